"""A product shot, as artists light them: a rounded box with UVs on a floor,
an HDRI world holding a bright softbox over a dim gradient, two area
softboxes, the denoiser on, and a Principled car paint box beside the coated
one for comparison. Rendered in Cycles (CPU, OSL).

    .venv/bin/python samples/product_shot.py --dataset out/utp.exr --out out/product

writes out/product.exr, out/product.png and the HDRI it made (out/product-hdri.exr).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import ecoat  # noqa: E402
from ecoat import render  # noqa: E402


def studio_hdri(path: Path, width: int = 256) -> Path:
    """An equirectangular studio: a dim vertical gradient and one bright
    rectangular softbox above and in front (radiance 40 against 0.02-0.3)."""
    height = width // 2
    v = (np.arange(height) + 0.5) / height  # 0 at the top (zenith)
    u = (np.arange(width) + 0.5) / width
    theta = v * math.pi
    sky = 0.02 + 0.28 * np.clip(np.cos(theta), 0, 1)[:, None] * np.ones(width)[None, :]
    softbox = (np.abs(u - 0.62)[None, :] < 0.06) & (np.abs(theta - 0.7)[:, None] < 0.18)
    rgb = np.repeat(sky[:, :, None], 3, axis=2)
    rgb[softbox] = 40.0
    img = bpy.data.images.new("studio", width, height, float_buffer=True, alpha=True)
    rgba = np.concatenate([rgb[::-1], np.ones((height, width, 1))], axis=2)  # Blender's rows: bottom first
    img.pixels.foreach_set(rgba.astype(np.float32).ravel())
    img.filepath_raw = str(path)
    img.file_format = "OPEN_EXR"
    img.save()
    return path


def rounded_box(name: str, location) -> bpy.types.Object:
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=location)
    box = bpy.context.active_object
    box.name = name
    bevel = box.modifiers.new("round", "BEVEL")
    bevel.width, bevel.segments = 0.06, 6
    bpy.ops.object.modifier_apply(modifier="round")
    bpy.ops.object.shade_smooth()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(island_margin=0.02)
    bpy.ops.object.mode_set(mode="OBJECT")
    return box


def car_paint(obj) -> None:
    render.add_car_paint(obj, "principled car paint", (0.55, 0.05, 0.04), 0.7, 0.35, coat_roughness=0.03)


def build_scene(
    dataset: str, hdri: Path, resolution, samples: int, quality: str = "MEASURED", close_up: bool = False
) -> bpy.types.Scene:
    """The shot; `quality` is the coating's (Native renders with Cycles' SVM,
    OSL off, as on a GPU); `close_up` puts the camera a hand's width from the
    coated box's front, where a tile spans a few dozen pixels."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types, "ECOAT_OT_assign_coating"):
        ecoat.register()
    scene = bpy.context.scene
    render.configure_cycles(scene, resolution, samples)
    scene.cycles.use_denoising = True  # OpenImageDenoise, Blender's default
    scene.view_settings.view_transform = "AgX"
    world = bpy.data.worlds.new("studio")
    tree = render.node_tree(world)
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(str(studio_hdri(hdri)))
    tree.links.new(env.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    scene.world = world
    bpy.ops.mesh.primitive_plane_add(size=8.0)
    floor = bpy.context.active_object
    floor_mat = bpy.data.materials.new("floor")
    render.node_tree(floor_mat).nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.5, 0.5, 0.5, 1)
    floor.data.materials.append(floor_mat)
    for name, location, rotation, power in (
        ("softbox left", (-1.2, -0.8, 1.6), (math.radians(50), 0.0, math.radians(-55)), 300.0),
        ("softbox right", (1.4, -0.4, 1.2), (math.radians(60), 0.0, math.radians(70)), 150.0),
    ):
        light = bpy.data.objects.new(name, bpy.data.lights.new(name, "AREA"))
        light.data.shape, light.data.size, light.data.size_y = "RECTANGLE", 0.8, 0.5
        light.data.energy = power
        light.location, light.rotation_euler = location, rotation
        scene.collection.objects.link(light)
    coated = rounded_box("coated box", (-0.32, 0.0, 0.25))
    painted = rounded_box("car paint box", (0.32, 0.0, 0.25))
    car_paint(painted)
    if close_up:
        render.add_camera(scene, (-0.30, -0.42, 0.30), rotation=(math.radians(88), 0.0, math.radians(4)), lens=50)
    else:
        render.add_camera(scene, (0.0, -2.2, 0.95), rotation=(math.radians(72), 0.0, 0.0), lens=50)
    bpy.ops.object.select_all(action="DESELECT")
    coated.select_set(True)
    bpy.context.view_layer.objects.active = coated
    if bpy.ops.ecoat.assign_coating(filepath=str(dataset)) != {"FINISHED"}:
        raise RuntimeError("assigning the coating failed")
    use_quality(scene, coated, quality)
    return scene


def use_quality(scene, obj, quality: str) -> None:
    """The coating of `obj` in `quality`; Native with OSL off (SVM: the
    kernel GPUs run), Measured with it on."""
    obj.material_slots[0].material.ecoat.quality = quality
    scene.cycles.shading_system = quality == "MEASURED"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True, help="ecoat dataset (.exr)")
    parser.add_argument("--out", default="out/product", help="output path without extension")
    parser.add_argument("--resolution", default="480x270", help="WIDTHxHEIGHT")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--quality", choices=("MEASURED", "NATIVE"), default="MEASURED")
    parser.add_argument("--close-up", action="store_true", help="the camera close to the coated box")
    args = parser.parse_args(argv)
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        parser.error(f"--resolution: expected WIDTHxHEIGHT, got '{args.resolution}'")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        scene = build_scene(
            args.dataset,
            out.with_name(out.name + "-hdri.exr"),
            (width, height),
            args.samples,
            args.quality,
            args.close_up,
        )
        start = time.perf_counter()
        render.render_still(scene, out.with_suffix(".exr"), out.with_suffix(".png"))
        print(f"product shot: {width}x{height}, {args.samples} samples in {time.perf_counter() - start:.1f} s")
    except RuntimeError as e:
        print(f"product shot: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
