"""Benchmark: Cycles render time of the demo scene with a measured coating in
each representation given, against the same scene with a Principled BSDF
(metallic, with clear coat), at the same resolution and samples. Prints the
times and their ratios.

    .venv/bin/python samples/bench_render.py --dataset REP=FILE [--dataset REP=FILE ...]
        [--resolution 320x180] [--samples 16] [--repeats 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402

import demo_scene  # noqa: E402


def best_render_time(repeats: int) -> float:
    """The shortest of `repeats` renders of the current scene, in seconds."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        bpy.ops.render.render(write_still=False)
        best = min(best, time.perf_counter() - start)
    return best


def time_render(dataset: str, material: str, resolution: tuple[int, int], samples: int, repeats: int) -> float:
    demo_scene.build_scene(dataset, material, resolution, samples)
    return best_render_time(repeats)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", action="append", required=True, help="NAME=FILE, or FILE")
    parser.add_argument("--resolution", default="320x180")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.resolution.lower().split("x"))
    datasets = [d.split("=", 1) if "=" in d else (Path(d).stem, d) for d in args.dataset]
    principled = time_render(None, "principled", (width, height), args.samples, args.repeats)
    times = {name: time_render(path, "coating", (width, height), args.samples, args.repeats) for name, path in datasets}
    print(f"bench: demo scene {width}x{height}, {args.samples} samples, best of {args.repeats}, CPU, OSL")
    print(f"bench: {'material':28s} {'seconds':>8s} {'ratio':>7s}")
    print(f"bench: {'Principled BSDF':28s} {principled:8.2f} {1.0:7.2f}")
    for name, seconds in times.items():
        print(f"bench: {'ecoat ' + name:28s} {seconds:8.2f} {seconds / principled:7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
