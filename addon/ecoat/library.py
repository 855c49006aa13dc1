"""The coating library (no bpy): datasets found in the library folders, each
with a preview thumbnail rendered from the data by ecoat's reference
evaluator (`ecoat thumbnail`), cached by the dataset's content hash.

Folders: the repository's `samples/` and `build/samples/` (made by the build),
then any the user adds in the add-on's preferences or in ECOAT_LIBRARY
(separated by the platform's path separator).
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from . import packing, paths
from .errors import EcoatError

THUMBNAIL_SIZE = 128


@dataclass(frozen=True)
class Coating:
    name: str
    dataset: Path
    thumbnail: Path | None  # None when it could not be made


def default_folders() -> list[Path]:
    root = paths.repository_root()
    folders = [root / "samples", root / "build" / "samples"]
    extra = os.environ.get("ECOAT_LIBRARY", "")
    folders += [Path(p) for p in extra.split(os.pathsep) if p]
    return folders


def find_datasets(folders: Iterable[Path]) -> list[Path]:
    """OpenEXR files in the folders (not their subfolders), sorted by name, no duplicates."""
    seen, found = set(), []
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            continue
        for path in sorted(folder.glob("*.exr")):
            key = path.resolve()
            if key not in seen:
                seen.add(key)
                found.append(path)
    return found


def thumbnail_cache() -> Path:
    return paths.cache_root().parent / "thumbnails"


def make_thumbnail(dataset: Path, cache: Path | None = None) -> Path:
    """The cached preview of a dataset, made if missing; raises EcoatError."""
    cache = cache or thumbnail_cache()
    target = cache / f"{packing.file_digest(dataset)}-{THUMBNAIL_SIZE}.png"
    if target.is_file() and target.stat().st_size > 0:
        return target
    cache.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(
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
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0 or not target.is_file():
        raise EcoatError(result.stderr.strip().removeprefix("ecoat: error: ") or f"no thumbnail for '{dataset}'")
    return target


def scan(
    folders: Iterable[Path],
    progress: Callable[[int, int], bool] | None = None,
    cache: Path | None = None,
) -> tuple[list[Coating], list[str]]:
    """Every dataset with its thumbnail, and the problems met. `progress(done,
    total)` is called after each dataset; returning False cancels the scan."""
    datasets = find_datasets(folders)
    coatings, problems = [], []
    for k, dataset in enumerate(datasets):
        try:
            thumb = make_thumbnail(dataset, cache)
            coatings.append(Coating(dataset.stem, dataset, thumb))
        except EcoatError as e:
            problems.append(str(e))
        if progress is not None and progress(k + 1, len(datasets)) is False:
            problems.append("cancelled")
            break
    return coatings, problems
