"""The batch's job before Blender is involved (batch_job.py and outputs.py, no
bpy): frames, job files, output names, whole-frame checks, and the command
line's refusals of what no run could do (exit 2, the fault named, no
traceback, nothing written). Nothing here renders."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from ecoat import batch_job, outputs
from ecoat.batch_job import OptionError

from batchrun import batch_env, coating_label, run_batch
from conftest import ROOT, dead_pid, run_ecoat


def test_the_core_and_the_command_lines_refusals_need_no_bpy():
    """The job's modules import no bpy, and a wrong option is refused before
    Blender is loaded (it costs no .blend's load)."""
    probe = (
        "import sys\n"
        "from ecoat import batch, batch_job, outputs\n"
        "code = batch.main(['--frames', '1'])\n"
        "print(code, 'bpy' in sys.modules)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=batch_env(), check=False, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["2", "False"], r.stdout + r.stderr
    assert "--out is required" in r.stderr


def test_frames_are_read_as_numbers_ranges_and_lists():
    assert batch_job.parse_frames("3, 5-7, 47") == [3, 5, 6, 7, 47]
    assert batch_job.parse_frames(4) == [4]
    assert batch_job.parse_frames(None, 12) == [12]  # none given: the scene's current frame
    for bad in ("3-1", "a", "1,,2", True, [1, 2]):
        with pytest.raises(OptionError, match="--frames: expected N, A-B"):
            batch_job.parse_frames(bad)
    with pytest.raises(OptionError, match="is 1000000000 frames, more than the 100000"):
        batch_job.parse_frames("1-1000000000")


def test_a_turntable_renders_its_own_frames_and_some_of_them_on_request():
    job = {"turntable": 4, "turn": "light:key"}
    assert batch_job.job_frames(job, 10, 99) == [10, 11, 12, 13]  # from the scene's first frame
    assert batch_job.job_frames(job, 10, 99, "11,13") == [11, 13]  # a farm chunk
    with pytest.raises(OptionError, match=r"\[20\] are not frames of the 4-frame turntable"):
        batch_job.job_frames(job, 10, 99, "12,20")
    assert batch_job.job_frames({"frames": "2-3"}, 10, 99) == [2, 3]
    assert batch_job.job_frames({}, 10, 99) == [99]


def test_a_jobs_paths_are_relative_to_the_job_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "jobs").mkdir()
    job = {"blend": "shot.blend", "out": "renders", "coatings": ["data/paint.exr", "/abs/other.exr"]}
    (tmp_path / "jobs" / "turn.json").write_text(json.dumps(job))
    resolved = batch_job.read_job("jobs/turn.json")
    jobs = (tmp_path / "jobs").resolve()
    assert resolved["blend"] == str(jobs / "shot.blend") and resolved["out"] == str(jobs / "renders")
    assert resolved["coatings"] == [str(jobs / "data" / "paint.exr"), "/abs/other.exr"]


def test_every_fault_of_a_job_is_named_in_one_message():
    with pytest.raises(OptionError) as e:
        batch_job.check_job({"samples": "abc", "cameras": "Front", "turntable": 4}, "j.json")
    message = str(e.value)
    assert message.startswith("job 'j.json': ")
    for fault in ("'out' is required", "'samples' must be", "'cameras' must be a list", "'turntable' and 'turn'"):
        assert fault in message, message
    with pytest.raises(OptionError, match=r"unknown keys \['frame'\]"):
        batch_job.check_job({"out": "x", "frame": 3}, "j.json")


def test_names_keep_to_safe_characters_and_stay_inside_out(tmp_path, lambert_dataset):
    assert batch_job.safe_name("../a/b") == "a_b" and batch_job.safe_name("..") == "_"
    assert batch_job.safe_name(".hidden  cam") == "hidden_cam"
    assert batch_job.output_stem("/x/my shot.blend", None, "../../Cam") == "my_shot_Cam"
    assert batch_job.output_stem(None, None, None) == "render"
    stem = batch_job.output_stem("/x/scene.blend", str(lambert_dataset), "Close")
    assert stem == f"scene_{coating_label(lambert_dataset)}_Close"
    exr, png = batch_job.frame_outputs(tmp_path, stem, 7)
    assert (exr.name, png.name) == (f"{stem}_0007.exr", f"{stem}_0007.png")
    assert exr.parent == tmp_path


def test_a_plan_writing_one_output_twice_is_refused_naming_it(tmp_path):
    batch_job.check_outputs([("a", 1), ("a", 2), ("b", 1)], tmp_path)
    with pytest.raises(OptionError, match="written twice: a_0001.exr, b_0002.exr"):
        batch_job.check_outputs([("a", 1), ("b", 2), ("a", 1), ("b", 2), ("a", 1)], tmp_path)


def test_a_frame_is_done_only_when_its_png_reads_back_whole(tmp_path):
    """A PNG another program wrote (the README's picture), whole, cut short
    and with one byte of its image data changed."""
    picture = (ROOT / "docs" / "images" / "product-shot.png").read_bytes()
    whole, short, flipped = (tmp_path / f"{n}.png" for n in ("whole", "short", "flipped"))
    whole.write_bytes(picture)
    short.write_bytes(picture[: len(picture) // 2])
    middle = len(picture) // 2
    flipped.write_bytes(picture[:middle] + bytes([picture[middle] ^ 0xFF]) + picture[middle + 1 :])
    assert outputs.png_problem(whole) is None
    assert outputs.png_problem(short) == "truncated"
    assert outputs.png_problem(flipped) == "chunk IDAT is corrupt"
    (tmp_path / "empty.png").write_bytes(b"")
    assert outputs.png_problem(tmp_path / "empty.png") == "empty"
    assert outputs.exr_problem(whole) == "not an OpenEXR file"
    assert outputs.frame_problem(tmp_path / "none.exr", whole) == "'none.exr' is missing"


def test_a_temporary_is_this_processs_own_and_a_dead_ones_is_removed(tmp_path):
    target = tmp_path / "scene_0001.exr"
    mine = outputs.partial_path(target)
    assert mine.parent == tmp_path and mine.name.startswith(f".scene_0001.exr.ecoat-{os.getpid()}-")
    assert outputs.partial_path(target) == mine  # one name a process: written once, never nested
    gone = dead_pid()
    dead = tmp_path / outputs.temporary_name("scene_0001.exr", pid=gone)
    other = tmp_path / outputs.temporary_name("scene_0002.exr", pid=gone)  # another output's
    # A stranger's look-alike: the same shape, a check that does not hold.
    good = outputs.temporary_name("scene_0001.exr", pid=gone, random="abcd")
    lookalike = tmp_path / (good[:-4] + ("zzzz" if not good.endswith("zzzz") else "yyyy"))
    for path in (mine, dead, other, lookalike):
        path.write_bytes(b"half a frame")
    outputs.remove_stale_partials([target])
    assert mine.exists() and not dead.exists() and other.exists() and lookalike.exists()
    assert list(outputs.own_partials(tmp_path)) == [mine]


def test_a_temporary_whose_pid_was_reused_is_stale_and_a_live_writers_is_not(tmp_path):
    """A pid taken again by a process that started after the temporary was
    last written (a reboot, a wrapped pid counter) is not its writer: the
    temporary is removed. A process older than the temporary may be its
    writer: kept. atomic_file.cpp judges the same way."""
    target = tmp_path / "scene_0001.exr"
    later = subprocess.Popen(["sleep", "30"])
    try:
        reused = tmp_path / outputs.temporary_name(target.name, pid=later.pid)
        reused.write_bytes(b"half a frame")
        os.utime(reused, (time.time() - 60, time.time() - 60))  # written before `later` started
        writing = tmp_path / outputs.temporary_name("scene_0002.exr", pid=later.pid)
        writing.write_bytes(b"being written")  # written now, by a process 0 s old: maybe its own
        os.utime(writing, (time.time() + 5, time.time() + 5))
        assert outputs.is_stale(reused) and not outputs.is_stale(writing)
        outputs.remove_stale_partials([target, tmp_path / "scene_0002.exr"])
        assert not reused.exists() and writing.exists()
    finally:
        later.kill()
        later.wait()


def test_the_add_on_and_the_command_line_name_temporaries_alike(tmp_path):
    """One naming for every writer (plugin/src/core/atomic_file.cpp, outputs.py):
    a temporary the add-on's writer left when killed is removed by the
    command line's next writer of that file, and the command line's own are
    told apart from strangers' by the add-on."""
    target = tmp_path / "paint.exr"
    stale = tmp_path / outputs.temporary_name(target.name, pid=dead_pid())
    stale.write_bytes(b"half a dataset")
    good = outputs.temporary_name(target.name, pid=dead_pid(), random="abcd")
    stranger = tmp_path / (good[:-4] + ("zzzz" if not good.endswith("zzzz") else "yyyy"))
    stranger.write_bytes(b"a user's file")
    r = run_ecoat(
        "synth",
        "--preset",
        "lambert",
        "--representation",
        "bivariate-isotropic",
        "--tile-size",
        "4",
        "--out",
        str(target),
    )
    assert r.returncode == 0, r.stderr
    assert target.is_file() and not stale.exists() and stranger.exists()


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
        ({"turntable": 1, "turn": "light:key"}, "'turntable' must be 2 to"),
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
        (["--out", "x", "--blend", "/no/such.blend"], "missing: .blend '/no/such.blend'"),
        (["--out", "x", "--frames", "3-1"], "--frames"),
        (["--out", "x", "--turntable", "4"], "go together"),
        (["--frames", "1"], "--out is required"),
        (["--out", "x", "--samples", "abc"], "--samples"),
        (["--out", "x", "--samples", "-5"], "--samples: expected a whole number"),
        (["--out", "x", "--frames", "1-1000000000"], "more than the 100000"),
        (["--out", "x", "--turntable", "1000000000", "--turn", "light:key"], "--turntable"),
        (["--out", "x", "--job-bundle", "bundle"], "--job-bundle needs --job"),
        (["--out", "x", "--pack-only", "--require-packs"], "exclude each other"),
    ],
)
def test_bad_options_exit_2(tmp_path, args, message):
    r = run_batch(*args, cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "x").exists()
