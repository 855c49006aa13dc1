"""The coating library: datasets found, previews made from the data and cached."""

from __future__ import annotations

import shutil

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
