"""Malformed input and output safety, through the command line.

Every dataset-reading command runs on every file of the malformed corpus
(tests/fuzz/make_corpus.py) and on a FIFO, /dev/zero and a folder: each must
fail (exit 1 or 2) within 10 s and under 1 GB of address space, with the file
named and the fault in words. `pack --out` must refuse what is not an ecoat
pack, and a full disk must fail cleanly, leaving nothing behind.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from conftest import ECOAT, ROOT

LIMIT_S = 10  # the limit for a malformed input
LIMIT_BYTES = 1 << 30  # 1 GB of address space (RLIMIT_AS), threads' stacks included

COMMANDS = {
    "lookup": lambda f, out: ["lookup", "--dataset", str(f), "--wi", "30,0", "--wv", "30,180"],
    "pack": lambda f, out: ["pack", str(f), "--out", str(out / "pack")],
    "thumbnail": lambda f, out: ["thumbnail", str(f), "--out", str(out / "thumb.png"), "--size", "16"],
    "fit-specular": lambda f, out: ["fit-specular", str(f), "--out", str(out / "fixed.exr")],
    "lifetime": lambda f, out: ["lifetime", "--dataset", str(f), "--patch", "4", "--top", "2"],
}


def limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT_BYTES, LIMIT_BYTES))


def run_limited(args: list[str], cwd: Path | None = None) -> subprocess.CompletedProcess:
    """`ecoat ARGS` under the limits; a run past LIMIT_S raises TimeoutExpired (the test fails)."""
    env = dict(os.environ, ECOAT_LOG_LEVEL="error")
    return subprocess.run(
        [str(ECOAT), *args],
        capture_output=True,
        text=True,
        timeout=LIMIT_S,
        env=env,
        cwd=cwd,
        preexec_fn=limit_memory,
        check=False,
    )


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """The malformed files and, for each, words its message must hold; plus a
    FIFO, /dev/zero and a folder, which must never be opened as files."""
    folder = tmp_path_factory.mktemp("corpus")
    subprocess.run(
        [sys.executable, str(ROOT / "tests" / "fuzz" / "make_corpus.py"), "--ecoat", str(ECOAT), "--out", str(folder)],
        check=True,
        capture_output=True,
    )
    expect = json.loads((folder / "corpus.json").read_text())
    os.mkfifo(folder / "fifo.exr")
    (folder / "folder.exr").mkdir()
    expect.update({"fifo.exr": "not a regular file", "folder.exr": "is a folder"})
    # What the tests below stand on (not a test of its own): the minimum of 60 files.
    assert len(expect) >= 60 and all((folder / name).exists() for name in expect)
    return folder, expect


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_malformed_file_fails_quickly_with_its_fault_named(corpus, tmp_path, command):
    folder, expect = corpus
    inputs = [(folder / name, words) for name, words in sorted(expect.items())] + [(Path("/dev/zero"), "regular")]

    def one(case: tuple[Path, str]) -> str | None:
        path, words = case
        out = tmp_path / path.name
        out.mkdir()
        r = run_limited(COMMANDS[command](path, out))
        message = r.stderr.strip()
        # The file's name, then the fault: at least a few words after it.
        named = f"'{path}'"
        fault = message.split(named, 1)[1] if named in message else ""
        problems = []
        if r.returncode not in (1, 2):
            problems.append(f"exit {r.returncode}")
        if named not in message or len(fault.split()) < 3:
            problems.append("the file and its fault are not named")
        if words and words not in message.lower():
            problems.append(f"'{words}' not said")
        if "unexpected failure" in message:
            problems.append("an exception escaped")
        if any(out.iterdir()):
            problems.append(f"left {[p.name for p in out.iterdir()]}")
        return f"{path.name}: {', '.join(problems)}: {message[:300]}" if problems else None

    with ThreadPoolExecutor(max_workers=2) as pool:
        failures = [f for f in pool.map(one, inputs) if f]
    assert not failures, "\n".join(failures)


def test_pack_refuses_an_out_that_is_not_an_ecoat_pack(tmp_path, lambert_dataset):
    user = tmp_path / "user"
    user.mkdir()
    (user / "notes.txt").write_text("mine")
    plain = tmp_path / "plain.txt"
    plain.write_text("mine too")
    cases = [(["--out", str(user)], None), (["--out", str(plain)], None), (["--out", "."], user)]
    for args, cwd in cases:
        r = run_limited(["pack", str(lambert_dataset), *args], cwd=cwd)
        assert r.returncode == 1, (args, r.stderr)
        assert "cannot pack into" in r.stderr
        assert any(w in r.stderr for w in ("not an ecoat pack", "not a folder", "the current folder")), r.stderr
    # Nothing of the user's is touched, nothing of ecoat's left beside it.
    assert (user / "notes.txt").read_text() == "mine" and plain.read_text() == "mine too"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.txt", "user"]
    assert [p.name for p in user.iterdir()] == ["notes.txt"]


def test_pack_replaces_its_own_pack(tmp_path, lambert_dataset, metallic_dataset):
    out = tmp_path / "pack"
    assert run_limited(["pack", str(lambert_dataset), "--out", str(out)]).returncode == 0
    r = run_limited(["pack", str(metallic_dataset), "--out", str(out)])
    assert r.returncode == 0, r.stderr
    manifest = json.loads((out / "ecoat_pack.json").read_text())
    assert manifest["source_dataset"] == str(metallic_dataset)
    assert [p.name for p in tmp_path.iterdir()] == ["pack"]


@pytest.fixture
def full_disk(tmp_path) -> Path:
    """A 1 MB tmpfs, filled to the last byte (mounting needs root)."""
    mount = tmp_path / "tmpfs"
    mount.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)], capture_output=True, text=True, check=False
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {r.stderr.strip()}")
    try:
        with open(mount / "filler", "wb", buffering=0) as f:  # unbuffered: nothing left to flush on close
            try:
                while f.write(b"\0" * 4096):
                    pass
            except OSError:  # ENOSPC: full
                pass
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def test_pack_on_a_full_disk_fails_and_leaves_nothing(full_disk, metallic_dataset):
    # OpenEXR's tile writer used to deadlock here; the limit of 10 s would catch it.
    r = run_limited(["pack", str(metallic_dataset), "--out", str(full_disk / "pack")])
    assert r.returncode == 1, r.stderr
    assert "disk is full" in r.stderr or "No space" in r.stderr
    assert [p.name for p in full_disk.iterdir()] == ["filler"]


def test_thumbnail_on_a_full_disk_fails_and_leaves_nothing(full_disk, metallic_dataset):
    r = run_limited(["thumbnail", str(metallic_dataset), "--out", str(full_disk / "t.png"), "--size", "32"])
    assert r.returncode == 1, r.stderr
    assert str(full_disk / "t.png") in r.stderr
    assert [p.name for p in full_disk.iterdir()] == ["filler"]


def test_pack_with_room_for_a_little_fails_as_cleanly(full_disk, metallic_dataset):
    # 300 KB free: the first of 6 pages of 128 px fits, the pack as a whole cannot.
    (full_disk / "filler").unlink()
    shutil.copyfile(metallic_dataset, full_disk / "filler")  # leave some room, not enough
    with open(full_disk / "more", "wb") as f:
        f.write(b"\0" * max(0, 1024 * 1024 - 300 * 1024 - (full_disk / "filler").stat().st_size))
    r = run_limited(["pack", str(metallic_dataset), "--out", str(full_disk / "pack"), "--page-size", "128"])
    assert r.returncode == 1, r.stderr
    assert str(full_disk / "pack") in r.stderr
    # The pages that did fit were written in the temporary folder, and removed with it.
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler", "more"]
