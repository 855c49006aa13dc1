"""A batch resumes where it stopped and never leaves a frame that looks done
but is not: frames whose files read back whole are skipped (and rendered
again with --overwrite), a broken frame is rendered again, a killed run's
temporaries are removed, Ctrl-C stops after the frame and a second Ctrl-C at
once."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import bpy
import pytest

from ecoat import batch_render, outputs

import scenes
from batchrun import run_batch, signal_at, start_batch
from conftest import dead_pid, leftovers


@pytest.fixture
def blend(scene, tmp_path, lambert_dataset) -> Path:
    """The coated shot, 16 px, 1 sample: frames render in a fraction of a second."""
    scenes.coated_shot(scene, lambert_dataset)
    return scenes.save_blend(tmp_path / "scene.blend")


def test_frames_written_whole_are_skipped(blend, tmp_path):
    out = tmp_path / "out"
    assert run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-3").returncode == 0
    exrs = sorted(out.glob("*.exr"))
    assert len(exrs) == 3, exrs
    stamps = [p.stat().st_mtime_ns for p in exrs]
    again = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-3")
    assert again.returncode == 0 and again.stdout.count("skipped") == 4  # 3 frames and the summary
    assert [p.stat().st_mtime_ns for p in exrs] == stamps


def test_overwrite_renders_a_done_frame_again(blend, tmp_path, metallic_dataset):
    out = tmp_path / "out"
    args = ("--blend", str(blend), "--out", str(out), "--frames", "1", "--coating", str(metallic_dataset))
    assert run_batch(*args).returncode == 0
    (exr,) = out.glob("*.exr")
    stamp = exr.stat().st_mtime_ns
    assert "skipped" in run_batch(*args).stdout
    r = run_batch(*args, "--overwrite")
    assert r.returncode == 0 and "1 rendered" in r.stdout
    assert exr.stat().st_mtime_ns != stamp


def test_a_broken_frame_is_rendered_again(blend, tmp_path):
    out = tmp_path / "out"
    assert run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-2").returncode == 0
    exr1, png2 = out / "scene_0001.exr", out / "scene_0002.png"
    assert outputs.frame_problem(exr1, exr1.with_suffix(".png")) is None
    # A truncated EXR and an empty PNG (what a full disk left) are not "done".
    exr1.write_bytes(exr1.read_bytes()[: exr1.stat().st_size // 2])
    png2.write_bytes(b"")
    assert "truncated" in outputs.exr_problem(exr1)
    assert outputs.png_problem(png2) == "empty"
    r = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1-2")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("rendering the frame again") == 2
    for frame in (1, 2):
        exr = out / f"scene_{frame:04d}.exr"
        assert outputs.frame_problem(exr, exr.with_suffix(".png")) is None
    assert not leftovers(out)


def test_temporaries_a_killed_run_left_are_removed(blend, tmp_path):
    """A run killed by SIGKILL leaves its temporary (.OUTPUT.ecoat-PID-...);
    the next run that renders that frame removes it, and keeps a running
    process's."""
    out = tmp_path / "out"
    out.mkdir()
    dead = out / outputs.temporary_name("scene_0001.exr", pid=dead_pid())
    alive = out / outputs.temporary_name("scene_0001.exr")  # this test's process: running
    dead.write_bytes(b"half a frame")
    alive.write_bytes(b"half a frame")
    r = run_batch("--blend", str(blend), "--out", str(out), "--frames", "1")
    assert r.returncode == 0, r.stderr
    assert not dead.exists() and alive.exists()
    assert outputs.frame_problem(out / "scene_0001.exr", out / "scene_0001.png") is None


def test_a_frame_is_rendered_under_one_temporary_name(scene, tmp_path, lambert_dataset):
    """Cycles writes a frame to this process's temporary name for it, with one
    temporary name (before: the batch's and render.render_still's, one
    inside the other), and the batch renames it into place."""
    scenes.coated_shot(scene, lambert_dataset)
    written = []

    def record(rendering, *_):
        written.append(Path(rendering.render.filepath).name)

    bpy.app.handlers.render_pre.append(record)
    try:
        result = batch_render.render_frames(scene, [1], tmp_path, "shot", (0, 1))
    finally:
        bpy.app.handlers.render_pre.remove(record)
    assert result == (1, 0, [])
    assert written == [outputs.partial_path(tmp_path / "shot_0001.exr").name]
    assert written[0].startswith(f".shot_0001.exr.ecoat-{os.getpid()}-")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shot_0001.exr", "shot_0001.png"]


def test_ctrl_c_stops_after_the_current_frame(blend, tmp_path):
    out = tmp_path / "out"
    process = start_batch("--blend", str(blend), "--out", str(out), "--frames", "1-40")
    first = signal_at(process, "] scene_")
    assert first
    rest, stderr = process.communicate(timeout=300)
    assert process.returncode == 130, (rest, stderr)
    assert "Ctrl-C" in stderr
    # The frame being rendered when the signal came is finished, no more: every
    # frame written is one the batch reported done (a frame is reported once
    # written; this reader may see the lines late on a busy machine, so which
    # frame the signal met is not known here), the batch stopped long before
    # the 40th, each frame written reads back whole and nothing temporary is left.
    reported = [line for line in [first, *rest.splitlines()] if "] scene_" in line and " in " in line]
    frames = sorted(out.glob("scene_*.exr"))
    assert len(frames) == len(reported) and 1 <= len(frames) < 40, (frames, reported)
    for exr in frames:
        assert outputs.frame_problem(exr, exr.with_suffix(".png")) is None
    assert not leftovers(out)


def test_a_second_ctrl_c_stops_at_once(scene, tmp_path, lambert_dataset):
    """Frames long enough (96 px, 64 samples) that 'at once' and 'after the
    frame' differ: the second SIGINT, sent while a frame renders, ends the
    process within a second; nothing temporary is left."""
    scenes.coated_shot(scene, lambert_dataset, resolution=96, samples=64)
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
