"""Benchmark: Cycles render time of the product shot (samples/product_shot.py:
a rounded coated box beside a Principled car paint box, a studio HDRI and two
area softboxes, the denoiser on) against the same shot with the coated box
in the Principled car paint too, at the same resolution and samples: the
coating in Native (Cycles' SVM, OSL off, as GPUs run it) and in Measured (OSL),
each against the Principled shot in the same shading system. Prints the
times and their ratios (best of `repeats`), wall and CPU (user + system, the
steadier figure on a shared machine).

    .venv/bin/python samples/bench_product.py --dataset FILE [--resolution 320x180] [--samples 16] [--repeats 2]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import product_shot  # noqa: E402
from bench_render import best_render_times  # noqa: E402


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True, help="ecoat dataset (.exr)")
    parser.add_argument("--resolution", default="320x180")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", default="out/bench", help="folder for the shot's HDRI")
    args = parser.parse_args(argv)
    try:
        resolution = tuple(int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        parser.error(f"--resolution: expected WIDTHxHEIGHT, got '{args.resolution}'")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    print(f"product shot {args.resolution}, {args.samples} samples, denoiser on (best of {args.repeats}):")
    print(f"  {'quality':10s} {'coated':>9s} {'Principled':>11s} {'ratio':>7s} {'CPU ratio':>10s}")
    for quality in ("NATIVE", "MEASURED"):
        try:
            scene = product_shot.build_scene(
                args.dataset, Path(args.out) / "product-hdri.exr", resolution, args.samples, quality
            )
        except RuntimeError as e:
            print(f"bench_product: error: {e}", file=sys.stderr)
            return 1
        coated, coated_cpu = best_render_times(args.repeats)
        box = bpy.data.objects["coated box"]
        product_shot.car_paint(box)
        box.material_slots[0].material = box.data.materials[-1]
        scene.cycles.shading_system = quality == "MEASURED"  # Principled in the same shading system
        principled, principled_cpu = best_render_times(args.repeats)
        print(
            f"  {quality.lower():10s} {coated:8.2f}s {principled:10.2f}s {coated / principled:6.2f}x"
            f" {coated_cpu / principled_cpu:9.2f}x"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
