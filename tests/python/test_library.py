"""The coating library: datasets found, previews made from the data and cached."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import bpy
import pytest

from ecoat import library

from conftest import ROOT


@pytest.fixture
def folder(tmp_path, metallic_dataset, lambert_dataset):
    shelf = tmp_path / "shelf"
    shelf.mkdir()
    shutil.copy(metallic_dataset, shelf / "metallic.exr")
    shutil.copy(lambert_dataset, shelf / "lambert.exr")
    return shelf


def test_build_makes_the_sample_coatings():
    names = [p.name for p in library.find_datasets(library.default_folders())]
    assert {"utp.exr", "polychromatic.exr"} <= set(names)


def test_scan_makes_and_reuses_previews(tmp_path, folder):
    cache = tmp_path / "thumbs"
    coatings, problems = library.scan([folder], cache=cache)
    assert problems == []
    assert [c.name for c in coatings] == ["lambert", "metallic"]
    for c in coatings:
        assert c.thumbnail.is_file() and c.thumbnail.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    stamps = [c.thumbnail.stat().st_mtime_ns for c in coatings]
    again, _ = library.scan([folder], cache=cache)
    assert [c.thumbnail.stat().st_mtime_ns for c in again] == stamps  # cached by content hash


def test_a_bad_file_is_named_and_the_rest_stays(tmp_path, folder):
    (folder / "broken.exr").write_bytes(b"not an image")
    coatings, problems = library.scan([folder], cache=tmp_path / "thumbs")
    assert [c.name for c in coatings] == ["lambert", "metallic"]
    assert len(problems) == 1 and "broken.exr" in problems[0]


def test_scan_can_be_cancelled(tmp_path, folder):
    coatings, problems = library.scan([folder], progress=lambda done, total: False, cache=tmp_path / "thumbs")
    assert len(coatings) == 1 and problems == ["cancelled"]


def test_library_in_blender(scene, monkeypatch, tmp_path, folder):
    monkeypatch.setenv("ECOAT_LIBRARY", str(folder))
    from ecoat import library_ui

    assert bpy.ops.ecoat.library_refresh() == {"FINISHED"}
    items = library_ui.library_items()
    keys = [item[0] for item in items]
    assert str(folder / "metallic.exr") in keys and str(ROOT / "build" / "samples" / "utp.exr") in keys
    assert all(isinstance(item[3], int) for item in items)  # preview icon ids
    scene.ecoat.library_choice = str(folder / "metallic.exr")
    assert scene.ecoat.dataset == str(folder / "metallic.exr")


def test_import_checks_the_file(scene, tmp_path, metallic_dataset):
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"\x76\x2f\x31\x01 truncated")
    with pytest.raises(RuntimeError, match="bad.exr"):
        bpy.ops.ecoat.import_dataset(filepath=str(bad))
    assert bpy.ops.ecoat.import_dataset(filepath=str(metallic_dataset)) == {"FINISHED"}
    assert scene.ecoat.dataset == str(metallic_dataset)


def test_coatings_of_the_same_name_show_their_folder(tmp_path):
    coatings = [
        library.Coating("utp", tmp_path / "samples" / "utp.exr", None),
        library.Coating("utp", tmp_path / "paints-2026" / "utp.exr", None),
        library.Coating("pearl", tmp_path / "samples" / "pearl.exr", None),
    ]
    assert library.display_names(coatings) == ["utp (samples)", "utp (paints-2026)", "pearl"]


def test_the_library_is_remembered_across_sessions(scene, tmp_path, folder):
    """A refreshed library comes back when the add-on is enabled again (a new
    session), without a refresh; a dataset deleted meanwhile is left out."""
    import ecoat
    from ecoat import library_ui

    coatings, _ = library.scan([folder], cache=tmp_path / "thumbs")
    library_ui.load_library(coatings)
    assert library.index_path().is_file()
    (folder / "lambert.exr").unlink()
    ecoat.unregister()
    assert library_ui.library_items()[0][0] == "", "unregistering keeps no library"
    ecoat.register()
    keys = [item[0] for item in library_ui.library_items()]
    assert keys == [str(folder / "metallic.exr")]


def test_a_library_folder_is_added_by_the_folder_picker(scene, tmp_path, folder):
    addons = bpy.context.preferences.addons
    if "ecoat" not in addons:  # registered by the tests, not enabled: give it its preferences
        addons.new().module = "ecoat"
    prefs = addons["ecoat"].preferences
    prefs.library_folders = ""
    assert bpy.ops.ecoat.library_add_folder(directory=str(folder)) == {"FINISHED"}
    assert bpy.ops.ecoat.library_add_folder(directory=str(folder)) == {"FINISHED"}  # not twice
    assert prefs.library_folders == str(folder)
    with pytest.raises(RuntimeError, match="is not a folder"):
        bpy.ops.ecoat.library_add_folder(directory=str(tmp_path / "none"))


class _Refresh:
    """The Refresh operator's own methods on a stand-in (Blender's event loop
    and window do not run here): invoke, the modal job's steps, Esc."""

    def __init__(self):
        from ecoat import library_ui

        self.reports: list[str] = []
        cls = library_ui.ECOAT_OT_library_refresh
        for name in ("invoke", "job_step", "job_finish", "job_cancel", "_load"):
            setattr(self, name, cls.__dict__[name].__get__(self))

    def report(self, _kind, message):
        self.reports.append(message)

    def start_job(self, _context, _interval):
        return {"RUNNING_MODAL"}


def test_the_refresh_scans_off_blenders_thread_past_a_fifo_and_dev_zero(scene, monkeypatch, tmp_path, folder):
    """Refresh in Blender: every dataset is checked, hashed and previewed on the
    job's worker thread, never on Blender's; each timer step returns at once;
    a FIFO named *.exr and a link to /dev/zero are skipped, not waited on;
    the real coatings are found."""
    import threading

    from ecoat import library_ui

    os.mkfifo(folder / "fifo.exr")
    (folder / "zero.exr").symlink_to("/dev/zero")
    monkeypatch.setenv("ECOAT_LIBRARY", str(folder))
    threads, real = set(), library.make_thumbnail

    def recorded(*args, **kwargs):
        threads.add(threading.get_ident())
        return real(*args, **kwargs)

    monkeypatch.setattr(library, "make_thumbnail", recorded)
    op = _Refresh()
    assert op.invoke(bpy.context, None) == {"RUNNING_MODAL"}
    deadline, slowest = time.monotonic() + 60, 0.0
    while True:
        start = time.monotonic()
        fraction = op.job_step(bpy.context)
        slowest = max(slowest, time.monotonic() - start)
        if fraction is None:
            break
        assert 0.0 <= fraction <= 1.0
        assert time.monotonic() < deadline, "the scan hung"
        time.sleep(0.02)
    assert op.job_finish(bpy.context) == {"FINISHED"}
    assert threads and threading.get_ident() not in threads, "a thumbnail was made on Blender's thread"
    assert slowest < 0.1, f"a timer step took {slowest:.3f} s on Blender's thread"
    keys = [item[0] for item in library_ui.library_items()]
    assert str(folder / "metallic.exr") in keys and str(folder / "lambert.exr") in keys
    assert not any("fifo" in k or "zero" in k for k in keys)


def test_the_refresh_is_cancelled_at_once(scene, monkeypatch, tmp_path, folder):
    """Esc while a thumbnail is being made: the job stops within a second, the
    ecoat process making it is ended, no preview is left half made, and the
    operator reports no failure."""
    slow = tmp_path / "slow-ecoat"
    pids = tmp_path / "pids"
    slow.write_text(f"#!/bin/sh\necho $$ >> {pids}\nexec sleep 60\n")
    slow.chmod(0o755)
    monkeypatch.setenv("ECOAT_BIN", str(slow))
    monkeypatch.setenv("ECOAT_LIBRARY", str(folder))
    cache = tmp_path / "thumbs"
    monkeypatch.setattr(library, "thumbnail_cache", lambda: cache)
    op = _Refresh()
    op.invoke(bpy.context, None)
    deadline = time.monotonic() + 30
    while not pids.exists() and time.monotonic() < deadline:
        assert op.job_step(bpy.context) is not None
        time.sleep(0.02)
    assert pids.exists(), "no thumbnail was started"
    start = time.monotonic()
    op.job_cancel(bpy.context)
    assert time.monotonic() - start < 1.0
    pid = int(pids.read_text().split()[0])
    time.sleep(0.2)
    assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]
    assert op.job_step(bpy.context) is None
    assert not list(cache.glob("*.png"))
    assert not any("failed" in r for r in op.reports), op.reports
