"""Packing a dataset into the textures the OSL shader reads, with a cache.

No bpy here. A pack is made by ``ecoat pack`` (the C++ side) into a folder of
the cache named by the SHA-256 of the dataset's bytes, so a changed file gets a
new pack and an unchanged one is reused. ``ecoat pack`` writes the manifest
``ecoat_pack.json`` last, so a pack without a valid manifest is incomplete and
is made again.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from . import contract, paths
from .errors import EcoatError

MANIFEST = "ecoat_pack.json"
# Representations the shader's lookup handles: all five.
SHADER_REPRESENTATIONS = ("btf", "isotropic", "bivariate-isotropic", "anisotropic", "bivariate-anisotropic")


@dataclass(frozen=True)
class Pack:
    folder: Path
    manifest: dict

    @property
    def pages(self) -> list[Path]:
        return [self.folder / name for name in self.manifest["atlas_pages"]]

    @property
    def cells(self) -> Path:
        return self.folder / self.manifest["cells"]


def file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_pack(folder: Path) -> Pack | None:
    """The pack in `folder`, or None when it is missing, partial or stale."""
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(manifest, dict) or manifest.get("format_version") != contract.get("PACK_FORMAT_VERSION"):
        return None
    pack = Pack(folder, manifest)
    try:
        pages = pack.pages
        if not pages or len(pages) > contract.get("MAX_ATLAS_PAGES"):
            return None
        if not all(p.is_file() for p in pages) or not pack.cells.is_file():
            return None
        if not isinstance(manifest["shader_inputs"], dict) or not isinstance(manifest["shader_file_inputs"], list):
            return None
    except (KeyError, TypeError):
        return None
    return pack


def default_page_size() -> int:
    return contract.get("DEFAULT_PAGE_SIZE")


class PackJob:
    """`ecoat pack` running in the background, so a UI can show progress and
    cancel it. The pack appears only when complete: ecoat writes it into a
    temporary folder renamed at the end; a cancelled job's folder is removed."""

    def __init__(self, dataset: Path, folder: Path, page_size: int | None = None):
        page_size = page_size or default_page_size()
        self.dataset, self.folder = dataset, folder
        folder.parent.mkdir(parents=True, exist_ok=True)
        command = [paths.ecoat_binary(), "--log-level", "error", "pack", dataset, "--out", folder]
        self._process = subprocess.Popen(
            [str(arg) for arg in (*command, "--page-size", page_size)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )

    def done(self) -> bool:
        return self._process.poll() is not None

    def result(self) -> Pack:
        """Waits for the pack; raises EcoatError when it failed."""
        _, stderr = self._process.communicate()
        if self._process.returncode != 0:
            message = (stderr or "").strip().removeprefix("ecoat: error: ")
            raise EcoatError(message or f"dataset '{self.dataset}': ecoat pack failed ({self._process.returncode})")
        pack = read_pack(self.folder)
        if pack is None:
            raise EcoatError(f"dataset '{self.dataset}': ecoat pack left no valid pack in '{self.folder}'")
        return check_representation(pack, self.dataset)

    def cancel(self) -> None:
        if self._process.poll() is None:
            self._process.terminate()
            self._process.wait()
        partial = self.folder.parent / f".partial-{self.folder.name}-{self._process.pid}"
        shutil.rmtree(partial, ignore_errors=True)


def pack_folder(dataset: Path, cache: Path | None, page_size: int | None) -> Path:
    page_size = page_size or default_page_size()
    name = file_digest(dataset) + ("" if page_size == default_page_size() else f"-page{page_size}")
    return (cache or paths.cache_root()) / name


def check_representation(pack: Pack, dataset: Path) -> Pack:
    representation = pack.manifest.get("representation")
    if representation not in SHADER_REPRESENTATIONS:
        raise EcoatError(
            f"dataset '{dataset}': representation '{representation}' cannot be rendered yet "
            f"(supported: {', '.join(SHADER_REPRESENTATIONS)})"
        )
    return pack


def cached_pack(dataset: str | Path, cache: Path | None = None, page_size: int | None = None) -> Pack | None:
    """The up-to-date pack of `dataset` if one is cached; raises EcoatError
    when the dataset is missing."""
    dataset = Path(dataset)
    if not dataset.is_file():
        raise EcoatError(f"dataset '{dataset}': file not found")
    pack = read_pack(pack_folder(dataset, cache, page_size))
    return check_representation(pack, dataset) if pack is not None else None


def start_pack(dataset: str | Path, cache: Path | None = None, page_size: int | None = None) -> PackJob:
    dataset = Path(dataset)
    return PackJob(dataset, pack_folder(dataset, cache, page_size), page_size)


def ensure_pack(dataset: str | Path, cache: Path | None = None, page_size: int | None = None) -> Pack:
    """Packs `dataset` unless an up-to-date pack is cached; raises EcoatError.
    `page_size` is the edge of a texture page in pixels."""
    pack = cached_pack(dataset, cache, page_size)
    return pack if pack is not None else start_pack(dataset, cache, page_size).result()


def shader_inputs(pack: Pack) -> dict:
    """The Script node's inputs that the pack decides, as the pack wrote them,
    with its file names made absolute: the add-on adds nothing of its own."""
    inputs = dict(pack.manifest["shader_inputs"])
    for name in pack.manifest["shader_file_inputs"]:
        inputs[name] = str(pack.folder / inputs[name])
    return inputs
