"""Shared fixtures: the built command line, sample datasets and a fresh bpy scene.

The render tests use the real bpy module (Cycles on the CPU, OSL on); nothing
of Blender or Cycles is mocked.
"""

from __future__ import annotations

import dis
import hashlib
import math
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
ECOAT = ROOT / "build" / "bin" / "ecoat"
sys.path.insert(0, str(ROOT / "addon"))


# Modules whose tests render in a child process (a batch, a farm runtime, an
# installed extension) or run a job of renders (the fidelity report): what the
# byte-code scan below cannot see.
RENDERS_IN_A_CHILD = {
    "test_batch_names",
    "test_batch_render",
    "test_batch_resume",
    "test_extension",
    "test_flamenco",
    "test_jobbundle",
    "test_report",
}
_HERE = str(Path(__file__).resolve().parent)
_SOURCES = (
    _HERE,
    str(Path(__file__).resolve().parents[2] / "addon"),
    str(Path(__file__).resolve().parents[2] / "samples"),
)


def _calls_render(func, seen: set) -> bool:
    """Whether FUNC, or a function of the tests, the add-on or the samples it
    calls, calls bpy.ops.render.render (Cycles or EEVEE): read from its byte code."""
    code = getattr(func, "__code__", None)
    if code is None or code in seen or not code.co_filename.startswith(_SOURCES):
        return False
    seen.add(code)
    stack = [code]
    while stack:
        c = stack.pop()
        instructions = list(dis.get_instructions(c))
        attrs = [i.argval for i in instructions if i.opname in ("LOAD_ATTR", "LOAD_METHOD")]
        if any(attrs[k : k + 3] == ["ops", "render", "render"] for k in range(len(attrs))):
            return True
        stack.extend(k for k in c.co_consts if isinstance(k, types.CodeType))
        called = []
        for i, ins in enumerate(instructions):
            if ins.opname not in ("LOAD_GLOBAL", "LOAD_NAME", "LOAD_DEREF"):
                continue
            target = func.__globals__.get(ins.argval)
            if isinstance(target, types.ModuleType) and i + 1 < len(instructions):
                target = getattr(target, str(instructions[i + 1].argval), None)
            called.append(target)
        if any(isinstance(f, types.FunctionType) and _calls_render(f, seen) for f in called):
            return True
    return False


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "render: renders in Cycles or EEVEE (here or in a child process); ./run test --quick leaves it out"
    )


def pytest_collection_modifyitems(config, items):
    """Marks `render` every test that renders: by its module (RENDERS_IN_A_CHILD)
    or by its byte code and its fixtures' (a call of bpy.ops.render.render)."""
    for item in items:
        if item.get_closest_marker("render"):
            continue
        funcs = [getattr(item, "function", None)]
        info = getattr(item, "_fixtureinfo", None)
        if info is not None:
            funcs += [d.func for defs in info.name2fixturedefs.values() for d in defs]
        seen: set = set()
        if item.module.__name__ in RENDERS_IN_A_CHILD or any(_calls_render(f, seen) for f in funcs if f):
            item.add_marker("render")


def sha256(path: Path) -> str:
    """A file's SHA-256 in hex, computed here: what the add-on names a
    dataset's pack folder and outputs by (docs/blender.md, docs/farm.md),
    checked against a digest the add-on did not compute."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def leftovers(folder: Path) -> list[Path]:
    """What in `folder` looks like a temporary ecoat or the add-on wrote (a
    file or staging folder named `.NAME.ecoat-PID-...`, or the older
    `.partial-...`): what an interrupted or failed write must not leave."""
    return [p for p in Path(folder).iterdir() if ".ecoat-" in p.name or p.name.startswith(".partial")]


def dead_pid() -> int:
    """The id of a process that has ended."""
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return int(gone.stdout)


def run_ecoat(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(ECOAT), *args], input=stdin, capture_output=True, text=True, check=False, timeout=300)


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    """Packs go to a cache of the test session's own, never the user's."""
    os.environ["ECOAT_CACHE_DIR"] = str(tmp_path_factory.mktemp("pack-cache"))
    assert ECOAT.is_file(), f"{ECOAT} is missing: run ./run build"


def synth(out: Path, preset: str, tile: int = 32, seed: int = 1) -> Path:
    r = run_ecoat(
        *"--log-level warning synth --preset".split(),
        preset,
        *"--representation bivariate-isotropic --tile-size".split(),
        str(tile),
        "--seed",
        str(seed),
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    return out


ALL_REPRESENTATIONS = ("btf", "isotropic", "bivariate-isotropic", "anisotropic", "bivariate-anisotropic")


def synth_all(folder: Path, preset: str, tile: int, seed: int = 1) -> dict[str, Path]:
    """The preset in every representation: {representation: dataset}."""
    made = {}
    for rep in ALL_REPRESENTATIONS:
        path = folder / f"{preset}-{rep}.exr"
        r = run_ecoat(
            *"--log-level warning synth --preset".split(),
            preset,
            "--representation",
            rep,
            "--tile-size",
            str(tile),
            "--seed",
            str(seed),
            "--out",
            str(path),
        )
        assert r.returncode == 0, r.stderr
        made[rep] = path
    return made


@pytest.fixture(scope="session")
def lambert_dataset(tmp_path_factory) -> Path:
    return synth(tmp_path_factory.mktemp("data") / "lambert.exr", "lambert", tile=8)


@pytest.fixture(scope="session")
def metallic_dataset(tmp_path_factory) -> Path:
    return synth(tmp_path_factory.mktemp("data") / "metallic.exr", "metallic", tile=32, seed=3)


@pytest.fixture
def scene():
    """A fresh, empty scene with the add-on registered."""
    import bpy

    import ecoat

    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types, "ECOAT_OT_assign_coating"):
        ecoat.register()
    return bpy.context.scene


def read_exr(path: Path, alpha: bool = False) -> np.ndarray:
    """Linear RGB (or RGBA) of an OpenEXR file as (rows, columns, channels),
    row 0 at the bottom (Blender's order: world +y is up in a camera without roll)."""
    import bpy

    img = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[:, :, : 4 if alpha else 3].astype(np.float64)


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR in dB with the reference's maximum as the peak."""
    mse = float(np.mean((image - reference) ** 2))
    peak = float(np.max(reference))
    return math.inf if mse == 0 else 10.0 * math.log10(peak * peak / mse)


def select_only(obj) -> None:
    import bpy

    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def as_looked_up(mat) -> None:
    """A coating material addressed as `ecoat lookup` addresses the data:
    tiles in place (Randomize Tiles off), point lookups (Filter Flakes off)
    and every image of the interpolation each sample (Stochastic Lookups
    off), for renders compared pixel by pixel with the C++ lookup."""
    mat.ecoat.randomize = False
    mat.ecoat.filter_lookups = False
    mat.ecoat.stochastic_lookups = False


def emission_only(script) -> None:
    """Turns the fitted closures off on a coating's Script node, so the
    shader's emission carries all of the data: what checks its own light
    integration (deterministic, so one sample suffices) against Cycles."""
    script.inputs["diffuse_albedo"].default_value = (0.0, 0.0, 0.0, 1.0)
    script.inputs["glossy_color"].default_value = (0.0, 0.0, 0.0, 1.0)
    script.inputs["coat_weight"].default_value = 0.0
