"""Benchmark: a farm task's chunk of 4 frames (one batch process, one Cycles
session kept between frames: Persistent Data) against the same 4 frames as 4
single-frame runs (4 processes, as a farm with chunks of 1 would run them), on
the demo scene with a measured coating. Prints both times, their ratio, the
render time of each frame (the first frame of a session pays the OSL shader's
optimisation and compile; a later frame pays it again only when the change
forces it), and the largest difference between a chunk's frame and the same
frame rendered alone (0 where Persistent Data gives the same pixels).

Each `--change` animates one thing over the 4 frames:
    object    the panel turns (a turntable: an object's transform)
    camera    the camera moves
    light     the key light moves
    strength  the key light's power changes
    exposure  the coating's exposure changes (a coating setting, keyed)
    world     the world's colour changes

    PYTHONPATH=addon .venv/bin/python samples/bench_chunks.py --dataset build/samples/utp.exr
        [--change object --change light ...] [--resolution 320x180] [--samples 16]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402

import demo_scene  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FRAMES = (1, 2, 3, 4)
CHANGES = ("object", "camera", "light", "strength", "exposure", "world")


def animate(scene, change: str) -> None:
    """Keys `change` on frames 1 and 4 (linear enough for a bench)."""
    panel = next(o for o in scene.objects if o.active_material and o.active_material.name.startswith("ecoat"))
    key = bpy.data.objects["key"]
    target, path, values = {
        "object": (panel, "rotation_euler", [(0.0, 0.0, 0.0), (0.0, 0.0, 1.2)]),
        "camera": (
            scene.camera,
            "location",
            [scene.camera.location.copy(), scene.camera.location + Vector((0.3, 0.2, 0.1))],
        ),
        "light": (key, "location", [tuple(key.location), (-0.9, -0.8, 1.4)]),
        "strength": (key.data, "energy", [key.data.energy, key.data.energy * 3.0]),
        "exposure": (panel.active_material.ecoat, "exposure", [0.0, 1.5]),
        "world": (None, None, None),
    }[change]
    if change == "world":
        background = scene.world.node_tree.nodes["Background"].inputs["Color"]
        for frame, colour in ((1, (0.05, 0.055, 0.06, 1.0)), (4, (0.3, 0.2, 0.1, 1.0))):
            background.default_value = colour
            background.keyframe_insert("default_value", frame=frame)
        return
    for frame, value in zip((1, 4), values, strict=True):
        setattr(target, path, value)
        target.keyframe_insert(path, frame=frame)


def run_batch(blend: Path, out: Path, frames: str) -> tuple[float, list[float], str]:
    """Wall time of one batch process, the render time of each of its frames."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    command = [sys.executable, "-m", "ecoat.batch", "--blend", str(blend), "--out", str(out), "--frames", frames]
    start = time.perf_counter()
    r = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - start
    if r.returncode != 0:
        raise SystemExit(f"bench_chunks: the batch failed: {r.stderr.strip()}")
    return wall, [float(t) for t in re.findall(r"\.exr in ([0-9.]+) s", r.stdout)], r.stdout


def read_exr(path: Path) -> np.ndarray:
    img = bpy.data.images.load(str(path))
    px = np.empty(img.size[0] * img.size[1] * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px


def bench(dataset: str, change: str, resolution: tuple[int, int], samples: int, folder: Path) -> None:
    demo_scene.build_scene(dataset, "coating", resolution, samples)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = FRAMES[0], FRAMES[-1]
    animate(scene, change)
    blend = folder / f"{change}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    chunk_wall, chunk_frames, _ = run_batch(blend, folder / f"{change}-chunk", f"{FRAMES[0]}-{FRAMES[-1]}")
    single_wall, single_frames = 0.0, []
    for frame in FRAMES:
        wall, times, _ = run_batch(blend, folder / f"{change}-single", str(frame))
        single_wall += wall
        single_frames += times
    diff = max(
        float(np.abs(read_exr(a) - read_exr(folder / f"{change}-single" / a.name)).max())
        for a in sorted((folder / f"{change}-chunk").glob("*.exr"))
    )
    print(
        f"{change:9s} chunk of 4: {chunk_wall:6.2f} s   4 single runs: {single_wall:6.2f} s   "
        f"ratio {chunk_wall / single_wall:.2f}   frames in the chunk: "
        f"{' '.join(f'{t:.2f}' for t in chunk_frames)} s   alone: {' '.join(f'{t:.2f}' for t in single_frames)} s   "
        f"max |chunk - alone| {diff:.2g}",
        flush=True,
    )


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default=str(ROOT / "build" / "samples" / "utp.exr"))
    parser.add_argument("--change", action="append", choices=CHANGES)
    parser.add_argument("--resolution", default="320x180")
    parser.add_argument("--samples", type=int, default=16)
    args = parser.parse_args(argv)
    resolution = tuple(int(v) for v in args.resolution.split("x"))
    print(f"bench_chunks: {args.resolution}, {args.samples} samples, {Path(args.dataset).name}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for change in args.change or CHANGES:
            bench(args.dataset, change, resolution, args.samples, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
