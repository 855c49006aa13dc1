"""Files the add-on writes whole or not at all: the temporary name a file is
written under beside its target, and whether a rendered frame's EXR and PNG
read back complete.

No bpy here: plain functions, tested with pytest.

A file is written under a temporary name in its target's folder and renamed
into place (a rename within one folder is atomic), so an interrupted write
never leaves a file that looks done. The name is the command line's
(plugin/src/core/atomic_file.cpp, docs/robustness.md): ``.NAME.ecoat-PID-RRRRCCCC``,
the process id, four random characters and four that check the rest, so that
a killed writer's temporary is told from a running one's and from a
stranger's look-alike, and either side removes the other's stale ones.
"""

from __future__ import annotations

import glob
import os
import secrets
import stat
import struct
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path

TEMP_TAG = ".ecoat-"
STAGING_MARKER = ".ecoat-staging"
_ALPHABET = "abcdefghijklmnopqrstuvwxyz0123456789"


def _name_check(name: str, pid: str, random: str) -> str:
    """FNV-1a over the target's name, the pid and the random part (each
    followed by 0xff), four characters in base 36: atomic_file.cpp's."""
    h = 1469598103934665603
    for part in (name, pid, random):
        for c in part.encode("utf-8", "surrogateescape"):
            h = ((h ^ c) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
        h = ((h ^ 0xFF) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    out = ""
    for _ in range(4):
        out += _ALPHABET[h % 36]
        h //= 36
    return out


def _stem(name: str) -> str:
    """The target's name as its temporaries carry it: at most 200 bytes of
    UTF-8, cut at a character, so the temporary's name stays within 255
    (atomic_file.cpp's temporary_stem)."""
    raw = os.fsencode(name)
    if len(raw) <= 200:
        return name
    cut = 200
    while cut > 0 and raw[cut] & 0xC0 == 0x80:
        cut -= 1
    return os.fsdecode(raw[:cut])


def temporary_name(name: str, pid: int | None = None, random: str | None = None) -> str:
    """The temporary's file name for a target called `name`."""
    name = _stem(name)
    pid_text = str(os.getpid() if pid is None else pid)
    random = random or "".join(secrets.choice(_ALPHABET) for _ in range(4))
    return f".{name}{TEMP_TAG}{pid_text}-{random}{_name_check(name, pid_text, random)}"


_own: dict[tuple[int, Path], str] = {}


def partial_path(path: Path) -> Path:
    """Where `path` is written before it is renamed into place: this process's
    own name for it, beside it (the same name each time it is asked)."""
    path = Path(path)
    key = (os.getpid(), path.absolute())
    if key not in _own:
        _own[key] = temporary_name(path.name)
    return path.with_name(_own[key])


def _parse(tmp: Path) -> tuple[str, int] | None:
    """(the target's name, the writer's pid) of an ecoat temporary's name, or
    None where the name is not one (its check fails)."""
    file = tmp.name
    tag = file.rfind(TEMP_TAG)
    if not file.startswith(".") or tag < 2:
        return None
    name, rest = file[1:tag], file[tag + len(TEMP_TAG) :]
    pid, _, tail = rest.partition("-")
    if not pid.isdigit() or len(pid) > 9 or len(tail) != 8 or _name_check(name, pid, tail[:4]) != tail[4:]:
        return None
    return name, int(pid)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # alive, another user's
        return True
    return True


def _started(pid: int) -> float | None:
    """When process `pid` started (seconds since the epoch), or None where
    /proc cannot tell: field 22 of /proc/PID/stat (clock ticks after boot)
    plus /proc/stat's btime."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text(errors="replace")
        ticks = float(fields[fields.rindex(")") + 1 :].split()[19])  # the name may hold spaces
        lines = Path("/proc/stat").read_text().splitlines()
        boot = next(float(line.split()[1]) for line in lines if line.startswith("btime "))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def is_stale(tmp: Path) -> bool:
    """Whether `tmp` is a temporary ecoat made (its name checks) whose writer
    is gone, this user's, and a regular file or a folder with ecoat's
    staging marker: what may be removed. A stranger's file never is. A
    writer's pid taken by a process that started after the temporary was
    last written (a pid reused) counts as gone, as in atomic_file.cpp."""
    parsed = _parse(tmp)
    if parsed is None or parsed[1] == os.getpid():
        return False
    try:
        st = tmp.lstat()
        if st.st_uid != os.geteuid():
            return False
        if stat.S_ISDIR(st.st_mode):
            st = (tmp / STAGING_MARKER).lstat()
            if st.st_uid != os.geteuid() or not stat.S_ISREG(st.st_mode):
                return False
        elif not stat.S_ISREG(st.st_mode):
            return False
    except OSError:
        return False
    if not _alive(parsed[1]):
        return True
    started = _started(parsed[1])
    return started is not None and started > st.st_mtime + 2.0


def own_partials(folder: Path) -> Iterator[Path]:
    """This process's temporaries in `folder` (what a stop removes)."""
    pid = os.getpid()
    return (p for p in Path(folder).glob(f".*{TEMP_TAG}{pid}-*") if (_parse(p) or ("", -1))[1] == pid)


def remove_stale_partials(targets: Iterable[Path]) -> None:
    """The temporaries of `targets` that a killed process (SIGKILL, a power
    cut) left: ecoat's own (is_stale), whose writer is gone. A running
    process's, and anything else, are kept."""
    import shutil

    for target in targets:
        target = Path(target)
        stem = _stem(target.name)
        for tmp in target.parent.glob(f".{glob.escape(stem)}{TEMP_TAG}*"):
            parsed = _parse(tmp)
            if parsed and parsed[0] == stem and is_stale(tmp):
                if tmp.is_dir():
                    shutil.rmtree(tmp, ignore_errors=True)
                else:
                    tmp.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    """`text` into `path` whole or not at all: written and flushed to disk
    under this process's temporary name, then renamed; the temporary removed
    on failure. Raises OSError."""
    path = Path(path)
    tmp = partial_path(path)
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# ---- A frame is done only when both its files read back whole.

# Scanlines per compressed chunk, by OpenEXR compression code.
_EXR_LINES_PER_CHUNK = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256}


def exr_problem(path: Path) -> str | None:
    """Why an OpenEXR file is not complete (header, offset table, every chunk
    inside the file), or None. Reads the container, not the pixels."""
    try:
        data = Path(path).read_bytes()
        if len(data) < 8 or data[:4] != b"\x76\x2f\x31\x01":
            return "not an OpenEXR file"
        flags = struct.unpack_from("<I", data, 4)[0]
        if flags & 0x1A00:  # tiled, deep or multi-part: not what Blender writes here
            return None if len(data) > 1024 else "too short"
        pos, attrs = 8, {}
        while data[pos] != 0:
            name_end = data.index(b"\0", pos)
            type_end = data.index(b"\0", name_end + 1)
            (size,) = struct.unpack_from("<i", data, type_end + 1)
            attrs[data[pos:name_end]] = data[type_end + 5 : type_end + 5 + size]
            pos = type_end + 5 + size
        pos += 1
        _, ymin, _, ymax = struct.unpack("<4i", attrs[b"dataWindow"])
        lines = _EXR_LINES_PER_CHUNK.get(attrs[b"compression"][0], 1)
        chunks = (ymax - ymin + lines) // lines
        offsets = struct.unpack_from(f"<{chunks}Q", data, pos)
        for offset in offsets:
            (size,) = struct.unpack_from("<i", data, offset + 4)
            if offset < pos or size < 0 or offset + 8 + size > len(data):
                return "truncated: a chunk lies beyond the end of the file"
    except (OSError, KeyError, IndexError, ValueError, struct.error) as e:
        return f"unreadable: {e or 'truncated'}"
    return None


def png_problem(path: Path) -> str | None:
    """Why a PNG is not complete (every chunk's CRC, IEND, the image data
    decompresses), or None."""
    try:
        data = Path(path).read_bytes()
        if data[:8] != b"\x89PNG\r\n\x1a\n":
            return "not a PNG file" if data else "empty"
        pos, idat, ended = 8, [], False
        while pos < len(data) and not ended:
            size, kind = struct.unpack_from(">I4s", data, pos)
            body = data[pos + 8 : pos + 8 + size]
            if len(body) != size or pos + 12 + size > len(data):
                return "truncated"
            if zlib.crc32(kind + body) != struct.unpack_from(">I", data, pos + 8 + size)[0]:
                return f"chunk {kind.decode(errors='replace')} is corrupt"
            idat += [body] if kind == b"IDAT" else []
            ended = kind == b"IEND"
            pos += 12 + size
        if not ended or not idat:
            return "truncated"
        zlib.decompress(b"".join(idat))
    except (OSError, struct.error, zlib.error) as e:
        return f"unreadable: {e}"
    return None


def frame_problem(exr: Path, png: Path) -> str | None:
    """Why a frame's pair of files is not done (one missing or incomplete), or None."""
    for path, check in ((Path(exr), exr_problem), (Path(png), png_problem)):
        if not path.is_file():
            return f"'{path.name}' is missing"
        problem = check(path)
        if problem:
            return f"'{path.name}' {problem}"
    return None
