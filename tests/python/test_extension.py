"""The installable extension: built by tools/package.py (what ./run package
runs) with Blender's own tooling, installed into a fresh bpy with an empty user
folder by Blender's own operator, and rendered without the repository on any path.

The zip is built once per session from the one build (build/, OpenImageIO
from its wheel: docs/packaging.md), which the tests' binary is too.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import ECOAT, ROOT


def _load(name: str, path: Path, package_dir: Path | None = None):
    spec = importlib.util.spec_from_file_location(
        name, path, submodule_search_locations=[str(package_dir)] if package_dir else None
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


package = _load("ecoat_package_tool", ROOT / "tools" / "package.py")


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory) -> Path:
    return package.package(package.BUILD_DIR, tmp_path_factory.mktemp("dist"))


def python_part_zip(tmp_path: Path, platform: str) -> Path:
    """The add-on's Python part alone (no bin/, lib/, osl/) as an extension zip for `platform`."""
    source = tmp_path / "src" / "ecoat"
    shutil.copytree(ROOT / "addon" / "ecoat", source, ignore=shutil.ignore_patterns("__pycache__"))
    package.set_platforms(source / "blender_manifest.toml", [platform])
    return package.build_zip(source, tmp_path / "dist", platform)


def fresh_env(home: Path) -> dict[str, str]:
    """An environment with an empty user folder (bpy 5.0 honours
    BLENDER_USER_RESOURCES; the others are set too, under it) and nothing
    that points at the repository."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ECOAT_", "BLENDER_", "PYTHON"))}
    resources = home / "blender"
    env.update(
        HOME=str(home),
        XDG_CONFIG_HOME=str(home / ".config"),
        XDG_CACHE_HOME=str(home / ".cache"),
        BLENDER_USER_RESOURCES=str(resources),
        BLENDER_USER_CONFIG=str(resources / "config"),
        BLENDER_USER_SCRIPTS=str(resources / "scripts"),
        BLENDER_USER_EXTENSIONS=str(resources / "extensions"),
    )
    return env


# What every script run_fresh_bpy runs can call: the extension installed
# from a zip, and the empty scene made a plane under a camera and a light.
SCRIPT_HELPERS = r"""
import bpy

# The zip installed into user_default and enabled: the operator's result, or its refusal.
def install(zip_path):
    try:
        return sorted(bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                              enable_on_install=True))
    except RuntimeError as e:
        return str(e)

# A 2 m plane filling an orthographic camera, lit by the point light 'key'; the scene and the plane.
def plane_under_a_light(render, resolution, samples):
    scene = bpy.context.scene
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj)
    render.configure_cycles(scene, (resolution, resolution), samples)
    render.black_world(scene)
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=1.6)
    render.add_point_light(scene, "key", (0.6, -0.4, 2.5), 300.0)
    return scene, plane
"""


def run_fresh_bpy(script: str, home: Path, *args: str, env: dict[str, str] | None = None) -> tuple[dict, str]:
    """Runs a script (after SCRIPT_HELPERS) in a fresh process of the venv's
    Python (bpy), from a folder outside the repository, in fresh_env(home)
    and `env`; the JSON it prints last, and everything it printed."""
    home.mkdir(parents=True, exist_ok=True)
    script_file = home / "script.py"
    script_file.write_text(SCRIPT_HELPERS + script)
    result = subprocess.run(
        [sys.executable, "-I", str(script_file), *args],  # -I: no cwd, no user site, no PYTHON* env
        cwd=home,
        env={**fresh_env(home), **(env or {})},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    lines = [line for line in result.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, output
    return json.loads(lines[-1].removeprefix("RESULT ")), output


INSTALL_AND_RENDER = r"""
import importlib, importlib.util, json, os, shutil, sys
from pathlib import Path
import bpy
import numpy as np

zip_path, root = sys.argv[1], sys.argv[2]
venv = Path(sys.prefix).resolve()  # bpy's own, may live in a checkout
found = {
    "repo_on_sys_path": [
        p for p in sys.path
        if p and Path(p).resolve().is_relative_to(Path(root).resolve()) and not Path(p).resolve().is_relative_to(venv)
    ],
    "ecoat_importable": importlib.util.find_spec("ecoat") is not None,
}
found["install"] = install(zip_path)
found["enabled"] = "bl_ext.user_default.ecoat" in bpy.context.preferences.addons
ecoat = importlib.import_module("bl_ext.user_default.ecoat")
paths = importlib.import_module("bl_ext.user_default.ecoat.paths")
library = importlib.import_module("bl_ext.user_default.ecoat.library")
render = importlib.import_module("bl_ext.user_default.ecoat.render")
found["module_file"] = ecoat.__file__
found["native_problem"] = ecoat.native_problem
found["binary"] = str(paths.ecoat_binary())
found["shader"] = str(paths.shader_path())
datasets = library.find_datasets(library.default_folders())
found["library"] = [str(p) for p in datasets]
dataset = next(p for p in datasets if p.stem == "utp")

scene, plane = plane_under_a_light(render, 24, 4)
bpy.ops.object.select_all(action="DESELECT")
plane.select_set(True)
bpy.context.view_layer.objects.active = plane
found["assign"] = sorted(bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=4.0))
found["material"] = plane.active_material.name if plane.active_material else None
exr = render.render_still(scene, Path.cwd() / "render.exr")
img = bpy.data.images.load(str(exr))
w, h = img.size
px = np.empty(w * h * 4, dtype=np.float32)
img.pixels.foreach_get(px)
found["pixels"] = px.reshape(h * w, 4)[:, :3].tolist()

# The native part gone (a damaged install): assigning reports what to
# install, as an operator report, never a traceback out of the operator.
ext = Path(ecoat.__file__).parent
shutil.move(ext / "bin", ext / "bin.gone")
os.environ["ECOAT_CACHE_DIR"] = str(Path.cwd() / "empty-cache")  # nothing packed yet
try:
    found["assign_missing"] = sorted(bpy.ops.ecoat.assign_coating(filepath=str(dataset)))
except RuntimeError as e:  # bpy.ops raises the operator's ERROR report as a RuntimeError
    found["assign_missing"] = str(e)
# Enabled again without it: it registers, and keeps what to install.
bpy.ops.preferences.addon_disable(module="bl_ext.user_default.ecoat")
bpy.ops.preferences.addon_enable(module="bl_ext.user_default.ecoat")
ecoat = importlib.import_module("bl_ext.user_default.ecoat")
found["reenabled"] = "bl_ext.user_default.ecoat" in bpy.context.preferences.addons
found["native_problem_missing"] = ecoat.native_problem
shutil.move(ext / "bin.gone", ext / "bin")
print("RESULT " + json.dumps(found))
"""


def test_manifest_passes_blender_validate():
    out = package.validate(ROOT / "addon" / "ecoat")
    assert "Success" in out, out


def test_zip_holds_the_native_part_shader_and_samples(extension_zip):
    assert extension_zip.name == f"ecoat-0.1.0-{package.this_platform().replace('-', '_')}.zip"
    assert "Success" in package.validate(extension_zip)
    with zipfile.ZipFile(extension_zip) as z:
        names = set(z.namelist())
        manifest = z.read("blender_manifest.toml").decode()
    for required in (
        "__init__.py",
        "paths.py",
        "bin/ecoat",
        "osl/ecoat_coating.osl",
        "osl/ecoat_contract.h",
        "samples/utp.exr",
        "samples/polychromatic.exr",
    ):
        assert required in names, f"{required} is not in {extension_zip.name}"
    libs = {n for n in names if n.startswith("lib/")}
    assert any(n.startswith("lib/libOpenImageIO.so") for n in libs), sorted(libs)[:10]
    assert not any(n.startswith(("lib/libc.so", "lib/libstdc++", "lib/ld-linux")) for n in libs)
    assert not any("__pycache__" in n for n in names)
    assert f'platforms = ["{package.this_platform()}"]' in manifest


# Issue 28: the Debian OpenImageIO's libraries made a 126 MB zip (346 MB installed).
MAX_ZIP_BYTES = 30_000_000


def test_zip_is_small_and_its_binary_runs_in_an_empty_environment(extension_zip, tmp_path):
    """At most 30 MB; extracted as Blender extracts it (no file modes), the
    binary runs with an empty environment from its own lib/ alone: --version
    names the wheel's OpenImageIO, and it packs a library coating."""
    assert extension_zip.stat().st_size <= MAX_ZIP_BYTES, extension_zip.stat().st_size
    installed = tmp_path / "ecoat"
    with zipfile.ZipFile(extension_zip) as z:
        z.extractall(installed)
    binary = installed / "bin" / "ecoat"
    binary.chmod(0o755)
    empty = {"PATH": "/usr/bin:/bin"}  # no LD_LIBRARY_PATH, no OCIO, no HOME
    r = subprocess.run([str(binary), "--version"], env=empty, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"ecoat 0.1.0 (OpenImageIO {package.OIIO_VERSION.rsplit('.', 1)[0]})", r.stdout
    pack = tmp_path / "pack"
    r = subprocess.run(
        [str(binary), "--log-level", "warning", "pack", str(installed / "samples" / "utp.exr"), "--out", str(pack)],
        env=empty,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert (pack / "ecoat_pack.json").is_file(), sorted(p.name for p in pack.iterdir())
    # Nothing but OpenImageIO, OpenColorIO and what those two need.
    libs = sorted(p.name for p in (installed / "lib").iterdir())
    assert not [n for n in libs if n.startswith(("libopenvdb", "libicu", "libgdal", "libavcodec", "librsvg"))], libs


def test_fresh_blender_installs_enables_and_renders_a_library_coating(extension_zip, tmp_path):
    found, output = run_fresh_bpy(INSTALL_AND_RENDER, tmp_path / "home", str(extension_zip), str(ROOT))
    assert found["repo_on_sys_path"] == []
    assert not found["ecoat_importable"]  # only as the extension, bl_ext.user_default.ecoat
    assert found["install"] == ["FINISHED"], output
    assert found["enabled"], output
    installed = tmp_path / "home" / "blender" / "extensions" / "user_default" / "ecoat"
    assert Path(found["module_file"]).parent == installed
    assert found["native_problem"] is None
    # Everything from inside the extension, nothing from the repository.
    assert Path(found["binary"]) == installed / "bin" / "ecoat"
    assert Path(found["shader"]) == installed / "osl" / "ecoat_coating.osl"
    assert [Path(p).name for p in found["library"]] == ["polychromatic.exr", "utp.exr"]
    assert all(Path(p).parent == installed / "samples" for p in found["library"])
    # The binary loads its libraries from the extension's lib/, the C/C++
    # runtime alone from the system.
    ldd = subprocess.run(["ldd", str(installed / "bin" / "ecoat")], capture_output=True, text=True, check=True)
    system = (
        "linux-vdso",
        "libc.so",
        "libm.so",
        "libdl.so",
        "libstdc++",
        "libgcc_s",
        "ld-linux",
        "libpthread",
        "libresolv",
    )
    for line in ldd.stdout.splitlines():
        name, _, where = line.strip().partition(" => ")
        if not Path(name.split()[0]).name.startswith(system):
            assert where.startswith(str(installed / "bin" / ".." / "lib")), line
    assert found["assign"] == ["FINISHED"], output
    assert found["material"] == "ecoat: utp"

    import numpy as np

    rgb = np.array(found["pixels"])
    assert rgb.shape == (24 * 24, 3)
    assert np.isfinite(rgb).all()
    # Non-black: the plane fills the frame and the key light reaches all of it.
    lum = rgb.mean(axis=1)
    assert lum.mean() > 1e-3, lum.mean()
    assert (lum > 1e-5).mean() > 0.9, (lum > 1e-5).mean()
    # Not magenta: Cycles' colour for a texture it cannot read is (1, 0, 1);
    # no pixel may have green below 10% of both red and blue while those are bright.
    magenta = (rgb[:, 1] < 0.1 * np.minimum(rgb[:, 0], rgb[:, 2])) & (np.minimum(rgb[:, 0], rgb[:, 2]) > 0.2)
    assert not magenta.any(), rgb[magenta][:5]

    # The binary removed: a report that says what to install.
    assert isinstance(found["assign_missing"], str), found["assign_missing"]
    assert f"install the ecoat extension built for {package.this_platform()}" in found["assign_missing"]
    assert "Traceback" not in found["assign_missing"]
    assert found["reenabled"], output
    assert f"install the ecoat extension built for {package.this_platform()}" in (
        found["native_problem_missing"] or ""
    ), output


REFUSE_OTHER_PLATFORM = r"""
import json, sys

ret = install(sys.argv[1])
print("RESULT " + json.dumps({"install": ret, "addons": [a.module for a in bpy.context.preferences.addons]}))
"""


def test_a_zip_for_another_platform_is_refused(tmp_path):
    # The Python part alone with a manifest naming another platform: Blender
    # refuses it from the manifest, before anything native is looked at.
    other = python_part_zip(tmp_path, "windows-x64")
    found, output = run_fresh_bpy(REFUSE_OTHER_PLATFORM, tmp_path / "home", str(other))
    # Blender's installer reports the refusal (in background mode the operator
    # still returns FINISHED, so its printed report is what says so).
    refusal = f"ecoat: This platform ({package.this_platform()}) isn't one of (windows-x64)"
    assert refusal in output, output
    assert not any(a.endswith(".ecoat") for a in found["addons"])
    assert not (tmp_path / "home" / "blender" / "extensions" / "user_default" / "ecoat").exists()


INSTALLED_BATCH = r"""
import importlib, json, runpy, sys
from pathlib import Path
import bpy

zip_path, dataset, work = sys.argv[1], sys.argv[2], Path(sys.argv[3])
found = {"ecoat_importable": importlib.util.find_spec("ecoat") is not None}
found["install"] = install(zip_path)
render = importlib.import_module("bl_ext.user_default.ecoat.render")
plane_under_a_light(render, 16, 1)
found["assign"] = sorted(bpy.ops.ecoat.assign_coating(filepath=dataset))
bpy.ops.wm.save_as_mainfile(filepath=str(work / "shot.blend"))
# As a module of the installed package (python -m bl_ext.user_default.ecoat.batch, or --python-expr) ...
batch = importlib.import_module("bl_ext.user_default.ecoat.batch")
found["module"] = batch.main(["--blend", str(work / "shot.blend"), "--out", str(work / "a"), "--frames", "1"])
# ... and as the script inside the extension (blender -b -P .../ecoat/batch.py -- ...).
script = Path(batch.__file__)
sys.argv = [str(script), "--", "--blend", str(work / "shot.blend"), "--out", str(work / "b"), "--frames", "1"]
try:
    runpy.run_path(str(script), run_name="__main__")
except SystemExit as e:
    found["script"] = e.code
found["script_file"] = str(script)
found["outputs"] = sorted(str(p.relative_to(work)) for p in work.rglob("*.exr"))
print("RESULT " + json.dumps(found))
"""


def test_the_batch_runs_from_the_installed_extension(tmp_path, lambert_dataset):
    """Installed into a fresh user folder, the batch runs as a module of the
    extension's package and as the script inside it (docs/farm.md's entries)."""
    zip_path = python_part_zip(tmp_path, package.this_platform())
    home, work = tmp_path / "home", tmp_path / "work"
    work.mkdir()
    # The Python part alone: the native part from the build (ECOAT_BIN, ECOAT_OSL_DIR).
    native = {"ECOAT_BIN": str(ECOAT), "ECOAT_OSL_DIR": str(ROOT / "osl")}
    found, output = run_fresh_bpy(INSTALLED_BATCH, home, str(zip_path), str(lambert_dataset), str(work), env=native)
    assert not found["ecoat_importable"] and found["install"] == ["FINISHED"] and found["assign"] == ["FINISHED"]
    assert found["module"] == 0 and found["script"] == 0, output[-3000:]
    assert Path(found["script_file"]).is_relative_to(home / "blender" / "extensions" / "user_default" / "ecoat")
    assert found["outputs"] == ["a/shot_0001.exr", "b/shot_0001.exr"]


def _copied_addon(tmp_path: Path, name: str, platforms: list[str]):
    """A copy of the add-on as an installed extension would lay it out, without
    its native part, imported under its own name (bpy-free modules only)."""
    folder = tmp_path / name
    shutil.copytree(ROOT / "addon" / "ecoat", folder, ignore=shutil.ignore_patterns("__pycache__"))
    package.set_platforms(folder / "blender_manifest.toml", platforms)
    (folder / "osl").mkdir()
    _load(name, folder / "__init__.py", folder)
    return importlib.import_module(f"{name}.paths"), importlib.import_module(f"{name}.errors")


def test_an_extension_of_another_platform_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.delenv("ECOAT_BIN", raising=False)
    paths, errors = _copied_addon(tmp_path, "ecoat_other_platform", ["windows-x64"])
    assert paths.repository_root() is None
    with pytest.raises(errors.EcoatError) as e:
        paths.ecoat_binary()
    message = str(e.value)
    assert "built for windows-x64" in message and f"runs on {paths.this_platform()}" in message, message
    assert f"install the ecoat extension built for {paths.this_platform()}" in message, message


def test_a_missing_native_binary_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.delenv("ECOAT_BIN", raising=False)
    paths, errors = _copied_addon(tmp_path, "ecoat_no_binary", [package.this_platform()])
    with pytest.raises(errors.EcoatError) as e:
        paths.ecoat_binary()
    message = str(e.value)
    assert str(tmp_path / "ecoat_no_binary" / "bin" / "ecoat") in message, message
    assert f"install the ecoat extension built for {paths.this_platform()}" in message, message
    with pytest.raises(errors.EcoatError, match="OSL shader was not found"):
        paths.shader_path()


def test_the_add_on_names_platforms_as_blender_does():
    from ecoat import paths

    assert paths.this_platform() == package.this_platform()  # bl_pkg's platform_from_this_system


def test_the_bundled_binary_gets_its_execute_bit_back(tmp_path, monkeypatch):
    # Blender's installer extracts zips without file modes.
    monkeypatch.delenv("ECOAT_BIN", raising=False)
    paths, _errors = _copied_addon(tmp_path, "ecoat_no_exec_bit", [package.this_platform()])
    binary = tmp_path / "ecoat_no_exec_bit" / "bin" / "ecoat"
    binary.parent.mkdir()
    binary.write_text("#!/bin/sh\necho ecoat\n")
    binary.chmod(0o644)
    assert paths.ecoat_binary() == binary
    assert os.access(binary, os.X_OK)
    assert subprocess.run([str(binary)], capture_output=True, text=True, check=True).stdout == "ecoat\n"


def test_in_the_repository_the_build_is_the_fallback():
    from ecoat import paths

    assert paths.repository_root() == ROOT
    if not os.environ.get("ECOAT_BIN"):
        assert paths.ecoat_binary() == ROOT / "build" / "bin" / "ecoat"
    if not os.environ.get("ECOAT_OSL_DIR"):
        assert paths.shader_path() == ROOT / "osl" / "ecoat_coating.osl"
    assert paths.sample_folders() == [ROOT / "samples", ROOT / "build" / "samples"]
