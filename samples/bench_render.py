"""Benchmark: Cycles render time of the demo scene with a measured coating in
each representation given, against the same scene with a Principled BSDF
(metallic, with clear coat), at the same resolution and samples. Prints the
times and their ratios, at equal samples and at equal noise.

Equal noise: a crop of the panel (the middle 30% of the frame) is rendered at
`--samples` and at `--reference-samples` (1024); the RMSE (display range) of the first against
the second, with the whole frame's render time, gives the time each material needs for a
given noise (variance falls as 1/samples, so time x RMSE^2 is constant), and
the ratio of those times is the figure at equal noise.

Each coating's ratios are taken against the Principled scene timed right
before it, so that the machine's speed drifting over the run cancels.

Per sample: the frame is timed again at 4 x `--samples`; the difference over
the extra samples is the time a sample costs once the frame is set up (Cycles
optimises and compiles the OSL shader anew for every render, a fixed cost
that weighs most on small test frames like this one). Beside the wall time,
the process's CPU time (user + system, both render threads) per sample: on a
shared machine another job's load moves the wall time far more than the CPU
time, and its ratio is the steadier figure.

`--quality MEASURED` (or NATIVE) times one shading system only, and
`--no-noise` skips the crops (the 1024-sample reference is most of the run at
960 x 540).

    .venv/bin/python samples/bench_render.py --dataset REP=FILE [--dataset REP=FILE ...]
        [--resolution 320x180] [--samples 16] [--repeats 2] [--reference-samples 1024]
        [--quality NATIVE|MEASURED] [--no-noise]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402

import demo_scene  # noqa: E402


def cpu_seconds() -> float:
    """The process's user + system time so far (every render thread)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def best_render_times(repeats: int) -> tuple[float, float]:
    """The shortest wall time and the least CPU time of `repeats` renders of
    the current scene, in seconds."""
    best, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), cpu_seconds()
        bpy.ops.render.render(write_still=False)
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, cpu_seconds() - start_cpu)
    return best, best_cpu


def time_render(dataset, material: str, resolution, samples: int, repeats: int, quality: str) -> tuple[float, float]:
    """The best render times (wall, CPU) of the demo scene; the Principled
    scene in the shading system `quality` renders in (Native: SVM; Measured:
    OSL)."""
    scene = demo_scene.build_scene(dataset, material, resolution, samples, quality)
    scene.cycles.shading_system = quality == "MEASURED"
    return best_render_times(repeats)


def crop_render(samples: int, folder: Path, name: str) -> np.ndarray:
    """The middle 30% of the current scene's frame at `samples`, in the
    display's range (linear RGB clipped to [0, 1], the view transform being
    Standard): the noise a viewer sees. Unclipped, a few pixels of the
    Principled coat's highlight (1400 at 16 samples, 150 at 256) would be all
    of the RMSE."""
    scene = bpy.context.scene
    scene.render.use_border, scene.render.use_crop_to_border = True, True
    scene.render.border_min_x, scene.render.border_max_x = 0.35, 0.65
    scene.render.border_min_y, scene.render.border_max_y = 0.35, 0.65
    scene.cycles.samples = samples
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.filepath = str(folder / f"{name}-{samples}.exr")
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(scene.render.filepath)
    pixels = np.array(image.pixels[:], dtype=np.float64).reshape(image.size[1], image.size[0], 4)[..., :3]
    bpy.data.images.remove(image)
    scene.render.use_border = False
    return np.clip(pixels, 0.0, 1.0)


def timing(dataset, material: str, resolution, samples: int, repeats: int, quality: str = "MEASURED"):
    """(seconds of the whole frame at `samples`, seconds per sample beyond
    the frame's set-up, CPU seconds per sample likewise) of one material;
    its scene stays built."""
    seconds, cpu = time_render(dataset, material, resolution, samples, repeats, quality)
    bpy.context.scene.cycles.samples = 4 * samples
    more, more_cpu = best_render_times(1)
    bpy.context.scene.cycles.samples = samples
    return seconds, (more - seconds) / (3 * samples), (more_cpu - cpu) / (3 * samples)


def noise(material: str, samples: int, reference: int) -> float:
    """The crop's RMSE at `samples` against `reference` samples, in the
    current scene."""
    with tempfile.TemporaryDirectory() as tmp:
        noisy = crop_render(samples, Path(tmp), material)
        truth = crop_render(reference, Path(tmp), material)
    return float(np.sqrt(((noisy - truth) ** 2).mean()))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", action="append", required=True, help="NAME=FILE, or FILE")
    parser.add_argument("--resolution", default="320x180")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--reference-samples", type=int, default=1024)
    parser.add_argument("--quality", choices=("NATIVE", "MEASURED"), action="append", help="default: both")
    parser.add_argument("--no-noise", action="store_true", help="time only: no crops, no equal-noise ratio")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.resolution.lower().split("x"))
    datasets = [d.split("=", 1) if "=" in d else (Path(d).stem, d) for d in args.dataset]
    size, n, ref = (width, height), args.samples, args.reference_samples
    qualities = args.quality or ["NATIVE", "MEASURED"]
    nan = float("nan")
    # The Principled scene is timed again right before each coating and each
    # ratio taken over that pair, so that the machine's speed drifting over
    # the run (the Principled frame took 1.1 s to 2.4 s within one run here) moves both alike.
    timing(None, "principled", size, n, 1)  # the process's first render: set-up not counted
    p_rmse = nan if args.no_noise else noise("principled", n, ref)
    rows, p_times = [], []
    for name, path in datasets:
        # Native in Cycles' SVM (OSL off, the kernel GPUs run) against the
        # Principled scene in SVM; Measured (OSL) against it in OSL.
        for quality in qualities:
            p_seconds, p_per_sample, p_cpu = timing(None, "principled", size, n, args.repeats, quality)
            seconds, per_sample, cpu = timing(path, "coating", size, n, args.repeats, quality)
            rmse = nan if args.no_noise else noise("coating", n, ref)
            p_times.append((p_seconds, p_per_sample, p_cpu))
            equal_noise = (seconds * rmse**2) / (p_seconds * p_rmse**2) if p_rmse > 0 else nan
            label = f"ecoat {name} {quality.lower()}"
            ratios = (seconds / p_seconds, per_sample / p_per_sample, cpu / p_cpu)
            rows.append((label, seconds, ratios[0], rmse, equal_noise, per_sample, ratios[1], cpu, ratios[2]))
    p_seconds, p_per_sample, p_cpu = (float(np.median([t[i] for t in p_times])) for i in range(3))
    print(f"bench: demo scene {width}x{height}, {n} samples, best of {args.repeats}, CPU")
    print("bench: native rows in Cycles' SVM (OSL off), measured rows in OSL, each against Principled in the same")
    if not args.no_noise:
        print(f"bench: equal noise from a crop's RMSE at {n} samples against {ref} (time x RMSE^2)")
    print(f"bench: per sample from the frame at {4 * n} samples less the frame at {n}: wall, and CPU (user + system)")
    print("bench: each ratio against the Principled scene timed right before it (its row: the median)")
    print(
        f"bench: {'material':36s} {'seconds':>8s} {'ratio':>7s} {'RMSE':>9s} {'equal-noise ratio':>18s}"
        f" {'ms/sample':>10s} {'per-sample ratio':>17s} {'CPU ms/sample':>14s} {'CPU ratio':>10s}"
    )
    for name, seconds, ratio, rmse, equal_noise, per_sample, per_sample_ratio, cpu, cpu_ratio in [
        ("Principled BSDF", p_seconds, 1.0, p_rmse, 1.0, p_per_sample, 1.0, p_cpu, 1.0),
        *rows,
    ]:
        print(
            f"bench: {name:36s} {seconds:8.2f} {ratio:7.2f} {rmse:9.5f} {equal_noise:18.2f}"
            f" {1000 * per_sample:10.1f} {per_sample_ratio:17.2f} {1000 * cpu:14.1f} {cpu_ratio:10.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
