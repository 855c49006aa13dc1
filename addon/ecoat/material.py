"""The coating material and the scene wiring it needs (the thin bpy layer).

The material is a Texture Coordinate node feeding UVs into the ecoat OSL Script
node, whose closure goes to the output. Each point light of the scene drives
one set of the shader's light inputs through drivers of type SUM with one
variable each (no Python expressions, so they run without auto-exec). Light
linking keeps those lights off the coated objects' built-in closures, so no
light is counted twice.
"""

from __future__ import annotations

import bpy

from . import packing, paths, render

MAX_LIGHTS = 8
MATERIAL_TAG = "ecoat_dataset"  # custom property: the dataset a material shows
EXCLUDE_COLLECTION = "ecoat: coated objects"


def build_material(name: str, pack: packing.Pack, dataset: str, tiles_per_uv: float) -> bpy.types.Material:
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    tree = render.node_tree(mat)
    tree.nodes.clear()
    coords = tree.nodes.new("ShaderNodeTexCoord")
    coords.location = (-400, 0)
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
    tree.links.new(script.outputs["BSDF"], output.inputs["Surface"])
    mat.cycles.emission_sampling = "NONE"
    mat[MATERIAL_TAG] = str(dataset)
    return mat


def coating_materials() -> list[bpy.types.Material]:
    return [m for m in bpy.data.materials if MATERIAL_TAG in m and m.node_tree]


def _driver(socket, index: int | None, light_obj, kind: str, path: str) -> None:
    fcurve = socket.driver_add("default_value", index) if index is not None else socket.driver_add("default_value")
    driver = fcurve.driver
    driver.type = "SUM"
    while driver.variables:
        driver.variables.remove(driver.variables[0])
    var = driver.variables.new()
    var.name = "v"
    if kind == "location":
        var.type = "TRANSFORMS"
        target = var.targets[0]
        target.id = light_obj
        target.transform_type = path
        target.transform_space = "WORLD_SPACE"
    else:
        var.type = "SINGLE_PROP"
        target = var.targets[0]
        target.id_type = "LIGHT"
        target.id = light_obj.data
        target.data_path = path


def _clear_light_inputs(script) -> None:
    for i in range(MAX_LIGHTS):
        for name in (f"light{i}_position", f"light{i}_color", f"light{i}_power"):
            socket = script.inputs[name]
            socket.driver_remove("default_value")
        script.inputs[f"light{i}_power"].default_value = 0.0


def scene_point_lights(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    lights = [o for o in scene.objects if o.type == "LIGHT" and o.data.type == "POINT"]
    return sorted(lights, key=lambda o: o.name)[:MAX_LIGHTS]


def light_warnings(scene: bpy.types.Scene) -> list[str]:
    """What the coating does not render of the scene's lights, for a report."""
    lights = [o for o in scene.objects if o.type == "LIGHT"]
    notes = []
    other = sorted(o.name for o in lights if o.data.type != "POINT")
    if other:
        notes.append(f"only point lights reach the coating; not driven: {', '.join(other)}")
    points = sorted((o for o in lights if o.data.type == "POINT"), key=lambda o: o.name)
    if len(points) > MAX_LIGHTS:
        notes.append(
            f"at most {MAX_LIGHTS} point lights are driven; left out: {', '.join(o.name for o in points[MAX_LIGHTS:])}"
        )
    soft = sorted(o.name for o in points[:MAX_LIGHTS] if o.data.shadow_soft_size > 0.0)
    if soft:
        notes.append(f"light radius is ignored (lit as a point) for: {', '.join(soft)}")
    return notes


def drive_lights(mat: bpy.types.Material, lights: list[bpy.types.Object]) -> None:
    script = mat.node_tree.nodes["ecoat_coating"]
    _clear_light_inputs(script)
    for i, light in enumerate(lights):
        position = script.inputs[f"light{i}_position"]
        for axis, transform in enumerate(("LOC_X", "LOC_Y", "LOC_Z")):
            _driver(position, axis, light, "location", transform)
        color = script.inputs[f"light{i}_color"]
        for k in range(3):
            _driver(color, k, light, "property", f"color[{k}]")
        _driver(script.inputs[f"light{i}_power"], None, light, "property", "energy")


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
    """Drives every coating material from the scene's point lights; returns their count."""
    lights = scene_point_lights(scene)
    for mat in coating_materials():
        drive_lights(mat, lights)
    exclude_from_lights(coated_objects(scene), lights)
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
