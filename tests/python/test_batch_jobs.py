"""Batch overrides and jobs: a coating override keeps the shot's settings,
outputs carry the coating's name, --overwrite, turntables in job files, and
job paths relative to the job file."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import pytest

from ecoat import batch, render

import scenes
from batchrun import run_batch
from conftest import read_exr


@pytest.fixture
def shot(scene, tmp_path, lambert_dataset) -> Path:
    """A saved shot whose coating has settings of its own: randomized tiles,
    an exposure of +1 stop, a tint, 7 tiles per UV unit."""
    scenes.oblique_scene(scene, resolution=16, samples=1)
    render.add_point_light(scene, "key", (0.8, 0.0, 1.4), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=7.0) == {"FINISHED"}
    mat = bpy.context.active_object.active_material
    mat.ecoat.randomize, mat.ecoat.exposure, mat.ecoat.tint = True, 1.0, (1.0, 0.5, 0.25)
    path = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _coating_settings(blend: Path, dataset: Path) -> dict:
    """Reassigns in this process as the batch does, and reads the result back."""
    from ecoat import batch

    bpy.ops.wm.open_mainfile(filepath=str(blend))
    batch.assign_coating(str(dataset), [])
    mat = bpy.data.objects["Plane"].active_material
    return {"dataset": Path(mat.ecoat.dataset).name, **{k: getattr(mat.ecoat, k) for k in batch.SHOT_SETTINGS}}


def test_a_coating_override_keeps_the_shots_settings(shot, metallic_dataset):
    got = _coating_settings(shot, metallic_dataset)
    assert got["dataset"] == metallic_dataset.name
    assert got["randomize"] and got["exposure"] == pytest.approx(1.0)
    assert tuple(got["tint"]) == pytest.approx((1.0, 0.5, 0.25))
    assert got["tiles_per_uv"] == pytest.approx(7.0) and got["mapping"] == "UV"


def test_outputs_carry_the_coating_and_overwrite_renders_again(shot, tmp_path, lambert_dataset, metallic_dataset):
    out = tmp_path / "out"
    for dataset in (lambert_dataset, metallic_dataset):
        r = run_batch("--blend", str(shot), "--out", str(out), "--frames", "1", "--coating", str(dataset))
        assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.glob("*.exr"))
    metallic = f"shot_{batch.coating_label(str(metallic_dataset))}_0001.exr"
    assert names == sorted([f"shot_{batch.coating_label(str(lambert_dataset))}_0001.exr", metallic]), names
    stamp = (out / metallic).stat().st_mtime_ns
    args = ("--blend", str(shot), "--out", str(out), "--frames", "1", "--coating", str(metallic_dataset))
    assert "skipped" in run_batch(*args).stdout
    r = run_batch(*args, "--overwrite")
    assert r.returncode == 0 and "1 rendered" in r.stdout
    assert (out / metallic).stat().st_mtime_ns != stamp


def test_a_job_file_turns_a_turntable_with_paths_relative_to_it(shot, tmp_path, metallic_dataset):
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    (jobs / "data").mkdir()
    (jobs / "data" / "paint.exr").write_bytes(metallic_dataset.read_bytes())
    (jobs / "shot.blend").write_bytes(shot.read_bytes())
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
    label = batch.coating_label(str(jobs / "data" / "paint.exr"))
    assert [p.name for p in frames] == [f"shot_{label}_{f:04d}.exr" for f in (1, 2, 3, 4)]
    first, half = read_exr(frames[0]), read_exr(frames[2])
    assert abs(first.mean() - half.mean()) > 1e-4 or (first != half).any(), "the light did not turn"
    bad = dict(job, turntable=1)
    (jobs / "bad.json").write_text(json.dumps(bad))
    r = run_batch("--job", str(jobs / "bad.json"))
    assert r.returncode == 2 and "turntable" in r.stderr
