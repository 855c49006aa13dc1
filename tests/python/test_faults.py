"""Faults under every writer of the command line (docs/robustness.md).

Real files, real processes, nothing mocked. Each writer of `WRITERS` is run
against a full file system (a small tmpfs, where this machine lets us mount
one), a file-size limit (RLIMIT_FSIZE, which always works), SIGTERM and SIGKILL
in the middle of its write, and its own inputs as --out. After each: the exit
code, a message naming the output, the previous output byte for byte as it was,
and no temporary left beside it.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import stat
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from ecoat import outputs

from conftest import ECOAT, ROOT, dead_pid, run_ecoat

# ---- Inputs shared by the writers ---------------------------------------------


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("fault-inputs")
    made = {}
    dataset = base / "lambert.exr"
    r = run_ecoat(*"--log-level warning synth --preset lambert --tile-size 8 --out".split(), str(dataset))
    assert r.returncode == 0, r.stderr
    made["dataset"] = dataset
    btf = base / "btf.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset metallic --representation btf --tile-size 2 --out".split(), str(btf)
    )
    assert r.returncode == 0, r.stderr
    made["btf"] = btf
    # A MERL file of the published layout (int32 90 90 180, three float64 planes).
    merl = base / "white.binary"
    n = 90 * 90 * 180
    with merl.open("wb") as f:
        f.write(struct.pack("<3i", 90, 90, 180))
        f.write(np.full(3 * n, 200.0, dtype="<f8").tobytes())
    made["merl"] = merl
    capture = base / "capture"
    r = run_ecoat(
        *"--log-level warning simulate-capture --preset lambert --camera 48x36".split(),
        *"--format png --no-white-reference --out".split(),
        str(capture),
    )
    assert r.returncode == 0, r.stderr
    made["capture"] = capture
    made["table"] = capture / "captures.csv"
    made["photo"] = sorted((capture / "photos").iterdir())[0]
    params = base / "params.json"
    params.write_text("{}")
    made["params"] = params
    return made


# Each writer: (arguments given the inputs and the output, the output is a folder).
WRITERS = {
    "synth": (lambda i, out: ["synth", "--preset", "lambert", "--tile-size", "16", "--out", out], False),
    "fit-specular": (lambda i, out: ["fit-specular", str(i["btf"]), "--out", out], False),
    "import-images": (
        lambda i, out: [
            "import",
            "images",
            str(i["table"]),
            "--corners",
            "--tile-size",
            "8",
            "--calibration",
            "1",
            "--out",
            out,
        ],
        False,
    ),
    "import-merl": (lambda i, out: ["import", "merl", str(i["merl"]), "--tile-size", "8", "--out", out], False),
    "thumbnail": (lambda i, out: ["thumbnail", "synth:vmp", "--size", "96", "--out", out], False),
    "world": (lambda i, out: ["world", "--color", "0.5,0.6,0.7", "--resolution", "16", "--out", out], False),
    "simulate-capture": (
        lambda i, out: [
            *"simulate-capture --preset lambert --camera 48x36 --format png --no-white-reference --out".split(),
            out,
        ],
        True,
    ),
    "pack": (lambda i, out: ["pack", str(i["dataset"]), "--out", out], True),
}
SUFFIX = {"thumbnail": ".png", "simulate-capture": "", "pack": ""}


def out_path(folder: Path, writer: str) -> Path:
    return folder / (writer + SUFFIX.get(writer, ".exr"))


def args_of(writer: str, inputs: dict, out: Path) -> list[str]:
    return ["--log-level", "warning", *WRITERS[writer][0](inputs, str(out))]


def snapshot(path: Path) -> dict[str, str]:
    """Every file under `path` (or `path` itself) by its SHA-256."""
    if path.is_file():
        return {"": hashlib.sha256(path.read_bytes()).hexdigest()}
    return {
        str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(path.rglob("*"))
        if p.is_file()
    }


def entries(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def run_limited(args: list[str], fsize: int | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    def limit():
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run(
        [str(ECOAT), *args], capture_output=True, text=True, timeout=timeout, preexec_fn=limit, check=False
    )


def make_old(writer: str, inputs: dict, folder: Path) -> tuple[Path, dict[str, str]]:
    """A complete earlier output of `writer` in `folder`, and its snapshot."""
    out = out_path(folder, writer)
    r = run_limited(args_of(writer, inputs, out))
    assert r.returncode == 0, r.stderr
    return out, snapshot(out)


def assert_untouched(out: Path, before: dict[str, str], names_before: set[str], r) -> None:
    assert snapshot(out) == before, f"{out} changed: {r.stderr}"
    assert entries(out.parent) == names_before, f"left behind: {entries(out.parent) - names_before}"


# ---- A file-size limit and a full file system ------------------------------------


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_file_size_limit_fails_with_a_message_and_keeps_the_old_output(writer, inputs, tmp_path):
    """RLIMIT_FSIZE below the size of the output's largest file: SIGXFSZ is ignored, the write
    fails with EFBIG, exit 1 naming the output, the old output as it was, no
    temporary left. (Before: death by SIGXFSZ, exit 153, temporaries left.)"""
    out, before = make_old(writer, inputs, tmp_path)
    names = entries(tmp_path)
    # Half the largest file the writer wrote: it cannot write that one.
    largest = max(p.stat().st_size for p in ([out] if out.is_file() else out.rglob("*")) if p.is_file())
    r = run_limited(args_of(writer, inputs, out), fsize=largest // 2)
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert str(out.name) in r.stderr and ("File too large" in r.stderr or "full" in r.stderr), r.stderr
    assert_untouched(out, before, names, r)


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 2 MiB tmpfs, mounted for the test (root only); skipped, with the
    reason, where mounting is not permitted."""
    mount = tmp_path / "tmpfs"
    mount.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def fill(folder: Path) -> Path:
    """Fills the file system of `folder` to the last byte."""
    filler = folder / "filler"
    with open(filler, "wb", buffering=0) as f:
        block = b"\0" * 65536
        try:
            while True:
                f.write(block)
        except OSError:
            pass
        try:
            while True:
                f.write(b"\0" * 512)
        except OSError:
            pass
    return filler


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_full_disk_fails_with_a_message_and_keeps_the_old_output(writer, inputs, small_tmpfs):
    """A full file system: exit 1 naming the output and the cause; the old
    output as it was; no temporary left. (Before: synth and import merl exited 0
    leaving an empty file, simulate-capture left empty photos, pack hung.)"""
    out, before = make_old(writer, inputs, small_tmpfs)
    fill(small_tmpfs)
    names = entries(small_tmpfs)
    r = run_limited(args_of(writer, inputs, out), timeout=60)
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert out.name in r.stderr and ("No space left" in r.stderr or "full" in r.stderr), r.stderr
    assert_untouched(out, before, names, r)


# ---- Signals in the middle of the write -----------------------------------------


def writing(pid: int, folder: Path) -> bool:
    """Whether process `pid` holds open for writing a file under `folder` that
    already has data in it: an unnamed temporary ("#INODE (deleted)"), a named
    one, or (a broken writer) the output itself."""
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return False
    for fd in fds:
        try:
            if not os.readlink(f"/proc/{pid}/fd/{fd}").startswith(str(folder) + "/"):
                continue
            info = Path(f"/proc/{pid}/fdinfo/{fd}").read_text()
            flags = int(info.split("flags:")[1].split()[0], 8)
            if flags & (os.O_WRONLY | os.O_RDWR) and os.stat(f"/proc/{pid}/fd/{fd}").st_size > 0:
                return True
        except (OSError, IndexError, ValueError):
            continue
    return False


def signal_mid_write(args: list[str], folder: Path, sig: int, out: Path, tries: int = 8) -> tuple[int, str, dict]:
    """Runs ecoat with `args` and sends it `sig` while it is provably writing
    under `folder`: once a file it writes there has grown, the process is
    stopped (SIGSTOP), seen still to hold it open, signalled, and continued.
    Retried where the write was missed (that run replaced `out`); fails if it
    never was. The exit status, standard error, and the snapshot of `out`
    just before the signalled run."""
    for _ in range(tries):
        before = snapshot(out) if out.exists() else {}
        p = subprocess.Popen([str(ECOAT), *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        caught = False
        deadline = time.monotonic() + 120
        while p.poll() is None and time.monotonic() < deadline:
            if writing(p.pid, folder):
                p.send_signal(signal.SIGSTOP)
                if writing(p.pid, folder):  # stopped mid-write: it cannot finish before the signal
                    p.send_signal(sig)
                    caught = True
                p.send_signal(signal.SIGCONT)
                if caught:
                    break
        _, err = p.communicate(timeout=60)
        if caught:
            return p.returncode, err.decode(errors="replace"), before
    pytest.fail(f"never caught ecoat {' '.join(args)} writing under {folder} in {tries} runs")


# Larger outputs than WRITERS', so that the write is long enough to be caught.
SIGNALLED = {
    "synth": lambda i, out: ["synth", "--preset", "lambert", "--tile-size", "64", "--out", out],
    "thumbnail": lambda i, out: ["thumbnail", "synth:lambert", "--size", "512", "--out", out],
    "world": lambda i, out: ["world", "--color", "0.5,0.6,0.7", "--resolution", "512", "--out", out],
}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_signal_mid_write_keeps_the_old_output_and_leaves_no_temporary(writer, sig, inputs, tmp_path):
    """The signal while the writer is writing (signal_mid_write: its file
    there has grown and is still open): the signal's exit status, the old
    output byte for byte as it was; after SIGTERM nothing of the write is
    left, after SIGKILL nothing once the next run of the writer has cleaned
    up (a killed process cannot)."""
    args = (
        ["--log-level", "warning", *SIGNALLED[writer](inputs, str(out_path(tmp_path, writer)))]
        if writer in SIGNALLED
        else args_of(writer, inputs, out_path(tmp_path, writer))
    )
    assert run_limited(args).returncode == 0
    out = out_path(tmp_path, writer)
    names = entries(tmp_path)
    code, err, before = signal_mid_write(args, tmp_path, sig, out)
    assert code == (-sig if sig == signal.SIGKILL else 128 + sig), (code, err)
    assert snapshot(out) == before, f"{out} changed: {err}"
    if sig == signal.SIGKILL:
        r = run_limited(args)  # the next run removes what the killed one left
        assert r.returncode == 0, r.stderr
    assert entries(tmp_path) == names, f"left behind: {entries(tmp_path) - names}"


@pytest.mark.parametrize("writer", ["simulate-capture", "pack"])
@pytest.mark.parametrize("cleaner", ["next run", "add-on"])
def test_a_killed_writers_staging_folder_is_removed_by_its_next_run(writer, cleaner, inputs, tmp_path):
    """SIGKILL while a folder writer builds its folder leaves the staging
    folder (nothing can remove it then); the next run into the same target,
    or the add-on (outputs.remove_stale_partials, what its pack cache and
    cancel call), recognises it as ecoat's (name, marker, dead pid) and
    removes it, and leaves a stranger's look-alike beside it."""
    out = out_path(tmp_path, writer)
    args = args_of(writer, inputs, out)
    strangers = tmp_path / f".{out.name}.ecoat-1-abcdefgh"  # ecoat's pattern, not its check, no marker
    strangers.mkdir()
    code, _, _ = signal_mid_write(args, tmp_path, signal.SIGKILL, out)
    assert code == -signal.SIGKILL
    left = entries(tmp_path) - {strangers.name, out.name}  # (a missed try may have made it)
    assert len(left) == 1 and next(iter(left)).startswith(f".{out.name}.ecoat-"), left
    assert (tmp_path / next(iter(left)) / ".ecoat-staging").is_file()
    if cleaner == "add-on":
        outputs.remove_stale_partials([out])
        assert entries(tmp_path) - {out.name} == {strangers.name}
    else:
        r = run_limited(args)
        assert r.returncode == 0, r.stderr
        assert entries(tmp_path) == {out.name, strangers.name}


# An LD_PRELOAD shim that sends the process SIGTERM (or STOP_SIGNAL) right after its Nth
# rename with RENAME_NOREPLACE (an entry moved into an empty --out folder; or
# STOP_RENAME_FLAGS=2, RENAME_EXCHANGE: an earlier output swapped out),
# and gives the signal thread time to act before the next one.
STOP_AFTER_RENAME = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>
int renameat2(int olddirfd, const char *oldpath, int newdirfd, const char *newpath, unsigned int flags) {
    static int calls = 0;
    int (*real)(int, const char *, int, const char *, unsigned int) = dlsym(RTLD_NEXT, "renameat2");
    int r = real(olddirfd, oldpath, newdirfd, newpath, flags);
    unsigned want = getenv("STOP_RENAME_FLAGS") ? atoi(getenv("STOP_RENAME_FLAGS")) : 1;
    if (flags == want && ++calls == atoi(getenv("STOP_AFTER_RENAME"))) {
        kill(getpid(), getenv("STOP_SIGNAL") ? atoi(getenv("STOP_SIGNAL")) : SIGTERM);
        usleep(300000);
    }
    return r;
}
"""


@pytest.fixture(scope="module")
def stop_after_rename(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("shim")
    (folder / "shim.c").write_text(STOP_AFTER_RENAME)
    lib = folder / "shim.so"
    r = subprocess.run(["cc", "-shared", "-fPIC", "-o", str(lib), str(folder / "shim.c"), "-ldl"], capture_output=True)
    assert r.returncode == 0, r.stderr
    return lib


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
@pytest.mark.parametrize("writer", ["simulate-capture", "pack"])
def test_a_stop_right_after_the_earlier_output_is_swapped_out(writer, sig, inputs, tmp_path, stop_after_rename):
    """The signal comes right after the new folder has been exchanged with the
    earlier one, while ecoat's files are taken out of the earlier one. SIGTERM:
    exit 143 saying the output had been written whole (it is the new one, not
    "left as it was"), the earlier folder removed, nothing beside it. SIGKILL:
    the earlier folder is left, still marked as ecoat's, and the next run
    removes it. (Before: "the earlier ones left as they were" while the new
    one was in place, and the earlier folder, unmarked, left for ever.)"""
    out, _ = make_old(writer, inputs, tmp_path)
    env = {**os.environ, "LD_PRELOAD": str(stop_after_rename), "STOP_AFTER_RENAME": "1"}
    env.update({"STOP_RENAME_FLAGS": "2", "STOP_SIGNAL": str(int(sig))})
    r = subprocess.run(
        [str(ECOAT), *args_of(writer, inputs, out)], capture_output=True, text=True, env=env, timeout=120
    )
    whole = "captures.csv" if writer == "simulate-capture" else "ecoat_pack.json"
    assert (out / whole).is_file(), r.stderr
    if sig == signal.SIGTERM:
        assert r.returncode == 128 + signal.SIGTERM, (r.returncode, r.stderr)
        assert f"'{out}' had been written whole" in r.stderr and "left as they were" not in r.stderr, r.stderr
        assert entries(tmp_path) == {out.name}, entries(tmp_path)
        return
    assert r.returncode == -signal.SIGKILL, (r.returncode, r.stderr)
    assert len(entries(tmp_path)) == 2, entries(tmp_path)  # the earlier folder, part emptied
    r = run_limited(args_of(writer, inputs, out))
    assert r.returncode == 0, r.stderr
    assert entries(tmp_path) == {out.name}, entries(tmp_path)


def test_a_manifest_listing_a_users_file_does_not_make_it_ecoats(inputs, tmp_path):
    """A pack's manifest edited to list a user's README.md among its files:
    the manifest is data, so the name, not ecoat's, makes the folder not a
    pack, and the README stays. (Before: pack exited 0 and deleted it.)"""
    out, _ = make_old("pack", inputs, tmp_path)
    (out / "README.md").write_text("precious")
    manifest = json.loads((out / "ecoat_pack.json").read_text())
    manifest["files"]["README.md"] = {"bytes": 8, "sha1": "0" * 40}
    (out / "ecoat_pack.json").write_text(json.dumps(manifest))
    r = run_limited(args_of("pack", inputs, out))
    assert r.returncode != 0 and "README.md" in r.stderr, r.stderr
    assert (out / "README.md").read_text() == "precious"


@pytest.mark.parametrize("writer", ["simulate-capture", "pack"])
def test_a_folder_part_filled_by_a_sigkill_is_replaced_by_the_next_run(writer, inputs, tmp_path, stop_after_rename):
    """SIGKILL after the second entry has been moved into the empty --out
    folder: nothing can take them out again, but what is there is known as
    ecoat's (the capture's marker goes in first; a pack's file names are
    its own), so the next run replaces it, with no --overwrite, and leaves
    nothing beside it. (Before: the capture folder was refused as a
    stranger's.)"""
    out = tmp_path / "given"
    out.mkdir()
    env = {**os.environ, "LD_PRELOAD": str(stop_after_rename), "STOP_AFTER_RENAME": "2", "STOP_SIGNAL": "9"}
    r = subprocess.run(
        [str(ECOAT), *args_of(writer, inputs, out)], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == -signal.SIGKILL, (r.returncode, r.stderr)
    assert len(list(out.iterdir())) == 2, list(out.iterdir())  # part filled
    r = subprocess.run([str(ECOAT), *args_of(writer, inputs, out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert entries(tmp_path) == {"given"}, entries(tmp_path)  # the killed run's staging folder removed
    whole = "captures.csv" if writer == "simulate-capture" else "ecoat_pack.json"
    assert (out / whole).is_file() and len(list(out.iterdir())) >= 3


@pytest.mark.parametrize("writer", ["simulate-capture", "pack"])
def test_sigterm_while_filling_an_empty_folder_leaves_it_empty(writer, inputs, tmp_path, stop_after_rename):
    """SIGTERM after the first entry has been moved into the empty --out
    folder: what ecoat moved in is taken out again, the folder stays, empty,
    with its mode; nothing is left beside it. (Before: half filled.)"""
    out = tmp_path / "given"
    out.mkdir()
    out.chmod(0o750)
    env = {**os.environ, "LD_PRELOAD": str(stop_after_rename), "STOP_AFTER_RENAME": "1"}
    r = subprocess.run(
        [str(ECOAT), *args_of(writer, inputs, out)], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == 128 + signal.SIGTERM, (r.returncode, r.stderr)
    assert list(out.iterdir()) == [], list(out.iterdir())
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert entries(tmp_path) == {"given"}
    # The shim at a later rename than there are entries: the folder is filled.
    env["STOP_AFTER_RENAME"] = "1000"
    r = subprocess.run(
        [str(ECOAT), *args_of(writer, inputs, out)], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert len(list(out.iterdir())) >= 2


# ---- Two writers to one path --------------------------------------------------------


def test_two_concurrent_writers_leave_one_whole_output(tmp_path):
    """Two synths of different seeds to one path at once: both exit 0 and the
    file reads as one of the two outputs, every looked-up value exactly. (Before:
    a shared temporary name; unreadable twice in 10 trials.)"""

    def values(path: Path) -> str:
        queries = "".join(f"{t} 0 {t} 180 {u} 0.5\n" for t in (0, 20, 40, 60) for u in (0.1, 0.5, 0.9))
        r = run_ecoat("lookup", "--dataset", str(path), stdin=queries)
        assert r.returncode == 0, r.stderr
        return r.stdout

    refs = []
    for seed in (1, 2):
        ref = tmp_path / f"ref{seed}.exr"
        r = run_ecoat("synth", "--preset", "vmp", "--tile-size", "8", "--seed", str(seed), "--out", str(ref))
        assert r.returncode == 0, r.stderr
        refs.append(values(ref))
    assert refs[0] != refs[1]
    out = tmp_path / "shared.exr"
    for _ in range(3):
        procs = [
            subprocess.Popen(
                [str(ECOAT), "synth", "--preset", "vmp", "--tile-size", "8", "--seed", str(seed), "--out", str(out)],
                stderr=subprocess.PIPE,
            )
            for seed in (1, 2)
        ]
        for p in procs:
            _, err = p.communicate(timeout=120)
            assert p.returncode == 0, err
        assert values(out) in refs
    assert entries(tmp_path) == {"ref1.exr", "ref2.exr", "shared.exr"}


# ---- --out naming an input ------------------------------------------------------------

SAME_AS_INPUT = {
    "synth --params": lambda i: ["synth", "--preset", "vmp", "--params", str(i["params"]), "--out", str(i["params"])],
    "fit-specular dataset": lambda i: ["fit-specular", str(i["btf"]), "--out", str(i["btf"])],
    "import images table": lambda i: ["import", "images", str(i["table"]), "--corners", "--out", str(i["table"])],
    "import images photo": lambda i: ["import", "images", str(i["table"]), "--corners", "--out", str(i["photo"])],
    "import merl file": lambda i: ["import", "merl", str(i["merl"]), "--out", str(i["merl"])],
    "thumbnail dataset": lambda i: ["thumbnail", str(i["dataset"]), "--out", str(i["dataset"])],
    "world image": lambda i: ["world", "--image", str(i["dataset"]), "--out", str(i["dataset"])],
    "pack into the dataset's folder": lambda i: ["pack", str(i["dataset"]), "--out", str(i["dataset"].parent)],
    "simulate-capture over its --params": lambda i: [
        *"simulate-capture --preset vmp --params".split(),
        str(i["params"]),
        "--out",
        str(i["params"].parent),
    ],
}


@pytest.mark.parametrize("case", sorted(SAME_AS_INPUT))
def test_out_naming_an_input_is_refused(case, inputs):
    """--out equal to (or holding) an input: refused with exit 2 naming it,
    the input byte for byte as it was. (Before: import and thumbnail
    overwrote their own inputs.)"""
    args = SAME_AS_INPUT[case](inputs)
    before = {k: snapshot(v) for k, v in inputs.items() if k != "capture"}
    r = run_ecoat(*args)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert args[-1] in r.stderr and "input" in r.stderr, r.stderr
    assert {k: snapshot(v) for k, v in inputs.items() if k != "capture"} == before


def test_out_through_a_link_to_an_input_is_refused(inputs, tmp_path):
    """The same file under another name (a hard link) is still the input."""
    link = tmp_path / "other-name.binary"
    os.link(inputs["merl"], link)
    r = run_ecoat("import", "merl", str(inputs["merl"]), "--out", str(link))
    assert r.returncode == 2 and str(link) in r.stderr, r.stderr


# ---- Strangers' files and folders -----------------------------------------------------


@pytest.mark.parametrize("writer", ["synth", "thumbnail", "import-merl", "fit-specular", "world"])
def test_a_strangers_file_is_replaced_only_with_overwrite(writer, inputs, tmp_path):
    """An existing file ecoat did not write: refused (exit 1, named); with
    --overwrite replaced by a whole output."""
    out = out_path(tmp_path, writer)
    out.write_bytes(b"the user's own file\n")
    r = run_ecoat(*args_of(writer, inputs, out))
    assert r.returncode == 1 and str(out) in r.stderr and "--overwrite" in r.stderr, r.stderr
    assert out.read_bytes() == b"the user's own file\n"
    r = run_ecoat(*args_of(writer, inputs, out), "--overwrite")
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() != b"the user's own file\n"


@pytest.mark.parametrize("writer", ["synth", "thumbnail", "world"])
def test_its_own_output_is_replaced_without_overwrite(writer, inputs, tmp_path):
    out, before = make_old(writer, inputs, tmp_path)
    r = run_ecoat(*args_of(writer, inputs, out))
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("writer", ["simulate-capture", "pack"])
def test_an_empty_folder_is_filled_keeping_its_mode(writer, inputs, tmp_path):
    """A folder given as --out is filled, never replaced: its inode and mode
    stay. (Before: pack replaced it, mode and owner lost.)"""
    out = tmp_path / "given"
    out.mkdir()
    out.chmod(0o750)
    ino = out.stat().st_ino
    r = run_ecoat(*args_of(writer, inputs, out))
    assert r.returncode == 0, r.stderr
    assert out.stat().st_ino == ino and stat.S_IMODE(out.stat().st_mode) == 0o750
    assert any(out.iterdir())
    # And a second run replaces its own output there.
    r = run_ecoat(*args_of(writer, inputs, out))
    assert r.returncode == 0, r.stderr


def test_simulate_capture_refuses_a_strangers_folder(inputs, tmp_path):
    """(Before: an existing folder was written over.)"""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "captures.csv").write_text("the user's\n")
    r = run_ecoat(*args_of("simulate-capture", inputs, out))
    assert r.returncode == 1 and str(out) in r.stderr, r.stderr
    assert (out / "captures.csv").read_text() == "the user's\n"


@pytest.mark.parametrize("name", ["ecoat_atlas_7.exr", ".partial-x", "ecoat_pack.json"])
def test_pack_keeps_user_files_that_look_like_its_own(name, inputs, tmp_path):
    """A pack folder holding a user's file named like ecoat's (or a symlink
    named ecoat_pack.json) is refused; the file stays. (Before: deleted.)"""
    out = tmp_path / "pack"
    r = run_ecoat("pack", str(inputs["dataset"]), "--out", str(out))
    assert r.returncode == 0, r.stderr
    user = out / name
    if name == "ecoat_pack.json":
        keep = tmp_path / "mine.json"
        keep.write_text("{}")
        user.unlink()
        user.symlink_to(keep)
    else:
        user.write_text("mine")
    r = run_ecoat("pack", str(inputs["dataset"]), "--out", str(out))
    assert r.returncode == 1 and "not an ecoat pack" in r.stderr, r.stderr
    assert user.is_symlink() if name == "ecoat_pack.json" else user.read_text() == "mine"


def test_pack_refuses_the_current_folder(inputs, tmp_path):
    here = tmp_path / "here"
    here.mkdir()
    r = subprocess.run(
        [str(ECOAT), "pack", str(inputs["dataset"]), "--out", "."], cwd=here, capture_output=True, text=True
    )
    assert r.returncode == 1 and "current folder" in r.stderr, r.stderr
    assert not any(here.iterdir())


# ---- Numbers ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, option",
    [
        ("lookup --dataset synth:vmp --wi 30,0 --wv 30,180 --specular-k nan", "--specular-k"),
        ("lookup --dataset synth:vmp --wi nan,0 --wv 30,180", "--wi"),
        ("lifetime --dataset synth:vmp --dpi nan", "--dpi"),
        ("lifetime --dataset synth:vmp --dpi inf", "--dpi"),
        ("lookup --dataset synth:vmp --threads -5", "--threads"),
        ("synth --preset vmp --max-elevation nan --out x.exr", "--max-elevation"),
        ("world --color 1,1,1 --strength 1e999 --out w.exr", "--strength"),
        ("world --color nan,1,1 --out w.exr", "--color"),
        # Finite but out of range (before: each was taken, and wrote or printed inf or NaN).
        ("lookup --dataset synth:vmp --wi 300,0 --wv 30,180", "--wi"),
        ("lookup --dataset synth:vmp --wi 30,0 --wv 30,1e300", "--wv"),
        ("lookup --dataset synth:vmp --wi 30,0 --wv 30,180 --specular-k 1e300", "--specular-k"),
        ("lookup --dataset synth:vmp --wi 30,0 --wv 30,180 --specular-color 1e300,1,1", "--specular-color"),
        ("world --color 1e38,1e38,1e38 --out w.exr", "--color"),
        ("world --color 1,1,1 --strength 1e30 --out w.exr", "--strength"),
        ("simulate-capture --preset vmp --camera 48x36 --light-distance 1e300 --out c", "distances"),
        ("simulate-capture --preset vmp --camera 0x0 --out c", "camera size"),
        ("simulate-capture --preset vmp --camera 48x36 --exposure-jitter 1e9 --out c", "--exposure-jitter"),
        # A negative seed (before: wrapped round to 2^64 - 1 and taken).
        ("lookup --dataset synth:vmp --wi 30,0 --wv 30,180 --seed -1", "--seed"),
        ("synth --preset vmp --seed -1 --out x.exr", "--seed"),
        ("simulate-capture --preset vmp --camera 48x36 --seed -1 --out c", "--seed"),
    ],
)
def test_non_finite_and_out_of_range_numbers_are_refused_by_name(args, option, tmp_path):
    r = subprocess.run([str(ECOAT), *args.split()], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and option in r.stderr, (r.returncode, r.stderr)
    assert not any(tmp_path.iterdir())


def test_a_number_below_its_bound_is_said_in_a_line(tmp_path):
    """(Before: "not in range 0.000000 to 179769313486231570814527..." with
    all 309 digits of the largest double.)"""
    r = run_limited(["simulate-capture", "--preset", "vmp", "--camera-distance", "-1", "--out", str(tmp_path / "c")])
    assert r.returncode == 2 and "--camera-distance: '-1' must be a number above 0" in r.stderr, r.stderr
    assert len(r.stderr) < 200, r.stderr


def test_an_empty_wi_is_refused(tmp_path):
    """(Before: `--wi ''` fell through to reading queries from stdin.)"""
    r = subprocess.run(
        [str(ECOAT), "lookup", "--dataset", "synth:vmp", "--wi", "", "--wv", "30,0"],
        input="",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--wi" in r.stderr, r.stderr


@pytest.mark.parametrize("binary", [False, True], ids=["text", "binary"])
@pytest.mark.parametrize("query", [(300, 0, 30, 180), (30, 0, 30, 1e300), (-5, 0, 30, 0)])
def test_lookup_queries_on_stdin_are_held_to_the_options_range(binary, query):
    """A query on standard input is a direction as --wi and --wv are (before:
    300 degrees or 1e300 printed 0 0 0 and exit 0)."""
    args = [str(ECOAT), "lookup", "--dataset", "synth:vmp", *(["--binary"] if binary else [])]
    data = struct.pack("<6d", *query, 0.5, 0.5) if binary else " ".join(map(str, (*query, 0.5, 0.5))) + "\n"
    r = subprocess.run(args, input=data if binary else data.encode(), capture_output=True, timeout=60)
    assert r.returncode == 2 and b"THETA in 0..180" in r.stderr, r.stderr


# ---- Inputs that are not files ----------------------------------------------------------


def test_an_import_table_that_is_a_fifo_is_refused(tmp_path):
    """(Before: the importer hung on the open.)"""
    fifo = tmp_path / "captures.csv"
    os.mkfifo(fifo)
    r = run_ecoat("import", "images", str(fifo), "--out", str(tmp_path / "d.exr"))
    assert r.returncode == 1 and str(fifo) in r.stderr and "not a regular file" in r.stderr, r.stderr


def test_a_folder_given_as_a_photo_is_a_folder(tmp_path):
    """(Before: "no such file".)"""
    (tmp_path / "p.png").mkdir()
    table = tmp_path / "t.csv"
    table.write_text("file,theta_i,phi_i,theta_v,phi_v\np.png,30,0,30,180\n")
    r = run_ecoat(
        "import",
        "images",
        str(table),
        "--representation",
        "isotropic",
        "--allow-missing",
        "--whole-photo",
        "--out",
        str(tmp_path / "d.exr"),
    )
    assert r.returncode == 1 and "p.png" in r.stderr and "is a folder" in r.stderr, r.stderr


# Every command's path options and arguments, each given a name that is not
# UTF-8 (BAD) while the others are good: (command line, the name shown).
NON_UTF8 = {
    "synth --out": ("synth --preset vmp --out BAD", "--out"),
    "synth --params": ("synth --preset vmp --params BAD --out OK.exr", "--params"),
    "lookup --dataset": ("lookup --dataset BAD --wi 30,0 --wv 30,180", "--dataset"),
    "lifetime --dataset": ("lifetime --dataset BAD", "--dataset"),
    "pack dataset": ("pack BAD --out OK", "dataset"),
    "pack --out": ("pack DATASET --out BAD", "--out"),
    "thumbnail dataset": ("thumbnail BAD --out OK.png", "dataset"),
    "thumbnail --out": ("thumbnail DATASET --out BAD", "--out"),
    "fit-specular dataset": ("fit-specular BAD --out OK.exr", "dataset"),
    "fit-specular --out": ("fit-specular BTF --out BAD", "--out"),
    "import images table": ("import images BAD --corners --out OK.exr", "table"),
    "import images --out": ("import images TABLE --corners --out BAD", "--out"),
    "import images --white-reference": (
        "import images TABLE --corners --white-reference BAD --out OK.exr",
        "--white-reference",
    ),
    "import merl file": ("import merl BAD --out OK.exr", "file"),
    "import merl --out": ("import merl MERL --out BAD", "--out"),
    "import utia dir": ("import utia BAD --out OK.exr", "dir"),
    "world --image": ("world --image BAD --out OK.exr", "--image"),
    "world --out": ("world --color 1,1,1 --out BAD", "--out"),
    "world --map": ("world --color 1,1,1 --out OK.exr --map BAD", "--map"),
    "world --ocio-config": ("world --image DATASET --ocio-config BAD --out OK.exr", "--ocio-config"),
    "simulate-capture --out": ("simulate-capture --preset vmp --out BAD", "--out"),
    "simulate-capture --params": ("simulate-capture --preset vmp --params BAD --out OK", "--params"),
}


@pytest.mark.parametrize("case", sorted(NON_UTF8))
def test_a_non_utf8_name_is_refused_naming_the_option(case, inputs, tmp_path):
    """Every command's every path: a name that is not UTF-8 is refused before
    anything runs, exit 2, naming the option (or argument) and showing the
    name with its stray byte as \\xNN; nothing written. (Before: only pack
    checked, and the others failed in a JSON library, named nothing, or wrote
    a manifest no reader takes.)"""
    line, option = NON_UTF8[case]
    bad = bytes(tmp_path) + b"/caf\xe9.exr"
    Path(os.fsdecode(bad)).write_bytes(inputs["dataset"].read_bytes())  # it exists: only its name is wrong
    given = {
        "DATASET": inputs["dataset"],
        "BTF": inputs["btf"],
        "TABLE": inputs["table"],
        "MERL": inputs["merl"],
    }
    args = []
    for word in line.split():
        if word == "BAD":
            args.append(bad)
        elif word.startswith("OK"):
            args.append(os.fsencode(tmp_path / word))
        else:
            args.append(os.fsencode(str(given.get(word, word))))
    before = entries(tmp_path)
    r = subprocess.run([os.fsencode(ECOAT), *args], capture_output=True, timeout=60)
    err = r.stderr.decode("utf-8")  # the message itself is UTF-8
    assert r.returncode == 2, (r.returncode, err)
    assert option in err and "not UTF-8" in err and "caf\\xe9.exr" in err, err
    assert entries(tmp_path) == before


# ---- Inputs that are not files, outputs that are not files, texts from a library ----


def test_a_fifo_given_as_a_world_image_or_an_ocio_config_is_refused_at_once(tmp_path):
    """OpenImageIO and OpenColorIO would block on a FIFO for ever (before: a
    hang until killed; the image was "no such file")."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    picture = ROOT / "docs" / "images" / "product-shot.png"
    for args in (
        ["world", "--image", str(fifo), "--out", str(tmp_path / "w.exr")],
        ["world", "--image", str(picture), "--colorspace", "srgb", "--ocio-config", str(fifo)],
    ):
        if "--out" not in args:
            args += ["--out", str(tmp_path / "w.exr")]
        r = run_limited(args, timeout=30)
        assert r.returncode == 1 and f"'{fifo}': not a regular file" in r.stderr, r.stderr
    assert entries(tmp_path) == {"fifo"}


@pytest.mark.skipif(os.geteuid() != 0, reason="making a device node needs root")
def test_a_device_given_as_out_is_never_replaced_even_when_told(tmp_path):
    """`--out` naming a device node (a copy of /dev/null's) with --overwrite:
    refused, the node left a node. (Before: replaced by a regular file; as
    root on /dev/null itself, the system's.)"""
    node = tmp_path / "null"
    os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    r = run_limited(["synth", "--preset", "lambert", "--tile-size", "2", "--out", str(node), "--overwrite"])
    assert r.returncode == 1 and "not a regular file" in r.stderr, r.stderr
    assert stat.S_ISCHR(node.lstat().st_mode)


def test_values_that_a_header_or_a_table_cannot_hold_are_refused_by_name(tmp_path):
    # --max-elevation 1e-300 is 0 as the header's 32-bit float: every reader refused the file it made.
    r = run_limited(["synth", "--preset", "lambert", "--max-elevation", "1e-300", "--out", str(tmp_path / "a.exr")])
    assert r.returncode == 2 and "max-elevation" in r.stderr, r.stderr
    # A photo named by a number in a JSON table (before: read as the photo '5').
    table = tmp_path / "t.json"
    table.write_text(json.dumps([{"file": 5, "theta_i": 10, "phi_i": 0, "theta_v": 10, "phi_v": 180}]))
    r = run_limited(["import", "images", str(table), "--whole-photo", "--out", str(tmp_path / "b.exr")])
    assert r.returncode == 1 and "'file' is 5, not a photo's name" in r.stderr, r.stderr
    # A JSON library's own tags stay out of the messages.
    params = tmp_path / "p.json"
    params.write_text('{"a": NaN}')
    r = run_limited(["synth", "--preset", "vmp", "--params", str(params), "--out", str(tmp_path / "c.exr")])
    assert r.returncode != 0 and "p.json" in r.stderr and "json.exception" not in r.stderr, r.stderr
    assert entries(tmp_path) == {"t.json", "p.json"}


def test_inputs_without_end_are_bounded(tmp_path):
    """Standard input that never ends (/dev/zero: every 48 bytes a valid
    query) and a table of a million rows were read until memory or patience
    ran out (2.9 GB after 8 s; 265 s and 700 MB): both are refused by count."""
    dataset = tmp_path / "a.exr"
    assert run_limited(["synth", "--preset", "lambert", "--tile-size", "2", "--out", str(dataset)]).returncode == 0
    with open("/dev/zero", "rb") as zero:
        r = subprocess.run(
            [str(ECOAT), "lookup", "--dataset", str(dataset), "--binary"],
            stdin=zero,
            capture_output=True,
            timeout=120,
        )
    assert r.returncode == 2 and b"more than 16777216 queries" in r.stderr and not r.stdout, r.stderr
    table = tmp_path / "big.csv"
    table.write_text("file,theta_i,phi_i,theta_v,phi_v\n" + "p.png,10,0,10,180\n" * 100001)
    r = run_limited(["import", "images", str(table), "--whole-photo", "--out", str(tmp_path / "b.exr")])
    assert r.returncode == 1 and "more than 100000 rows" in r.stderr and "big.csv" in r.stderr, r.stderr


def test_a_long_legal_name_is_written_and_its_temporaries_fit(tmp_path):
    """A 249-byte name (the limit is 255): the temporary, 25 bytes longer,
    carries the name cut to 200 bytes, in both namings (before: "File name
    too long" for every name of 235 to 255 bytes)."""
    from ecoat import outputs

    name = "é" * 100 + "g" * 45 + ".exr"  # 249 bytes of UTF-8, é cut nowhere
    assert len(os.fsencode(name)) == 249
    out = tmp_path / name
    assert len(os.fsencode(outputs.temporary_name(name))) <= 255
    stale = tmp_path / outputs.temporary_name(name, pid=dead_pid())
    stale.write_bytes(b"half")
    r = run_limited(["synth", "--preset", "lambert", "--tile-size", "2", "--out", str(out)])
    assert r.returncode == 0, r.stderr
    assert entries(tmp_path) == {name}  # the add-on's stale temporary of it removed by the command line
