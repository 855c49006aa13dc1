"""The scene's lights as the coating sees them: which lights, their signature,
the drivers that feed them into the shader, the world's table and warnings.

The shader evaluates up to ECOAT_MAX_LIGHTS lights (ecoat_contract.h). Each
light of the scene (point, sun, spot, area) drives one set of the shader's
light inputs through drivers of type SUM with one variable each (no Python
expressions, so they run without auto-exec); the light's type and shape are
set when the lights are synced (on assignment, by the refresh operator, and
by the handlers when the scene's light signature changes). The lights reach
the coating's fitted closures as they reach any material (no light linking):
the shader's emission adds only the data minus those closures, so no light is
counted twice. The world is synced with them (``world.py``).
"""

from __future__ import annotations

import math

import bpy

from . import contract, material, world

# The light-linking collection of earlier versions, which kept the lights off
# the closures; a scene synced now is freed of it.
OLD_EXCLUDE_COLLECTION = "ecoat: coated objects"
_world_problems: dict[str, str] = {}  # scene name -> what the last sync left out of the world
# Shader input suffix of light i: light{i}_{suffix} (osl/ecoat_inputs.h).
LIGHT_INPUTS = tuple(i.name for i in contract.light_inputs())
# Light data property driving light{i}_size, per light type.
_SIZE_PROPERTY = {"POINT": "shadow_soft_size", "SPOT": "shadow_soft_size", "SUN": "angle", "AREA": "size"}


def max_lights() -> int:
    return contract.get("MAX_LIGHTS")


def light_type_codes() -> dict[str, int]:
    """Blender light type -> the shader's light*_type (ECOAT_LIGHT_*)."""
    return {kind: contract.get(f"LIGHT_{kind}") for kind in ("POINT", "SUN", "SPOT", "AREA")}


def area_shape_codes() -> dict[str, int]:
    """Blender area shape -> the shader's light*_shape (ECOAT_SHAPE_*)."""
    return {shape: contract.get(f"SHAPE_{shape}") for shape in ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")}


def scene_lights(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    """The lights the coating is driven from, in name order."""
    codes = light_type_codes()
    lights = [o for o in scene.objects if o.type == "LIGHT" and o.data.type in codes]
    return sorted(lights, key=lambda o: o.name)[: max_lights()]


def signature(scene: bpy.types.Scene) -> str:
    """What the drivers depend on beyond the values they read: which lights,
    their types and shapes. A change means the lights must be synced again."""
    parts = [world.signature(scene), f"osl:{material.osl_runs(scene)}"]
    for obj in scene_lights(scene):
        data = obj.data
        parts.append(
            f"{obj.name}:{data.name}:{data.type}:{getattr(data, 'shape', '')}:{getattr(data, 'use_soft_falloff', '')}"
        )
    return "|".join(parts)


def warnings(scene: bpy.types.Scene) -> list[str]:
    """What the coating does not render of the scene's lights, for a report."""
    lights = sorted((o for o in scene.objects if o.type == "LIGHT"), key=lambda o: o.name)
    codes = light_type_codes()
    notes = []
    other = [o.name for o in lights if o.data.type not in codes]
    if other:
        notes.append(f"light type not supported; not driven: {', '.join(other)}")
    known = [o for o in lights if o.data.type in codes]
    limit = max_lights()
    if len(known) > limit:
        notes.append(f"at most {limit} lights are driven; left out: {', '.join(o.name for o in known[limit:])}")
    spread = [o.name for o in known[:limit] if o.data.type == "AREA" and o.data.spread < math.pi - 1e-5]
    if spread:
        notes.append(f"area light spread is taken as 180 degrees for: {', '.join(spread)}")
    problem = _world_problems.get(scene.name) or world.describe(scene)[1]
    if problem:
        notes.append(problem)
    return notes


def _driver(socket, index: int | None, light_obj, kind: str, path: str) -> None:
    fcurve = socket.driver_add("default_value", index) if index is not None else socket.driver_add("default_value")
    driver = fcurve.driver
    driver.type = "SUM"
    while driver.variables:
        driver.variables.remove(driver.variables[0])
    var = driver.variables.new()
    var.name = "v"
    target = var.targets[0]
    if kind == "transform":
        var.type = "TRANSFORMS"
        target.id = light_obj
        target.transform_type = path
        target.transform_space = "WORLD_SPACE"
        target.rotation_mode = "XYZ"
    else:
        var.type = "SINGLE_PROP"
        target.id_type = "LIGHT"
        target.id = light_obj.data
        target.data_path = path


def _clear_inputs(script) -> None:
    for i in range(max_lights()):
        for name in LIGHT_INPUTS:
            script.inputs[f"light{i}_{name}"].driver_remove("default_value")
        script.inputs[f"light{i}_type"].default_value = contract.get("LIGHT_OFF")
        script.inputs[f"light{i}_power"].default_value = 0.0


def drive(mat: bpy.types.Material, lights: list[bpy.types.Object]) -> None:
    """Drives the material's shader from `lights` (at most max_lights())."""
    script = mat.node_tree.nodes[material.SCRIPT_NODE]
    _clear_inputs(script)
    codes, shapes = light_type_codes(), area_shape_codes()
    for i, light in enumerate(lights):
        kind = light.data.type
        inputs = {name: script.inputs[f"light{i}_{name}"] for name in LIGHT_INPUTS}
        inputs["type"].default_value = codes[kind]
        for axis, letter in enumerate("XYZ"):
            _driver(inputs["position"], axis, light, "transform", f"LOC_{letter}")
            _driver(inputs["rotation"], axis, light, "transform", f"ROT_{letter}")
            _driver(inputs["scale"], axis, light, "transform", f"SCALE_{letter}")
        for k in range(3):
            _driver(inputs["color"], k, light, "property", f"color[{k}]")
        _driver(inputs["power"], None, light, "property", "energy")
        _driver(inputs["size"], None, light, "property", _SIZE_PROPERTY[kind])
        if kind == "AREA":
            _driver(inputs["size_y"], None, light, "property", "size_y")
            inputs["shape"].default_value = shapes[light.data.shape]
        if kind in ("POINT", "SPOT"):
            inputs["sphere"].default_value = 0 if getattr(light.data, "use_soft_falloff", True) else 1
        if kind == "SPOT":
            _driver(inputs["spot_size"], None, light, "property", "spot_size")
            _driver(inputs["spot_blend"], None, light, "property", "spot_blend")


def release_old_linking(scene: bpy.types.Scene) -> None:
    """Undoes the light linking earlier versions set (their own collection
    only; an artist's own linking is never touched)."""
    for obj in scene.objects:
        if obj.type == "LIGHT":
            receivers = obj.light_linking.receiver_collection
            if receivers is not None and receivers.name == OLD_EXCLUDE_COLLECTION:
                obj.light_linking.receiver_collection = None
    old = bpy.data.collections.get(OLD_EXCLUDE_COLLECTION)
    if old is not None and old.users == 0:
        bpy.data.collections.remove(old)


def sync(scene: bpy.types.Scene, can_bake: bool = True) -> int:
    """Drives every coating material from the scene's lights and points it at
    the world's table; returns the lights' count. A world that must be baked
    is baked only when `can_bake` (an operator, not a handler)."""
    lights = scene_lights(scene)
    mats = material.coating_materials()
    osl = material.osl_runs(scene)
    for mat in mats:
        drive(mat, lights)
        material.route(mat, osl)
    release_old_linking(scene)
    problem = world.sync(scene, [m.node_tree.nodes[material.SCRIPT_NODE] for m in mats], can_bake)
    if problem:
        _world_problems[scene.name] = problem
    else:
        _world_problems.pop(scene.name, None)
    scene.ecoat.light_signature = signature(scene)
    return len(lights)


def sync_if_changed(scene: bpy.types.Scene) -> bool:
    """Syncs when the lights changed since the last sync; True if it did."""
    if not material.coating_materials() or scene.ecoat.light_signature == signature(scene):
        return False
    sync(scene, can_bake=False)
    return True
