"""Builds the installable ecoat extension for this platform with Blender's own
extension tooling (``blender_ext.py`` of bpy's ``bl_pkg``).

    .venv/bin/python tools/package.py [--build-dir build] [--out out] [--platform linux-x64]

Steps: build (``cmake --build``), lay out the extension's tree with the CMake
install rules (``cmake --install --prefix build/extension``: the add-on, ``bin/ecoat``
with its ``lib/``, ``osl/``, ``samples/``), name the platform in the staged
manifest, ``validate`` it and ``build`` the zip: ``out/ecoat-VERSION-PLATFORM.zip``
(the platform with ``_`` as ``bl_pkg`` names split packages). Used by ``./run package``
and ``tests/python/test_extension.py``.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = "blender_manifest.toml"


class PackageError(RuntimeError):
    """A step of the packaging failed; the message names the step and its output."""


def blender_ext() -> Path:
    """bpy's extension command line (``bl_pkg/cli/blender_ext.py``), found without importing bpy."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise PackageError("bpy is not installed in this Python: run './run setup'")
    for location in spec.submodule_search_locations:
        found = sorted(Path(location).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
        if found:
            return found[-1]
    raise PackageError("bpy has no bl_pkg/cli/blender_ext.py (Blender's extension tooling)")


def this_platform() -> str:
    """The platform as Blender's extensions name it (linux-x64, windows-x64,
    macos-arm64, ...): bl_pkg's own ``platform_from_this_system``."""
    spec = importlib.util.spec_from_file_location("bl_pkg_blender_ext", blender_ext())
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.platform_from_this_system()


def _run(step: str, command: list[str], cwd: Path | None = None) -> str:
    result = subprocess.run([str(c) for c in command], cwd=cwd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise PackageError(f"{step} failed ({' '.join(map(str, command))}):\n{result.stdout}{result.stderr}")
    return result.stdout


def validate(source: Path) -> str:
    """``blender_ext validate`` on a folder or zip holding a manifest; raises PackageError."""
    return _run("validate", [sys.executable, blender_ext(), "validate", source])


def set_platforms(manifest: Path, platforms: list[str]) -> None:
    """Names the platforms in a manifest (its ``platforms = [...]`` line, added if missing)."""
    text = manifest.read_text()
    line = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]"
    if re.search(r"^platforms\s*=.*$", text, flags=re.M):
        text = re.sub(r"^platforms\s*=.*$", line, text, count=1, flags=re.M)
    else:
        text = text.replace("\n[", f"\n{line}\n\n[", 1)
    manifest.write_text(text)


def build_zip(source: Path, out_dir: Path, platform: str) -> Path:
    """``blender_ext build`` of an extension folder into ``out_dir``; the zip's path."""
    manifest = tomllib.loads((source / MANIFEST).read_text())
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{manifest['id']}-{manifest['version']}-{platform.replace('-', '_')}.zip"
    validate(source)
    _run("build", [sys.executable, blender_ext(), "build", "--source-dir", source, "--output-filepath", target])
    if not target.is_file():
        raise PackageError(f"build wrote no '{target}'")
    return target


def stage(build_dir: Path, stage_dir: Path) -> Path:
    """Builds, then lays out the extension's tree with the CMake install rules."""
    if not (build_dir / "CMakeCache.txt").is_file():
        raise PackageError(f"no CMake build in '{build_dir}': run './run build'")
    _run("cmake --build", ["cmake", "--build", build_dir])
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    _run("cmake --install", ["cmake", "--install", build_dir, "--prefix", stage_dir])
    return stage_dir


def package(build_dir: Path = ROOT / "build", out_dir: Path = ROOT / "out", platform: str | None = None) -> Path:
    """The extension zip for ``platform`` (this one by default) from ``build_dir``."""
    platform = platform or this_platform()
    source = stage(build_dir, build_dir / "extension")
    set_platforms(source / MANIFEST, [platform])
    return build_zip(source, out_dir, platform)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build-dir", type=Path, default=ROOT / "build")
    parser.add_argument("--out", type=Path, default=ROOT / "out", help="folder the zip is written to")
    parser.add_argument(
        "--platform",
        default=None,
        help=f"the platform the manifest names (default: this one, {this_platform()}); "
        "the native part is always the one the build made",
    )
    args = parser.parse_args(argv)
    try:
        zip_path = package(args.build_dir, args.out, args.platform)
    except PackageError as e:
        print(f"package: {e}", file=sys.stderr)
        return 1
    print(f"{zip_path} ({zip_path.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
