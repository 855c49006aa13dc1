"""Packing a dataset into the textures the OSL shader reads, with a cache.

No bpy here. A pack is made by ``ecoat pack`` (the C++ side) into a folder of
the cache named by the SHA-256 of the dataset's bytes, so a changed file gets a
new pack and an unchanged one is reused. ``ecoat pack`` writes the manifest
``ecoat_pack.json`` last, with the size and SHA-1 of every file it wrote; a
pack whose manifest or files do not match (incomplete, truncated, emptied,
zeroed) is made again. Packs run with a timeout, end with the process that
started them, and concurrent packs of one dataset into one cache take turns.
"""

from __future__ import annotations

import atexit
import errno
import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from . import cli_log, contract, manifest_check, outputs, paths
from .errors import EcoatError

try:
    import fcntl  # POSIX file locks
except ImportError:  # Windows: no flock; concurrent packs of one dataset are then not serialised
    fcntl = None

MANIFEST = "ecoat_pack.json"
LOCKS = ".ecoat-locks"  # the cache's folder of lock files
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
    """SHA-256 of a regular file. Opened without blocking and checked once
    open, so that a file swapped for a FIFO or a device after a check is
    refused (OSError), never waited on or read for ever."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file", str(path))
        digest = hashlib.sha256()
        with os.fdopen(fd, "rb", closefd=False) as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        return digest.hexdigest()
    finally:
        os.close(fd)


# Manifest keys the add-on reads; a manifest without one of them is broken.
MANIFEST_KEYS = (
    *("representation", "slot_count", "tile_size_mm", "atlas_pages", "cells"),
    *("shader_inputs", "shader_file_inputs", "files"),
)
# The manifest's "native" block (the Native rendering's textures and base,
# docs/native.md): its texture files and its numbers.
NATIVE_FILES = ("flake_normal", "flake_color", "flake_roughness", "view_color")
NATIVE_COLOURS = ("diffuse_albedo", "glossy_color")
NATIVE_NUMBERS = ("view_color_width", "flake_beckmann", "glossy_roughness", "coat_weight", "coat_ior", "coat_roughness")
_verified: dict[tuple[str, int, int], str] = {}  # (path, size, mtime_ns) -> sha1, checked this session


def _sha1(path: Path) -> str:
    stat = path.stat()
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    if key not in _verified:
        digest = hashlib.sha1(usedforsecurity=False)
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        _verified[key] = digest.hexdigest()
    return _verified[key]


def _examine(folder: Path) -> tuple[dict | None, str | None]:
    """The pack's manifest when it is whole, else why not: its manifest has
    every key and the current format, and every file it names has the size
    and SHA-1 that ``ecoat pack`` recorded when it wrote it."""
    manifest, problem = _read_manifest(folder)
    if problem is None:
        problem = _files_problem(folder, manifest)
    return (manifest, None) if problem is None else (None, problem)


def _read_manifest(folder: Path) -> tuple[dict | None, str | None]:
    # Only a regular file of the pack, of a manifest's size: a FIFO or a link
    # to /dev/zero would block or never end.
    problem = manifest_check.name_problem(folder, MANIFEST)
    if problem is not None:
        return None, problem
    try:
        if (folder / MANIFEST).stat().st_size > manifest_check.MAX_MANIFEST_BYTES:
            return None, "the manifest is too large to be one ecoat wrote"
        manifest = json.loads((folder / MANIFEST).read_text())
    except OSError:
        return None, "no manifest"
    except ValueError:
        return None, "the manifest is not valid JSON"
    if not isinstance(manifest, dict):
        return None, "the manifest is not a JSON object"
    if manifest.get("format_version") != contract.get("PACK_FORMAT_VERSION"):
        return None, (
            f"format version {manifest.get('format_version')} (this add-on reads {contract.get('PACK_FORMAT_VERSION')})"
        )
    missing = [key for key in MANIFEST_KEYS if key not in manifest]
    if missing:
        return None, f"the manifest lacks {', '.join(missing)}"
    problem = _native_problem(manifest.get("native"))
    if problem is None:  # every value by type and range, every file inside the pack
        problem = manifest_check.problem(folder, manifest, SHADER_REPRESENTATIONS, contract.get("MAX_ATLAS_PAGES"))
    if problem is not None:
        return None, problem
    return manifest, None


def _native_problem(native) -> str | None:
    """Why the manifest's "native" block cannot be used, or None. A pack
    without one was made before Native rendering (and is made again)."""
    if native is None:
        return "the manifest has no Native textures (made by an older ecoat pack)"
    if not isinstance(native, dict):
        return "the manifest's Native block is not a JSON object"
    for key in NATIVE_FILES:
        if not isinstance(native.get(key), str):
            return f"the manifest's Native block names no '{key}' file"
    for key in NATIVE_COLOURS:
        value = native.get(key)
        if not (isinstance(value, list) and len(value) == 3 and all(_is_number(x) for x in value)):
            return f"the manifest's Native '{key}' is not three numbers"
    for key in NATIVE_NUMBERS:
        if not _is_number(native.get(key)):
            return f"the manifest's Native '{key}' is not a number"
    return None


def _is_number(value) -> bool:
    import math

    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _files_problem(folder: Path, manifest: dict) -> str | None:
    pages, files = manifest["atlas_pages"], manifest["files"]
    if not isinstance(pages, list) or not pages or len(pages) > contract.get("MAX_ATLAS_PAGES"):
        return "the manifest's atlas pages are not a list of 1 to MAX_ATLAS_PAGES names"
    if not isinstance(manifest["shader_inputs"], dict) or not isinstance(manifest["shader_file_inputs"], list):
        return "the manifest's shader inputs are malformed"
    if not isinstance(files, dict):
        return "the manifest's file records are malformed"
    named = {
        *pages,
        manifest["cells"],
        *(manifest["shader_inputs"].get(k) for k in manifest["shader_file_inputs"]),
        *(manifest["native"][k] for k in NATIVE_FILES),
    }
    for name in sorted(named, key=str):
        record = files.get(name) if isinstance(name, str) else None
        if not isinstance(record, dict) or "/" in name or name.startswith("."):
            return f"the manifest has no record of '{name}'"
        path = folder / name
        try:
            if path.stat().st_size != record.get("bytes"):
                return f"'{name}' is {path.stat().st_size} bytes, the pack wrote {record.get('bytes')}"
            if _sha1(path) != str(record.get("sha1", "")).lower():
                return f"'{name}' does not have the checksum the pack recorded (damaged)"
        except OSError as e:
            return f"'{name}': {e.strerror}"
    return None


def pack_problem(folder: Path) -> str | None:
    """Why the pack in `folder` cannot be used (missing, partial, stale or
    damaged), or None when it is whole."""
    return _examine(folder)[1]


def read_pack(folder: Path) -> Pack | None:
    """The pack in `folder`, or None when it cannot be used (see pack_problem)."""
    manifest, _ = _examine(folder)
    return None if manifest is None else Pack(folder, manifest)


def default_page_size() -> int:
    return contract.get("DEFAULT_PAGE_SIZE")


def pack_timeout() -> float:
    """Seconds a pack may run before it is stopped: ECOAT_PACK_TIMEOUT, else
    30 minutes (the 6561-image BTF packs in a few seconds)."""
    try:
        return float(os.environ.get("ECOAT_PACK_TIMEOUT", "1800"))
    except ValueError:
        raise EcoatError(
            f"ECOAT_PACK_TIMEOUT is '{os.environ['ECOAT_PACK_TIMEOUT']}', not a number of seconds"
        ) from None


def _tied_to_this_process(command: list) -> list:
    """The command, killed when this process (Blender) exits, where
    util-linux's setpriv can arrange it (Linux); no Python runs in the child.
    SIGKILL, because Blender's threads may block SIGTERM and a child inherits
    the mask; the temporary folder a killed pack leaves is removed by the next
    pack of the same dataset (outputs.remove_stale_partials)."""
    setpriv = shutil.which("setpriv") if sys.platform.startswith("linux") else None
    return [setpriv, "--pdeathsig", "KILL", "--", *command] if setpriv else command


_running: set[subprocess.Popen] = set()


@atexit.register
def _stop_running_packs() -> None:
    for process in list(_running):
        if process.poll() is None:
            process.kill()


class _Lock:
    """An exclusive lock on a pack folder shared by every process that packs
    into the same cache: one packs, the others wait and then use its pack."""

    def __init__(self, folder: Path):
        # Lock files stay (removing one another process waits on would break
        # the lock); they are empty and live in one folder of the cache.
        locks = folder.parent / LOCKS
        locks.mkdir(parents=True, exist_ok=True)
        self._file = open(locks / f"{folder.name}.lock", "a+")  # noqa: SIM115 (held across calls)

    def acquire(self, block: bool) -> bool:
        if fcntl is None:
            return True
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | (0 if block else fcntl.LOCK_NB))
            return True
        except BlockingIOError:
            return False

    def release(self) -> None:
        if not self._file.closed:
            if fcntl is not None:
                fcntl.flock(self._file, fcntl.LOCK_UN)
            self._file.close()


class PackJob:
    """`ecoat pack` running in the background, so a UI can show progress and
    cancel it. The pack appears only when complete: ecoat writes it into a
    temporary folder renamed at the end; a cancelled job's folder is removed.
    While another process packs the same dataset into the same cache, the job
    waits for it and then uses its pack (the lock is the folder's)."""

    def __init__(self, dataset: Path, folder: Path, page_size: int | None = None, timeout: float | None = None):
        self.dataset, self.folder = dataset, folder
        self._page_size = page_size or default_page_size()
        self._timeout = pack_timeout() if timeout is None else timeout
        self._started = time.monotonic()
        self._process: subprocess.Popen | None = None
        self._pack: Pack | None = None
        self._fraction, self._errors = 0.0, []
        self._lock = _Lock(folder)
        self._poll_lock()

    def _poll_lock(self) -> None:
        """Takes the lock if it is free; then uses a pack made meanwhile, or starts one."""
        if self._process is not None or self._pack is not None or not self._lock.acquire(block=False):
            return
        self._pack = read_pack(self.folder)
        if self._pack is not None:
            self._lock.release()
            return
        outputs.remove_stale_partials([self.folder])
        # Info level: ecoat reports its progress in JSON lines (cli_log), read
        # by a thread so that the pipe never fills and progress() can show them.
        command = [paths.ecoat_binary(), "--log-level", "info", "pack", self.dataset, "--out", self.folder]
        self._process = subprocess.Popen(
            _tied_to_this_process([str(arg) for arg in (*command, "--page-size", self._page_size)]),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=cli_log.environment(),
        )
        _running.add(self._process)
        self._reader = threading.Thread(target=self._read_log, daemon=True)
        self._reader.start()

    def _read_log(self) -> None:
        for line in self._process.stderr:
            record = cli_log.parse(line)
            if record is None:
                continue
            if record.progress is not None:
                self._fraction = record.progress.fraction
            elif record.level == "error":
                self._errors.append(record.message)

    def progress(self) -> float:
        """How far the pack is, 0 to 1 (1 when it is done)."""
        return 1.0 if self._pack is not None else self._fraction

    def _timed_out(self) -> bool:
        return time.monotonic() - self._started > self._timeout

    def done(self) -> bool:
        self._poll_lock()
        if self._pack is not None:
            return True
        if self._process is None:
            return self._timed_out()
        return self._process.poll() is not None or self._timed_out()

    def result(self) -> Pack:
        """Waits for the pack (at most the timeout); raises EcoatError when it
        failed or took too long."""
        while self._process is None and self._pack is None:
            if self._timed_out():
                self._lock.release()
                raise EcoatError(
                    f"dataset '{self.dataset}': another process has been packing it into '{self.folder}' "
                    f"for over {self._timeout:.0f} s"
                )
            time.sleep(0.05)
            self._poll_lock()
        if self._pack is not None:
            return check_representation(self._pack, self.dataset)
        try:
            remaining = max(0.0, self._timeout - (time.monotonic() - self._started))
            self._process.wait(timeout=remaining)
            self._reader.join(timeout=10)
        except subprocess.TimeoutExpired:
            self.cancel()
            raise EcoatError(
                f"dataset '{self.dataset}': ecoat pack did not finish within {self._timeout:.0f} s and was stopped "
                "(set ECOAT_PACK_TIMEOUT for more)"
            ) from None
        finally:
            _running.discard(self._process)
        try:
            if self._process.returncode != 0:
                message = "; ".join(self._errors)
                raise EcoatError(message or f"dataset '{self.dataset}': ecoat pack failed ({self._process.returncode})")
            manifest, problem = _examine(self.folder)
            if problem is not None:
                raise EcoatError(
                    f"dataset '{self.dataset}': ecoat pack left no valid pack in '{self.folder}': {problem}"
                )
            return check_representation(Pack(self.folder, manifest), self.dataset)
        finally:
            self._lock.release()

    def cancel(self) -> None:
        if self._process is not None:
            if self._process.poll() is None:
                self._process.terminate()
                try:
                    self._process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self._process.kill()
                    self._process.wait()
            _running.discard(self._process)
            # The staging folder, where the stop did not reach the pack's own cleanup (a kill).
            outputs.remove_stale_partials([self.folder])
        self._lock.release()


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


def native_inputs(pack: Pack) -> dict:
    """The pack's Native block (docs/native.md) as the pack wrote it, with its file
    names made absolute."""
    native = dict(pack.manifest["native"])
    for name in NATIVE_FILES:
        native[name] = str(pack.folder / native[name])
    return native
