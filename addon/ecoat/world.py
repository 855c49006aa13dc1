"""The world as the coating sees it: what lights it (an Environment Texture
image, a uniform colour), the light table ``ecoat world`` makes of it (cached
by content), and the warnings for what cannot be turned into one.

The fitted closures see the world through Cycles itself, whatever its nodes;
the table lets the shader's emission add what the closures miss of the data
(docs/measured.md). Without a table the world still lights the
closures, and a warning says what was left out.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import bpy

from . import cli_log, outputs, packing, paths

TABLE_RESOLUTION = 256  # rows of the grid `ecoat world` builds the distribution on
# Blender colour spaces whose pixels are scene-linear Rec.709 already.
LINEAR_SPACES = ("Linear Rec.709", "Non-Color", "Raw", "Linear", "scene_linear")


def ocio_config() -> str:
    """Blender's OpenColorIO config (or $OCIO), which names the images' spaces."""
    env = os.environ.get("OCIO")
    if env:
        return env
    path = Path(bpy.utils.resource_path("LOCAL")) / "datafiles" / "colormanagement" / "config.ocio"
    return str(path) if path.is_file() else ""


@dataclass(frozen=True)
class WorldSource:
    """A world `ecoat world` can tabulate: an image (with the Mapping node's
    rotation) or a colour, times the Background's strength."""

    image: str = ""
    color: tuple[float, float, float] | None = None
    strength: float = 1.0
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    colorspace: str = ""  # the image's, when it is not scene-linear
    bake: str = ""  # the world to bake into `image` first (a world of other nodes)

    def arguments(self) -> list[str]:
        args = ["--strength", repr(self.strength), "--rotation", ",".join(repr(r) for r in self.rotation)]
        if self.color is not None:
            return [*args, "--color", ",".join(repr(c) for c in self.color)]
        if self.colorspace:
            args += ["--colorspace", self.colorspace, "--ocio-config", ocio_config()]
        return [*args, "--image", self.image]

    def key(self) -> str:
        """Names the table by what it is made of: the image's content, not its path."""
        content = _digest(Path(self.image)) if self.image else ""
        text = json.dumps(
            [self.color, self.strength, self.rotation, self.colorspace, content, TABLE_RESOLUTION, "world-3"]
        )
        return hashlib.sha1(text.encode(), usedforsecurity=False).hexdigest()


_digests: dict[tuple[str, int, int], str] = {}  # (path, size, mtime_ns) -> content digest


def _digest(path: Path) -> str:
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _digests:
        _digests[key] = packing.file_digest(path)
    return _digests[key]


def _linked_node(socket):
    return socket.links[0].from_node if socket.is_linked and socket.links else None


def _output_node(tree):
    outputs = [n for n in tree.nodes if n.type == "OUTPUT_WORLD"]
    active = [n for n in outputs if n.is_active_output]
    return (active or outputs or [None])[0]


def describe(scene: bpy.types.Scene) -> tuple[WorldSource | None, str | None]:
    """The scene's world as a WorldSource, or None and why not (None: no world
    light at all, nothing to say)."""
    world = scene.world
    if world is None:
        return None, None
    if world.node_tree is None:
        c = tuple(float(v) for v in world.color)
        return WorldSource(color=c), None
    out = _output_node(world.node_tree)
    background = _linked_node(out.inputs["Surface"]) if out else None
    if background is None:
        return None, None
    if background.type != "BACKGROUND" or background.inputs["Strength"].is_linked:
        return _baked_source(world)
    strength = float(background.inputs["Strength"].default_value)
    source = _linked_node(background.inputs["Color"])
    if source is None:
        c = tuple(float(v) for v in background.inputs["Color"].default_value[:3])
        return WorldSource(color=c, strength=strength), None
    if source.type != "TEX_ENVIRONMENT":
        return _baked_source(world)
    image = source.image
    if image is None:
        return None, f"world '{world.name}': the Environment Texture has no image"
    if source.projection != "EQUIRECTANGULAR" or image.packed_file is not None:
        return _baked_source(world)  # a mirror ball, or pixels held in the .blend
    path = Path(bpy.path.abspath(image.filepath, library=image.library)) if image.filepath else None
    if path is None or not path.is_file():
        return (
            None,
            f"world '{world.name}': the image '{image.name}' ({image.filepath or 'packed'}) cannot be read from disk",
        )
    rotation = (0.0, 0.0, 0.0)
    mapping = _linked_node(source.inputs["Vector"])
    if mapping is not None:
        if (
            mapping.type != "MAPPING"
            or mapping.vector_type not in ("POINT", "VECTOR")
            or any(s.is_linked for s in mapping.inputs if s.name in ("Location", "Rotation", "Scale"))
            or (mapping.vector_type == "POINT" and any(abs(v) > 0.0 for v in mapping.inputs["Location"].default_value))
            or len({round(float(v), 9) for v in mapping.inputs["Scale"].default_value}) != 1
            or mapping.inputs["Scale"].default_value[0] <= 0.0
        ):
            return _baked_source(world)
        rotation = tuple(float(v) for v in mapping.inputs["Rotation"].default_value)
    space = image.colorspace_settings.name
    colorspace = "" if space in LINEAR_SPACES else space
    return WorldSource(image=str(path), strength=strength, rotation=rotation, colorspace=colorspace), None


BAKE_HEIGHT = 256  # rows of the equirectangular image a world of other nodes is baked to
BAKE_SAMPLES = 64


def _value(value) -> str:
    if isinstance(value, (int, float, str, bool)) or value is None:
        return repr(value)
    if hasattr(value, "name"):
        return value.name  # an ID (an image, a texture)
    try:
        return repr(tuple(value))
    except TypeError:
        return repr(value)


def _tree_state(world) -> str:
    """Every setting of every node of the world's tree, and its links: a
    baked world is made again when any of them changes."""
    skip = {"location", "width", "height", "select", "name", "label", "color", "hide", "mute"}
    parts = []
    for node in sorted(world.node_tree.nodes, key=lambda n: n.name):
        props = [
            f"{p.identifier}={_value(getattr(node, p.identifier, None))}"
            for p in node.bl_rna.properties
            if not p.is_readonly and p.identifier not in skip
        ]
        for socket in node.inputs:
            if not socket.is_linked and hasattr(socket, "default_value"):
                props.append(f"{socket.identifier}={_value(socket.default_value)}")
        parts.append(f"{node.bl_idname}:{node.name}:{';'.join(props)}")
    links = sorted(
        f"{k.from_node.name}.{k.from_socket.identifier}>{k.to_node.name}.{k.to_socket.identifier}"
        for k in world.node_tree.links
    )
    return "|".join(parts + links)


def _baked_source(world) -> tuple[WorldSource | None, str | None]:
    """A world of other nodes (a Sky Texture, gradients, a linked strength):
    baked to an equirectangular image when the lights are synced by an
    operator (Assign, Refresh Lights, a batch render), then tabulated."""
    key = hashlib.sha1(_tree_state(world).encode(), usedforsecurity=False).hexdigest()
    baked = table_folder() / f"baked_{key}.exr"
    note = None
    if any(n.type == "LIGHT_PATH" for n in world.node_tree.nodes):
        note = f"world '{world.name}': it uses a Light Path node; it is baked as the camera sees it"
    if not baked.is_file():
        return WorldSource(image=str(baked), bake=world.name), note
    return WorldSource(image=str(baked)), note


_baking = False


def baking() -> bool:
    """True while a world is being baked: the handlers leave that render alone."""
    return _baking


def bake(world, target: Path) -> None:
    """Renders `world` alone through an equirectangular camera (Cycles, box
    filter: each pixel the mean radiance over it) into `target`."""
    global _baking
    _baking = True
    scene = bpy.data.scenes.new("ecoat world bake")
    cam_data = bpy.data.cameras.new("ecoat world bake")
    cam = bpy.data.objects.new("ecoat world bake", cam_data)
    try:
        scene.world = world
        cam_data.type = "PANO"
        cam_data.panorama_type = "EQUIRECTANGULAR"
        # Cycles' panoramic camera, turned so its image is the Environment
        # Texture's convention (centre towards +X, top towards +Z).
        cam.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2)
        scene.collection.objects.link(cam)
        scene.camera = cam
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = BAKE_SAMPLES
        scene.cycles.use_denoising = False
        scene.cycles.pixel_filter_type = "BOX"
        scene.cycles.filter_width = 1.0
        scene.render.resolution_x, scene.render.resolution_y = 2 * BAKE_HEIGHT, BAKE_HEIGHT
        scene.render.resolution_percentage = 100
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.view_settings.exposure = 0.0
        scene.view_settings.gamma = 1.0
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"
        partial = outputs.partial_path(target)
        scene.render.filepath = str(partial)
        scene.render.use_file_extension = False  # the temporary's name as it is
        try:
            bpy.ops.render.render(write_still=True, scene=scene.name)
            os.replace(partial, target)
        finally:
            partial.unlink(missing_ok=True)
    finally:
        _baking = False
        bpy.data.objects.remove(cam)
        bpy.data.cameras.remove(cam_data)
        bpy.data.scenes.remove(scene)


def signature(scene: bpy.types.Scene) -> str:
    """Changes when the world's table would: for the lights' signature."""
    source, problem = describe(scene)
    if source is None:
        return f"world:none:{problem}"
    stamp = ""
    if source.image and Path(source.image).is_file():
        st = Path(source.image).stat()
        stamp = f"{st.st_size}:{st.st_mtime_ns}"
    return f"world:{source}:{stamp}"


def table_folder() -> Path:
    return paths.cache_root().parent / "worlds"  # beside the packs, as the library index is


def ensure_table(source: WorldSource) -> tuple[Path, Path]:
    """The light table for `source` and the world's map beside it, made by
    `ecoat world` unless they are cached. Raises EcoatError with ecoat's
    message."""
    from .errors import EcoatError

    folder = table_folder()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"world_{source.key()}.exr"
    world_map = folder / f"world_{source.key()}_map.exr"
    if target.is_file() and world_map.is_file():
        return target, world_map
    command = [str(paths.ecoat_binary()), "world", *source.arguments(), "--resolution", str(TABLE_RESOLUTION)]
    command += ["--out", str(target), "--map", str(world_map)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=600, env=cli_log.environment())
    if run.returncode != 0:
        raise EcoatError(cli_log.last_error(run.stderr, f"ecoat world: exit {run.returncode}"))
    return target, world_map


def sync(scene: bpy.types.Scene, scripts, can_bake: bool = True) -> str | None:
    """Points every Script node in `scripts` at the world's table and map (or at none);
    returns a warning for what the table leaves out, if anything. A world that
    must be baked is baked only when `can_bake` (not from inside a handler)."""
    from .errors import EcoatError

    source, problem = describe(scene)
    table = world_map = ""
    rotation = (0.0, 0.0, 0.0)
    if source is not None and source.bake and not can_bake:
        problem = f"world '{source.bake}': changed; Refresh Lights bakes it (until then it lights the closures only)"
        source = None
    if source is not None:
        try:
            if source.bake:
                table_folder().mkdir(parents=True, exist_ok=True)
                bake(bpy.data.worlds[source.bake], Path(source.image))
                source = WorldSource(image=source.image)
            table, world_map = (str(p) for p in ensure_table(source))
            rotation = source.rotation
        except (EcoatError, OSError, subprocess.SubprocessError) as e:
            problem = f"world '{scene.world.name}': {e}; the coating renders from the lamps and its fitted closures"
    for script in scripts:
        script.inputs["world_table"].default_value = table
        if "world_map" in script.inputs:  # a node of an older shader has none
            script.inputs["world_map"].default_value = world_map
            script.inputs["world_rotation"].default_value = rotation
    return problem
