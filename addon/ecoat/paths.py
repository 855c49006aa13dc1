"""Where the add-on finds the ecoat build, the OSL shader and its pack cache.

No bpy here: plain functions, tested with pytest.

Without configuration everything is found relative to the repository that holds
this add-on (``addon/ecoat`` inside it): the command line at ``build/bin/ecoat``
and the shader at ``osl/ecoat_coating.osl``. ``ECOAT_BIN``, ``ECOAT_OSL_DIR`` and
``ECOAT_CACHE_DIR`` override them.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import EcoatError

SHADER_NAME = "ecoat_coating.osl"


def repository_root() -> Path:
    return Path(__file__).resolve().parents[2]


def ecoat_binary() -> Path:
    override = os.environ.get("ECOAT_BIN")
    path = Path(override) if override else repository_root() / "build" / "bin" / "ecoat"
    if not path.is_file() or not os.access(path, os.X_OK):
        raise EcoatError(
            f"the ecoat command line was not found at '{path}': build it with './run build' or set ECOAT_BIN"
        )
    return path


def shader_path() -> Path:
    override = os.environ.get("ECOAT_OSL_DIR")
    folder = Path(override) if override else repository_root() / "osl"
    path = folder / SHADER_NAME
    if not path.is_file():
        raise EcoatError(f"the ecoat OSL shader was not found at '{path}'")
    return path


def cache_root() -> Path:
    override = os.environ.get("ECOAT_CACHE_DIR")
    if override:
        return Path(override)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ecoat" / "packs"
