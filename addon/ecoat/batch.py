"""Batch renders: frames, turntables and JSON jobs, from the command line.

With the bpy module:
    PYTHONPATH=addon .venv/bin/python -m ecoat.batch --blend scene.blend --out renders/ --frames 1-24
With a Blender binary (the .blend opened by Blender):
    blender -b scene.blend -P addon/ecoat/batch.py -- --out renders/ --turntable 72 --turn object:Car

Options:
    --blend FILE          the .blend to open (module mode)
    --out DIR             where EXR and PNG files go (required)
    --frames LIST         frames to render: 47, 1-30 or 3,5-10 (default: the scene's frame)
    --turntable N         add a full turn of --turn in N frames and render them (the dynamics case)
    --turn KIND:NAME      object:NAME or light:NAME to turn about the world Z axis
    --coating DATASET     assign this coating ...
    --objects A,B         ... to these objects, and/or
    --materials M,N       ... to the objects using these materials (default: the objects already coated)
    --camera NAME         render through this camera
    --resolution WxH, --samples N
    --job FILE.json       many renders: {"blend": ..., "out": ..., "coatings": [...], "objects": [...],
                          "cameras": [...], "frames": "1-4", "samples": 16, "resolution": "320x180"};
                          every coating x camera x frame is rendered
Frames whose EXR and PNG already exist are skipped, so an interrupted job resumes.
On a Flamenco farm, the job type in farm/ecoat_batch.js runs this script per chunk of frames.
Exit codes: 0 done, 1 a render or file failed, 2 bad options.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script by Blender (-P): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bpy  # noqa: E402

from ecoat import render  # noqa: E402
from ecoat.errors import EcoatError  # noqa: E402


class BatchError(Exception):
    """A failure the batch reports and exits 1 for."""


class OptionError(BatchError):
    """A wrong option: exit 2."""


def parse_frames(text: str | None, scene) -> list[int]:
    """'47', '1-30' or '3, 5-10, 47' (Flamenco's chunks) into frame numbers."""
    if not text:
        return [scene.frame_current]
    frames: list[int] = []
    try:
        for part in str(text).split(","):
            part = part.strip()
            if "-" in part[1:]:
                a, b = (int(v) for v in part.split("-", 1))
                if b < a:
                    raise ValueError
                frames.extend(range(a, b + 1))
            else:
                frames.append(int(part))
    except ValueError:
        raise OptionError(f"--frames: expected N, A-B or a comma-separated list of them, got '{text}'") from None
    return frames


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        if w <= 0 or h <= 0:
            raise ValueError
        return w, h
    except ValueError:
        raise OptionError(f"--resolution: expected WIDTHxHEIGHT, got '{text}'") from None


def add_turntable(scene, turn: str, frames: int) -> list[int]:
    """Keyframes a full turn about world Z over `frames` frames (linear)."""
    kind, _, name = turn.partition(":")
    obj = bpy.data.objects.get(name)
    if kind not in ("object", "light") or obj is None or (kind == "light") != (obj.type == "LIGHT"):
        raise OptionError(f"--turn: no {kind or '?'} named '{name}' (expected object:NAME or light:NAME)")
    if frames < 2:
        raise OptionError("--turntable: needs at least 2 frames")
    start = scene.frame_start
    pivot = bpy.data.objects.new(f"ecoat turntable {name}", None)
    scene.collection.objects.link(pivot)
    if kind == "object":
        pivot.location = obj.matrix_world.translation
    obj.parent = pivot
    obj.matrix_parent_inverse = pivot.matrix_world.inverted()
    # Linear keys (a constant angular speed); the preference decides how new
    # keys interpolate, across Blender versions' action layouts.
    edit = bpy.context.preferences.edit
    saved = edit.keyframe_new_interpolation_type
    edit.keyframe_new_interpolation_type = "LINEAR"
    try:
        for k, angle in ((0, 0.0), (frames, 2.0 * math.pi)):
            pivot.rotation_euler = (0.0, 0.0, angle)
            pivot.keyframe_insert("rotation_euler", index=2, frame=start + k)
    finally:
        edit.keyframe_new_interpolation_type = saved
    return list(range(start, start + frames))  # the last frame (a full turn) equals the first


def assign_coating(dataset: str, objects: list[str], materials: list[str] | None = None) -> None:
    from ecoat import material

    if materials:
        unknown = [m for m in materials if m not in bpy.data.materials]
        if unknown:
            raise OptionError(f"--materials: no material named {', '.join(unknown)}")
        wanted = set(materials)
        objects = objects + [
            o.name
            for o in bpy.context.scene.objects
            if o.type == "MESH" and any(s.material and s.material.name in wanted for s in o.material_slots)
        ]
    names = objects or [o.name for o in material.coated_objects(bpy.context.scene)]
    targets = [bpy.data.objects.get(n) for n in names]
    missing = [n for n, o in zip(names, targets, strict=True) if o is None or o.type != "MESH"]
    if missing or not targets:
        raise OptionError(f"--objects: no mesh named {', '.join(missing) or '(none given, none coated)'}")
    bpy.ops.object.select_all(action="DESELECT")
    for obj in targets:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = targets[0]
    try:
        result = bpy.ops.ecoat.assign_coating(filepath=dataset)
    except RuntimeError as e:
        raise BatchError(str(e).strip()) from None
    if result != {"FINISHED"}:
        raise BatchError(f"assigning '{dataset}' failed")


def render_frames(scene, frames: list[int], out: Path, stem: str, progress: tuple[int, int]) -> tuple[int, int]:
    done, total = progress
    rendered = skipped = 0
    for frame in frames:
        done += 1
        exr = out / f"{stem}_{frame:04d}.exr"
        png = exr.with_suffix(".png")
        if exr.is_file() and png.is_file():
            print(f"batch: [{done}/{total}] {exr.name} exists, skipped", flush=True)
            skipped += 1
            continue
        scene.frame_set(frame)
        start = time.perf_counter()
        try:
            render.render_still(scene, exr, png)
        except Exception as e:  # Blender's render errors arrive as RuntimeError
            raise BatchError(f"frame {frame}: render failed: {e}") from None
        print(f"batch: [{done}/{total}] {exr.name} in {time.perf_counter() - start:.1f} s", flush=True)
        rendered += 1
    return rendered, skipped


def open_blend(path: str | None) -> None:
    import ecoat

    # Registered first: the coating's drivers read the add-on's settings.
    if not hasattr(bpy.types, "ECOAT_OT_assign_coating"):
        ecoat.register()
    if path:
        if not Path(path).is_file():
            raise BatchError(f"--blend: file not found: '{path}'")
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path))
        except RuntimeError as e:
            raise BatchError(f"--blend: cannot open '{path}': {e}") from None


def run_job(job: dict, job_path: str) -> None:
    known = {"blend", "out", "coatings", "objects", "materials", "cameras", "frames", "samples", "resolution"}
    unknown = set(job) - known
    if unknown:
        raise OptionError(f"job '{job_path}': unknown keys {sorted(unknown)} (allowed: {sorted(known)})")
    if "out" not in job:
        raise OptionError(f"job '{job_path}': 'out' is required")
    coatings = job.get("coatings") or [None]
    cameras = job.get("cameras") or [None]
    combos = list(itertools.product(coatings, cameras))
    open_blend(job.get("blend"))
    frames = parse_frames(job.get("frames"), bpy.context.scene)
    total = len(combos) * len(frames)
    done = 0
    for coating, camera in combos:
        open_blend(job.get("blend"))  # each combination starts from the saved scene
        scene = bpy.context.scene
        apply_overrides(scene, job.get("samples"), job.get("resolution"), camera)
        if coating:
            assign_coating(coating, job.get("objects") or [], job.get("materials") or [])
        stem = "_".join(p for p in (Path(coating).stem if coating else "scene", camera or "") if p)
        render_frames(scene, frames, Path(job["out"]), stem, (done, total))
        done += len(frames)


def apply_overrides(scene, samples, resolution, camera) -> None:
    if samples is not None:
        scene.cycles.samples = int(samples)
    if resolution:
        scene.render.resolution_x, scene.render.resolution_y = parse_resolution(resolution)
    if camera:
        cam = bpy.data.objects.get(camera)
        if cam is None or cam.type != "CAMERA":
            raise OptionError(f"--camera: no camera named '{camera}'")
        scene.camera = cam


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="ecoat.batch", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--blend")
    parser.add_argument("--out")
    parser.add_argument("--frames")
    parser.add_argument("--turntable", type=int)
    parser.add_argument("--turn")
    parser.add_argument("--coating")
    parser.add_argument("--objects", default="")
    parser.add_argument("--materials", default="")
    parser.add_argument("--camera")
    parser.add_argument("--resolution")
    parser.add_argument("--samples", type=int)
    parser.add_argument("--job")
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return 2 if e.code else 0
    try:
        if args.job:
            try:
                job = json.loads(Path(args.job).read_text())
            except (OSError, ValueError) as e:
                raise BatchError(f"job '{args.job}': {e}") from None
            if not isinstance(job, dict):
                raise BatchError(f"job '{args.job}': expected a JSON object")
            run_job(job, args.job)
            return 0
        if not args.out:
            print("batch: error: --out is required", file=sys.stderr)
            return 2
        if (args.turntable is None) != (args.turn is None):
            print("batch: error: --turntable and --turn go together", file=sys.stderr)
            return 2
        open_blend(args.blend)
        scene = bpy.context.scene
        apply_overrides(scene, args.samples, args.resolution, args.camera)
        if args.coating:
            assign_coating(
                args.coating, [n for n in args.objects.split(",") if n], [m for m in args.materials.split(",") if m]
            )
        frames = add_turntable(scene, args.turn, args.turntable) if args.turntable else parse_frames(args.frames, scene)
        stem = Path(args.blend or bpy.data.filepath or "render").stem
        rendered, skipped = render_frames(scene, frames, Path(args.out), stem, (0, len(frames)))
        print(f"batch: {rendered} rendered, {skipped} skipped", flush=True)
        return 0
    except (BatchError, EcoatError) as e:
        print(f"batch: error: {e}", file=sys.stderr)
        return 2 if isinstance(e, OptionError) else 1


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
