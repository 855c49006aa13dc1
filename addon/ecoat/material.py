"""The coating material (the thin bpy layer).

The material renders in one of two ways (docs/native.md), by its Quality setting:

- **Measured**: a Texture Coordinate node (UVs) and a Tangent node (along the
  UV map's U) feeding the ecoat OSL Script node, whose closure goes to
  Cycles' output. The Script node's inputs come in three groups, and each has
  one owner: the pack's (``ecoat_pack.json``'s "shader_inputs", copied as
  they are), the scene's (linked coordinates here, lights in ``lights.py``)
  and the artist's (the material's ``ecoat`` settings, driven or written here).
- **Native**: the pack's per-texel flake textures and its base lobes in
  Cycles' and EEVEE's own nodes (no Script node), so every device, EEVEE and
  the denoising passes render them. EEVEE's output always shows Native, and
  Cycles' does wherever Measured cannot run (a GPU device, OSL off): never
  black, the device never switched.
"""

from __future__ import annotations

from pathlib import Path

import bpy

from . import contract, packing, paths, render

SCRIPT_NODE = "ecoat_coating"
OUTPUT_NODE = "ecoat output"  # Cycles: the OSL shader (Measured), else the Native nodes
EEVEE_OUTPUT_NODE = "ecoat eevee output"  # EEVEE and the viewport: the Native nodes
# The fitted closures of materials made before Native (replaced by the Native
# nodes when their pack is applied again).
OLD_FIT_NODES = ("ecoat fit diffuse", "ecoat fit glossy", "ecoat fit coat", "ecoat fit")
# The Native rendering (docs/native.md) in Cycles' and EEVEE's own nodes, inline in
# the material's tree beside the Script node: its drivers then live, as the
# Script node's do, in the material's own tree (a copied material keeps its
# own, revive_drivers finds them) and no node group datablock can be shared
# or orphaned between materials.
NATIVE_SUM = "ecoat native"  # the Native closures' sum: EEVEE's output, and Cycles' where Measured cannot run
NATIVE_DIFFUSE, NATIVE_GLOSSY = "ecoat native diffuse", "ecoat native glossy"
NATIVE_COAT, NATIVE_FLAKES = "ecoat native coat", "ecoat native flakes"
NATIVE_FRAME = "ecoat native frame"
# The pack's per-texel textures (the manifest's "native" keys) -> Image Texture node names.
NATIVE_TEXTURES = {
    "flake_normal": "ecoat native flake normal",
    "flake_color": "ecoat native flake color",
    "flake_roughness": "ecoat native flake roughness",
    "view_color": "ecoat native view color",
}
# The pack's base (the manifest's "native" values) -> the RGB or Value node holding it.
NATIVE_BASE = {
    "diffuse_albedo": "ecoat native diffuse albedo",
    "glossy_color": "ecoat native glossy color",
    "glossy_roughness": "ecoat native glossy roughness",
}
# The pack's representation, for Randomize Tiles' turns (a Value node: 1 where
# the data have no azimuths, 0 where they have, as the shader's `azimuthal`).
NATIVE_ISOTROPIC = "ecoat native isotropic"
ISOTROPIC_REPRESENTATIONS = ("isotropic", "bivariate-isotropic")
# The material's ecoat settings the Native nodes read, each driven into a
# Value node (an RGB node for the tint) named "ecoat native <setting>".
NATIVE_SETTINGS = (
    *(("exposure", 1), ("tint", 3), ("flake_scale", 1), ("mapping", 1), ("tiles_per_uv", 1), ("tile_mm", 1)),
    *(("randomize", 1), ("random_seed", 1)),
)
# The shader's inputs by owner (osl/ecoat_inputs.h, read by contract.py):
# linked from the Texture Coordinate and Tangent nodes; the material's ecoat
# settings the shader reads, each driven into the input of the same name (a
# driver reads an enum as its index and a bool as 0/1, which are the shader's
# codes), as (name, components); left at the shader's defaults (sampling) or
# set when the lights are synced (the world's table, map and rotation,
# ``world.py``).
LINKED_INPUTS = tuple(i.name for i in contract.shader_inputs("LINKED"))
DRIVEN_SETTINGS = tuple((i.name, i.components) for i in contract.shader_inputs("ARTIST"))
ARTISTIC_INPUTS = tuple(name for name, _ in DRIVEN_SETTINGS)
SCENE_INPUTS = tuple(i.name for i in contract.shader_inputs("SCENE"))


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
    _build_native(tree)
    if "BSDF" not in script.outputs:
        raise packing.EcoatError(
            f"the OSL shader '{script.filepath}' did not compile or its parameters could not be read "
            "(is Cycles' oslquery module on sys.path?)"
        )
    apply_pack(mat, pack)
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
    scene = bpy.context.scene
    route(mat, scene is not None and osl_runs(scene))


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


class _Nodes:
    """Adds nodes to a tree, inside a frame, each at the next place of a grid;
    a value given for an input is linked when it is a socket, else set."""

    def __init__(self, tree, frame):
        self.tree, self.frame, self.count = tree, frame, 0

    def new(self, kind: str, name: str | None = None, **props):
        node = self.tree.nodes.new(kind)
        node.parent = self.frame
        if name:
            node.name = node.label = name
        for key, value in props.items():
            setattr(node, key, value)
        node.location = (-1600 + 190 * (self.count // 10), -700 - 160 * (self.count % 10))
        self.count += 1
        return node

    def feed(self, socket, value) -> None:
        if isinstance(value, bpy.types.NodeSocket):
            self.tree.links.new(value, socket)
        else:
            socket.default_value = value

    def math(self, operation: str, *values):
        node = self.new("ShaderNodeMath", operation=operation)
        for socket, value in zip(node.inputs, values, strict=False):
            self.feed(socket, value)
        return node.outputs[0]

    def vmath(self, operation: str, *values, scale=None):
        node = self.new("ShaderNodeVectorMath", operation=operation)
        for socket, value in zip(node.inputs, values, strict=False):
            self.feed(socket, value)
        if scale is not None:
            self.feed(node.inputs["Scale"], scale)
        return node.outputs["Value" if operation in ("DOT_PRODUCT", "LENGTH") else "Vector"]

    def mix(self, factor, a, b):
        """a where `factor` is 0, b where it is 1 (vectors)."""
        node = self.new("ShaderNodeMix", data_type="VECTOR")
        for index, value in ((0, factor), (4, a), (5, b)):
            self.feed(node.inputs[index], value)
        return node.outputs[1]

    def combine(self, x, y, z):
        node = self.new("ShaderNodeCombineXYZ")
        for socket, value in zip(node.inputs, (x, y, z), strict=True):
            self.feed(socket, value)
        return node.outputs[0]

    def separate(self, vector):
        node = self.new("ShaderNodeSeparateXYZ")
        self.feed(node.inputs[0], vector)
        return tuple(node.outputs)

    def turn(self, vector, angle, invert: bool = False):
        """`vector` turned about +z by `angle` (counter-clockwise), or back."""
        node = self.new("ShaderNodeVectorRotate", rotation_type="Z_AXIS", invert=invert)
        self.feed(node.inputs["Vector"], vector)
        self.feed(node.inputs["Angle"], angle)
        return node.outputs[0]

    def to_world(self, vector):
        node = self.new("ShaderNodeVectorTransform", vector_type="VECTOR", convert_from="OBJECT", convert_to="WORLD")
        self.feed(node.inputs[0], vector)
        return node.outputs[0]

    def image(self, name: str, vector, interpolation: str, extension: str):
        node = self.new("ShaderNodeTexImage", name, interpolation=interpolation, extension=extension)
        self.feed(node.inputs["Vector"], vector)
        return node.outputs["Color"]


def _build_native(tree) -> None:
    """The Native nodes (docs/native.md), replacing the fitted closures of materials
    made before them: the base (a Diffuse BSDF and a Glossy BSDF, GGX, their
    colours times the pack's colour by the view angle), a Principled BSDF
    holding only its coat (black base, no specular), and the flakes (a Glossy
    BSDF, GGX, whose colour, roughness and normal are the pack's per-texel
    textures), added. The tiles lie as the OSL shader lays them: the UV map
    times tiles per UV over the flake scale, or triplanar along the object
    normal's dominant axis with the tile's size in mm; Randomize Tiles lays
    irregular cells of about half a tile, each turning (and, for isotropic data,
    mirroring) and shifting the tile at random, and turns the flake normal with
    it. Exposure and tint scale the base and the flakes, not the
    coat (the shader's `artistic`). EEVEE's output shows the sum."""
    from math import pi

    for name in (*OLD_FIT_NODES, NATIVE_SUM, NATIVE_FRAME):
        if name in tree.nodes:
            tree.nodes.remove(tree.nodes[name])
    frame = tree.nodes.new("NodeFrame")
    frame.name, frame.label = NATIVE_FRAME, "ecoat Native"
    b = _Nodes(tree, frame)
    setting = {
        name: b.new("ShaderNodeRGB" if size == 3 else "ShaderNodeValue", f"ecoat native {name}").outputs[0]
        for name, size in NATIVE_SETTINGS
    }
    base = {
        key: b.new("ShaderNodeValue" if key == "glossy_roughness" else "ShaderNodeRGB", name).outputs[0]
        for key, name in NATIVE_BASE.items()
    }
    coords = b.new("ShaderNodeTexCoord")
    geometry = b.new("ShaderNodeNewGeometry")

    # Tile coordinates. UV: the map times tiles per UV over the flake scale.
    scale = b.math("DIVIDE", 1.0, b.math("MAXIMUM", setting["flake_scale"], 0.01))
    p_uv = b.vmath("SCALE", coords.outputs["UV"], scale=b.math("MULTIPLY", setting["tiles_per_uv"], scale))
    # Triplanar: along the object normal's dominant axis k, u and v on the
    # other two (x: y, z; y: x, z; z: x, y), in metres (each axis times the
    # object's scale along it), tile_mm per tile; u flipped where n_k < 0, so
    # that no face shows its tiles mirrored.
    nx, ny, nz = b.separate(coords.outputs["Normal"])
    ax, ay, az = (b.math("ABSOLUTE", c) for c in (nx, ny, nz))
    largest = b.math("MAXIMUM", ax, b.math("MAXIMUM", ay, az))
    is_x = b.math("COMPARE", ax, largest, 0.0)
    is_y = b.math("MULTIPLY", b.math("COMPARE", ay, largest, 0.0), b.math("SUBTRACT", 1.0, is_x))
    is_z = b.math("SUBTRACT", b.math("SUBTRACT", 1.0, is_x), is_y)
    axis_scale = [b.vmath("LENGTH", b.to_world(axis)) for axis in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    sx, sy, sz = b.separate(b.vmath("MULTIPLY", coords.outputs["Object"], b.combine(*axis_scale)))
    u = b.math("MULTIPLY_ADD", is_x, b.math("SUBTRACT", sy, sx), sx)
    v = b.math("MULTIPLY_ADD", is_z, b.math("SUBTRACT", sy, sz), sz)
    n_k = b.math("MULTIPLY_ADD", is_x, nx, b.math("MULTIPLY_ADD", is_y, ny, b.math("MULTIPLY", is_z, nz)))
    flip = b.math("MULTIPLY_ADD", b.math("LESS_THAN", n_k, 0.0), -2.0, 1.0)
    per_metre = b.math("MULTIPLY", b.math("DIVIDE", 1000.0, b.math("MAXIMUM", setting["tile_mm"], 1e-3)), scale)
    p_tri = b.combine(b.math("MULTIPLY", b.math("MULTIPLY", flip, u), per_metre), b.math("MULTIPLY", v, per_metre), 0.0)
    p = b.mix(setting["mapping"], p_uv, p_tri)
    # Randomize Tiles, as the shader lays the cells (osl/ecoat_mapping.h,
    # ecoat_tile_cell): irregular cells (a Voronoi Texture of one point per
    # square of a lattice of RANDOM_CELLS_PER_TILE squares per tile), each
    # showing the tile turned about its point and shifted by (r_u, r_v) of a
    # tile, so that no cell lattice shows and no cell holds a whole tile. r,
    # r_u and r_v are three independent draws of a White Noise of the cell's
    # point and the seed: its Value and its Color's green and blue (its red is
    # its Value). The turn is what the data allow: without azimuths
    # (isotropic data, whose flake normals' azimuths are drawn anyway) any
    # angle 2 pi frac(2 r) and a mirror image (v -> -v) where floor(2 r) is 1,
    # so that the tile's motifs point every way; with azimuths a half turn
    # where floor(2 r) is 1, which keeps a grain at any angle. No blend band
    # at the borders (Cycles' nodes draw no random number per sample).
    cells = b.new("ShaderNodeTexVoronoi", voronoi_dimensions="2D", feature="F1", distance="EUCLIDEAN")
    b.feed(cells.inputs["Vector"], p)
    b.feed(cells.inputs["Scale"], float(contract.get("RANDOM_CELLS_PER_TILE")))
    b.feed(cells.inputs["Randomness"], 1.0)
    centre = cells.outputs["Position"]
    centre_u, centre_v, _ = b.separate(centre)
    noise = b.new("ShaderNodeTexWhiteNoise", noise_dimensions="3D")
    b.feed(noise.inputs["Vector"], b.combine(centre_u, centre_v, setting["random_seed"]))
    twice = b.math("MULTIPLY", noise.outputs["Value"], 2.0)
    half = b.math("FLOOR", twice)
    isotropic = b.math("MULTIPLY", setting["randomize"], b.new("ShaderNodeValue", NATIVE_ISOTROPIC).outputs[0])
    any_angle = b.math("MULTIPLY", b.math("SUBTRACT", twice, half), 2 * pi)
    half_turn = b.math("MULTIPLY", half, pi)
    angle = b.math(
        "MULTIPLY",
        setting["randomize"],
        b.math("MULTIPLY_ADD", isotropic, b.math("SUBTRACT", any_angle, half_turn), half_turn),
    )
    mirror = b.combine(1.0, b.math("MULTIPLY_ADD", b.math("MULTIPLY", isotropic, half), -2.0, 1.0), 1.0)
    _, r_u, r_v = b.separate(noise.outputs["Color"])
    turned = b.vmath("MULTIPLY", b.turn(b.vmath("SUBTRACT", p, centre), angle), mirror)
    shifted = b.vmath("ADD", turned, b.combine(r_u, r_v, 0.0))
    tile = b.mix(setting["randomize"], p, shifted)

    # The per-texel textures: up close each texel is a flake (Closest), far
    # away a pixel's samples average them; the tile repeats.
    flake_normal = b.image(NATIVE_TEXTURES["flake_normal"], tile, "Closest", "REPEAT")
    flake_color = b.image(NATIVE_TEXTURES["flake_color"], tile, "Closest", "REPEAT")
    flake_roughness = b.image(NATIVE_TEXTURES["flake_roughness"], tile, "Closest", "REPEAT")
    facing = b.new("ShaderNodeLayerWeight")
    facing.inputs["Blend"].default_value = 0.5
    view = b.image(NATIVE_TEXTURES["view_color"], b.combine(facing.outputs["Facing"], 0.5, 0.0), "Linear", "EXTEND")

    # The flake normal: decoded, mirrored and turned back as its tile was
    # mirrored and turned (the tile's frame turns the other way), then a tangent-space normal map
    # along the UV map's U, or (triplanar) the projection's frame in world
    # space: t = flip x the object's u axis made orthogonal to N, b = N x t.
    n_tile = b.vmath("MULTIPLY_ADD", flake_normal, (2.0, 2.0, 2.0), (-1.0, -1.0, -1.0))
    n_surface = b.turn(b.vmath("MULTIPLY", n_tile, mirror), angle, invert=True)
    normal_map = b.new("ShaderNodeNormalMap", space="TANGENT")
    normal_map.inputs["Strength"].default_value = 1.0
    b.feed(normal_map.inputs["Color"], b.vmath("MULTIPLY_ADD", n_surface, (0.5, 0.5, 0.5), (0.5, 0.5, 0.5)))
    n = geometry.outputs["Normal"]
    t = b.vmath("SCALE", b.to_world(b.combine(b.math("SUBTRACT", 1.0, is_x), is_x, 0.0)), scale=flip)
    t = b.vmath("NORMALIZE", b.vmath("SUBTRACT", t, b.vmath("SCALE", n, scale=b.vmath("DOT_PRODUCT", t, n))))
    bitangent = b.vmath("CROSS_PRODUCT", n, t)
    tx, ty, tz = b.separate(n_surface)
    in_plane = b.vmath("ADD", b.vmath("SCALE", t, scale=tx), b.vmath("SCALE", bitangent, scale=ty))
    n_tri = b.vmath("NORMALIZE", b.vmath("ADD", in_plane, b.vmath("SCALE", n, scale=tz)))
    flake_n = b.mix(setting["mapping"], normal_map.outputs["Normal"], n_tri)

    # The closures.
    artistic = b.vmath("SCALE", setting["tint"], scale=b.math("POWER", 2.0, setting["exposure"]))
    diffuse = b.new("ShaderNodeBsdfDiffuse", NATIVE_DIFFUSE)
    diffuse.inputs["Roughness"].default_value = 0.0
    b.feed(diffuse.inputs["Color"], b.vmath("MULTIPLY", b.vmath("MULTIPLY", base["diffuse_albedo"], view), artistic))
    glossy = b.new("ShaderNodeBsdfAnisotropic", NATIVE_GLOSSY, distribution="GGX")  # Cycles' Glossy BSDF
    b.feed(glossy.inputs["Color"], b.vmath("MULTIPLY", b.vmath("MULTIPLY", base["glossy_color"], view), artistic))
    b.feed(glossy.inputs["Roughness"], base["glossy_roughness"])
    flakes = b.new("ShaderNodeBsdfAnisotropic", NATIVE_FLAKES, distribution="GGX")
    # Diffuse bounce rays (a floor's) see the base and coat only, as Measured's
    # other rays see its fitted closures: the flakes' glints, reached from a
    # diffuse surface, are caustics Cycles never aims at (a grainy floor).
    light_path = b.new("ShaderNodeLightPath")
    not_diffuse = b.math("SUBTRACT", 1.0, light_path.outputs["Is Diffuse Ray"])
    b.feed(
        flakes.inputs["Color"],
        b.vmath("SCALE", b.vmath("MULTIPLY", flake_color, artistic), scale=not_diffuse),
    )
    b.feed(flakes.inputs["Roughness"], flake_roughness)
    b.feed(flakes.inputs["Normal"], flake_n)
    coat = b.new("ShaderNodeBsdfPrincipled", NATIVE_COAT)
    coat.inputs["Base Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    coat.inputs["Specular IOR Level"].default_value = 0.0
    total = diffuse.outputs["BSDF"]
    for k, shader in enumerate((glossy, flakes, coat)):
        add = b.new("ShaderNodeAddShader", NATIVE_SUM if k == 2 else None)
        b.feed(add.inputs[0], total)
        b.feed(add.inputs[1], shader.outputs["BSDF"])
        total = add.outputs["Shader"]
    eevee = tree.nodes.get(EEVEE_OUTPUT_NODE)
    if eevee is None:
        eevee = tree.nodes.new("ShaderNodeOutputMaterial")
        eevee.name = EEVEE_OUTPUT_NODE
        eevee.location = (450, -450)
    eevee.target = "EEVEE"
    tree.links.new(total, eevee.inputs["Surface"])


def _apply_native(tree, pack: packing.Pack) -> None:
    """The pack's Native part (its manifest's "native") onto the Native
    nodes: the per-texel textures, read as data (no colour transform), and
    the base lobes and coat."""
    native = packing.native_inputs(pack)
    for key, name in NATIVE_TEXTURES.items():
        image = bpy.data.images.load(native[key], check_existing=True)
        image.reload()  # a pack made again in the same folder
        image.colorspace_settings.name = "Non-Color"
        tree.nodes[name].image = image
    nodes = tree.nodes
    isotropic = pack.manifest.get("representation") in ISOTROPIC_REPRESENTATIONS
    nodes[NATIVE_ISOTROPIC].outputs[0].default_value = 1.0 if isotropic else 0.0
    # The flakes' distribution the pack fitted them with (Beckmann for isotropic data).
    nodes[NATIVE_FLAKES].distribution = "BECKMANN" if native["flake_beckmann"] else "GGX"
    nodes[NATIVE_BASE["diffuse_albedo"]].outputs[0].default_value = (*native["diffuse_albedo"], 1.0)
    nodes[NATIVE_BASE["glossy_color"]].outputs[0].default_value = (*native["glossy_color"], 1.0)
    nodes[NATIVE_BASE["glossy_roughness"]].outputs[0].default_value = native["glossy_roughness"]
    coat = nodes[NATIVE_COAT]
    coat.inputs["Coat Weight"].default_value = min(1.0, native["coat_weight"])
    coat.inputs["Coat IOR"].default_value = native["coat_ior"]
    coat.inputs["Coat Roughness"].default_value = native["coat_roughness"]


def has_native(mat: bpy.types.Material) -> bool:
    return NATIVE_SUM in mat.node_tree.nodes


def route(mat: bpy.types.Material, osl: bool) -> None:
    """Cycles' output takes the OSL shader where the material asks for
    Measured and OSL runs (`osl`), else the Native nodes (which need no OSL):
    never a black object. A material made before Native keeps its fitted
    closures, or the shader, until its pack is applied again."""
    tree = mat.node_tree
    output, script = tree.nodes.get(OUTPUT_NODE), tree.nodes.get(SCRIPT_NODE)
    if output is None or script is None:
        return
    native = tree.nodes.get(NATIVE_SUM) or tree.nodes.get(OLD_FIT_NODES[-1])
    measured = osl and mat.ecoat.quality == "MEASURED"
    source = script.outputs["BSDF"] if measured or native is None else native.outputs["Shader"]
    links = output.inputs["Surface"].links
    if not links or links[0].from_socket != source:
        tree.links.new(source, output.inputs["Surface"])


def osl_runs(scene: bpy.types.Scene) -> bool:
    """Whether Cycles runs the OSL shader in this scene (on the CPU: the
    shader's trace() calls keep it off OptiX)."""
    return scene.render.engine == "CYCLES" and scene.cycles.shading_system and scene.cycles.device == "CPU"


def quality_note(mat: bpy.types.Material, scene: bpy.types.Scene) -> str | None:
    """One line for the panel when the material does not render as its
    Quality says: Measured where it cannot run, or no Native nodes."""
    if not has_native(mat):
        return "Made before Native: open the file with the add-on enabled, or assign the coating again"
    if mat.ecoat.quality == "MEASURED" and not osl_runs(scene):
        if scene.render.engine != "CYCLES":
            why = "not Cycles"
        elif scene.cycles.device != "CPU":
            why = "a GPU device"
        else:
            why = "OSL off"
        return f"Renders Native here ({why}): Measured needs Cycles OSL on the CPU"
    return None


def apply_pack(mat: bpy.types.Material, pack: packing.Pack) -> None:
    """Sets the Script node's inputs that the pack decides, as the pack says,
    and the Native nodes' textures and values (building those first where a
    material made before them has none). Colour sockets hold RGBA; the
    pack's colours are RGB."""
    tree = mat.node_tree
    script = tree.nodes[SCRIPT_NODE]
    for key, value in packing.shader_inputs(pack).items():
        socket = script.inputs[key]
        socket.default_value = (*value, 1.0) if socket.type == "RGBA" and len(value) == 3 else value
    if not has_native(mat):
        _build_native(tree)
        _drive_native(mat)
    _apply_native(tree, pack)


def _drive(socket, mat: bpy.types.Material, name: str, size: int) -> None:
    """Drivers from the material's ecoat setting `name` into `socket`
    (SUM of one variable: no Python expression, so they run without auto-exec)."""
    for index in range(size) if size > 1 else (None,):
        fcurve = socket.driver_add("default_value", index) if index is not None else socket.driver_add("default_value")
        driver = fcurve.driver
        driver.type = "SUM"
        var = driver.variables[0] if driver.variables else driver.variables.new()
        var.type = "SINGLE_PROP"
        var.targets[0].id_type = "MATERIAL"
        var.targets[0].id = mat
        var.targets[0].data_path = f"ecoat.{name}" + (f"[{index}]" if index is not None else "")


def _drive_native(mat: bpy.types.Material) -> None:
    for name, size in NATIVE_SETTINGS:
        _drive(mat.node_tree.nodes[f"ecoat native {name}"].outputs[0], mat, name, size)


def drive_settings(mat: bpy.types.Material) -> None:
    """Every setting of the material's ecoat group drives the shader input of
    its name, and the Native nodes' setting of its name, so keyframes render
    frame by frame."""
    script = mat.node_tree.nodes[SCRIPT_NODE]
    for name, size in DRIVEN_SETTINGS:
        _drive(script.inputs[name], mat, name, size)
    if has_native(mat):
        _drive_native(mat)


def _uv_triangles(obj: bpy.types.Object):
    """The mesh's triangles in world space (metres, object transform applied)
    and in its active UV map: arrays (n, 3, 3) and (n, 3, 2). Raises
    EcoatError naming the object when it has no UV map or no faces."""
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
    return verts[tri_verts].reshape(-1, 3, 3), uv.reshape(-1, 2)[tri_loops].reshape(-1, 3, 2)


def uv_metres_per_unit(obj: bpy.types.Object) -> float:
    """World-space metres one unit of the object's active UV map spans: the
    square root of the mesh's world area over its UV area (object scale and
    the scene's unit scale included). Raises EcoatError naming the object
    when it has no UV map or a degenerate one."""
    import numpy as np

    p, t = _uv_triangles(obj)
    world = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    if not uv_area > 1e-12 or not world > 0:
        raise packing.EcoatError(f"mesh '{obj.name}': its UV map covers no area: unwrap it or use triplanar mapping")
    scale = bpy.context.scene.unit_settings.scale_length if bpy.context.scene else 1.0
    return float(np.sqrt(world / uv_area)) * scale


# Above this ratio of a UV map's two axes' densities, the flakes show
# stretched (an elongated flake reads as a scratch); the assignment says so.
UV_STRETCH_LIMIT = 1.5


def uv_stretch(obj: bpy.types.Object) -> float:
    """How much the object's active UV map stretches the tile one way against
    the other: per triangle, the ratio of the larger to the smaller singular
    value of the map from UV to the surface (metres per UV unit along the
    map's most and least stretched directions: 1 for a square-UV plane, 2 for
    one scaled 2:1), averaged over the surface weighted by area. Triangles of
    no UV area are left out; 1.0 when none has any."""
    import numpy as np

    p, t = _uv_triangles(obj)
    edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=2)  # (n, 3, 2)
    uv_edges = np.stack([t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]], axis=2)  # (n, 2, 2)
    det = uv_edges[:, 0, 0] * uv_edges[:, 1, 1] - uv_edges[:, 0, 1] * uv_edges[:, 1, 0]
    area = 0.5 * np.linalg.norm(np.cross(edges[:, :, 0], edges[:, :, 1]), axis=1)
    keep = (np.abs(det) > 1e-14) & (area > 0)
    if not keep.any():
        return 1.0
    jacobian = edges[keep] @ np.linalg.inv(uv_edges[keep])  # metres per UV unit, (n, 3, 2)
    sigma = np.linalg.svd(jacobian, compute_uv=False)
    ratio = sigma[:, 0] / np.maximum(sigma[:, 1], 1e-30)
    ratio = np.where(np.isfinite(ratio), ratio, 1e6)
    return float((ratio * area[keep]).sum() / area[keep].sum())


def uv_stretch_warning(obj: bpy.types.Object) -> str | None:
    """A line for the artist when the object's UV map stretches the flakes
    beyond UV_STRETCH_LIMIT, with the fix; None otherwise."""
    try:
        stretch = uv_stretch(obj)
    except packing.EcoatError as e:  # no UV map, no faces: that is the warning
        return str(e)
    if stretch <= UV_STRETCH_LIMIT:
        return None
    return (
        f"mesh '{obj.name}': its UV map stretches the flakes {stretch:.1f}:1; set Mapping to Triplanar "
        "(the Effect Coating panel) or unwrap it without stretch"
    )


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
    """Why the coatings set to Measured would not render it in this scene, for
    a report (none when every coating is set to Native). On a GPU device the
    one line says that Native renders there: turning OSL on would not help."""
    if not any(m.ecoat.quality == "MEASURED" for m in coating_materials()):
        return []
    if scene.render.engine == "CYCLES" and scene.cycles.device == "GPU":
        return [
            "on the GPU device the coating renders Native (its Quality setting); "
            "Measured runs on the CPU device with Cycles OSL"
        ]
    if scene.render.engine != "CYCLES" or not scene.cycles.shading_system:
        return [
            "Measured quality renders in Cycles with Open Shading Language, which this scene has off; "
            "until then the coating renders Native"
        ]
    return []


def osl_would_help(scene: bpy.types.Scene) -> bool:
    """Whether Use Cycles OSL would make the Measured coatings render Measured:
    OSL or Cycles off on the CPU device (on a GPU it would not)."""
    off = scene.render.engine != "CYCLES" or not scene.cycles.shading_system
    return off and scene.cycles.device == "CPU" and bool(osl_problems(scene))


def use_cycles_osl(scene: bpy.types.Scene) -> None:
    """Cycles with OSL; the render device stays as the artist set it."""
    scene.render.engine = "CYCLES"
    scene.cycles.shading_system = True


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


# Packs being made again for coatings whose pack is missing, by dataset: in
# the background (a subprocess of `ecoat pack`), so that opening a file never
# waits for one; finish_rebuilds() applies each when it is done.
_rebuilds: dict[Path, packing.PackJob] = {}


def _dataset_of(mat: bpy.types.Material) -> Path:
    return Path(bpy.path.abspath(mat.ecoat.dataset)).resolve()


def relink_packs(wait: bool = True) -> list[str]:
    """Coatings whose packed textures are missing (a .blend opened on another
    machine, or a cleared cache) are packed again from their dataset: at
    once where the pack is cached, else by a background pack that this call
    waits for (`wait`) or leaves to finish_rebuilds(). Returns what could not
    be relinked, for the console."""
    from .errors import EcoatError

    problems = []
    for mat in coating_materials():
        # Older .blend files kept Auto: the coating would join the light tree.
        if mat.cycles.emission_sampling != "NONE":
            mat.cycles.emission_sampling = "NONE"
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
        if not _needs_pack(mat):
            continue
        dataset = _dataset_of(mat)
        try:
            pack = packing.cached_pack(dataset)
            if pack is None:
                if dataset not in _rebuilds:
                    _rebuilds[dataset] = packing.start_pack(dataset)
                    print(f"ecoat: info: packing '{dataset}' again in the background (its pack is missing)")
                if not wait:
                    continue
                pack = _rebuilds.pop(dataset).result()
        except EcoatError as e:
            problems.append(f"{mat.name}: {e}")
            continue
        _use_pack(mat, pack)
    return problems


def _needs_pack(mat: bpy.types.Material) -> bool:
    """Verified by content (sizes and checksums the pack recorded), not only
    by the files being there: a truncated or zeroed pack is made again, and
    so is one made before Native (its format version is older)."""
    script = mat.node_tree.nodes.get(SCRIPT_NODE)
    if script is None:
        return False
    return packing.pack_problem(Path(script.inputs["cells"].default_value).parent) is not None or not has_native(mat)


def _use_pack(mat: bpy.types.Material, pack: packing.Pack) -> None:
    apply_pack(mat, pack)
    scene = bpy.context.scene
    route(mat, scene is not None and osl_runs(scene))


def rebuilding() -> dict[Path, float]:
    """The datasets being packed again, each with its progress (0 to 1)."""
    return {dataset: job.progress() for dataset, job in _rebuilds.items()}


def finish_rebuilds(wait: bool = False) -> list[str]:
    """Applies the background packs that are done (all of them, waiting,
    with `wait`) to the coatings of their dataset; returns the failures."""
    from .errors import EcoatError

    problems = []
    for dataset, job in list(_rebuilds.items()):
        if not wait and not job.done():
            continue
        del _rebuilds[dataset]
        try:
            pack = job.result()
        except EcoatError as e:
            problems.append(str(e))
            continue
        for mat in coating_materials():
            if _dataset_of(mat) == dataset and _needs_pack(mat):
                _use_pack(mat, pack)
    return problems


def cancel_rebuilds() -> None:
    """Stops the background packs (another file opened, the add-on disabled)."""
    while _rebuilds:
        _rebuilds.popitem()[1].cancel()
