"""Batch renders through `python -m ecoat.batch`, in a process of their own."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import pytest

from ecoat import batch, render

import scenes
from batchrun import run_batch
from conftest import psnr, read_exr


@pytest.fixture
def blend(scene, tmp_path, lambert_dataset) -> Path:
    """A saved scene: a coated plane under a light that moves from frame 1 to 3."""
    scenes.oblique_scene(scene, resolution=16, samples=1)
    light = render.add_point_light(scene, "key", (0.8, 0.0, 1.4), 50.0)
    for frame, x in ((1, 0.8), (3, -0.8)):
        light.location.x = x
        light.keyframe_insert("location", index=0, frame=frame)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_frames_render_resume_and_differ(blend, tmp_path):
    out = tmp_path / "out"
    r = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-3")
    assert r.returncode == 0, r.stderr
    exrs = sorted(out.glob("*.exr"))
    assert [p.name for p in exrs] == [f"scene_{f:04d}.exr" for f in (1, 2, 3)]
    assert all(p.with_suffix(".png").is_file() for p in exrs)
    assert "[3/3]" in r.stdout
    first, last = read_exr(exrs[0]), read_exr(exrs[2])
    assert psnr(last, first) < 30.0  # the keyframed light moved
    # Frames after the first keep Cycles' scene (Persistent Data); frame 3
    # rendered alone, in a fresh scene, is the same image.
    alone = run_batch("--blend", str(blend), "--out", str(tmp_path / "alone"), "--frames", "3")
    assert alone.returncode == 0, alone.stderr
    assert psnr(read_exr(tmp_path / "alone" / "scene_0003.exr"), last) >= 60.0
    stamps = [p.stat().st_mtime_ns for p in exrs]
    again = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-3")
    assert again.returncode == 0 and again.stdout.count("skipped") == 4  # 3 frames and the summary
    assert [p.stat().st_mtime_ns for p in exrs] == stamps


def test_turntable_turns_the_light_a_full_circle(blend, tmp_path):
    out = tmp_path / "turn"
    r = run_batch("--blend", str(blend), "--out", str(out), "--turntable", "4", "--turn", "light:key")
    assert r.returncode == 0, r.stderr
    exrs = sorted(out.glob("*.exr"))
    assert len(exrs) == 4
    images = [read_exr(p) for p in exrs]
    assert psnr(images[1], images[0]) < 30.0  # a quarter turn later


def test_job_renders_every_coating_and_frame(blend, tmp_path, lambert_dataset, metallic_dataset):
    job = tmp_path / "job.json"
    out = tmp_path / "job"
    coatings = [str(lambert_dataset), str(metallic_dataset)]
    job.write_text(
        json.dumps({"blend": str(blend), "out": str(out), "frames": "1-2", "objects": ["Plane"], "coatings": coatings})
    )
    r = run_batch("--job", str(job))
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.glob("*.exr"))
    labels = [batch.coating_label(c) for c in coatings]
    assert names == sorted(f"scene_{c}_{f:04d}.exr" for c in labels for f in (1, 2))
    assert psnr(read_exr(out / f"scene_{labels[1]}_0001.exr"), read_exr(out / f"scene_{labels[0]}_0001.exr")) < 30.0


def test_override_by_material(blend, tmp_path, metallic_dataset):
    out = tmp_path / "by-material"
    common = ("--blend", str(blend), "--out", str(out), "--frames", "1")
    r = run_batch(*common, "--coating", str(metallic_dataset), "--materials", "ecoat: lambert")
    assert r.returncode == 0, r.stderr
    plain = tmp_path / "plain"
    assert run_batch("--blend", str(blend), "--out", str(plain), "--frames", "1").returncode == 0
    assert psnr(read_exr(next(out.glob("*.exr"))), read_exr(next(plain.glob("*.exr")))) < 30.0
    bad = run_batch("--blend", str(blend), "--out", str(out), "--coating", str(metallic_dataset), "--materials", "nope")
    assert bad.returncode == 2 and "no material named nope" in bad.stderr


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["--out", "x", "--blend", "/no/such.blend"], 2, "missing: .blend '/no/such.blend'"),
        (["--out", "x", "--frames", "3-1"], 2, "--frames"),
        (["--out", "x", "--turntable", "4"], 2, "go together"),
        (["--frames", "1"], 2, "--out is required"),
    ],
)
def test_bad_options_exit_non_zero(tmp_path, args, code, message):
    r = run_batch(*args)
    assert r.returncode == code, (r.stdout, r.stderr)
    assert message in r.stderr
