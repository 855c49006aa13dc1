"""The batch's Blender side: opens the .blend, applies a job to its scene
(settings, cameras, a coating override, a turntable), checks or makes the
packs, and renders each frame whole or not at all.

The job itself, its checks and its output names are batch_job.py's (no bpy);
the command line is batch.py's.
"""

from __future__ import annotations

import importlib
import itertools
import math
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import bpy

from . import assignment, jobbundle, lights, material, outputs, packing, render
from .batch_job import (
    MAX_FRAMES,
    BatchError,
    Interrupted,
    OptionError,
    check_outputs,
    check_samples,
    frame_outputs,
    job_frames,
    output_stem,
    parse_resolution,
    preflight,
)
from .errors import EcoatError

# ---- Signals: Ctrl-C stops after the frame, a second Ctrl-C or SIGTERM at once.

# Set by the first Ctrl-C: the batch stops once the current frame is written.
_stop_requested = False
# The folders this run writes frames into: when a signal stops the batch at
# once, this process's temporaries there (outputs.own_partials, never an
# output's name) are removed.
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
        for tmp in outputs.own_partials(folder):
            tmp.unlink(missing_ok=True)
    print(f"batch: {message}: stopped at once", file=sys.stderr, flush=True)
    os._exit(code)


def watch_signals() -> tuple | None:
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


def unwatch_signals(watch: tuple | None) -> None:
    if watch is None:
        return
    (wakeup, sigint, sigterm), reader, writer = watch
    signal.set_wakeup_fd(wakeup)
    signal.signal(signal.SIGINT, sigint)
    signal.signal(signal.SIGTERM, sigterm)
    writer.close()
    reader.close()


# ---- The scene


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


def blend_object_names(blend: str) -> set[str]:
    """The objects of a .blend, from its library index (not by opening it);
    the open file's own where it is that .blend (Export Farm Job...)."""
    if bpy.data.filepath and Path(bpy.data.filepath).resolve() == Path(blend).resolve():
        return set(bpy.data.objects.keys())
    try:
        with bpy.data.libraries.load(str(blend)) as (source, _):
            return set(source.objects)
    except (OSError, RuntimeError, ValueError) as e:
        raise BatchError(f"--blend: cannot read '{blend}': {e}") from None


def check_inputs(job: dict) -> None:
    """batch_job.preflight for a job, the .blend's names read by Blender."""
    preflight(
        job.get("blend"), job.get("coatings", []), job.get("cameras", []), job.get("objects", []), blend_object_names
    )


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


def override_coating(scene, dataset: str, objects: list[str], materials: list[str] | None = None) -> None:
    """Puts `dataset` where the shot shows a coating (or the named materials),
    object by object, slot by slot, keeping each slot's settings (through
    assignment.assign_coating: the selection and the active object stay)."""
    if materials:
        unknown = [m for m in materials if m not in bpy.data.materials]
        if unknown:
            raise OptionError(f"--materials: no material named {', '.join(unknown)}")
        wanted = set(materials)
        objects = objects + [
            o.name
            for o in scene.objects
            if o.type == "MESH" and any(s.material and s.material.name in wanted for s in o.material_slots)
        ]
    names = list(dict.fromkeys(objects)) or [o.name for o in material.coated_objects(scene)]
    targets = [bpy.data.objects.get(n) for n in names]
    missing = [n for n, o in zip(names, targets, strict=True) if o is None or o.type != "MESH"]
    if missing or not targets:
        raise OptionError(f"--objects: no mesh named {', '.join(missing) or '(none given, none coated)'}")
    path = Path(bpy.path.abspath(dataset))
    pack = packing.ensure_pack(path)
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
            done = assignment.assign_coating(
                scene,
                [obj],
                path,
                pack,
                indices=None if index is None else [index],
                mapping=settings.get("mapping", "UV"),
                tiles_per_uv=settings.get("tiles_per_uv", 0.0),
                settings=settings,
            )
            for warning in done.warnings:
                print(f"batch: warning: {obj.name}: {warning}", flush=True)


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
    shown = {s.material for o in scene.objects for s in o.material_slots if s.material}
    return [m for m in material.coating_materials() if m in shown]


def scene_datasets(scene) -> list[str]:
    """The datasets of the coatings the scene shows, as absolute paths."""
    return list(dict.fromkeys(bpy.path.abspath(m.ecoat.dataset) for m in scene_coatings(scene) if m.ecoat.dataset))


def check_packs(coatings: list[str]) -> None:
    """Every coating the run assigns and every coating the scene shows has
    its pack; else one message naming each that lacks one."""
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


# ---- Frames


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
            problem = outputs.frame_problem(exr, png)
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
        tmp_exr, tmp_png = (outputs.partial_path(p) for p in (exr, png))
        _out_folders.add(out)
        outputs.remove_stale_partials((exr, png))
        try:
            out.mkdir(parents=True, exist_ok=True)
            render.write_still(scene, tmp_exr, tmp_png)
            problem = outputs.frame_problem(tmp_exr, tmp_png)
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


# ---- A job


def _stems(job: dict, combos: list[tuple]) -> dict[tuple, str]:
    """Each coating x camera's output stem; the open file names a job without a .blend."""
    return {combo: output_stem(job.get("blend") or bpy.data.filepath, *combo) for combo in combos}


def run_job(job: dict, job_path: str, pack_only: bool = False, require_packs: bool = False) -> int:
    """Renders every coating x camera x frame of a resolved job; returns the exit code."""
    combos = list(itertools.product(job.get("coatings") or [None], job.get("cameras") or [None]))
    check_inputs(job)
    if require_packs:
        forbid_packing()
    open_blend(job.get("blend"))
    if require_packs:
        check_packs(job.get("coatings", []))
    if pack_only:
        pack_all(job.get("coatings", []))
        return 0
    scene = bpy.context.scene
    frames = job_frames(job, scene.frame_start, scene.frame_current, job.get("select_frames"))
    if len(combos) * len(frames) > MAX_FRAMES:
        raise OptionError(f"job '{job_path}': {len(combos) * len(frames)} renders, more than {MAX_FRAMES}")
    out = Path(job["out"])
    stems = _stems(job, combos)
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
            override_coating(scene, coating, job.get("objects") or [], job.get("materials") or [])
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
    if not job.get("blend"):
        raise OptionError(f"job '{job_path}': a job bundle needs 'blend'")
    try:
        jobbundle.check_folder(folder)
    except jobbundle.BundleError as e:
        raise OptionError(str(e)) from None
    check_inputs(job)
    forbid_packing()  # exporting reads the scene; it never packs
    open_blend(job["blend"])
    scene = bpy.context.scene
    frames = job_frames(job, scene.frame_start, scene.frame_current)
    combos = list(itertools.product(job.get("coatings") or [None], job.get("cameras") or [None]))
    stems = _stems(job, combos)
    check_outputs([(stem, f) for stem in stems.values() for f in frames], Path(job["out"]))
    try:
        path = jobbundle.write(
            folder, job, frames, Path(pack_cache) if pack_cache else None, inputs=scene_datasets(scene)
        )
    except jobbundle.BundleError as e:
        raise BatchError(str(e)) from None
    tasks = len(combos) * len(jobbundle.chunks(frames, job.get("chunk", jobbundle.DEFAULT_CHUNK)))
    print(f"batch: wrote '{path}': {len(frames) * len(combos)} renders in {tasks} tasks", flush=True)
