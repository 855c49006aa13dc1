"""Files the add-on writes whole or not at all: the temporary name a file is
written under beside its target, and whether a rendered frame's EXR and PNG
read back complete.

No bpy here: plain functions, tested with pytest.

A file is written as ``.partial-<pid>-<name>`` in its target's folder and
renamed into place (a rename within one folder is atomic), so an interrupted
write never leaves a file that looks done. The process id tells a running
writer's temporary from one a killed process left behind.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path

PARTIAL_PREFIX = ".partial-"


def partial_path(path: Path) -> Path:
    """Where `path` is written before it is renamed into place: this process's
    own name for it, beside it."""
    path = Path(path)
    return path.with_name(f"{PARTIAL_PREFIX}{os.getpid()}-{path.name}")


def own_partials(folder: Path) -> Iterator[Path]:
    """This process's temporaries in `folder` (what a stop removes)."""
    return Path(folder).glob(f"{PARTIAL_PREFIX}{os.getpid()}-*")


def remove_stale_partials(targets: Iterable[Path]) -> None:
    """The temporaries of `targets` that a killed process (SIGKILL, a power
    cut) left: those whose process is gone. A running process's are kept."""
    for target in targets:
        target = Path(target)
        for tmp in target.parent.glob(f"{PARTIAL_PREFIX}*-{target.name}"):
            pid = tmp.name[len(PARTIAL_PREFIX) :].split("-", 1)[0]
            if not pid.isdigit() or int(pid) == os.getpid():
                continue
            try:
                os.kill(int(pid), 0)
            except ProcessLookupError:
                tmp.unlink(missing_ok=True)
            except OSError:  # alive, another user's
                pass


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
