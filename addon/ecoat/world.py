"""The world as the coating sees it: what lights it (an Environment Texture
image, a uniform colour), the light table ``ecoat world`` makes of it (cached
by content), and the warnings for what cannot be turned into one.

The fitted closures see the world through Cycles itself, whatever its nodes;
the table lets the shader's emission add what the closures miss of the data
(README "How the light splits"). Without a table the world still lights the
closures, and a warning says what was left out.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import bpy

from . import packing, paths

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

    def arguments(self) -> list[str]:
        args = ["--strength", repr(self.strength), "--rotation", ",".join(repr(r) for r in self.rotation)]
        if self.color is not None:
            return [*args, "--color", ",".join(repr(c) for c in self.color)]
        if self.colorspace:
            args += ["--colorspace", self.colorspace, "--ocio-config", ocio_config()]
        return [*args, "--image", self.image]

    def key(self) -> str:
        """Names the table by what it is made of: the image's content, not its path."""
        content = packing.file_digest(Path(self.image)) if self.image else ""
        text = json.dumps(
            [self.color, self.strength, self.rotation, self.colorspace, content, TABLE_RESOLUTION, "world-2"]
        )
        return hashlib.sha1(text.encode(), usedforsecurity=False).hexdigest()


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
    if background.type != "BACKGROUND":
        return (
            None,
            f"world '{world.name}': a {background.bl_label} node feeds the World Output; only a Background is read",
        )
    if background.inputs["Strength"].is_linked:
        return None, f"world '{world.name}': the Background's strength is linked from nodes; it cannot be tabulated"
    strength = float(background.inputs["Strength"].default_value)
    source = _linked_node(background.inputs["Color"])
    if source is None:
        c = tuple(float(v) for v in background.inputs["Color"].default_value[:3])
        return WorldSource(color=c, strength=strength), None
    if source.type != "TEX_ENVIRONMENT":
        return None, (
            f"world '{world.name}': a {source.bl_label} node lights it; only an Environment Texture or a colour is "
            f"tabulated, so the world reaches the coating through its fitted closures only"
        )
    if source.projection != "EQUIRECTANGULAR":
        return (
            None,
            f"world '{world.name}': the Environment Texture's {source.projection.lower()} projection is not read",
        )
    image = source.image
    if image is None:
        return None, f"world '{world.name}': the Environment Texture has no image"
    path = Path(bpy.path.abspath(image.filepath, library=image.library)) if image.filepath else None
    if path is None or not path.is_file():
        return (
            None,
            f"world '{world.name}': the image '{image.name}' ({image.filepath or 'packed'}) cannot be read from disk",
        )
    rotation = (0.0, 0.0, 0.0)
    mapping = _linked_node(source.inputs["Vector"])
    if mapping is not None:
        if mapping.type != "MAPPING" or mapping.vector_type not in ("POINT", "VECTOR"):
            return (
                None,
                f"world '{world.name}': the Environment Texture's vector comes from a {mapping.bl_label}; "
                "only a Mapping node's rotation is read",
            )
        if any(s.is_linked for s in mapping.inputs if s.name in ("Rotation", "Scale")):
            return None, f"world '{world.name}': the Mapping node's rotation or scale is linked from nodes"
        rotation = tuple(float(v) for v in mapping.inputs["Rotation"].default_value)
    space = image.colorspace_settings.name
    colorspace = "" if space in LINEAR_SPACES else space
    return WorldSource(image=str(path), strength=strength, rotation=rotation, colorspace=colorspace), None


def signature(scene: bpy.types.Scene) -> str:
    """Changes when the world's table would: for the lights' signature."""
    source, problem = describe(scene)
    if source is None:
        return f"world:none:{problem}"
    stamp = ""
    if source.image:
        st = Path(source.image).stat()
        stamp = f"{st.st_size}:{st.st_mtime_ns}"
    return f"world:{source}:{stamp}"


def table_folder() -> Path:
    return paths.cache_root().parent / "worlds"  # beside the packs, as the library index is


def ensure_table(source: WorldSource) -> Path:
    """The light table for `source`, made by `ecoat world` unless it is cached.
    Raises EcoatError with ecoat's message."""
    from .errors import EcoatError

    folder = table_folder()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"world_{source.key()}.exr"
    if target.is_file():
        return target
    command = [str(paths.ecoat_binary()), "world", *source.arguments(), "--resolution", str(TABLE_RESOLUTION)]
    command += ["--out", str(target)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=600)
    if run.returncode != 0:
        message = run.stderr.strip().splitlines()[-1] if run.stderr.strip() else f"exit {run.returncode}"
        raise EcoatError(message.removeprefix("ecoat: error: "))
    return target


def sync(scene: bpy.types.Scene, scripts) -> str | None:
    """Points every Script node in `scripts` at the world's table (or at none);
    returns a warning for what the table leaves out, if anything."""
    from .errors import EcoatError

    source, problem = describe(scene)
    table = ""
    if source is not None:
        try:
            table = str(ensure_table(source))
        except (EcoatError, OSError, subprocess.SubprocessError) as e:
            problem = f"world '{scene.world.name}': {e}; the coating renders from the lamps and its fitted closures"
    for script in scripts:
        script.inputs["world_table"].default_value = table
    return problem
