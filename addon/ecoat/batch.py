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
    --overwrite           render frames whose outputs exist again (default: skip them)
    --job FILE.json       many renders: {"blend": ..., "out": ..., "coatings": [...], "objects": [...],
                          "cameras": [...], "frames": "1-4", "samples": 16, "resolution": "320x180",
                          "turntable": 72, "turn": "object:Car", "overwrite": false};
                          every coating x camera x frame is rendered; paths are relative
                          to the job file
Outputs are named <blend>_<coating>_<camera>_<frame>.exr/.png (coating and camera
when given). A coating override keeps each slot's settings (mapping, scale,
randomize, exposure, tint, flake scale, quality). Frames whose EXR and PNG already exist and
read back complete are skipped, so an interrupted job resumes; a frame is written
under temporary names, checked, then renamed.
Ctrl-C (SIGINT) stops after the frame being rendered. At most MAX_FRAMES renders a run.
On a Flamenco farm, the job type in farm/ecoat_batch.js runs this script per chunk of frames.
Exit codes: 0 done, 1 a render or file failed, 2 bad options, 130 stopped by Ctrl-C.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import signal
import struct
import sys
import time
import zlib
from pathlib import Path

if __package__ in (None, ""):  # run as a script by Blender (-P): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bpy  # noqa: E402

from ecoat import lights, render  # noqa: E402
from ecoat.errors import EcoatError  # noqa: E402


class BatchError(Exception):
    """A failure the batch reports and exits 1 for."""


class OptionError(BatchError):
    """A wrong option: exit 2."""


class Interrupted(BatchError):
    """Stopped by Ctrl-C after a frame: exit 130."""


# Renders one run may ask for (frames x coatings x cameras): a typo such as
# 1-1000000000 is refused before anything is listed or rendered.
MAX_FRAMES = 100_000
MAX_SAMPLES = 1 << 20
MAX_RESOLUTION = 65_536

# Set by the SIGINT handler: the batch stops once the current frame is written.
_stop_requested = False


def _request_stop(signum, frame) -> None:
    global _stop_requested
    if _stop_requested:  # a second Ctrl-C: stop now
        raise KeyboardInterrupt
    _stop_requested = True
    print("batch: Ctrl-C: stopping after this frame (again to stop now)", file=sys.stderr, flush=True)


def parse_frames(text: str | None, scene) -> list[int]:
    """'47', '1-30' or '3, 5-10, 47' (Flamenco's chunks) into frame numbers."""
    if text is None or text == "":
        return [scene.frame_current]
    if isinstance(text, bool) or not isinstance(text, (str, int)):
        raise OptionError(f"--frames: expected N, A-B or a comma-separated list of them, got {text!r}")
    ranges: list[tuple[int, int]] = []
    try:
        for part in str(text).split(","):
            part = part.strip()
            if "-" in part[1:]:
                a, b = (int(v) for v in part.split("-", 1))
                if b < a:
                    raise ValueError
            else:
                a = b = int(part)
            ranges.append((a, b))
    except ValueError:
        raise OptionError(f"--frames: expected N, A-B or a comma-separated list of them, got '{text}'") from None
    # Counted before any list is built: 1-1000000000 would not fit in memory.
    count = sum(b - a + 1 for a, b in ranges)
    if count > MAX_FRAMES:
        raise OptionError(f"--frames: '{text}' is {count} frames, more than the {MAX_FRAMES} a batch renders")
    return [f for a, b in ranges for f in range(a, b + 1)]


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        if not isinstance(text, str):
            raise ValueError
        w, h = (int(v) for v in text.lower().split("x"))
        if not (0 < w <= MAX_RESOLUTION and 0 < h <= MAX_RESOLUTION):
            raise ValueError
        return w, h
    except ValueError:
        raise OptionError(f"--resolution: expected WIDTHxHEIGHT, each 1 to {MAX_RESOLUTION}, got {text!r}") from None


def check_samples(value) -> int:
    """Cycles samples: a whole number from 1 (a bool or "abc" is not one)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_SAMPLES:
        raise OptionError(f"--samples: expected a whole number from 1 to {MAX_SAMPLES}, got {value!r}")
    return value


# ---- Verified outputs: a frame is done only when both files read back whole.

# Scanlines per compressed chunk, by OpenEXR compression code.
_EXR_LINES_PER_CHUNK = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256}


def exr_problem(path: Path) -> str | None:
    """Why an OpenEXR file is not complete (header, offset table, every chunk
    inside the file), or None. Reads the container, not the pixels."""
    try:
        data = path.read_bytes()
        if len(data) < 8 or data[:4] != b"\x76\x2f\x31\x01":
            return "not an OpenEXR file"
        flags = struct.unpack_from("<I", data, 4)[0]
        if flags & 0x1A00:  # tiled, deep or multi-part: not what Blender writes here
            return None if len(data) > 1024 else "too short"
        pos, attrs = 8, {}
        while data[pos] != 0:
            name_end = data.index(b"\0", pos)
            type_end = data.index(b"\0", name_end + 1)
            (size,) = struct.unpack_from("<i", data, type_end + 1)
            attrs[data[pos:name_end]] = data[type_end + 5 : type_end + 5 + size]
            pos = type_end + 5 + size
        pos += 1
        _, ymin, _, ymax = struct.unpack("<4i", attrs[b"dataWindow"])
        lines = _EXR_LINES_PER_CHUNK.get(attrs[b"compression"][0], 1)
        chunks = (ymax - ymin + lines) // lines
        offsets = struct.unpack_from(f"<{chunks}Q", data, pos)
        for offset in offsets:
            (size,) = struct.unpack_from("<i", data, offset + 4)
            if offset < pos or size < 0 or offset + 8 + size > len(data):
                return "truncated: a chunk lies beyond the end of the file"
    except (OSError, KeyError, IndexError, ValueError, struct.error) as e:
        return f"unreadable: {e or 'truncated'}"
    return None


def png_problem(path: Path) -> str | None:
    """Why a PNG is not complete (every chunk's CRC, IEND, the image data
    decompresses), or None."""
    try:
        data = path.read_bytes()
        if data[:8] != b"\x89PNG\r\n\x1a\n":
            return "not a PNG file" if data else "empty"
        pos, idat, ended = 8, [], False
        while pos < len(data) and not ended:
            size, kind = struct.unpack_from(">I4s", data, pos)
            body = data[pos + 8 : pos + 8 + size]
            if len(body) != size or pos + 12 + size > len(data):
                return "truncated"
            if zlib.crc32(kind + body) != struct.unpack_from(">I", data, pos + 8 + size)[0]:
                return f"chunk {kind.decode(errors='replace')} is corrupt"
            idat += [body] if kind == b"IDAT" else []
            ended = kind == b"IEND"
            pos += 12 + size
        if not ended or not idat:
            return "truncated"
        zlib.decompress(b"".join(idat))
    except (OSError, struct.error, zlib.error) as e:
        return f"unreadable: {e}"
    return None


def frame_problem(exr: Path, png: Path) -> str | None:
    for path, check in ((exr, exr_problem), (png, png_problem)):
        if not path.is_file():
            return f"'{path.name}' is missing"
        problem = check(path)
        if problem:
            return f"'{path.name}' {problem}"
    return None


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


# The shot's settings a coating override keeps (the dataset's own tile size
# comes with the new coating).
SHOT_SETTINGS = (
    "mapping",
    "tiles_per_uv",
    "randomize",
    "blend_width",
    "random_seed",
    "filter_lookups",
    "magnification",
    "stochastic_lookups",
    "exposure",
    "tint",
    "flake_scale",
    "quality",
)


def assign_coating(dataset: str, objects: list[str], materials: list[str] | None = None) -> None:
    """Puts `dataset` where the shot shows a coating (or the named materials),
    object by object, slot by slot, keeping each slot's settings."""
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
    names = list(dict.fromkeys(objects)) or [o.name for o in material.coated_objects(bpy.context.scene)]
    targets = [bpy.data.objects.get(n) for n in names]
    missing = [n for n, o in zip(names, targets, strict=True) if o is None or o.type != "MESH"]
    if missing or not targets:
        raise OptionError(f"--objects: no mesh named {', '.join(missing) or '(none given, none coated)'}")
    for obj in targets:
        # The slots to replace: those showing the named materials, else those
        # showing a coating, else the active one.
        slots = [
            i
            for i, s in enumerate(obj.material_slots)
            if s.material
            and (s.material.name in (materials or ()) or (not materials and material.is_coating(s.material)))
        ]
        for index in slots or [None]:
            old = obj.material_slots[index].material if index is not None else None
            settings = {k: getattr(old.ecoat, k) for k in SHOT_SETTINGS} if material.is_coating(old) else {}
            if "tint" in settings:
                settings["tint"] = tuple(settings["tint"])
            bpy.ops.object.select_all(action="DESELECT")
            obj.select_set(True)
            bpy.context.view_layer.objects.active = obj
            try:
                result = bpy.ops.ecoat.assign_coating(
                    filepath=dataset,
                    slot_indices="" if index is None else str(index),
                    mapping=settings.get("mapping", "UV"),
                    tiles_per_uv=settings.get("tiles_per_uv", 0.0),
                )
            except RuntimeError as e:
                raise BatchError(str(e).strip()) from None
            if result != {"FINISHED"}:
                raise BatchError(f"assigning '{dataset}' failed")
            new = obj.material_slots[index if index is not None else obj.active_material_index].material
            for key, value in settings.items():
                setattr(new.ecoat, key, value)


def output_stem(blend: str | None, coating: str | None, camera: str | None) -> str:
    """<blend>_<coating>_<camera>: every render of a job has a name of its own."""
    parts = (Path(blend or bpy.data.filepath or "render").stem, Path(coating).stem if coating else "", camera or "")
    return "_".join(p for p in parts if p)


def render_frames(
    scene, frames: list[int], out: Path, stem: str, progress: tuple[int, int], overwrite: bool = False
) -> tuple[int, int]:
    done, total = progress
    # Several frames keep Cycles' scene between them (Persistent Data): the
    # coating's OSL shader is optimised and compiled once instead of every
    # frame (0.5 s a frame on the demo scene), recompiled only when its
    # inputs change. The artist's own setting comes back afterwards.
    persistent = scene.render.use_persistent_data
    scene.render.use_persistent_data = persistent or len(frames) > 1
    try:
        return _render_frames(scene, frames, out, stem, done, total, overwrite)
    finally:
        scene.render.use_persistent_data = persistent


def _render_frames(
    scene, frames: list[int], out: Path, stem: str, done: int, total: int, overwrite: bool
) -> tuple[int, int]:
    rendered = skipped = 0
    for frame in frames:
        done += 1
        exr = out / f"{stem}_{frame:04d}.exr"
        png = exr.with_suffix(".png")
        if exr.is_file() and png.is_file() and not overwrite:
            problem = frame_problem(exr, png)
            if problem is None:
                print(f"batch: [{done}/{total}] {exr.name} exists, skipped", flush=True)
                skipped += 1
                continue
            print(f"batch: [{done}/{total}] {problem}: rendering the frame again", flush=True)
        scene.frame_set(frame)
        # The lights and the world's table (a changed world baked): synced for
        # the first frame, then only when their signature changed. A sync
        # re-creates the lights' drivers on the Script node, and Cycles then
        # compiles the coating's shader again even with Persistent Data
        # (docs/measured.md); moving lights follow their drivers without one.
        if rendered == 0 or scene.ecoat.light_signature != lights.signature(scene):
            lights.sync(scene)
        start = time.perf_counter()
        # Rendered under temporary names and renamed only once both read back
        # whole: a full disk or a kill never leaves a frame that looks done.
        tmp_exr, tmp_png = out / f".partial-{exr.name}", out / f".partial-{png.name}"
        try:
            out.mkdir(parents=True, exist_ok=True)
            render.render_still(scene, tmp_exr, tmp_png)
            problem = frame_problem(tmp_exr, tmp_png)
            if problem:
                raise BatchError(f"frame {frame}: the render was not written whole ({problem}; disk full?)")
            os.replace(tmp_exr, exr)
            os.replace(tmp_png, png)
        except BatchError:
            raise
        except Exception as e:  # Blender's render errors arrive as RuntimeError; OSError from the disk
            raise BatchError(f"frame {frame}: render failed: {e}") from None
        finally:
            for tmp in (tmp_exr, tmp_png):
                tmp.unlink(missing_ok=True)
        print(f"batch: [{done}/{total}] {exr.name} in {time.perf_counter() - start:.1f} s", flush=True)
        rendered += 1
        if _stop_requested:
            raise Interrupted(f"stopped by Ctrl-C after frame {frame} ({done}/{total})")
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


# The job file's schema: each key, the JSON type it takes, and what it means.
JOB_SCHEMA = {
    "blend": (str, "the .blend to open"),
    "out": (str, "the folder for EXR and PNG files (required)"),
    "coatings": (list, "a list of dataset paths"),
    "objects": (list, "a list of object names"),
    "materials": (list, "a list of material names"),
    "cameras": (list, "a list of camera names"),
    "frames": ((str, int), 'frames: 47, "1-30" or "3,5-10"'),
    "samples": (int, f"Cycles samples, 1 to {MAX_SAMPLES}"),
    "resolution": (str, '"WIDTHxHEIGHT"'),
    "turntable": (int, f"frames of a full turn, 2 to {MAX_FRAMES}"),
    "turn": (str, '"object:NAME" or "light:NAME", what the turntable turns'),
    "overwrite": (bool, "true renders frames that exist again"),
}


def check_job(job: dict, job_path: str) -> None:
    """Every key known and of its type, lists of non-empty strings, numbers in
    range; one message lists every fault (exit 2)."""
    where = f"job '{job_path}'"
    unknown = set(job) - set(JOB_SCHEMA)
    if unknown:
        raise OptionError(f"{where}: unknown keys {sorted(unknown)} (allowed: {sorted(JOB_SCHEMA)})")
    faults = []
    if "out" not in job:
        faults.append("'out' is required")
    for key, value in job.items():
        kind, meaning = JOB_SCHEMA[key]
        # A string where a list belongs would be iterated letter by letter; a
        # bool is an int to Python but not to a job file.
        if (isinstance(value, bool) and kind is not bool) or not isinstance(value, kind):
            faults.append(f"'{key}' must be {meaning}, got {json.dumps(value)}")
        elif kind is list and not all(isinstance(v, str) and v for v in value):
            faults.append(f"'{key}' must be {meaning} (non-empty strings), got {json.dumps(value)}")
        elif kind is str and not value:
            faults.append(f"'{key}' must be {meaning}, got an empty string")
    if ("turntable" in job) != ("turn" in job):
        faults.append("'turntable' and 'turn' go together")
    if faults:
        raise OptionError(f"{where}: " + "; ".join(faults))
    try:
        if "turntable" in job and not 2 <= job["turntable"] <= MAX_FRAMES:
            raise OptionError(f"'turntable' must be 2 to {MAX_FRAMES} frames, got {job['turntable']}")
        if "samples" in job:
            check_samples(job["samples"])
        if "resolution" in job:
            parse_resolution(job["resolution"])
        if "frames" in job:
            frames = parse_frames(job["frames"], None)
            renders = len(frames) * max(1, len(job.get("coatings", []))) * max(1, len(job.get("cameras", [])))
            if renders > MAX_FRAMES:
                raise OptionError(f"{renders} renders (frames x coatings x cameras), more than {MAX_FRAMES}")
    except OptionError as e:
        raise OptionError(f"{where}: {e}") from None


def _relative_to(job_path: str, value: str) -> str:
    """A path of the job file, relative to the job file's folder."""
    return str((Path(job_path).resolve().parent / value).resolve()) if value else value


def run_job(job: dict, job_path: str) -> None:
    check_job(job, job_path)
    job = dict(job)
    for key in ("blend", "out"):
        if key in job:
            job[key] = _relative_to(job_path, job[key])
    if "coatings" in job:
        job["coatings"] = [_relative_to(job_path, c) for c in job["coatings"]]
    coatings = job.get("coatings") or [None]
    cameras = job.get("cameras") or [None]
    combos = list(itertools.product(coatings, cameras))
    open_blend(job.get("blend"))
    frames = parse_frames(job.get("frames"), bpy.context.scene)
    if "turntable" in job:
        frames = list(range(bpy.context.scene.frame_start, bpy.context.scene.frame_start + job["turntable"]))
    if len(combos) * len(frames) > MAX_FRAMES:
        raise OptionError(f"job '{job_path}': {len(combos) * len(frames)} renders, more than {MAX_FRAMES}")
    total = len(combos) * len(frames)
    done = 0
    for coating, camera in combos:
        open_blend(job.get("blend"))  # each combination starts from the saved scene
        scene = bpy.context.scene
        apply_overrides(scene, job.get("samples"), job.get("resolution"), camera)
        if coating:
            assign_coating(coating, job.get("objects") or [], job.get("materials") or [])
        if "turntable" in job:
            add_turntable(scene, job["turn"], job["turntable"])
        stem = output_stem(job.get("blend"), coating, camera)
        render_frames(scene, frames, Path(job["out"]), stem, (done, total), job.get("overwrite", False))
        done += len(frames)


def apply_overrides(scene, samples, resolution, camera) -> None:
    if samples is not None:
        scene.cycles.samples = check_samples(samples)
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
    parser.add_argument("--overwrite", action="store_true")
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return 2 if e.code else 0
    try:
        previous = signal.signal(signal.SIGINT, _request_stop)
    except ValueError:  # not the main thread (called from a test or an add-on): no Ctrl-C to catch
        previous = None
    try:
        return _run(args)
    except KeyboardInterrupt:
        print("batch: stopped by Ctrl-C", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _run(args) -> int:
    try:
        if args.turntable is not None and not 2 <= args.turntable <= MAX_FRAMES:
            raise OptionError(f"--turntable: expected 2 to {MAX_FRAMES} frames, got {args.turntable}")
        if args.samples is not None:
            check_samples(args.samples)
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
        stem = output_stem(args.blend, args.coating, args.camera)
        rendered, skipped = render_frames(scene, frames, Path(args.out), stem, (0, len(frames)), args.overwrite)
        print(f"batch: {rendered} rendered, {skipped} skipped", flush=True)
        return 0
    except Interrupted as e:
        print(f"batch: {e}", file=sys.stderr)
        return 130
    except (BatchError, EcoatError) as e:
        print(f"batch: error: {e}", file=sys.stderr)
        return 2 if isinstance(e, OptionError) else 1


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
