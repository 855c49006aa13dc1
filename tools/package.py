"""Builds the installable ecoat extension for this platform with Blender's own
extension tooling (``blender_ext.py`` of bpy's ``bl_pkg``).

    .venv/bin/python tools/package.py [--build-dir build] [--out out] [--platform linux-x64]
    .venv/bin/python tools/package.py --configure [--werror]     (what ./run build does first)

Steps: fetch OpenImageIO's own wheel and source distribution from PyPI (pinned,
checked against their SHA-256, kept in ``BUILD_DIR/deps``; docs/packaging.md
says why this OpenImageIO and not the system's), configure ``BUILD_DIR`` (the
one build, ``build/``: the tests run the binary that ships) with
``-DECOAT_OIIO_WHEEL``, build the binary and the sample coatings, lay out the
extension's tree with the CMake install rules (``cmake --install --strip
--prefix BUILD_DIR/extension``: the add-on, ``bin/ecoat`` with its ``lib/``,
``osl/``, ``samples/``), name the platform in the staged manifest, ``validate`` it
and ``build`` the zip: ``out/ecoat-VERSION-PLATFORM.zip`` (the platform with ``_``
as ``bl_pkg`` names split packages). Used by ``./run package`` and
``tests/python/test_extension.py``.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import re
import shutil
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = "blender_manifest.toml"
BUILD_DIR = ROOT / "build"

# OpenImageIO's wheel: its libOpenImageIO has OpenEXR, OpenColorIO and the few
# formats it reads inside (hidden symbols) and needs only zlib and the C/C++
# runtime. Its headers come from the same release's source distribution.
OIIO_VERSION = "3.2.3.0"
OIIO_SOURCE = ("openimageio-3.2.3.0.tar.gz", "380dc0e7f35bd4db3b16e80688f9b7eaf9177de56be94866e2abcc249b582331")
# The native part's platform (Blender's name) -> (pip's platform tag, wheel, SHA-256).
OIIO_WHEELS = {
    "linux-x64": (
        "manylinux_2_28_x86_64",
        "openimageio-3.2.3.0-cp311-cp311-manylinux_2_28_x86_64.whl",
        "beed98fbdea69aecd0d3e0235f60c5027ff8ad1a39cde6a38eb91cebd1a20467",
    ),
}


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


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _pip_download(deps_dir: Path, name: str, sha256: str, *options: str) -> Path:
    """One pinned file of the openimageio release from PyPI (pip), checked against its SHA-256."""
    target = deps_dir / name
    if not target.is_file():
        _run(
            f"downloading {name}",
            [sys.executable, "-m", "pip", "download", "-q", "--disable-pip-version-check", "--no-deps",
             *options, "--dest", deps_dir, f"openimageio=={OIIO_VERSION}"],
        )  # fmt: skip
        if not target.is_file():
            raise PackageError(f"pip downloaded no '{target}'")
    if _sha256(target) != sha256:
        target.unlink()
        raise PackageError(f"'{target}' is not the pinned openimageio {OIIO_VERSION} (SHA-256 differs): removed")
    return target


def fetch_oiio(deps_dir: Path, platform: str) -> tuple[Path, Path]:
    """The unpacked OpenImageIO wheel for ``platform`` and its source
    distribution's headers, in ``deps_dir`` (fetched once)."""
    if platform not in OIIO_WHEELS:
        raise PackageError(f"no pinned OpenImageIO wheel for {platform} (tools/package.py OIIO_WHEELS)")
    tag, wheel_name, wheel_sha = OIIO_WHEELS[platform]
    deps_dir.mkdir(parents=True, exist_ok=True)
    wheel_dir = deps_dir / f"openimageio-{OIIO_VERSION}-{platform}"
    source_dir = deps_dir / f"openimageio-{OIIO_VERSION}"
    if not (wheel_dir / ".complete").is_file():
        wheel = _pip_download(
            deps_dir, wheel_name, wheel_sha, "--only-binary=:all:", "--platform", tag, "--python-version", "3.11"
        )
        shutil.rmtree(wheel_dir, ignore_errors=True)
        with zipfile.ZipFile(wheel) as z:
            z.extractall(wheel_dir, [n for n in z.namelist() if n.startswith("OpenImageIO/lib/")])
        (wheel_dir / ".complete").write_text(wheel_sha + "\n")
    if not (source_dir / ".complete").is_file():
        source = _pip_download(deps_dir, OIIO_SOURCE[0], OIIO_SOURCE[1], "--no-binary=:all:")
        shutil.rmtree(source_dir, ignore_errors=True)
        prefix = source_dir.name + "/"
        with tarfile.open(source) as t:
            members = [
                m
                for m in t.getmembers()
                if m.name in (prefix + "CMakeLists.txt", prefix + "LICENSE.md", prefix + "THIRD-PARTY.md")
                or m.name.startswith(prefix + "src/include/")
            ]
            t.extractall(deps_dir, members, filter="data")
        (source_dir / ".complete").write_text(OIIO_SOURCE[1] + "\n")
    return wheel_dir, source_dir


def configure(build_dir: Path, native_platform: str, werror: bool = False) -> None:
    """The CMake build (the development one and the extension's are one: the
    tests run the binary that ships), with OpenImageIO from its wheel."""
    wheel_dir, source_dir = fetch_oiio(build_dir / "deps", native_platform)
    if (build_dir / "CMakeCache.txt").is_file():
        return
    _run(
        "cmake configure",
        ["cmake", "-S", ROOT, "-B", build_dir, "-G", "Ninja", "-DCMAKE_BUILD_TYPE=Release",
         f"-DECOAT_WERROR={'ON' if werror else 'OFF'}",
         f"-DECOAT_OIIO_WHEEL={wheel_dir}", f"-DECOAT_OIIO_SOURCE={source_dir}"],
    )  # fmt: skip


def stage(build_dir: Path, stage_dir: Path) -> Path:
    """Builds the binary and the samples, then lays out the extension's tree
    with the CMake install rules (binaries stripped)."""
    if not (build_dir / "CMakeCache.txt").is_file():
        raise PackageError(f"no CMake build in '{build_dir}': run './run package'")
    _run("cmake --build", ["cmake", "--build", build_dir, "--target", "ecoat", "samples"])
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    _run("cmake --install", ["cmake", "--install", build_dir, "--strip", "--prefix", stage_dir])
    return stage_dir


def package(build_dir: Path = BUILD_DIR, out_dir: Path = ROOT / "out", platform: str | None = None) -> Path:
    """The extension zip for ``platform`` (this one by default) from ``build_dir``
    (configured here when it is not yet)."""
    native = this_platform()
    platform = platform or native
    configure(build_dir, native)
    source = stage(build_dir, build_dir / "extension")
    set_platforms(source / MANIFEST, [platform])
    return build_zip(source, out_dir, platform)


def installed_size(zip_path: Path) -> int:
    """Bytes the zip's files take once extracted."""
    with zipfile.ZipFile(zip_path) as z:
        return sum(i.file_size for i in z.infolist())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build-dir", type=Path, default=BUILD_DIR, help="the build folder (default: build/)")
    parser.add_argument("--out", type=Path, default=ROOT / "out", help="folder the zip is written to")
    parser.add_argument(
        "--platform",
        default=None,
        help=f"the platform the manifest names (default: this one, {this_platform()}); "
        "the native part is always the one the build made",
    )
    parser.add_argument(
        "--configure",
        action="store_true",
        help="only fetch OpenImageIO and configure the build folder (what ./run build does first)",
    )
    parser.add_argument("--werror", action="store_true", help="with --configure: warnings are errors (CI)")
    args = parser.parse_args(argv)
    try:
        if args.configure:
            configure(args.build_dir, this_platform(), werror=args.werror)
            return 0
        zip_path = package(args.build_dir, args.out, args.platform)
    except PackageError as e:
        print(f"package: {e}", file=sys.stderr)
        return 1
    print(f"{zip_path} ({zip_path.stat().st_size / 1e6:.1f} MB, {installed_size(zip_path) / 1e6:.1f} MB installed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
