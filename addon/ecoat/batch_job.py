"""What a batch run is, before Blender is involved: its command-line options,
the job file's schema and checks, the frames it renders and the names of the
files it writes.

No bpy here: plain functions, tested with pytest. The batch's Blender side
(batch_render.py) opens the .blend and renders; batch.py is the command line
that joins the two. Every fault of a job is an OptionError (exit 2) whose
message names the option or key, the value and what it must be.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Callable
from pathlib import Path

from . import packing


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


# ---- Options and values


def parser(description: str) -> argparse.ArgumentParser:
    """The batch's command line (batch.py's docstring says what each option does)."""
    parser = argparse.ArgumentParser(
        prog="ecoat.batch", description=description, formatter_class=argparse.RawDescriptionHelpFormatter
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
    return parser


def parse_frames(text: str | int | None, current: int | None = None) -> list[int]:
    """'47', '1-30' or '3, 5-10, 47' (Flamenco's chunks) into frame numbers;
    none given: the scene's `current` frame."""
    if text is None or text == "":
        if current is None:
            raise OptionError("--frames: no frames given")
        return [current]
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


# ---- The job file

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
            frames = parse_frames(job["frames"])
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


def read_job(job_path: str) -> dict:
    """A job file read, checked and resolved."""
    try:
        job = json.loads(Path(job_path).read_text())
    except (OSError, ValueError) as e:
        raise BatchError(f"job '{job_path}': {e}") from None
    if not isinstance(job, dict):
        raise BatchError(f"job '{job_path}': expected a JSON object")
    return resolve_job(job, job_path)


def job_from_options(args: argparse.Namespace) -> tuple[dict, str]:
    """The command line as a resolved job and the name its messages give it:
    the job file's, or the single-run options' (their paths as given, relative
    to the working folder). Refuses what no run could do, before any .blend is
    opened. `--frames` picks frames of the job ('select_frames')."""
    if args.turntable is not None and not 2 <= args.turntable <= MAX_FRAMES:
        raise OptionError(f"--turntable: expected 2 to {MAX_FRAMES} frames, got {args.turntable}")
    if args.samples is not None:
        check_samples(args.samples)
    if args.pack_only and args.require_packs:
        raise OptionError("--pack-only and --require-packs exclude each other")
    if args.frames:
        parse_frames(args.frames)
    if args.job:
        job = read_job(args.job)
        if args.frames and not args.job_bundle:
            job["select_frames"] = args.frames
        return job, args.job
    if args.job_bundle:
        raise OptionError("--job-bundle needs --job")
    if not args.out and not args.pack_only:
        raise OptionError("--out is required")
    if (args.turntable is None) != (args.turn is None):
        raise OptionError("--turntable and --turn go together")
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
    if args.frames:
        job["select_frames"] = args.frames
    return job, "the options"


def job_frames(job: dict, frame_start: int, frame_current: int, selected: str | None = None) -> list[int]:
    """The frames a job renders: its turntable's (from the scene's first
    frame), else its list, else the scene's current frame; `selected` picks
    some of them (a farm chunk)."""
    if "turntable" in job:
        frames = list(range(frame_start, frame_start + job["turntable"]))
        if selected:
            wanted = set(parse_frames(selected))
            outside = sorted(wanted - set(frames))
            if outside:
                raise OptionError(f"--frames: {outside} are not frames of the {job['turntable']}-frame turntable")
            frames = [f for f in frames if f in wanted]
        return frames
    return parse_frames(selected if selected else job.get("frames"), frame_current)


def preflight(
    blend: str | None,
    coatings: list[str],
    cameras: list[str],
    objects: list[str],
    object_names: Callable[[str], set[str]],
) -> None:
    """Refuses a run that names a missing .blend, dataset, camera or object,
    listing every missing name, before anything is opened or written.
    `object_names(blend)` gives the .blend's object names (the Blender side
    reads its library index, not the whole file); asked only where a camera
    or object is named."""
    missing = []
    if blend and not Path(blend).is_file():
        missing.append(f".blend '{blend}'")
    missing += [f"dataset '{c}'" for c in dict.fromkeys(coatings) if not Path(c).is_file()]
    if (cameras or objects) and blend and Path(blend).is_file():
        names = object_names(blend)
        missing += [f"camera '{c}'" for c in dict.fromkeys(cameras) if c not in names]
        missing += [f"object '{o}'" for o in dict.fromkeys(objects) if o not in names]
    if missing:
        raise OptionError(f"missing: {', '.join(missing)}")


# ---- Output names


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
    """<blend>_<coating>_<camera>: every render of a job has a name of its own
    (`blend` the .blend rendered; none: 'render')."""
    parts = (
        safe_name(Path(blend or "render").stem),
        coating_label(coating) if coating else "",
        safe_name(camera) if camera else "",
    )
    return "_".join(p for p in parts if p)


def frame_outputs(out: Path, stem: str, frame: int) -> tuple[Path, Path]:
    """A frame's EXR and PNG in `out`."""
    exr = Path(out) / f"{stem}_{frame:04d}.exr"
    return exr, exr.with_suffix(".png")


def check_outputs(plan: list[tuple[str, int]], out: Path) -> None:
    """Refuses a run that would write one output twice (a frame listed twice,
    two cameras or coatings of one name), naming each such output."""
    seen, twice = set(), []
    for stem, frame in plan:
        exr, _ = frame_outputs(out, stem, frame)
        if exr.parent.resolve() != Path(out).resolve():  # safe_name makes this impossible; kept as the rule
            raise OptionError(f"'{exr}' would be written outside --out '{out}'")
        if exr.name in seen and exr.name not in twice:
            twice.append(exr.name)
        seen.add(exr.name)
    if twice:
        raise OptionError(
            f"these outputs would be written twice: {', '.join(twice)} (a frame, camera or coating listed twice?)"
        )
