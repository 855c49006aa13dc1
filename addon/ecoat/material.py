"""The coating material and the scene wiring it needs (the thin bpy layer).

The material is a Texture Coordinate node (UVs) and a Tangent node (along the
UV map's U) feeding the ecoat OSL Script node, whose closure goes to the
output. Each light of the scene (point, sun, spot, area; up to eight) drives
one set of the shader's light inputs through drivers of type SUM with one
variable each (no Python expressions, so they run without auto-exec); the
light's type and shape are set when the lights are synced (on assignment and
by the refresh operator). Light linking keeps those lights off the coated
objects' built-in closures, so no light is counted twice.
"""

from __future__ import annotations

import bpy

from . import packing, paths, render

MAX_LIGHTS = 8
MATERIAL_TAG = "ecoat_dataset"  # custom property: the dataset a material shows
EXCLUDE_COLLECTION = "ecoat: coated objects"


def build_material(
    name: str, pack: packing.Pack, dataset: str, tiles_per_uv: float, mapping: str = "UV"
) -> bpy.types.Material:
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    tree = render.node_tree(mat)
    tree.nodes.clear()
    coords = tree.nodes.new("ShaderNodeTexCoord")
    coords.location = (-400, 0)
    tangent = tree.nodes.new("ShaderNodeTangent")
    tangent.direction_type = "UV_MAP"
    tangent.location = (-400, -250)
    script = tree.nodes.new("ShaderNodeScript")
    script.name = "ecoat_coating"
    script.mode = "EXTERNAL"
    script.filepath = str(paths.shader_path())
    script.location = (-100, 0)
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    output.location = (250, 0)
    if "BSDF" not in script.outputs:
        raise packing.EcoatError(
            f"the OSL shader '{script.filepath}' did not compile or its parameters could not be read "
            "(is Cycles' oslquery module on sys.path?)"
        )
    for key, value in packing.shader_inputs(pack).items():
        script.inputs[key].default_value = value
    script.inputs["tiles_per_uv"].default_value = tiles_per_uv
    tree.links.new(coords.outputs["UV"], script.inputs["uv"])
    tree.links.new(coords.outputs["Object"], script.inputs["object_position"])
    tree.links.new(coords.outputs["Normal"], script.inputs["object_normal"])
    tree.links.new(tangent.outputs["Tangent"], script.inputs["tangent"])
    tree.links.new(script.outputs["BSDF"], output.inputs["Surface"])
    mat.cycles.emission_sampling = "NONE"
    mat[MATERIAL_TAG] = str(dataset)
    # Relative to the .blend when there is one, so a project folder moves whole.
    mat.ecoat.dataset = bpy.path.relpath(str(dataset)) if bpy.data.filepath else str(dataset)
    mat.ecoat.representation = pack.manifest["representation"]
    mat.ecoat.images = pack.manifest["slot_count"]
    mat.ecoat.tile_mm = pack.manifest["tile_size_mm"]
    mat.ecoat.mapping = mapping
    apply_mapping(mat)
    _drive_artistic_controls(mat, script)
    return mat


def apply_mapping(mat: bpy.types.Material) -> None:
    """Writes the material's mapping settings into the shader."""
    script = mat.node_tree.nodes.get("ecoat_coating") if mat.node_tree else None
    if script is None:
        return
    script.inputs["mapping"].default_value = 1 if mat.ecoat.mapping == "TRIPLANAR" else 0
    script.inputs["tile_mm"].default_value = mat.ecoat.tile_mm
    script.inputs["randomize"].default_value = 1 if mat.ecoat.randomize else 0
    script.inputs["blend_width"].default_value = mat.ecoat.blend_width
    script.inputs["random_seed"].default_value = float(mat.ecoat.random_seed)


def _drive_artistic_controls(mat: bpy.types.Material, script) -> None:
    """The shader's artistic inputs follow the material's settings (keyframable)."""
    for name, size in (("exposure", None), ("flake_scale", None), ("tint", 3)):
        socket = script.inputs[name]
        for index in range(size) if size else (None,):
            fcurve = (
                socket.driver_add("default_value", index) if index is not None else socket.driver_add("default_value")
            )
            driver = fcurve.driver
            driver.type = "SUM"
            var = driver.variables[0] if driver.variables else driver.variables.new()
            var.type = "SINGLE_PROP"
            var.targets[0].id_type = "MATERIAL"
            var.targets[0].id = mat
            var.targets[0].data_path = f"ecoat.{name}" + (f"[{index}]" if index is not None else "")


def coating_materials() -> list[bpy.types.Material]:
    return [m for m in bpy.data.materials if MATERIAL_TAG in m and m.node_tree]


LIGHT_TYPES = {"POINT": 1, "SUN": 2, "SPOT": 3, "AREA": 4}
AREA_SHAPES = {"SQUARE": 0, "RECTANGLE": 1, "DISK": 2, "ELLIPSE": 3}
# Shader input suffix -> light data property driving it, per light type.
_SIZE_PROPERTY = {"POINT": "shadow_soft_size", "SPOT": "shadow_soft_size", "SUN": "angle", "AREA": "size"}
LIGHT_INPUTS = ("type", "position", "rotation", "scale", "color", "power", "size", "size_y", "sphere", "shape",
                "spot_size", "spot_blend")  # fmt: skip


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


def _clear_light_inputs(script) -> None:
    for i in range(MAX_LIGHTS):
        for name in LIGHT_INPUTS:
            socket = script.inputs[f"light{i}_{name}"]
            socket.driver_remove("default_value")
        script.inputs[f"light{i}_type"].default_value = 0
        script.inputs[f"light{i}_power"].default_value = 0.0


def scene_lights(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    """The lights the coating is driven from, in name order."""
    lights = [o for o in scene.objects if o.type == "LIGHT" and o.data.type in LIGHT_TYPES]
    return sorted(lights, key=lambda o: o.name)[:MAX_LIGHTS]


def light_warnings(scene: bpy.types.Scene) -> list[str]:
    """What the coating does not render of the scene's lights, for a report."""
    lights = sorted((o for o in scene.objects if o.type == "LIGHT"), key=lambda o: o.name)
    notes = []
    other = [o.name for o in lights if o.data.type not in LIGHT_TYPES]
    if other:
        notes.append(f"light type not supported; not driven: {', '.join(other)}")
    known = [o for o in lights if o.data.type in LIGHT_TYPES]
    if len(known) > MAX_LIGHTS:
        notes.append(
            f"at most {MAX_LIGHTS} lights are driven; left out: {', '.join(o.name for o in known[MAX_LIGHTS:])}"
        )
    spread = [o.name for o in known[:MAX_LIGHTS] if o.data.type == "AREA" and o.data.spread < 3.14159]
    if spread:
        notes.append(f"area light spread is taken as 180 degrees for: {', '.join(spread)}")
    return notes


def drive_lights(mat: bpy.types.Material, lights: list[bpy.types.Object]) -> None:
    script = mat.node_tree.nodes["ecoat_coating"]
    _clear_light_inputs(script)
    for i, light in enumerate(lights):
        kind = light.data.type
        inputs = {name: script.inputs[f"light{i}_{name}"] for name in LIGHT_INPUTS}
        inputs["type"].default_value = LIGHT_TYPES[kind]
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
            inputs["shape"].default_value = AREA_SHAPES[light.data.shape]
        if kind in ("POINT", "SPOT"):
            inputs["sphere"].default_value = 0 if getattr(light.data, "use_soft_falloff", True) else 1
        if kind == "SPOT":
            _driver(inputs["spot_size"], None, light, "property", "spot_size")
            _driver(inputs["spot_blend"], None, light, "property", "spot_blend")


def exclude_from_lights(objects, lights) -> None:
    """Light linking: the driven lights do not reach the coated objects' closures."""
    shared = bpy.data.collections.get(EXCLUDE_COLLECTION) or bpy.data.collections.new(EXCLUDE_COLLECTION)
    for light in lights:
        receivers = light.light_linking.receiver_collection
        if receivers is None:
            light.light_linking.receiver_collection = shared
            receivers = shared
        for obj in objects:
            if obj.name not in receivers.objects:
                receivers.objects.link(obj)
            # collection_objects runs parallel to objects and has no name lookup.
            index = list(receivers.objects).index(obj)
            receivers.collection_objects[index].light_linking.link_state = "EXCLUDE"


def coated_objects(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    mats = set(coating_materials())
    return [
        o
        for o in scene.objects
        if o.type == "MESH" and any(slot.material in mats for slot in o.material_slots if slot.material)
    ]


def sync_scene(scene: bpy.types.Scene) -> int:
    """Drives every coating material from the scene's lights; returns their count."""
    from .handlers import SIGNATURE_KEY, light_signature

    lights = scene_lights(scene)
    for mat in coating_materials():
        drive_lights(mat, lights)
    exclude_from_lights(coated_objects(scene), lights)
    scene[SIGNATURE_KEY] = light_signature(scene)
    return len(lights)


def use_cycles_osl(scene: bpy.types.Scene) -> None:
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.shading_system = True


def assign(objects, mat: bpy.types.Material) -> None:
    for obj in objects:
        if not obj.material_slots:
            obj.data.materials.append(mat)
        for slot in obj.material_slots:
            slot.material = mat
