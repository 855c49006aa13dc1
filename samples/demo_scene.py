"""The demo scene: a curved, car-body-like panel with a measured coating under
a point light, rendered in Cycles (CPU, OSL).

    .venv/bin/python samples/demo_scene.py --dataset out/metallic.exr --out out/demo

writes out/demo.exr (linear) and out/demo.png (view transform "Standard").
`--material principled` renders the same scene with a Principled BSDF
(metallic, with clear coat) instead, for comparisons and the benchmark.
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

import ecoat  # noqa: E402
from ecoat import render  # noqa: E402

# The panel is 1.2 m x 0.6 m and one UV unit spans its 1.2 m. Tiles of the
# sample's physical 5 mm would put 240 across it, far below a pixel at 640 px;
# the demo enlarges them so that single flakes stay visible.
TILES_PER_UV = 16.0


def _panel(scene: bpy.types.Scene) -> bpy.types.Object:
    """A fender-like panel: a UV-mapped grid bent across and along."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=96, y_subdivisions=48, size=1.0, calc_uvs=True)
    panel = bpy.context.active_object
    panel.name = "panel"
    panel.scale = (1.2, 0.6, 1.0)
    bpy.ops.object.transform_apply(scale=True)
    for v in panel.data.vertices:
        x, y = v.co.x, v.co.y
        v.co.z = 0.18 * math.cos(math.pi * y / 0.75) + 0.05 * math.sin(2.2 * x) - 0.04 * x * x
    for poly in panel.data.polygons:
        poly.use_smooth = True
    # Square tiles: the grid's UVs span [0, 1] on both axes of a 2:1 panel.
    for loop_uv in panel.data.uv_layers.active.data:
        loop_uv.uv.y *= 0.6 / 1.2
    return panel


def _ground(scene: bpy.types.Scene) -> None:
    bpy.ops.mesh.primitive_plane_add(size=8.0, location=(0.0, 0.0, -0.25))
    ground = bpy.context.active_object
    ground.name = "ground"
    mat = bpy.data.materials.new("ground")
    bsdf = render.node_tree(mat).nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (0.18, 0.18, 0.18, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.8
    ground.data.materials.append(mat)


def _principled(panel: bpy.types.Object) -> None:
    render.add_car_paint(panel, "principled metallic", (0.8, 0.8, 0.82), metallic=1.0, roughness=0.35)


def build_scene(
    dataset: str | None, material: str, resolution: tuple[int, int], samples: int, quality: str = "MEASURED"
) -> bpy.types.Scene:
    """The demo scene with the coating in `quality` (Native with OSL off:
    Cycles' SVM, the kernel GPUs run) or the Principled car paint."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types, "ECOAT_OT_assign_coating"):
        ecoat.register()
    scene = bpy.context.scene
    render.configure_cycles(scene, resolution, samples)
    world = bpy.data.worlds.new("studio")
    render.node_tree(world).nodes["Background"].inputs["Color"].default_value = (0.05, 0.055, 0.06, 1.0)
    scene.world = world
    _ground(scene)
    panel = _panel(scene)
    render.add_point_light(scene, "key", (0.9, -0.8, 1.4), 180.0)
    render.add_point_light(scene, "rim", (-1.2, 0.9, 0.9), 60.0, color=(0.9, 0.95, 1.0))
    render.add_camera(scene, (1.25, -1.55, 1.05), rotation=(math.radians(62), 0.0, math.radians(38)), lens=40)
    bpy.ops.object.select_all(action="DESELECT")
    panel.select_set(True)
    bpy.context.view_layer.objects.active = panel
    if material == "coating":
        result = bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=TILES_PER_UV)
        if result != {"FINISHED"}:
            raise RuntimeError(f"assigning the coating failed: {result}")
        panel.material_slots[0].material.ecoat.quality = quality
        scene.cycles.shading_system = quality == "MEASURED"
    else:
        _principled(panel)
    return scene


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", help="ecoat dataset (.exr)")
    parser.add_argument("--out", default="out/demo", help="output path without extension")
    parser.add_argument("--material", choices=("coating", "principled"), default="coating")
    parser.add_argument("--resolution", default="640x360", help="WIDTHxHEIGHT")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--quality", choices=("MEASURED", "NATIVE"), default="MEASURED")
    args = parser.parse_args(argv)
    if args.material == "coating" and not args.dataset:
        parser.error("--dataset is needed for --material coating")
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        parser.error(f"--resolution: expected WIDTHxHEIGHT, got '{args.resolution}'")
    try:
        scene = build_scene(args.dataset, args.material, (width, height), args.samples, args.quality)
        start = time.perf_counter()
        out = Path(args.out)
        render.render_still(scene, out.with_suffix(".exr"), out.with_suffix(".png"))
        print(f"demo: rendered {width}x{height}, {args.samples} samples in {time.perf_counter() - start:.1f} s")
    except RuntimeError as e:
        print(f"demo: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
