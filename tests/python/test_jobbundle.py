"""Farm job bundles, run for real: `python -m ecoat.batch --job-bundle` writes an
OpenJD template that `openjd check` accepts and `openjd run` (the reference
runtime, openjd-cli from PyPI) renders on this machine as a farm worker would.
Nothing of Blender, Cycles or OpenJD is mocked. Renders are 32x32 px, 1 sample."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import bpy
import pytest

import ecoat
from ecoat import outputs, packing, render

import scenes
from batchrun import coating_label, run_batch, signal_at, start_batch
from conftest import sha256

OPENJD = Path(sys.executable).with_name("openjd")
pytestmark = pytest.mark.skipif(not OPENJD.is_file(), reason="openjd-cli is not installed in .venv (./run setup)")


def openjd(*args: str) -> subprocess.CompletedProcess:
    # The workers' environment comes from the template (PYTHONPATH), not from the test.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([str(OPENJD), *args], capture_output=True, text=True, env=env, timeout=600, check=False)


def job_params(bundle: Path) -> str:
    """parameter_values.yaml (Deadline Cloud's list form; JSON is YAML) as openjd run's inline JSON."""
    values = json.loads((bundle / "parameter_values.yaml").read_text().split("\n", 1)[1])
    return json.dumps({p["name"]: p["value"] for p in values["parameterValues"]})


@pytest.fixture(scope="module")
def farm(tmp_path_factory, lambert_dataset, metallic_dataset) -> dict:
    """A job folder: a saved .blend (a coated plane, a camera 'Cam', a light),
    two coatings of one file name in two folders, a job of 2 coatings x 2
    frames in chunks of 2, exported as a bundle."""
    root = tmp_path_factory.mktemp("farm")
    for folder, dataset in (("a", lambert_dataset), ("b", metallic_dataset)):
        (root / folder).mkdir()
        shutil.copy(dataset, root / folder / "paint.exr")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types, "ECOAT_OT_assign_coating"):
        ecoat.register()
    scene = bpy.context.scene
    scenes.oblique_scene(scene, resolution=32, samples=1)
    scene.camera.name = "Cam"
    render.add_point_light(scene, "key", (0.8, 0.0, 1.4), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(root / "shot.blend"))
    job = {
        "blend": "shot.blend",
        "out": "renders",
        "coatings": ["a/paint.exr", "b/paint.exr"],
        "cameras": ["Cam"],
        "frames": "1-2",
        "samples": 1,
        "resolution": "32x32",
        "chunk": 2,
    }
    (root / "job.json").write_text(json.dumps(job))
    r = run_batch("--job", str(root / "job.json"), "--job-bundle", str(root / "bundle"))
    assert r.returncode == 0, r.stderr
    outputs = []
    for folder in ("a", "b"):
        label = coating_label(root / folder / "paint.exr")
        outputs += [root / "renders" / f"shot_{label}_Cam_{f:04d}.exr" for f in (1, 2)]
    return {
        "root": root,
        "bundle": root / "bundle",
        "cache": root / "bundle" / "packs",
        "outputs": outputs,
        "own": lambert_dataset,  # the .blend's own coating
    }


def manifests(cache: Path) -> dict[str, int]:
    return {p.parent.name: p.stat().st_mtime_ns for p in cache.glob(f"*/{packing.MANIFEST}")}


@pytest.mark.render
def test_openjd_packs_once_then_renders_every_coating_and_frame(farm):
    bundle, cache = farm["bundle"], farm["cache"]
    assert {p.name for p in bundle.iterdir()} >= {"template.yaml", "parameter_values.yaml", "asset_references.yaml"}
    check = openjd("check", str(bundle / "template.yaml"))
    assert check.returncode == 0 and "passes validation" in check.stdout, check.stdout + check.stderr
    assets = json.loads((bundle / "asset_references.yaml").read_text().split("\n", 1)[1])["assetReferences"]
    inputs = [str(farm["root"] / p) for p in ("shot.blend", "a/paint.exr", "b/paint.exr")] + [str(farm["own"])]
    assert sorted(assets["inputs"]["filenames"]) == sorted(inputs)
    assert str(farm["root"] / "renders") in assets["outputs"]["directories"]

    # The Pack step alone (a task a coating): each coating packed once. The
    # .blend's own coating is a/paint.exr's bytes under another name: the
    # same pack, packed by whichever task came first, found by the other.
    pack = openjd("run", str(bundle / "template.yaml"), "--job-param", job_params(bundle), "--step", "Pack")
    assert pack.returncode == 0, pack.stdout[-3000:]
    assert pack.stdout.count("batch: packed '") == 2, pack.stdout[-3000:]
    assert f"packed '{farm['root'] / 'b' / 'paint.exr'}'" in pack.stdout
    packed = manifests(cache)
    digests = {sha256(farm["root"] / f / "paint.exr") for f in ("a", "b")}  # the cache's folder names
    assert set(packed) == digests

    # The Render step alone: 4 EXR and 4 PNG, whole, named by coating, camera
    # and frame; no task packed (the cache's manifests untouched).
    run = openjd("run", str(bundle / "template.yaml"), "--job-param", job_params(bundle), "--step", "Render")
    assert run.returncode == 0, run.stdout[-3000:]
    assert "packed '" not in run.stdout
    assert manifests(cache) == packed
    names = sorted(p.name for p in (farm["root"] / "renders").iterdir())
    assert names == sorted([p.name for p in farm["outputs"]] + [p.with_suffix(".png").name for p in farm["outputs"]])
    for exr in farm["outputs"]:
        assert outputs.frame_problem(exr, exr.with_suffix(".png")) is None
    assert run.stdout.count(" rendered, 0 skipped, 0 failed") == 2  # two tasks (a chunk of 2 frames each)

    # The whole job again (a re-queued job: Pack, then Render): nothing packed,
    # nothing rendered, every output skipped, exit 0.
    stamps = [p.stat().st_mtime_ns for p in farm["outputs"]]
    again = openjd(
        *("run", str(bundle / "template.yaml"), "--job-param", job_params(bundle)),
        *("--step", "Render", "--run-dependencies"),
    )
    assert again.returncode == 0, again.stdout[-3000:]
    assert "packed '" not in again.stdout and again.stdout.count("is packed already") >= 2
    assert again.stdout.count("0 rendered, 2 skipped, 0 failed") == 2, again.stdout[-3000:]
    assert [p.stat().st_mtime_ns for p in farm["outputs"]] == stamps
    assert manifests(cache) == packed


def test_a_render_task_never_packs(farm, tmp_path):
    """With an empty cache a render task fails, saying the Pack step did not run."""
    r = run_batch(
        *("--blend", str(farm["root"] / "shot.blend"), "--out", str(tmp_path / "out"), "--frames", "1"),
        *("--coating", str(farm["root"] / "b" / "paint.exr"), "--require-packs", "--pack-cache", str(tmp_path / "c")),
    )
    assert r.returncode == 1, r.stderr
    assert "run the Pack step first" in r.stderr and "b/paint.exr" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()
    assert not list((tmp_path / "c").glob(f"*/{packing.MANIFEST}"))


def test_sigterm_on_a_render_task_leaves_nothing_that_looks_done(farm, tmp_path):
    out = tmp_path / "out"
    # The scene's own coating, 40 frames at 32 px and 16 samples: SIGTERM
    # comes while a frame renders.
    process = start_batch(
        "--blend", str(farm["root"] / "shot.blend"), "--out", str(out), "--frames", "1-40", "--samples", "16"
    )
    assert signal_at(process, "] shot_0001.exr in", signal.SIGTERM, delay=0.05)  # into the next frame's render
    rest, stderr = process.communicate(timeout=120)
    assert process.returncode == 143, (rest, stderr)
    assert "SIGTERM" in stderr
    # Every file named as an output reads back whole; nothing temporary is left.
    exrs = sorted(out.glob("*.exr"))
    assert 1 <= len(exrs) < 40
    for exr in exrs:
        assert outputs.frame_problem(exr, exr.with_suffix(".png")) is None, exr
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [p.name for p in exrs] + [p.with_suffix(".png").name for p in exrs]
    )


def test_a_job_naming_missing_files_is_refused_before_anything_is_written(farm, tmp_path):
    job = {
        "blend": str(farm["root"] / "shot.blend"),
        "out": str(tmp_path / "out"),
        "coatings": [str(farm["root"] / "a" / "paint.exr"), "/no/such/one.exr", "/no/such/two.exr"],
        "cameras": ["Cam", "Side", "Top"],
    }
    (tmp_path / "job.json").write_text(json.dumps(job))
    for extra in ([], ["--job-bundle", str(tmp_path / "bundle")]):
        r = run_batch("--job", str(tmp_path / "job.json"), *extra)
        assert r.returncode == 2, r.stderr
        for name in ("dataset '/no/such/one.exr'", "dataset '/no/such/two.exr'", "camera 'Side'", "camera 'Top'"):
            assert name in r.stderr
        assert "Traceback" not in r.stderr
        assert not (tmp_path / "out").exists() and not (tmp_path / "bundle").exists()
    (tmp_path / "job.json").write_text(json.dumps(dict(job, blend="/no/such.blend", coatings=[], cameras=[])))
    r = run_batch("--job", str(tmp_path / "job.json"), "--job-bundle", str(tmp_path / "bundle"))
    assert r.returncode == 2 and ".blend '/no/such.blend'" in r.stderr
    assert not (tmp_path / "bundle").exists()


def test_a_folder_ecoat_did_not_write_is_never_overwritten(farm, tmp_path):
    theirs = tmp_path / "bundle"
    theirs.mkdir()
    (theirs / "template.yaml").write_text("someone else's\n")
    job = farm["root"] / "job.json"
    r = run_batch("--job", str(job), "--job-bundle", str(theirs))
    assert r.returncode == 2 and "was not written by ecoat" in r.stderr, r.stderr
    assert (theirs / "template.yaml").read_text() == "someone else's\n"
    assert sorted(p.name for p in theirs.iterdir()) == ["template.yaml"]
    # ecoat's own bundle is written again in place.
    assert run_batch("--job", str(job), "--job-bundle", str(farm["bundle"])).returncode == 0


def test_a_failing_frame_is_named_and_the_others_still_render(farm, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "shot_0001.exr").mkdir()  # frame 1 cannot be written: a folder holds its name
    r = run_batch("--blend", str(farm["root"] / "shot.blend"), "--out", str(out), "--frames", "1-2")
    assert r.returncode == 1, r.stderr
    assert "frame 1:" in r.stderr and "Is a directory" in r.stderr, r.stderr
    assert outputs.frame_problem(out / "shot_0002.exr", out / "shot_0002.png") is None
    assert "1 rendered, 0 skipped, 1 failed" in r.stdout


def test_the_export_operator_writes_a_bundle_openjd_accepts(farm, tmp_path):
    """Export Farm Job... in this process, on the saved shot: the same bundle
    as the batch's, validated by openjd check; refusals are operator reports."""
    bpy.ops.wm.open_mainfile(filepath=str(farm["root"] / "shot.blend"))
    coatings = [str(farm["root"] / f / "paint.exr") for f in ("a", "b")]
    bundle = tmp_path / "bundle"
    ret = bpy.ops.ecoat.export_farm_job(
        directory=str(bundle),
        coatings=";".join(coatings),
        cameras="Cam",
        frames="1-5",
        chunk=2,
        out=str(tmp_path / "r"),
    )
    assert ret == {"FINISHED"}
    check = openjd("check", str(bundle / "template.yaml"))
    assert check.returncode == 0, check.stdout + check.stderr
    template = json.loads((bundle / "template.yaml").read_text().split("\n", 1)[1])
    render_step = next(s for s in template["steps"] if s["name"] == "Render")
    params = {p["name"]: p["range"] for p in render_step["parameterSpace"]["taskParameterDefinitions"]}
    assert params == {"Coating": coatings, "Camera": ["Cam"], "Frames": ["1-2", "3-4", "5"]}
    assert render_step["dependencies"] == [{"dependsOn": "Pack"}]
    # A missing camera and dataset: one report naming both, nothing written.
    with pytest.raises(RuntimeError, match=r"dataset '/no/such\.exr'.*camera 'Side'"):
        bpy.ops.ecoat.export_farm_job(directory=str(tmp_path / "b2"), coatings="/no/such.exr", cameras="Side")
    assert not (tmp_path / "b2").exists()
    # A folder someone else wrote: refused, untouched.
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("mine")
    with pytest.raises(RuntimeError, match="not written by ecoat"):
        bpy.ops.ecoat.export_farm_job(directory=str(tmp_path / "theirs"), coatings=coatings[0])
    assert [p.name for p in (tmp_path / "theirs").iterdir()] == ["notes.txt"]


def test_templates_for_python_and_blender_workers_are_valid_openjd():
    """Both runners' templates pass openjd-model's validation; chunks keep
    gaps and order (a turntable's or a list's frames)."""
    from ecoat import jobbundle

    assert jobbundle.chunks([1, 2, 3, 4, 5], 2) == ["1-2", "3-4", "5"]
    assert jobbundle.chunks([1, 2, 3, 7, 9, 10], 4) == ["1-3,7", "9-10"]
    job = {"blend": "/s/shot.blend", "out": "/s/out", "coatings": ["/d/a.exr"], "turntable": 8, "turn": "object:Car"}
    for runner in ("python", "blender"):
        doc = jobbundle.template(job, list(range(1, 9)), runner)
        assert jobbundle.validate(doc) is None, (runner, jobbundle.validate(doc))
        args = doc["steps"][1]["script"]["actions"]["onRun"]["args"]
        assert "--require-packs" in args and args[args.index("--turntable") + 1] == "8"
    with pytest.raises(jobbundle.BundleError, match="cannot go into a job template"):
        jobbundle.template(dict(job, objects=["{{Param.X}}"]), [1], "python")
