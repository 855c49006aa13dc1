"""Where the add-on finds its native command line, the OSL shader, the sample
coatings and its pack cache.

No bpy here: plain functions, tested with pytest.

Installed as an extension (``./run package``), everything is inside the add-on's
own folder: ``bin/ecoat`` (with its shared libraries in ``lib/``), ``osl/`` (the
shader and ``ecoat_contract.h``) and ``samples/``. Only when they are not there
(the add-on run from ``addon/ecoat`` of a checkout) does it fall back to the
repository: ``build/bin/ecoat``, ``osl/``, ``samples/`` and ``build/samples/``.
``ECOAT_BIN``, ``ECOAT_OSL_DIR`` and ``ECOAT_CACHE_DIR`` override them.
"""

from __future__ import annotations

import os
import platform as host
import stat
import sys
import tomllib
from pathlib import Path

from .errors import EcoatError

SHADER_NAME = "ecoat_coating.osl"
BINARY_NAME = "ecoat.exe" if sys.platform == "win32" else "ecoat"
MANIFEST_NAME = "blender_manifest.toml"


def extension_root() -> Path:
    """The add-on's own folder: the extension's root once installed."""
    return Path(__file__).resolve().parent


def repository_root() -> Path | None:
    """The checkout holding this add-on (``addon/ecoat`` inside it), or None
    when the add-on is installed as an extension."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "CMakeLists.txt").is_file() and (root / "osl").is_dir() else None


def this_platform() -> str:
    """The platform as Blender's extensions name it: linux-x64, windows-x64, macos-arm64, ..."""
    system = {"darwin": "macos", "win32": "windows"}.get(sys.platform, host.system().lower())
    machine = host.machine().lower()
    machine = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64"}.get(machine, machine)
    return f"{system}-{machine}"


def extension_platforms() -> list[str]:
    """The platforms the add-on's manifest names (empty: any, or no manifest)."""
    manifest = extension_root() / MANIFEST_NAME
    try:
        data = tomllib.loads(manifest.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return []
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise EcoatError(f"the add-on's manifest '{manifest}' cannot be read: {e}") from e
    generated = data.get("build", {}).get("generated", {})
    return list(generated.get("platforms") or data.get("platforms") or [])


def _install_hint() -> str:
    tag = this_platform()
    return (
        f"install the ecoat extension built for {tag} (ecoat-VERSION-{tag.replace('-', '_')}.zip) "
        "with Preferences > Get Extensions > Install from Disk"
    )


def check_platform() -> None:
    """Raises EcoatError when the installed extension was built for another platform."""
    platforms = extension_platforms()
    if platforms and this_platform() not in platforms:
        raise EcoatError(
            f"this ecoat extension ('{extension_root()}') was built for {', '.join(platforms)}, "
            f"and Blender runs on {this_platform()}: {_install_hint()}"
        )


def _make_executable(path: Path) -> None:
    """Blender's extension installer extracts zips without file modes, so the
    bundled binary arrives without its execute bit; give it back."""
    if sys.platform == "win32" or os.access(path, os.X_OK):
        return
    try:
        path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    except OSError as e:
        raise EcoatError(f"the ecoat command line '{path}' is not executable and cannot be made so: {e}") from e


def ecoat_binary() -> Path:
    """The command line: ECOAT_BIN, else the extension's ``bin/``, else the
    repository's build. Raises EcoatError saying what to install."""
    override = os.environ.get("ECOAT_BIN")
    if override:
        path = Path(override)
        if not path.is_file() or not os.access(path, os.X_OK):
            raise EcoatError(f"the ecoat command line was not found at '{path}' (ECOAT_BIN): no executable file there")
        return path
    if repository_root() is None:  # installed: the manifest names what was built
        check_platform()
    bundled = extension_root() / "bin" / BINARY_NAME
    if bundled.is_file():
        _make_executable(bundled)
        return bundled
    root = repository_root()
    built = root / "build" / "bin" / BINARY_NAME if root else None
    if built is not None and built.is_file() and os.access(built, os.X_OK):
        return built
    where = f"'{bundled}'" + (f" or '{built}' (build it with './run build')" if built else "")
    raise EcoatError(f"the ecoat command line was not found at {where}: {_install_hint()}, or set ECOAT_BIN")


def osl_dir() -> Path:
    """The shader's folder: ECOAT_OSL_DIR, else the extension's ``osl/``, else the repository's."""
    override = os.environ.get("ECOAT_OSL_DIR")
    if override:
        return Path(override)
    bundled = extension_root() / "osl"
    root = repository_root()
    if (bundled / SHADER_NAME).is_file() or root is None:
        return bundled
    return root / "osl"


def shader_path() -> Path:
    path = osl_dir() / SHADER_NAME
    if not path.is_file():
        raise EcoatError(f"the ecoat OSL shader was not found at '{path}': {_install_hint()}")
    return path


def sample_folders() -> list[Path]:
    """The sample coatings: the extension's ``samples/``, else the repository's
    ``samples/`` and ``build/samples/`` (made by the build)."""
    bundled = extension_root() / "samples"
    if bundled.is_dir():
        return [bundled]
    root = repository_root()
    return [root / "samples", root / "build" / "samples"] if root else []


def cache_root() -> Path:
    override = os.environ.get("ECOAT_CACHE_DIR")
    if override:
        return Path(override)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ecoat" / "packs"
