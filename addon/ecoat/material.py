"""The coating material (the thin bpy layer).

The material is a Texture Coordinate node (UVs) and a Tangent node (along the
UV map's U) feeding the ecoat OSL Script node, whose closure goes to the
output. The Script node's inputs come in three groups, and each has one
owner: the pack's (``ecoat_pack.json``'s "shader_inputs", copied as they are),
the scene's (linked coordinates here, lights in ``lights.py``) and the
artist's (the material's ``ecoat`` settings, driven or written here).
"""

from __future__ import annotations

import bpy

from . import packing, paths, render

SCRIPT_NODE = "ecoat_coating"
# Shader inputs linked from the Texture Coordinate and Tangent nodes.
LINKED_INPUTS = ("uv", "tangent", "object_position", "object_normal")
# Shader inputs the material's ecoat settings set (driven or written).
ARTISTIC_INPUTS = ("exposure", "tint", "flake_scale", "mapping", "tile_mm", "randomize", "blend_width", "random_seed")
# Shader inputs the add-on sets from the assign operator and keeps at their defaults.
SCENE_INPUTS = ("tiles_per_uv", "light_strata")


def build_material(
    name: str, pack: packing.Pack, dataset: str, tiles_per_uv: float, mapping: str = "UV"
) -> bpy.types.Material:
    """The coating material for `dataset`, built in a fresh datablock: a
    failure at any step removes it and leaves every existing material as it
    was. A coating material of the same name showing the same dataset is
    then replaced by the new one everywhere it is used; one showing another
    dataset (another file of the same name) is kept, and the new one gets a
    name of its own."""
    existing = bpy.data.materials.get(name)
    mat = bpy.data.materials.new(name)
    try:
        _fill_material(mat, pack, dataset, tiles_per_uv, mapping)
    except BaseException:
        bpy.data.materials.remove(mat)
        raise
    if existing is not None and is_coating(existing) and _same_file(existing.ecoat.dataset, dataset):
        existing.user_remap(mat)
        bpy.data.materials.remove(existing)
        mat.name = name
    return mat


def _same_file(a: str, b: str) -> bool:
    from pathlib import Path

    try:
        return Path(bpy.path.abspath(a)).resolve() == Path(bpy.path.abspath(b)).resolve()
    except OSError:
        return False


def _fill_material(mat: bpy.types.Material, pack: packing.Pack, dataset: str, tiles_per_uv: float, mapping: str):
    tree = render.node_tree(mat)
    tree.nodes.clear()
    coords = tree.nodes.new("ShaderNodeTexCoord")
    coords.location = (-400, 0)
    tangent = tree.nodes.new("ShaderNodeTangent")
    tangent.direction_type = "UV_MAP"
    tangent.location = (-400, -250)
    script = tree.nodes.new("ShaderNodeScript")
    script.name = SCRIPT_NODE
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
    apply_pack(script, pack)
    script.inputs["tiles_per_uv"].default_value = tiles_per_uv
    tree.links.new(coords.outputs["UV"], script.inputs["uv"])
    tree.links.new(coords.outputs["Object"], script.inputs["object_position"])
    tree.links.new(coords.outputs["Normal"], script.inputs["object_normal"])
    tree.links.new(tangent.outputs["Tangent"], script.inputs["tangent"])
    tree.links.new(script.outputs["BSDF"], output.inputs["Surface"])
    mat.cycles.emission_sampling = "NONE"
    # Relative to the .blend when there is one, so a project folder moves whole.
    mat.ecoat.dataset = bpy.path.relpath(str(dataset)) if bpy.data.filepath else str(dataset)
    mat.ecoat.representation = pack.manifest["representation"]
    mat.ecoat.images = pack.manifest["slot_count"]
    mat.ecoat.tile_mm = pack.manifest["tile_size_mm"]
    mat.ecoat.mapping = mapping
    apply_mapping(mat)
    _drive_artistic_controls(mat, script)


def apply_pack(script, pack: packing.Pack) -> None:
    """Sets the Script node's inputs that the pack decides, as the pack says.
    Colour sockets hold RGBA; the pack's colours are RGB."""
    for key, value in packing.shader_inputs(pack).items():
        socket = script.inputs[key]
        socket.default_value = (*value, 1.0) if socket.type == "RGBA" and len(value) == 3 else value


def apply_mapping(mat: bpy.types.Material) -> None:
    """Writes the material's mapping settings into the shader."""
    script = mat.node_tree.nodes.get(SCRIPT_NODE) if mat.node_tree else None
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


def is_coating(mat: bpy.types.Material | None) -> bool:
    """A material made by build_material (its settings name a dataset)."""
    return bool(mat is not None and mat.ecoat.dataset and mat.node_tree and SCRIPT_NODE in mat.node_tree.nodes)


def coating_materials() -> list[bpy.types.Material]:
    return [m for m in bpy.data.materials if is_coating(m)]


def coated_objects(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    mats = set(coating_materials())
    return [
        o
        for o in scene.objects
        if o.type == "MESH" and any(slot.material in mats for slot in o.material_slots if slot.material)
    ]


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


def revive_drivers() -> int:
    """Drivers that failed while the add-on was not registered (a .blend opened
    before it) are marked invalid and never run again; mark them valid."""
    revived = 0
    for mat in coating_materials():
        anim = mat.node_tree.animation_data
        for fcurve in anim.drivers if anim else []:
            if not fcurve.driver.is_valid:
                fcurve.driver.is_valid = True
                revived += 1
    return revived


def relink_packs() -> list[str]:
    """Coatings whose packed textures are missing (a .blend opened on another
    machine, or a cleared cache) are packed again from their dataset.
    Returns what could not be relinked, for the console."""
    from pathlib import Path

    from .errors import EcoatError

    problems = []
    for mat in coating_materials():
        script = mat.node_tree.nodes.get(SCRIPT_NODE)
        if script is None:
            continue
        # Verified by content (sizes and checksums the pack recorded), not only
        # by the files being there: a truncated or zeroed pack is made again.
        if packing.pack_problem(Path(script.inputs["cells"].default_value).parent) is None:
            continue
        dataset = Path(bpy.path.abspath(mat.ecoat.dataset))
        try:
            pack = packing.ensure_pack(dataset)
        except EcoatError as e:
            problems.append(f"{mat.name}: {e}")
            continue
        apply_pack(script, pack)
    return problems
