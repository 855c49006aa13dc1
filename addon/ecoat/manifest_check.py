"""A pack's manifest (``ecoat_pack.json``) read as data, never as instructions.

No bpy here. A pack in the cache may have been edited by someone else, so
every value the add-on hands to Blender or the shader is checked by type and
range, and every file it names must lie in the pack's own folder: a plain file
name (no folder part, no ``..``, not hidden, not absolute), a regular file,
not a symbolic link. `problem` says what is wrong, or None; packing.py then
makes the pack again (or reports it), never "unexpected failure".
"""

from __future__ import annotations

import math
import re
import stat
from pathlib import Path

_SHA1 = re.compile(r"[0-9a-fA-F]{40}")
MAX_MANIFEST_BYTES = 16 << 20  # ecoat's are a few kB
_MAX_SLOTS = 1 << 24  # far beyond any dataset; a bound for a tampered count
_NATIVE_FILES = ("flake_normal", "flake_color", "flake_roughness", "view_color")


def is_number(value, low: float = -math.inf, high: float = math.inf) -> bool:
    """A finite JSON number (not a bool) in [low, high]."""
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and low <= value <= high
    )


def is_count(value, low: int = 0, high: int = _MAX_SLOTS) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high


def name_problem(folder: Path, name) -> str | None:
    """Why `name` is not a file of the pack in `folder`, or None."""
    if not isinstance(name, str) or not name:
        return f"a file name that is not text: {name!r}"
    if "/" in name or "\\" in name or "\0" in name or name in (".", "..") or name.startswith("."):
        return f"the file name '{name}' is not a plain file name of the pack"
    path = folder / name
    try:
        st = path.lstat()
    except OSError:
        return None  # a missing file: the file records' check reports it
    if stat.S_ISLNK(st.st_mode):
        return f"'{name}' is a symbolic link, not a file the pack wrote"
    if not stat.S_ISREG(st.st_mode):
        return f"'{name}' is not a regular file"
    return None


def _shader_inputs_problem(folder: Path, inputs, file_inputs) -> str | None:
    if not isinstance(inputs, dict) or not isinstance(file_inputs, list):
        return "the manifest's shader inputs are malformed"
    if not all(isinstance(k, str) for k in file_inputs):
        return "the manifest's shader file inputs are not names"
    for key in file_inputs:
        if key not in inputs:
            return f"the manifest's shader file input '{key}' has no value"
        problem = name_problem(folder, inputs[key])
        if problem:
            return f"shader input '{key}': {problem}"
    listed = set(file_inputs)
    for key, value in inputs.items():
        if key in listed:
            continue
        if isinstance(value, list):
            if not (1 <= len(value) <= 4 and all(is_number(x) for x in value)):
                return f"the manifest's shader input '{key}' is not a list of finite numbers"
        elif not is_number(value):
            # A text value not listed as a file would reach the shader as is.
            return f"the manifest's shader input '{key}' is not a finite number ({value!r})"
    return None


def _files_problem(folder: Path, files) -> str | None:
    if not isinstance(files, dict):
        return "the manifest's file records are malformed"
    for name, record in files.items():
        problem = name_problem(folder, name)
        if problem:
            return problem
        if not (isinstance(record, dict) and is_count(record.get("bytes"), 0, 1 << 40)):
            return f"the manifest's record of '{name}' has no size"
        if not (isinstance(record.get("sha1"), str) and _SHA1.fullmatch(record["sha1"])):
            return f"the manifest's record of '{name}' has no SHA-1"
    return None


def problem(folder: Path, manifest: dict, representations, max_pages: int) -> str | None:
    """Why the manifest of the pack in `folder` cannot be trusted, or None."""
    if manifest.get("representation") not in representations:
        return f"the manifest's representation {manifest.get('representation')!r} is not one the shader reads"
    if not is_count(manifest.get("slot_count"), 1):
        return "the manifest's slot count is not a positive whole number"
    if not is_number(manifest.get("tile_size_mm"), 1e-9):
        return "the manifest's tile size is not a positive number"
    for key in ("max_elevation", "closure_fit_residual"):
        if key in manifest and not is_number(manifest[key]):
            return f"the manifest's '{key}' is not a finite number"
    pages = manifest.get("atlas_pages")
    if not isinstance(pages, list) or not 1 <= len(pages) <= max_pages:
        return "the manifest's atlas pages are not a list of 1 to MAX_ATLAS_PAGES names"
    for name in [*pages, manifest.get("cells")]:
        p = name_problem(folder, name)
        if p:
            return p
    p = _shader_inputs_problem(folder, manifest.get("shader_inputs"), manifest.get("shader_file_inputs"))
    if p:
        return p
    native = manifest.get("native")
    if isinstance(native, dict):
        for key in _NATIVE_FILES:
            p = name_problem(folder, native.get(key))
            if p:
                return f"Native '{key}': {p}"
        for key, value in native.items():
            if key in _NATIVE_FILES:
                continue
            if isinstance(value, list):
                if not all(is_number(x) for x in value):
                    return f"the manifest's Native '{key}' is not a list of finite numbers"
            elif not is_number(value):
                return f"the manifest's Native '{key}' is not a finite number"
    return _files_problem(folder, manifest.get("files"))
