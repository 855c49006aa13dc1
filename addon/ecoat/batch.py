"""Batch renders: frames, turntables and JSON jobs, from the command line.

With the bpy module (from the repository, or with the folder holding an installed `ecoat` on PYTHONPATH):
    PYTHONPATH=addon .venv/bin/python -m ecoat.batch --blend scene.blend --out renders/ --frames 1-24
With a Blender binary (the .blend opened by Blender), the script inside the repository or the installed extension:
    blender -b scene.blend -P addon/ecoat/batch.py -- --out renders/ --turntable 72 --turn object:Car
    blender -b scene.blend -P ~/.config/blender/4.2/extensions/user_default/ecoat/batch.py -- --out renders/
With the extension enabled (its package is bl_ext.<repo>.ecoat):
    blender -b --python-expr "import bl_ext.user_default.ecoat.batch as b; b.cli()" -- --job job.json

Options:
    --blend FILE          the .blend to open (module mode)
    --out DIR             where EXR and PNG files go (required)
    --frames LIST         frames to render: 47, 1-30 or 3,5-10 (default: the scene's frame; with
                          --turntable, which of the turntable's frames)
    --turntable N         add a full turn of --turn in N frames and render them (the dynamics case)
    --turn KIND:NAME      object:NAME turns about its own vertical axis through its origin,
                          light:NAME orbits the world Z axis
    --coating DATASET     assign this coating ...
    --objects A,B         ... to these objects, and/or
    --materials M,N       ... to the objects using these materials (default: the objects already coated)
    --camera NAME         render through this camera
    --resolution WxH, --samples N
    --overwrite           render frames whose outputs exist again (default: skip them)
    --job FILE.json       many renders: {"blend": ..., "out": ..., "coatings": [...], "objects": [...],
                          "cameras": [...], "frames": "1-4", "samples": 16, "resolution": "320x180",
                          "turntable": 72, "turn": "object:Car", "overwrite": false, "chunk": 4};
                          every coating x camera x frame is rendered; paths are relative
                          to the job file
    --job-bundle DIR      with --job: write a farm job bundle (OpenJD template.yaml, Deadline Cloud's
                          parameter_values.yaml and asset_references.yaml) instead of rendering
    --pack-cache DIR      the pack cache to use (default: ECOAT_CACHE_DIR or the user's cache)
    --pack-only           pack the coatings (and the .blend's own) into the cache, render nothing
    --require-packs       never pack: fail when a coating's pack is not in the cache (farm render tasks)
Outputs are named <blend>_<coating>-<digest>_<camera>_<frame>.exr/.png (coating and camera
when given; <digest> is the start of the dataset's SHA-256, so a/paint.exr and b/paint.exr
differ; names keep letters, digits and . _ + - only, so nothing lands outside --out).
A coating override keeps each slot's settings (mapping, scale,
randomize, exposure, tint, flake scale, quality). Frames whose EXR and PNG already exist and
read back complete are skipped, so an interrupted job resumes; a frame is written
under temporary names, checked, then renamed. A frame that fails is reported and the
others still render (exit 1 names every failed frame).
Ctrl-C (SIGINT) stops after the frame being rendered; a second Ctrl-C stops at once (exit 130);
SIGTERM (a farm cancelling a task) stops at once (exit 143); neither leaves a partial output.
At most MAX_FRAMES renders a run.
On a farm: docs/farm.md (OpenJD / Deadline Cloud bundles, and the Flamenco job type in farm/ecoat_batch.js).
Exit codes: 0 done, 1 a render or file failed, 2 bad options, 130 stopped by Ctrl-C, 143 by SIGTERM.
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import json
import math
import os
import re
import signal
import socket
import struct
import sys
import threading
import time
import zlib
from pathlib import Path

if __package__ in (None, ""):
    # Run as a script by Blender (-P). Inside an installed, enabled extension the
    # package is already loaded as bl_ext.<repo>.ecoat: this file's modules are
    # its modules (one copy of the add-on's state). Otherwise the folder above
    # this one makes `ecoat` importable (the repository's addon/).
    _here = Path(__file__).resolve().parent
    __package__ = next(
        (
            name
            for name, module in list(sys.modules.items())
            if name.split(".")[-1] == "ecoat"
            and any(Path(p).resolve() == _here for p in (getattr(module, "__path__", None) or ()))
        ),
        None,
    )
    if __package__ is None:
        sys.path.insert(0, str(_here.parent))
        __package__ = "ecoat"
    importlib.import_module(__package__)

import bpy  # noqa: E402

from . import lights, packing, render  # noqa: E402
from .errors import EcoatError  # noqa: E402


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

# Set by the first Ctrl-C: the batch stops once the current frame is written.
_stop_requested = False
# The folders this run writes frames into: when a signal stops the batch at
# once, this process's temporaries there (.partial-<pid>-*, its own and
# render.render_still's, never an output's name) are removed.
_out_folders: set[Path] = set()


def _request_stop(signum=None, frame=None) -> None:
    """The first Ctrl-C: said at once (from the watcher thread), acted on after the frame."""
    global _stop_requested
    if not _stop_requested:
        _stop_requested = True
        print("batch: Ctrl-C: stopping after this frame (again to stop now)", file=sys.stderr, flush=True)


def _ignore(signum, frame) -> None:
    """SIGTERM's Python handler: the watcher thread acts on it."""


def _stop_now(message: str, code: int) -> None:
    for folder in list(_out_folders):
        for tmp in folder.glob(f".partial-{os.getpid()}-*"):
            tmp.unlink(missing_ok=True)
    print(f"batch: {message}: stopped at once", file=sys.stderr, flush=True)
    os._exit(code)


def _watch_signals() -> tuple | None:
    """Python runs signal handlers between bytecodes of the main thread, so
    during a frame's render (inside Cycles) a handler waits for the frame. The
    C-level handler writes each signal's number to a wakeup socket at once; a
    thread reads it (Blender releases the GIL while it renders) and stops the
    process on a second SIGINT or a SIGTERM, removing the frame's temporaries.
    Returns what to restore, or None off the main thread (a test, an add-on)."""
    try:
        reader, writer = socket.socketpair()
        writer.setblocking(False)
        previous = (
            signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False),
            signal.signal(signal.SIGINT, _request_stop),
            signal.signal(signal.SIGTERM, _ignore),
        )
    except ValueError:  # not the main thread
        return None

    def watch() -> None:
        interrupts = 0
        while True:
            try:
                data = reader.recv(64)
            except OSError:
                return
            if not data:
                return
            for number in data:
                if number == signal.SIGTERM:
                    _stop_now("SIGTERM", 128 + signal.SIGTERM)
                if number == signal.SIGINT:
                    interrupts += 1
                    if interrupts >= 2:
                        _stop_now("a second Ctrl-C", 130)
                    _request_stop()

    threading.Thread(target=watch, name="ecoat batch signals", daemon=True).start()
    return previous, reader, writer


def _unwatch_signals(watch: tuple | None) -> None:
    if watch is None:
        return
    (wakeup, sigint, sigterm), reader, writer = watch
    signal.set_wakeup_fd(wakeup)
    signal.signal(signal.SIGINT, sigint)
    signal.signal(signal.SIGTERM, sigterm)
    writer.close()
    reader.close()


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
    """A full turn in `frames` frames at a constant angular speed, the last frame
    one step short of the first (3 frames: 0, 120, 240 degrees). An object turns
    about the vertical axis through its own origin and stays where it is; a
    light orbits the world Z axis. A driver on an empty's Z rotation does the
    turning (Blender's simple expressions: no Python needed, no keys whose
    interpolation the preferences decide)."""
    kind, _, name = turn.partition(":")
    obj = bpy.data.objects.get(name)
    if kind not in ("object", "light") or obj is None or (kind == "light") != (obj.type == "LIGHT"):
        raise OptionError(f"--turn: no {kind or '?'} named '{name}' (expected object:NAME or light:NAME)")
    if frames < 2:
        raise OptionError("--turntable: needs at least 2 frames")
    start = scene.frame_start
    pivot = bpy.data.objects.new(f"ecoat turntable {name}", None)
    scene.collection.objects.link(pivot)
    world = obj.matrix_world.copy()
    if kind == "object":
        pivot.location = world.translation
    bpy.context.view_layer.update()  # the pivot's matrix_world, before parenting to it
    obj.parent = pivot
    obj.matrix_world = world  # where it was: the parent inverse makes up for the pivot
    driver = pivot.driver_add("rotation_euler", 2).driver
    driver.type = "SCRIPTED"
    driver.expression = f"(frame - {start}) * {2.0 * math.pi / frames!r}"
    bpy.context.view_layer.update()
    return list(range(start, start + frames))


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
    from . import material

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


def safe_name(text: str) -> str:
    """A name (a camera's, a coating's, a .blend's) as part of a file name:
    letters, digits and . _ + - only, never starting with a dot, so no name
    makes a folder, a hidden file or a path outside --out."""
    name = re.sub(r"[^A-Za-z0-9._+-]+|\.{2,}", "_", text)
    return re.sub(r"_{2,}", "_", name).strip("._") or "_"


def coating_label(dataset: str) -> str:
    """<file name>-<the first 8 hex digits of its SHA-256>: coatings of one
    name from two folders differ, and an edited dataset is rendered anew."""
    return f"{safe_name(Path(dataset).stem)}-{packing.file_digest(Path(dataset))[:8]}"


def output_stem(blend: str | None, coating: str | None, camera: str | None) -> str:
    """<blend>_<coating>_<camera>: every render of a job has a name of its own."""
    parts = (
        safe_name(Path(blend or bpy.data.filepath or "render").stem),
        coating_label(coating) if coating else "",
        safe_name(camera) if camera else "",
    )
    return "_".join(p for p in parts if p)


def frame_outputs(out: Path, stem: str, frame: int) -> tuple[Path, Path]:
    exr = out / f"{stem}_{frame:04d}.exr"
    return exr, exr.with_suffix(".png")


def check_outputs(plan: list[tuple[str, int]], out: Path) -> None:
    """Refuses a run that would write one output twice (a frame listed twice,
    two cameras or coatings of one name), naming each such output."""
    seen, twice = set(), []
    for stem, frame in plan:
        exr, _ = frame_outputs(out, stem, frame)
        if exr.parent.resolve() != out.resolve():  # safe_name makes this impossible; kept as the rule
            raise OptionError(f"'{exr}' would be written outside --out '{out}'")
        if exr.name in seen and exr.name not in twice:
            twice.append(exr.name)
        seen.add(exr.name)
    if twice:
        raise OptionError(
            f"these outputs would be written twice: {', '.join(twice)} (a frame, camera or coating listed twice?)"
        )


def render_frames(
    scene, frames: list[int], out: Path, stem: str, progress: tuple[int, int], overwrite: bool = False
) -> tuple[int, int, list[str]]:
    """Renders `frames` (skipping those done); returns (rendered, skipped,
    failures), a failure being 'frame N: why'; the other frames still render."""
    done, total = progress
    # Frames of one chunk share Cycles' session (Persistent Data): the
    # coating's OSL shader is optimised and compiled once instead of every
    # frame, recompiled only when its inputs change (docs/farm.md says which
    # changes do). The artist's own setting comes back afterwards.
    persistent = scene.render.use_persistent_data
    scene.render.use_persistent_data = persistent or len(frames) > 1
    try:
        return _render_frames(scene, frames, out, stem, done, total, overwrite)
    finally:
        scene.render.use_persistent_data = persistent


def _remove_stale_partials(out: Path, outputs: tuple[Path, ...]) -> None:
    """Temporaries of these outputs that a killed run (SIGKILL, a power cut)
    left: .partial-<pid>-<name> whose process is gone."""
    for output in outputs:
        for tmp in out.glob(f".partial-*-{output.name}"):
            pid = tmp.name.split("-", 2)[1]
            if not pid.isdigit() or int(pid) == os.getpid():
                continue
            try:
                os.kill(int(pid), 0)
            except ProcessLookupError:
                tmp.unlink(missing_ok=True)
            except OSError:  # alive, another user's
                pass


def _render_frames(
    scene, frames: list[int], out: Path, stem: str, done: int, total: int, overwrite: bool
) -> tuple[int, int, list[str]]:
    rendered = skipped = 0
    failures: list[str] = []
    for frame in frames:
        if _stop_requested:
            raise Interrupted(f"stopped by Ctrl-C before frame {frame} ({done}/{total})")
        done += 1
        exr, png = frame_outputs(out, stem, frame)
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
        # Rendered under temporary names (this process's own: two runs writing
        # one frame never share one) and renamed only once both read back
        # whole: a full disk or a kill never leaves a frame that looks done.
        tmp_exr, tmp_png = (out / f".partial-{os.getpid()}-{p.name}" for p in (exr, png))
        _out_folders.add(out)
        _remove_stale_partials(out, (exr, png))
        try:
            out.mkdir(parents=True, exist_ok=True)
            render.render_still(scene, tmp_exr, tmp_png)
            problem = frame_problem(tmp_exr, tmp_png)
            if problem:
                raise BatchError(f"frame {frame}: the render was not written whole ({problem}; disk full?)")
            os.replace(tmp_exr, exr)
            os.replace(tmp_png, png)
        except BatchError as e:
            failures.append(str(e))
        except Exception as e:  # Blender's render errors arrive as RuntimeError; OSError from the disk
            failures.append(f"frame {frame}: render failed: {e}")
        else:
            print(f"batch: [{done}/{total}] {exr.name} in {time.perf_counter() - start:.1f} s", flush=True)
            rendered += 1
        finally:
            for tmp in (tmp_exr, tmp_png):
                tmp.unlink(missing_ok=True)
        if failures and failures[-1].startswith(f"frame {frame}:"):
            print(f"batch: [{done}/{total}] error: {exr.name}: {failures[-1]}", file=sys.stderr, flush=True)
        if _stop_requested:
            raise Interrupted(f"stopped by Ctrl-C after frame {frame} ({done}/{total})")
    return rendered, skipped, failures


def open_blend(path: str | None) -> None:
    # Registered first: the coating's drivers read the add-on's settings.
    if not hasattr(bpy.types, "ECOAT_OT_assign_coating"):
        importlib.import_module(__package__).register()
    if path:
        if not Path(path).is_file():
            raise BatchError(f"--blend: file not found: '{path}'")
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path))
        except RuntimeError as e:
            raise BatchError(f"--blend: cannot open '{path}': {e}") from None


def preflight(blend: str | None, coatings: list[str], cameras: list[str], objects: list[str]) -> None:
    """Refuses a run that names a missing .blend, dataset, camera or object,
    listing every missing name, before anything is opened or written. The
    .blend's names are read from its library index, not by opening it."""
    missing = []
    if blend and not Path(blend).is_file():
        missing.append(f".blend '{blend}'")
    missing += [f"dataset '{c}'" for c in dict.fromkeys(coatings) if not Path(c).is_file()]
    if (cameras or objects) and blend and Path(blend).is_file():
        if bpy.data.filepath and Path(bpy.data.filepath).resolve() == Path(blend).resolve():
            names = set(bpy.data.objects.keys())  # the open file (Export Farm Job...)
        else:
            try:
                with bpy.data.libraries.load(str(blend)) as (source, _):
                    names = set(source.objects)
            except (OSError, RuntimeError, ValueError) as e:
                raise BatchError(f"--blend: cannot read '{blend}': {e}") from None
        missing += [f"camera '{c}'" for c in dict.fromkeys(cameras) if c not in names]
        missing += [f"object '{o}'" for o in dict.fromkeys(objects) if o not in names]
    if missing:
        raise OptionError(f"missing: {', '.join(missing)}")


# ---- Packs on a farm: a Pack step packs every coating once into the job's
# cache (--pack-only); Render tasks (--require-packs) never pack.


def use_pack_cache(folder: str | None) -> None:
    """Packs go to and come from `folder` (ECOAT_CACHE_DIR for this process)."""
    if folder:
        os.environ["ECOAT_CACHE_DIR"] = str(Path(folder).resolve())


def _refuse_to_pack(dataset, cache=None, page_size=None):
    raise EcoatError(
        f"dataset '{dataset}': no pack of it in the cache '{cache or os.environ.get('ECOAT_CACHE_DIR', '')}' "
        "(a render task never packs: run the job's Pack step first)"
    )


def forbid_packing() -> None:
    """From here on every pack this process would start fails instead (the
    add-on's packing module starts each one through start_pack)."""
    packing.start_pack = _refuse_to_pack


def scene_coatings(scene) -> list:
    """The coatings the scene's objects show (a replaced one left in the file is not)."""
    from . import material

    shown = {s.material for o in scene.objects for s in o.material_slots if s.material}
    return [m for m in material.coating_materials() if m in shown]


def scene_datasets(scene) -> list[str]:
    """The datasets of the coatings the scene shows, as absolute paths."""
    return list(dict.fromkeys(bpy.path.abspath(m.ecoat.dataset) for m in scene_coatings(scene) if m.ecoat.dataset))


def check_packs(coatings: list[str]) -> None:
    """Every coating the run assigns and every coating the scene shows has
    its pack; else one message naming each that lacks one."""
    from . import material

    problems = []
    for dataset in dict.fromkeys(coatings):
        if packing.cached_pack(dataset) is None:
            problems.append(f"dataset '{dataset}' is not packed in '{os.environ.get('ECOAT_CACHE_DIR', '')}'")
    for mat in scene_coatings(bpy.context.scene):
        script = mat.node_tree.nodes.get(material.SCRIPT_NODE)
        cells = script.inputs["cells"].default_value if script is not None else ""
        problem = packing.pack_problem(Path(cells).parent) if cells else "no pack"
        if problem:
            problems.append(f"material '{mat.name}' ({mat.ecoat.dataset}): {problem}")
    if problems:
        raise BatchError("packs missing (a render task never packs: run the Pack step first): " + "; ".join(problems))


def pack_all(coatings: list[str]) -> None:
    """Packs the open scene's coatings and `coatings`, each once, into the cache.
    A missing dataset of the scene's own is a warning (the job's coatings may
    replace it; a render that keeps it fails, naming it)."""
    own = scene_datasets(bpy.context.scene)
    for dataset in [d for d in own if not Path(d).is_file()]:
        print(f"batch: warning: the .blend's coating dataset '{dataset}' is missing: not packed", flush=True)
    for dataset in dict.fromkeys([*(d for d in own if Path(d).is_file()), *coatings]):
        start = time.perf_counter()
        if packing.cached_pack(dataset) is not None:
            print(f"batch: '{dataset}' is packed already", flush=True)
            continue
        pack = packing.ensure_pack(dataset)
        print(f"batch: packed '{dataset}' into '{pack.folder}' in {time.perf_counter() - start:.1f} s", flush=True)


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
    "chunk": (int, "frames per farm task in a job bundle, 1 or more (default 4)"),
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
        if "chunk" in job and not 1 <= job["chunk"] <= MAX_FRAMES:
            raise OptionError(f"'chunk' must be 1 to {MAX_FRAMES} frames, got {job['chunk']}")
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


def resolve_job(job: dict, job_path: str) -> dict:
    """The job checked, its paths made absolute (relative to the job file)."""
    check_job(job, job_path)
    job = dict(job)
    for key in ("blend", "out"):
        if key in job:
            job[key] = _relative_to(job_path, job[key])
    if "coatings" in job:
        job["coatings"] = [_relative_to(job_path, c) for c in job["coatings"]]
    return job


def job_frames(job: dict, scene, selected: str | None = None) -> list[int]:
    """The frames a job renders: its turntable's, else its list, else the scene's."""
    if "turntable" in job:
        frames = list(range(scene.frame_start, scene.frame_start + job["turntable"]))
        if selected:
            wanted = set(parse_frames(selected, scene))
            outside = sorted(wanted - set(frames))
            if outside:
                raise OptionError(f"--frames: {outside} are not frames of the {job['turntable']}-frame turntable")
            frames = [f for f in frames if f in wanted]
        return frames
    return parse_frames(selected if selected else job.get("frames"), scene)


def run_job(job: dict, job_path: str, pack_only: bool = False, require_packs: bool = False) -> int:
    """Renders every coating x camera x frame of a resolved job; returns the exit code."""
    coatings = job.get("coatings") or [None]
    cameras = job.get("cameras") or [None]
    preflight(job.get("blend"), job.get("coatings", []), job.get("cameras", []), job.get("objects", []))
    if require_packs:
        forbid_packing()
    open_blend(job.get("blend"))
    if require_packs:
        check_packs(job.get("coatings", []))
    if pack_only:
        pack_all(job.get("coatings", []))
        return 0
    combos = list(itertools.product(coatings, cameras))
    frames = job_frames(job, bpy.context.scene, job.get("select_frames"))
    if len(combos) * len(frames) > MAX_FRAMES:
        raise OptionError(f"job '{job_path}': {len(combos) * len(frames)} renders, more than {MAX_FRAMES}")
    out = Path(job["out"])
    stems = {combo: output_stem(job.get("blend"), *combo) for combo in combos}
    check_outputs([(stems[combo], f) for combo in combos for f in frames], out)
    total = len(combos) * len(frames)
    done = rendered = skipped = 0
    failures: list[str] = []
    for coating, camera in combos:
        if len(combos) > 1:
            open_blend(job.get("blend"))  # each combination starts from the saved scene
        scene = bpy.context.scene
        apply_overrides(scene, job.get("samples"), job.get("resolution"), camera)
        if coating:
            assign_coating(coating, job.get("objects") or [], job.get("materials") or [])
        if require_packs:
            check_packs([])
        if "turntable" in job:
            add_turntable(scene, job["turn"], job["turntable"])
        stem = stems[coating, camera]
        r, s, f = render_frames(scene, frames, out, stem, (done, total), job.get("overwrite", False))
        rendered, skipped, failures = rendered + r, skipped + s, failures + [f"{stem}: {x}" for x in f]
        done += len(frames)
    print(f"batch: {rendered} rendered, {skipped} skipped, {len(failures)} failed", flush=True)
    if failures:
        print(f"batch: error: {len(failures)} frames failed: " + "; ".join(failures), file=sys.stderr, flush=True)
        return 1
    return 0


def write_bundle(job: dict, job_path: str, folder: Path, pack_cache: str | None) -> None:
    """A resolved job as a farm job bundle (jobbundle.py); refused, before
    anything is written, for what a render of it would refuse."""
    from . import jobbundle

    if not job.get("blend"):
        raise OptionError(f"job '{job_path}': a job bundle needs 'blend'")
    try:
        jobbundle.check_folder(folder)
    except jobbundle.BundleError as e:
        raise OptionError(str(e)) from None
    preflight(job["blend"], job.get("coatings", []), job.get("cameras", []), job.get("objects", []))
    forbid_packing()  # exporting reads the scene; it never packs
    open_blend(job["blend"])
    frames = job_frames(job, bpy.context.scene)
    combos = list(itertools.product(job.get("coatings") or [None], job.get("cameras") or [None]))
    stems = [output_stem(job["blend"], *combo) for combo in combos]
    check_outputs([(stem, f) for stem in stems for f in frames], Path(job["out"]))
    try:
        path = jobbundle.write(
            folder, job, frames, Path(pack_cache) if pack_cache else None, inputs=scene_datasets(bpy.context.scene)
        )
    except jobbundle.BundleError as e:
        raise BatchError(str(e)) from None
    tasks = len(combos) * len(jobbundle.chunks(frames, job.get("chunk", jobbundle.DEFAULT_CHUNK)))
    print(f"batch: wrote '{path}': {len(frames) * len(combos)} renders in {tasks} tasks", flush=True)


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
    parser.add_argument("--job-bundle")
    parser.add_argument("--pack-cache")
    parser.add_argument("--pack-only", action="store_true")
    parser.add_argument("--require-packs", action="store_true")
    parser.add_argument("--overwrite", action="store_true")
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return 2 if e.code else 0
    watch = _watch_signals()
    try:
        return _run(args)
    except KeyboardInterrupt:
        print("batch: stopped by Ctrl-C", file=sys.stderr)
        return 130
    finally:
        _unwatch_signals(watch)


def cli() -> int:
    """The entry for Blender's --python-expr: the options after '--'; exits."""
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    sys.exit(main(argv))


def _job_from_options(args) -> dict:
    """The single-run options as a job (paths as given, relative to the working folder)."""
    job = {"out": args.out}
    for key, value in (
        ("blend", args.blend),
        ("samples", args.samples),
        ("resolution", args.resolution),
        ("turntable", args.turntable),
        ("turn", args.turn),
    ):
        if value is not None:
            job[key] = value
    if args.coating:
        job["coatings"] = [args.coating]
    if args.camera:
        job["cameras"] = [args.camera]
    job["objects"] = [n for n in args.objects.split(",") if n]
    job["materials"] = [m for m in args.materials.split(",") if m]
    if args.overwrite:
        job["overwrite"] = True
    return job


def _run(args) -> int:
    try:
        if args.turntable is not None and not 2 <= args.turntable <= MAX_FRAMES:
            raise OptionError(f"--turntable: expected 2 to {MAX_FRAMES} frames, got {args.turntable}")
        if args.samples is not None:
            check_samples(args.samples)
        if args.pack_only and args.require_packs:
            raise OptionError("--pack-only and --require-packs exclude each other")
        use_pack_cache(args.pack_cache)
        if args.job:
            try:
                job = json.loads(Path(args.job).read_text())
            except (OSError, ValueError) as e:
                raise BatchError(f"job '{args.job}': {e}") from None
            if not isinstance(job, dict):
                raise BatchError(f"job '{args.job}': expected a JSON object")
            job = resolve_job(job, args.job)
            if args.job_bundle:
                write_bundle(job, args.job, Path(args.job_bundle), args.pack_cache)
                return 0
            if args.frames:
                job["select_frames"] = args.frames
            return run_job(job, args.job, args.pack_only, args.require_packs)
        if args.job_bundle:
            raise OptionError("--job-bundle needs --job")
        if not args.out and not args.pack_only:
            print("batch: error: --out is required", file=sys.stderr)
            return 2
        if (args.turntable is None) != (args.turn is None):
            print("batch: error: --turntable and --turn go together", file=sys.stderr)
            return 2
        job = _job_from_options(args)
        if args.frames:
            job["select_frames"] = args.frames
        return run_job(job, "the options", args.pack_only, args.require_packs)
    except Interrupted as e:
        print(f"batch: {e}", file=sys.stderr)
        return 130
    except (BatchError, EcoatError) as e:
        print(f"batch: error: {e}", file=sys.stderr)
        return 2 if isinstance(e, OptionError) else 1


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
