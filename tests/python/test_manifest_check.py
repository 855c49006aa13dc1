"""Packs and libraries from elsewhere are data (addon/ecoat/manifest_check.py,
packing.py, library.py): a tampered manifest is refused and repacked, never
followed; the library scan opens only regular files and can be cancelled.
Real packs made by `ecoat pack`; nothing mocked."""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from ecoat import library, packing
from ecoat.errors import EcoatError

from conftest import synth


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return synth(tmp_path_factory.mktemp("mc") / "vmp.exr", "vmp", tile=8)


@pytest.fixture
def pack(dataset, tmp_path) -> packing.Pack:
    return packing.ensure_pack(dataset, cache=tmp_path / "cache")


def tamper(pack: packing.Pack, edit) -> None:
    path = pack.folder / packing.MANIFEST
    manifest = json.loads(path.read_text())
    edit(manifest)
    path.write_text(json.dumps(manifest))


TAMPERED = {
    # An absolute path as a file input: the shader would read any file.
    "absolute file input": lambda m: m["shader_inputs"].__setitem__("atlas0", "/etc/passwd"),
    "file input with ..": lambda m: m["shader_inputs"].__setitem__("cells", "../x.exr"),
    # A file input left out of shader_file_inputs was taken as is (before).
    "text input not listed as a file": lambda m: m["shader_file_inputs"].remove("atlas1"),
    "cells outside": lambda m: m.__setitem__("cells", "/tmp/cells.exr"),
    "null slot count": lambda m: m.__setitem__("slot_count", None),
    "string tile size": lambda m: m.__setitem__("tile_size_mm", "5"),
    "NaN shader number": lambda m: m["shader_inputs"].__setitem__("specular_k", float("nan")),
    "list of text": lambda m: m["shader_inputs"].__setitem__("specular_color", ["a", "b", "c"]),
    "bad sha1": lambda m: next(iter(m["files"].values())).__setitem__("sha1", None),
    "Native file outside": lambda m: m["native"].__setitem__("flake_color", "/etc/hosts"),
}


@pytest.mark.parametrize("case", sorted(TAMPERED))
def test_a_tampered_manifest_is_refused_and_repacked(case, pack, dataset, tmp_path):
    """read_pack refuses it with a reason (no exception); ensure_pack makes
    the pack again, whose inputs all lie in the pack folder."""
    tamper(pack, TAMPERED[case])
    problem = packing.pack_problem(pack.folder)
    assert problem is not None
    assert packing.read_pack(pack.folder) is None
    again = packing.ensure_pack(dataset, cache=tmp_path / "cache")
    folder = again.folder.resolve()
    for name, value in packing.shader_inputs(again).items():
        if name in again.manifest["shader_file_inputs"]:
            assert Path(value).resolve().parent == folder, (name, value)


def test_a_symlink_out_of_the_pack_is_refused(pack, tmp_path):
    """A page replaced by a link to a file elsewhere (its size and SHA-1 the
    same) is not the pack's file."""
    page = pack.folder / pack.manifest["atlas_pages"][0]
    outside = tmp_path / "outside.exr"
    shutil.copy(page, outside)
    page.unlink()
    page.symlink_to(outside)
    problem = packing.pack_problem(pack.folder)
    assert problem is not None and "symbolic link" in problem, problem


def test_a_manifest_that_is_a_fifo_does_not_block(pack):
    manifest = pack.folder / packing.MANIFEST
    manifest.unlink()
    os.mkfifo(manifest)
    start = time.monotonic()
    problem = packing.pack_problem(pack.folder)
    assert problem is not None and "not a regular file" in problem
    assert time.monotonic() - start < 5


def test_the_library_scan_skips_fifos_and_devices(dataset, tmp_path):
    """A FIFO named *.exr and a link to /dev/zero are never opened (before:
    hashed first, a hang); the real dataset is found."""
    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(dataset, lib / "real.exr")
    os.mkfifo(lib / "fifo.exr")
    (lib / "zero.exr").symlink_to("/dev/zero")
    assert library.find_datasets([lib]) == [lib / "real.exr"]
    for name in ("fifo.exr", "zero.exr"):
        with pytest.raises(EcoatError, match="not a regular file"):
            library.make_thumbnail(lib / name, cache=tmp_path / "thumbs")


def test_a_thumbnail_can_be_cancelled(dataset, tmp_path):
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(EcoatError, match="cancelled"):
        library.make_thumbnail(dataset, cache=tmp_path / "thumbs", cancel=cancel)
    assert not any((tmp_path / "thumbs").glob("*.png"))
