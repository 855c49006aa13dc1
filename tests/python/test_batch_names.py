"""The names the batch writes its frames under, on disk: each coating's
name carries its dataset's digest (coatings of one file name are told apart),
no camera's name leaves --out, and a job that would write one output twice is
refused before anything is rendered."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import bpy
import pytest

import scenes
from batchrun import coating_label, run_batch
from conftest import read_exr


@pytest.fixture
def blend(scene, tmp_path, lambert_dataset) -> Path:
    """The coated shot with its camera named 'Cam', and a second camera named to escape --out."""
    scenes.coated_shot(scene, lambert_dataset)
    scene.camera.name = "Cam"
    escape = bpy.data.objects.new("../../escaped", scene.camera.data)
    escape.matrix_world = scene.camera.matrix_world
    scene.collection.objects.link(escape)
    return scenes.save_blend(tmp_path / "scene.blend")


def test_outputs_carry_the_coatings_name_and_digest(blend, tmp_path, lambert_dataset, metallic_dataset):
    out = tmp_path / "out"
    for dataset in (lambert_dataset, metallic_dataset):
        r = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1", "--coating", str(dataset))
        assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.glob("*.exr"))
    expected = sorted(f"scene_{coating_label(d)}_0001.exr" for d in (lambert_dataset, metallic_dataset))
    assert names == expected, names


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
