"""The coating library (no bpy): datasets found in the library folders, each
with a preview thumbnail rendered from the data by ecoat's reference
evaluator (`ecoat thumbnail`), cached by the dataset's content hash.

Folders: the extension's own `samples/` (installed), else the repository's
`samples/` and `build/samples/` (made by the build; a development fallback,
see `paths.sample_folders`), then any the user adds in the add-on's preferences or in ECOAT_LIBRARY
(separated by the platform's path separator).
"""

from __future__ import annotations

import os
import stat
import subprocess
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from . import cli_log, outputs, packing, paths
from .errors import EcoatError

THUMBNAIL_SIZE = 128
# Budgets of a scan, so that a strange library never hangs Blender: the largest
# dataset hashed, the seconds one thumbnail may take, the seconds of a scan.
MAX_DATASET_BYTES = int(os.environ.get("ECOAT_LIBRARY_MAX_BYTES", str(16 << 30)))
THUMBNAIL_TIMEOUT = float(os.environ.get("ECOAT_THUMBNAIL_TIMEOUT", "120"))
SCAN_SECONDS = float(os.environ.get("ECOAT_LIBRARY_SCAN_SECONDS", "900"))


@dataclass(frozen=True)
class Coating:
    name: str
    dataset: Path
    thumbnail: Path | None  # None when it could not be made


def default_folders() -> list[Path]:
    folders = paths.sample_folders()
    extra = os.environ.get("ECOAT_LIBRARY", "")
    folders += [Path(p) for p in extra.split(os.pathsep) if p]
    return folders


def dataset_problem(dataset: Path) -> str | None:
    """Why `dataset` is not opened at all (checked before any read or hash):
    not there, not a regular file (a FIFO, a link to /dev/zero), or larger
    than MAX_DATASET_BYTES; None when it may be read."""
    try:
        st = Path(dataset).stat()
    except OSError:
        return f"dataset '{dataset}': file not found"
    if stat.S_ISDIR(st.st_mode):
        return f"dataset '{dataset}': it is a folder"
    if not stat.S_ISREG(st.st_mode):
        return f"dataset '{dataset}': not a regular file"
    if st.st_size > MAX_DATASET_BYTES:
        return f"dataset '{dataset}': {st.st_size} bytes, more than the library reads ({MAX_DATASET_BYTES})"
    return None


def find_datasets(folders: Iterable[Path]) -> list[Path]:
    """Regular OpenEXR files in the folders (not their subfolders), sorted by
    name, no duplicates."""
    seen, found = set(), []
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            continue
        for path in sorted(folder.glob("*.exr")):
            try:
                if not stat.S_ISREG(path.stat().st_mode):
                    continue  # a FIFO, a device or a folder named *.exr
            except OSError:
                continue
            key = path.resolve()
            if key not in seen:
                seen.add(key)
                found.append(path)
    return found


def thumbnail_cache() -> Path:
    return paths.cache_root().parent / "thumbnails"


def make_thumbnail(dataset: Path, cache: Path | None = None, cancel: threading.Event | None = None) -> Path:
    """The cached preview of a dataset, made if missing; raises EcoatError
    (also when `cancel` is set, or after THUMBNAIL_TIMEOUT seconds). The file
    is checked (dataset_problem) before it is hashed."""
    cache = cache or thumbnail_cache()
    dataset = Path(dataset)
    problem = dataset_problem(dataset)
    if problem is not None:
        raise EcoatError(problem)
    try:
        target = cache / f"{packing.file_digest(dataset)}-{THUMBNAIL_SIZE}.png"
    except OSError as e:
        raise EcoatError(f"dataset '{dataset}': cannot read it ({e.strerror})") from None
    if target.is_file() and target.stat().st_size > 0:
        return target
    if cancel is not None and cancel.is_set():
        raise EcoatError(f"no thumbnail for '{dataset}': cancelled")
    cache.mkdir(parents=True, exist_ok=True)
    process = subprocess.Popen(
        [
            str(paths.ecoat_binary()),
            "--log-level",
            "error",
            "thumbnail",
            str(dataset),
            "--out",
            str(target),
            "--size",
            str(THUMBNAIL_SIZE),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
        env=cli_log.environment(),
    )
    deadline = time.monotonic() + THUMBNAIL_TIMEOUT
    while True:
        try:
            _, stderr = process.communicate(timeout=0.1)
            break
        except subprocess.TimeoutExpired:
            cancelled = cancel is not None and cancel.is_set()
            if cancelled or time.monotonic() > deadline:
                process.terminate()  # ecoat removes what it was writing
                process.communicate()
                why = "cancelled" if cancelled else f"it took over {THUMBNAIL_TIMEOUT:g} s"
                raise EcoatError(f"no thumbnail for '{dataset}': {why}") from None
    if process.returncode != 0 or not target.is_file():
        raise EcoatError(cli_log.last_error(stderr, f"no thumbnail for '{dataset}'"))
    return target


def scan(
    folders: Iterable[Path],
    progress: Callable[[int, int], bool] | None = None,
    cache: Path | None = None,
    cancel: threading.Event | None = None,
) -> tuple[list[Coating], list[str]]:
    """Every dataset with its thumbnail, and the problems met. `progress(done,
    total)` is called after each dataset; returning False cancels the scan,
    as do `cancel` (which also stops the thumbnail being made) and running
    past SCAN_SECONDS."""
    datasets = find_datasets(folders)
    coatings, problems = [], []
    deadline = time.monotonic() + SCAN_SECONDS
    for k, dataset in enumerate(datasets):
        if cancel is not None and cancel.is_set():
            problems.append("cancelled")
            break
        if time.monotonic() > deadline:
            problems.append(f"library scan stopped after {SCAN_SECONDS:g} s; {len(datasets) - k} dataset(s) not seen")
            break
        try:
            thumb = make_thumbnail(dataset, cache, cancel=cancel)
            coatings.append(Coating(dataset.stem, dataset, thumb))
        except EcoatError as e:
            problems.append(str(e))
        if progress is not None and progress(k + 1, len(datasets)) is False:
            problems.append("cancelled")
            break
    return coatings, problems


class ScanJob:
    """`scan` on a worker thread, so that the thread that starts it (Blender's)
    never lists, opens, hashes or waits on a dataset: `fraction()` while it
    runs, `cancel()` to stop it (the thumbnail being made included), `wait()`
    for the end; then `coatings` and `problems`. A failure of the worker is a
    problem, never an exception on the caller's thread."""

    def __init__(self, folders: Iterable[Path], cache: Path | None = None):
        self.coatings: list[Coating] = []
        self.problems: list[str] = []
        self._folders, self._cache = list(folders), cache
        self._done, self._total = 0, 0
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ecoat-library-scan", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        def progress(done: int, total: int) -> bool:
            self._done, self._total = done, total
            return not self._cancel.is_set()

        try:
            self.coatings, self.problems = scan(self._folders, progress, self._cache, self._cancel)
        except Exception as e:  # never let the worker's surprise vanish unreported
            self.problems = [f"library scan failed: {type(e).__name__}: {e}"]

    def running(self) -> bool:
        return self._thread.is_alive()

    def fraction(self) -> float:
        return self._done / self._total if self._total else 0.0

    def cancel(self, timeout: float = 5.0) -> None:
        self._cancel.set()
        self._thread.join(timeout)

    def wait(self) -> None:
        self._thread.join()


def display_names(coatings: Iterable[Coating]) -> list[str]:
    """Each coating's name for a list; coatings of the same name carry their
    folder ("utp (samples)", "utp (paints-2026)") so they can be told apart."""
    coatings = list(coatings)
    counts: dict[str, int] = {}
    for c in coatings:
        counts[c.name] = counts.get(c.name, 0) + 1
    return [f"{c.name} ({c.dataset.parent.name})" if counts[c.name] > 1 else c.name for c in coatings]


def index_path() -> Path:
    """Where the library's last scan is remembered between sessions."""
    return paths.cache_root().parent / "library.json"


def save_index(coatings: Iterable[Coating], path: Path | None = None) -> None:
    """Remembers the coatings found (written to a temporary file, then renamed)."""
    import json

    path = path or index_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    entries = [{"name": c.name, "dataset": str(c.dataset), "thumbnail": str(c.thumbnail or "")} for c in coatings]
    try:
        outputs.write_text(path, json.dumps({"coatings": entries}, indent=1))
    except OSError as e:
        raise EcoatError(f"cannot remember the library in '{path}': {e.strerror}") from None


def load_index(path: Path | None = None) -> list[Coating]:
    """The coatings of the last scan whose datasets are still there (their
    previews when those are too); nothing when there was no scan or the
    index cannot be read."""
    import json

    path = path or index_path()
    try:
        entries = json.loads(path.read_text())["coatings"]
        coatings = []
        for e in entries:
            dataset, thumbnail = Path(e["dataset"]), Path(e["thumbnail"]) if e["thumbnail"] else None
            if dataset.is_file():
                coatings.append(
                    Coating(str(e["name"]), dataset, thumbnail if thumbnail and thumbnail.is_file() else None)
                )
        return coatings
    except (OSError, ValueError, KeyError, TypeError):
        return []
