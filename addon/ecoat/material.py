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
OUTPUT_NODE = "ecoat output"  # Cycles: the OSL shader, or the fitted closures where OSL cannot run
EEVEE_OUTPUT_NODE = "ecoat eevee output"  # EEVEE and the viewport: the fitted closures
# The fitted closures (closure_fit.h) as Cycles' and EEVEE's own nodes.
FIT_DIFFUSE, FIT_GLOSSY, FIT_COAT, FIT_SUM = "ecoat fit diffuse", "ecoat fit glossy", "ecoat fit coat", "ecoat fit"
# Shader inputs linked from the Texture Coordinate and Tangent nodes.
LINKED_INPUTS = ("uv", "tangent", "object_position", "object_normal")
# The material's ecoat settings the shader reads, each driven into the input
# of the same name (a driver reads an enum as its index and a bool as 0/1,
# which are the shader's codes); (name, components).
DRIVEN_SETTINGS = (
    *(("exposure", 1), ("tint", 3), ("flake_scale", 1), ("mapping", 1), ("tiles_per_uv", 1), ("tile_mm", 1)),
    *(("randomize", 1), ("blend_width", 1), ("random_seed", 1), ("filter_lookups", 1), ("magnification", 1)),
    ("stochastic_lookups", 1),
)
ARTISTIC_INPUTS = tuple(name for name, _ in DRIVEN_SETTINGS)
# Shader inputs left at the shader's defaults (sampling), and the world's
# light table, map and rotation, set when the lights are synced (``world.py``).
SCENE_INPUTS = ("light_strata", "world_samples", "world_table", "world_map", "world_rotation")


def build_material(name: str, pack: packing.Pack, dataset: str, share: bool = False) -> bpy.types.Material:
    """The coating material for `dataset`, built in a fresh datablock: a
    failure at any step removes it and leaves every existing material as it
    was. Each call makes its own material (Blender numbers the name when it
    is taken), so objects coated one after the other keep their own
    settings; with `share`, an existing coating material of the same
    dataset is returned instead, as it is."""
    if share:
        for existing in coating_materials():
            if _same_file(existing.ecoat.dataset, dataset):
                return existing
    mat = bpy.data.materials.new(name)
    try:
        _fill_material(mat, pack, dataset)
    except BaseException:
        bpy.data.materials.remove(mat)
        raise
    return mat


def _same_file(a: str, b: str) -> bool:
    from pathlib import Path

    try:
        return Path(bpy.path.abspath(a)).resolve() == Path(bpy.path.abspath(b)).resolve()
    except OSError:
        return False


def _fill_material(mat: bpy.types.Material, pack: packing.Pack, dataset: str) -> None:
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
    script.location = (-100, 0)
    _compile_shader(script)
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    output.name = OUTPUT_NODE
    output.target = "CYCLES"
    output.location = (250, 0)
    _build_fit(tree)
    if "BSDF" not in script.outputs:
        raise packing.EcoatError(
            f"the OSL shader '{script.filepath}' did not compile or its parameters could not be read "
            "(is Cycles' oslquery module on sys.path?)"
        )
    apply_pack(script, pack)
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
    drive_settings(mat)


def _compile_shader(script) -> None:
    """Points the Script node at the shader. Blender compiles it (and gives
    the node its sockets) only while Cycles is the scene's engine, so Cycles
    is the engine for that moment and the artist's engine is put back."""
    scene = bpy.context.scene
    engine = scene.render.engine if scene else None
    try:
        if scene is not None:
            scene.render.engine = "CYCLES"
        script.filepath = str(paths.shader_path())
    finally:
        if scene is not None:
            scene.render.engine = engine


def _build_fit(tree) -> None:
    """The fitted closures in plain nodes: a Diffuse BSDF, a Glossy BSDF (GGX)
    and a Principled BSDF holding only its coat (black base, no specular),
    added; EEVEE's output shows them, and Cycles' where OSL cannot run."""
    diffuse = tree.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.name = FIT_DIFFUSE
    glossy = tree.nodes.new("ShaderNodeBsdfAnisotropic")  # Cycles' Glossy BSDF
    glossy.name = FIT_GLOSSY
    glossy.distribution = "GGX"
    coat = tree.nodes.new("ShaderNodeBsdfPrincipled")
    coat.name = FIT_COAT
    coat.inputs["Base Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    coat.inputs["Specular IOR Level"].default_value = 0.0
    first = tree.nodes.new("ShaderNodeAddShader")
    total = tree.nodes.new("ShaderNodeAddShader")
    total.name = FIT_SUM
    for k, node in enumerate((diffuse, glossy, coat)):
        node.location = (-100, -350 - 200 * k)
    first.location, total.location = (100, -400), (250, -450)
    tree.links.new(diffuse.outputs["BSDF"], first.inputs[0])
    tree.links.new(glossy.outputs["BSDF"], first.inputs[1])
    tree.links.new(first.outputs["Shader"], total.inputs[0])
    tree.links.new(coat.outputs["BSDF"], total.inputs[1])
    eevee = tree.nodes.new("ShaderNodeOutputMaterial")
    eevee.name = EEVEE_OUTPUT_NODE
    eevee.target = "EEVEE"
    eevee.location = (450, -450)
    tree.links.new(total.outputs["Shader"], eevee.inputs["Surface"])


def _apply_fit(tree, inputs: dict) -> None:
    """The pack's fitted closures onto the plain nodes (materials made before
    the fit existed have none: they keep rendering through OSL only)."""
    if FIT_SUM not in tree.nodes:
        return
    diffuse, glossy, coat = tree.nodes[FIT_DIFFUSE], tree.nodes[FIT_GLOSSY], tree.nodes[FIT_COAT]
    diffuse.inputs["Color"].default_value = (*inputs["diffuse_albedo"], 1.0)
    diffuse.inputs["Roughness"].default_value = 0.0
    glossy.inputs["Color"].default_value = (*inputs["glossy_color"], 1.0)
    glossy.inputs["Roughness"].default_value = inputs["glossy_roughness"]
    coat.inputs["Coat Weight"].default_value = min(1.0, inputs["coat_weight"])
    coat.inputs["Coat IOR"].default_value = inputs["coat_ior"]
    coat.inputs["Coat Roughness"].default_value = inputs["coat_roughness"]


def route(mat: bpy.types.Material, osl: bool) -> None:
    """Cycles' output takes the OSL shader where OSL runs, else the fitted
    closures (which need no OSL): never a black object."""
    tree = mat.node_tree
    output, script = tree.nodes.get(OUTPUT_NODE), tree.nodes.get(SCRIPT_NODE)
    if output is None or script is None or FIT_SUM not in tree.nodes:
        return
    source = script.outputs["BSDF"] if osl else tree.nodes[FIT_SUM].outputs["Shader"]
    links = output.inputs["Surface"].links
    if not links or links[0].from_socket != source:
        tree.links.new(source, output.inputs["Surface"])


def osl_runs(scene: bpy.types.Scene) -> bool:
    """Whether Cycles runs the OSL shader in this scene (on the CPU: the
    shader's trace() calls keep it off OptiX)."""
    return scene.render.engine == "CYCLES" and scene.cycles.shading_system and scene.cycles.device == "CPU"


def apply_pack(script, pack: packing.Pack) -> None:
    """Sets the Script node's inputs that the pack decides, as the pack says,
    and the fitted closures' nodes. Colour sockets hold RGBA; the pack's
    colours are RGB."""
    inputs = packing.shader_inputs(pack)
    for key, value in inputs.items():
        socket = script.inputs[key]
        socket.default_value = (*value, 1.0) if socket.type == "RGBA" and len(value) == 3 else value
    _apply_fit(script.id_data, inputs)


def drive_settings(mat: bpy.types.Material) -> None:
    """Every setting of the material's ecoat group drives the shader input of
    its name, so keyframes render frame by frame."""
    script = mat.node_tree.nodes[SCRIPT_NODE]
    for name, size in DRIVEN_SETTINGS:
        socket = script.inputs[name]
        for index in range(size) if size > 1 else (None,):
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


def uv_metres_per_unit(obj: bpy.types.Object) -> float:
    """World-space metres one unit of the object's active UV map spans: the
    square root of the mesh's world area over its UV area (object scale and
    the scene's unit scale included). Raises EcoatError naming the object
    when it has no UV map or a degenerate one."""
    import numpy as np

    mesh = obj.data
    if not mesh.uv_layers.active:
        raise packing.EcoatError(f"mesh '{obj.name}' has no UV map: use triplanar mapping or set tiles per UV")
    mesh.calc_loop_triangles()
    tris = len(mesh.loop_triangles)
    if tris == 0:
        raise packing.EcoatError(f"mesh '{obj.name}' has no faces to coat")
    verts = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", verts)
    verts = verts.reshape(-1, 3) @ np.array(obj.matrix_world)[:3, :3].T
    tri_verts = np.empty(tris * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("vertices", tri_verts)
    tri_loops = np.empty(tris * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("loops", tri_loops)
    uv = np.empty(len(mesh.loops) * 2)
    mesh.uv_layers.active.data.foreach_get("uv", uv)
    p = verts[tri_verts].reshape(-1, 3, 3)
    t = uv.reshape(-1, 2)[tri_loops].reshape(-1, 3, 2)
    world = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    if not uv_area > 1e-12 or not world > 0:
        raise packing.EcoatError(f"mesh '{obj.name}': its UV map covers no area: unwrap it or use triplanar mapping")
    scale = bpy.context.scene.unit_settings.scale_length if bpy.context.scene else 1.0
    return float(np.sqrt(world / uv_area)) * scale


def physical_tiles_per_uv(objects, tile_mm: float) -> float:
    """Tiles per UV unit that give the tile its measured size on `objects`
    (their mean, weighted alike, when their UV densities differ)."""
    metres = [uv_metres_per_unit(obj) for obj in objects]
    return sum(metres) / len(metres) * 1000.0 / tile_mm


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


def osl_problems(scene: bpy.types.Scene) -> list[str]:
    """Why the coating would not render its data in this scene, for a report."""
    problems = []
    if scene.render.engine != "CYCLES" or not scene.cycles.shading_system:
        problems.append(
            "the coating renders its data in Cycles with Open Shading Language, which this scene has off; "
            "until then it renders its fitted closures (no flakes)"
        )
    if scene.render.engine == "CYCLES" and scene.cycles.device == "GPU":
        problems.append(
            "the coating's shader runs on the CPU (its trace() calls keep it off OptiX); "
            "on the GPU it renders its fitted closures (no flakes)"
        )
    return problems


def use_cycles_osl(scene: bpy.types.Scene) -> None:
    """Cycles with OSL; the render device stays as the artist set it."""
    scene.render.engine = "CYCLES"
    scene.cycles.shading_system = True


def target_slots(obj: bpy.types.Object, which: str, indices: list[int] | None = None) -> list[int]:
    """The material slots of `obj` an assignment coats: the active one, all,
    or the listed indices; a mesh without slots gets one."""
    if indices:
        bad = [i for i in indices if not 0 <= i < len(obj.material_slots)]
        if bad:
            raise packing.EcoatError(
                f"mesh '{obj.name}' has {len(obj.material_slots)} material slot(s), no slot {bad[0]}"
            )
        return sorted(set(indices))
    if not obj.material_slots:
        return [0]
    return list(range(len(obj.material_slots))) if which == "ALL" else [obj.active_material_index]


def assign(objects, mat: bpy.types.Material, which: str = "ACTIVE", indices: list[int] | None = None) -> None:
    """Puts `mat` into the chosen slots of each object, and nowhere else."""
    for obj in objects:
        slots = target_slots(obj, which, indices)
        if not obj.material_slots:
            obj.data.materials.append(mat)
            continue
        for index in slots:
            obj.material_slots[index].material = mat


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
        # The shader's path was saved as it was on the machine that saved the
        # .blend (an extension folder, a checkout): point it at this one's.
        if not Path(bpy.path.abspath(script.filepath)).is_file():
            try:
                _compile_shader(script)
            except EcoatError as e:
                problems.append(f"{mat.name}: {e}")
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
