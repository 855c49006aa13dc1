"""What the batch renders, through `python -m ecoat.batch` in a process of its
own: frames follow the scene's animation and a frame of a chunk is the frame
rendered alone, turntables turn, a job renders every coating x frame, a
coating override (by material, from a job file with paths relative to it)
renders the new coating. Images are compared by PSNR: < 30 dB is "differs",
>= 60 dB "the same image"."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import scenes
from batchrun import coating_label, run_batch
from conftest import psnr, read_exr


@pytest.fixture
def blend(scene, tmp_path, lambert_dataset) -> Path:
    """The coated shot under a light that moves from frame 1 to 3."""
    light = scenes.coated_shot(scene, lambert_dataset)
    for frame, x in ((1, 0.8), (3, -0.8)):
        light.location.x = x
        light.keyframe_insert("location", index=0, frame=frame)
    return scenes.save_blend(tmp_path / "scene.blend")


def test_frames_follow_the_animation_and_match_a_frame_rendered_alone(blend, tmp_path):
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
    coatings = [lambert_dataset, metallic_dataset]
    spec = {"blend": str(blend), "out": str(out), "frames": "1-2", "objects": ["Plane"]}
    job.write_text(json.dumps({**spec, "coatings": [str(c) for c in coatings]}))
    r = run_batch("--job", str(job))
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.glob("*.exr"))
    labels = [coating_label(c) for c in coatings]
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


def test_a_job_file_turns_a_turntable_with_paths_relative_to_it(scene, tmp_path, lambert_dataset, metallic_dataset):
    jobs = tmp_path / "jobs"
    (jobs / "data").mkdir(parents=True)
    (jobs / "data" / "paint.exr").write_bytes(metallic_dataset.read_bytes())
    scenes.coated_shot(scene, lambert_dataset, tiles_per_uv=7.0)
    scenes.save_blend(jobs / "shot.blend")
    job = {
        "blend": "shot.blend",
        "out": "renders",
        "coatings": ["data/paint.exr"],
        "turntable": 4,
        "turn": "light:key",
        "samples": 1,
    }
    (jobs / "turn.json").write_text(json.dumps(job))
    r = run_batch("--job", "jobs/turn.json", cwd=tmp_path)  # relative to the job, not to the working folder
    assert r.returncode == 0, r.stderr
    frames = sorted((jobs / "renders").glob("*.exr"))
    label = coating_label(jobs / "data" / "paint.exr")
    assert [p.name for p in frames] == [f"shot_{label}_{f:04d}.exr" for f in (1, 2, 3, 4)]
    first, half = read_exr(frames[0]), read_exr(frames[2])
    assert abs(first.mean() - half.mean()) > 1e-4 or (first != half).any(), "the light did not turn"
