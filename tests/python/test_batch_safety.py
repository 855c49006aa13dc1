"""The batch refuses bad job files, stops cleanly on Ctrl-C and counts a frame
as done only when its files read back whole."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import pytest

from ecoat import batch, render

import scenes
from batchrun import run_batch, signal_at, start_batch


@pytest.fixture
def blend(scene, tmp_path, lambert_dataset) -> Path:
    """A saved scene of a coated plane, 16 px, 1 sample: frames render in a fraction of a second."""
    scenes.oblique_scene(scene, resolution=16, samples=1)
    render.add_point_light(scene, "key", (0.8, 0.0, 1.4), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.mark.parametrize(
    ("job", "message"),
    [
        ({"samples": "abc"}, "'samples' must be Cycles samples"),
        ({"samples": -5}, "--samples: expected a whole number from 1"),
        ({"samples": True}, "'samples' must be"),
        ({"frames": "1-1000000000"}, "more than the 100000"),
        ({"frames": [1, 2]}, "'frames' must be"),
        ({"objects": "Plane"}, "'objects' must be a list"),
        ({"coatings": "utp.exr"}, "'coatings' must be a list"),
        ({"cameras": ["Front", 3]}, "non-empty strings"),
        ({"resolution": "0x10"}, "--resolution"),
        ({"out": 5}, "'out' must be"),
    ],
)
def test_a_bad_job_file_is_refused_before_anything_runs(tmp_path, job, message):
    path = tmp_path / "job.json"
    path.write_text(json.dumps({"out": str(tmp_path / "out"), "blend": "/no/such.blend", **job}))
    r = run_batch("--job", str(path))
    # Exit 2 (a wrong option), the fault named, no traceback; the (missing) blend never opened.
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr and str(path) in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--samples", "abc"], "--samples"),
        (["--samples", "-5"], "--samples: expected a whole number"),
        (["--frames", "1-1000000000"], "more than the 100000"),
        (["--turntable", "1000000000", "--turn", "light:key"], "--turntable"),
    ],
)
def test_bad_options_exit_2(tmp_path, args, message):
    r = run_batch("--out", str(tmp_path / "out"), *args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr


def test_a_broken_frame_is_rendered_again(blend, tmp_path):
    out = tmp_path / "out"
    assert run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-2").returncode == 0
    exr1, png2 = out / "scene_0001.exr", out / "scene_0002.png"
    assert batch.frame_problem(exr1, exr1.with_suffix(".png")) is None
    # A truncated EXR and an empty PNG (what a full disk left) are not "done".
    exr1.write_bytes(exr1.read_bytes()[: exr1.stat().st_size // 2])
    png2.write_bytes(b"")
    assert "truncated" in batch.exr_problem(exr1)
    assert batch.png_problem(png2) == "empty"
    r = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-2")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("rendering the frame again") == 2
    for frame in (1, 2):
        exr = out / f"scene_{frame:04d}.exr"
        assert batch.frame_problem(exr, exr.with_suffix(".png")) is None
    assert not list(out.glob(".partial-*"))


def test_ctrl_c_stops_after_the_current_frame(blend, tmp_path):
    out = tmp_path / "out"
    process = start_batch("--blend", str(blend), "--out", str(out), "--frames", "1-40")
    assert signal_at(process, "] scene_")
    seen = 1
    rest, stderr = process.communicate(timeout=300)
    assert process.returncode == 130, (rest, stderr)
    assert "Ctrl-C" in stderr
    # The frame being rendered when the signal came is finished, no more; each
    # one written reads back whole and nothing temporary is left.
    frames = sorted(out.glob("scene_*.exr"))
    assert seen <= len(frames) <= seen + 1
    for exr in frames:
        assert batch.frame_problem(exr, exr.with_suffix(".png")) is None
    assert not list(out.glob(".partial-*"))
