"""The batch's outputs and turntables, and the batch from the installed extension:
coatings of one file name told apart, names that cannot leave --out, a job that
would write one output twice refused, a turntable that turns in place at a
constant speed, a second Ctrl-C that stops at once."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import bpy
import pytest

from ecoat import batch, render

import scenes
from batchrun import run_batch, start_batch
from conftest import ECOAT, ROOT, read_exr


@pytest.fixture
def blend(scene, tmp_path, lambert_dataset) -> Path:
    """A coated plane, 16 px, 1 sample, and a second camera named to escape --out."""
    scenes.oblique_scene(scene, resolution=16, samples=1)
    scene.camera.name = "Cam"
    render.add_point_light(scene, "key", (0.8, 0.0, 1.4), 50.0)
    escape = bpy.data.objects.new("../../escaped", scene.camera.data)
    escape.matrix_world = scene.camera.matrix_world
    scene.collection.objects.link(escape)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_coatings_of_one_file_name_do_not_collide(blend, tmp_path, lambert_dataset, metallic_dataset):
    for folder, dataset in (("a", lambert_dataset), ("b", metallic_dataset)):
        (tmp_path / folder).mkdir()
        shutil.copy(dataset, tmp_path / folder / "paint.exr")
    job = {"blend": str(blend), "out": "out", "coatings": ["a/paint.exr", "b/paint.exr"], "frames": "1"}
    (tmp_path / "job.json").write_text(json.dumps(job))
    r = run_batch("--job", str(tmp_path / "job.json"))
    assert r.returncode == 0, r.stderr
    exrs = sorted((tmp_path / "out").glob("*.exr"))
    assert len(exrs) == 2, [p.name for p in exrs]  # before: one name, the second coating skipped
    assert all(p.name.startswith("scene_paint-") for p in exrs)
    assert (read_exr(exrs[0]) != read_exr(exrs[1])).any()


def test_no_name_writes_outside_out(blend, tmp_path):
    out = tmp_path / "deep" / "out"
    r = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1", "--camera", "../../escaped")
    assert r.returncode == 0, r.stderr
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file() and p.suffix != ".blend")
    assert written == [Path("deep/out/scene_escaped_0001.exr"), Path("deep/out/scene_escaped_0001.png")], written
    assert batch.safe_name("../a/b") == "a_b" and batch.safe_name("..") == "_"


@pytest.mark.parametrize(
    ("job", "twice"),
    [
        ({"cameras": ["Cam", "Cam"], "frames": "1"}, "scene_Cam_0001.exr"),
        ({"frames": "1,2,1"}, "scene_0001.exr"),
    ],
)
def test_a_job_writing_one_output_twice_is_refused(blend, tmp_path, job, twice):
    (tmp_path / "job.json").write_text(json.dumps({"blend": str(blend), "out": str(tmp_path / "out"), **job}))
    r = run_batch("--job", str(tmp_path / "job.json"))
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "written twice" in r.stderr and twice in r.stderr
    assert not (tmp_path / "out").exists()


def test_a_turntable_turns_in_place_at_a_constant_speed(scene):
    """An object off the origin at z = 0.6: 3 frames turn it 0, 120 and 240
    degrees about the vertical through its origin; it never moves."""
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(1.0, 2.0, 0.6))
    cube = bpy.context.active_object
    cube.name = "Car"
    frames = batch.add_turntable(scene, "object:Car", 3)
    assert frames == [scene.frame_start + k for k in range(3)]
    for k, frame in enumerate(frames):
        scene.frame_set(frame)
        world = cube.matrix_world
        assert tuple(world.translation) == pytest.approx((1.0, 2.0, 0.6), abs=1e-6)  # before: z 1.2
        x_axis = world.to_3x3().col[0]
        angle = math.degrees(math.atan2(x_axis.y, x_axis.x)) % 360.0
        assert angle == pytest.approx(120.0 * k, abs=1e-3), (frame, angle)  # before: 0 / 93.3 / -93.3
        assert world.to_3x3().col[2].z == pytest.approx(1.0, abs=1e-6)  # about the vertical only


def test_a_second_ctrl_c_stops_at_once(scene, tmp_path, lambert_dataset):
    """Frames long enough (96 px, 64 samples) that 'at once' and 'after the
    frame' differ: the second SIGINT, sent while a frame renders, ends the
    process within a second; nothing temporary is left."""
    scenes.oblique_scene(scene, resolution=96, samples=64)
    render.add_point_light(scene, "key", (0.8, 0.0, 1.4), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "slow.blend"))
    out = tmp_path / "out"
    process = start_batch("--blend", str(tmp_path / "slow.blend"), "--out", str(out), "--frames", "1-10")
    for line in process.stdout:
        if "] slow_0001.exr in" in line:
            frame_time = float(line.rsplit(" in ", 1)[1].split()[0])
            break
    time.sleep(0.2)  # frame 2 is rendering
    process.send_signal(signal.SIGINT)
    time.sleep(0.2)
    sent = time.perf_counter()
    process.send_signal(signal.SIGINT)
    rest, stderr = process.communicate(timeout=120)
    stopped = time.perf_counter() - sent
    assert process.returncode == 130, (rest, stderr)
    assert "second Ctrl-C" in stderr, stderr
    assert frame_time > 1.5, f"frames of {frame_time} s are too short to tell 'at once' from 'after the frame'"
    assert stopped < 1.0, f"{stopped:.2f} s after the second Ctrl-C (a frame takes {frame_time} s)"
    assert sorted(p.name for p in out.iterdir()) == ["slow_0001.exr", "slow_0001.png"]


INSTALLED_BATCH = r"""
import importlib, json, runpy, sys
from pathlib import Path
import bpy

zip_path, dataset, work = sys.argv[1], sys.argv[2], Path(sys.argv[3])
found = {"ecoat_importable": importlib.util.find_spec("ecoat") is not None}
found["install"] = sorted(bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                                  enable_on_install=True))
render = importlib.import_module("bl_ext.user_default.ecoat.render")
scene = bpy.context.scene
for obj in list(scene.objects):
    bpy.data.objects.remove(obj)
render.configure_cycles(scene, (16, 16), 1)
render.black_world(scene)
bpy.ops.mesh.primitive_plane_add(size=2.0)
render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=1.6)
render.add_point_light(scene, "key", (0.6, -0.4, 2.5), 300.0)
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
    from test_extension import fresh_env, package

    source = tmp_path / "src" / "ecoat"
    shutil.copytree(ROOT / "addon" / "ecoat", source, ignore=shutil.ignore_patterns("__pycache__"))
    zip_path = package.build_zip(source, tmp_path / "dist", package.this_platform())
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir()
    work.mkdir()
    (home / "script.py").write_text(INSTALLED_BATCH)
    # The Python part alone: the native part from the build (ECOAT_BIN, ECOAT_OSL_DIR).
    env = dict(fresh_env(home), ECOAT_BIN=str(ECOAT), ECOAT_OSL_DIR=str(ROOT / "osl"))
    r = subprocess.run(
        [sys.executable, "-I", str(home / "script.py"), str(zip_path), str(lambert_dataset), str(work)],
        cwd=home,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    lines = [line for line in r.stdout.splitlines() if line.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout[-3000:] + r.stderr[-3000:]
    found = json.loads(lines[-1].removeprefix("RESULT "))
    assert not found["ecoat_importable"] and found["install"] == ["FINISHED"] and found["assign"] == ["FINISHED"]
    assert found["module"] == 0 and found["script"] == 0, r.stderr[-3000:]
    assert Path(found["script_file"]).is_relative_to(home / "blender" / "extensions" / "user_default" / "ecoat")
    assert found["outputs"] == ["a/shot_0001.exr", "b/shot_0001.exr"]


def test_temporaries_a_killed_run_left_are_removed(blend, tmp_path):
    """A run killed by SIGKILL leaves .partial-<pid>-<output>; the next run
    that renders that frame removes it, and keeps a running process's."""
    out = tmp_path / "out"
    out.mkdir()
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = out / f".partial-{gone.stdout.strip()}-scene_0001.exr"
    alive = out / f".partial-{os.getpid()}-scene_0001.exr"  # this test's process: running
    dead.write_bytes(b"half a frame")
    alive.write_bytes(b"half a frame")
    r = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1")
    assert r.returncode == 0, r.stderr
    assert not dead.exists() and alive.exists()
    assert batch.frame_problem(out / "scene_0001.exr", out / "scene_0001.png") is None
