"""Writes a corpus of malformed dataset files: the fuzz target's seeds and the
corpus test's inputs (tests/python/test_corpus.py).

    .venv/bin/python tests/fuzz/make_corpus.py --ecoat build/bin/ecoat --out DIR

Two small valid datasets are made with `ecoat synth` (bivariate isotropic,
83 tiles of 8 x 8 px, and a BTF of 4 x 4 px tiles with a specular lobe); every
other file is one of them broken in one way: a header attribute wrong, missing
or of the wrong type (with oiiotool), the pixels of the wrong kind, or the
bytes cut, flipped or replaced. DIR/corpus.json maps each file name to words
that the reader's message about it must contain (lower case), so that a test
can check the fault is named, not only that the command failed.
"""

from __future__ import annotations

import argparse
import json
import random
import struct
import subprocess
import sys
from pathlib import Path

# The attributes every dataset must carry (plugin/include/ecoat/dataset.h).
REQUIRED = [
    f"ecoat:{name}"
    for name in (
        "format_version representation step_theta_h step_theta_d step_phi_d step_phi_h max_elevation "
        "azimuth_separation slot_count tile_width tile_height atlas_columns tile_size_mm colorspace quantity "
        "units source"
    ).split()
]


def oiiotool(*args: str) -> None:
    subprocess.run(["oiiotool", *args], check=True, capture_output=True)


def exr_header(data: bytes) -> tuple[list[tuple[str, str, bytes]], int]:
    """The attributes (name, type, value) of a single-part EXR, and where the header ends."""
    pos, attrs = 8, []
    while data[pos] != 0:
        name_end = data.index(b"\0", pos)
        type_end = data.index(b"\0", name_end + 1)
        (size,) = struct.unpack_from("<i", data, type_end + 1)
        value_at = type_end + 5
        name, kind = data[pos:name_end].decode(), data[name_end + 1 : type_end].decode()
        attrs.append((name, kind, data[value_at : value_at + size]))
        pos = value_at + size
    return attrs, pos + 1


def with_header(data: bytes, attrs: list[tuple[str, str, bytes]]) -> bytes:
    """The same file with its header rewritten (the offset table is not moved, so it points off)."""
    _, end = exr_header(data)
    head = bytearray(data[:8])
    for name, kind, value in attrs:
        head += name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value
    return bytes(head) + b"\0" + data[end:]


def make(ecoat: str, out: Path, fuzz_seeds: bool = False) -> dict[str, str]:
    out.mkdir(parents=True, exist_ok=True)
    base, btf = out / "valid-bivariate.exr", out / "valid-btf.exr"
    synth = [ecoat, "--log-level", "warning", "synth", "--seed", "1"]
    subprocess.run(
        [
            *synth,
            *"--preset metallic --representation bivariate-isotropic --tile-size 8 --out".split(),
            str(base),
        ],
        check=True,
    )
    subprocess.run(
        [*synth, "--preset", "metallic", "--representation", "btf", "--tile-size", "4", "--out", str(btf)], check=True
    )
    expect: dict[str, str] = {}

    # Every edited copy is made by one oiiotool run (each copy read anew onto
    # its stack, edited, written): about 70 processes' start-up (0.3 s each
    # with Debian's OpenImageIO) became one. `-d` holds for every later
    # output, so the copies of another pixel type go last; no file carries
    # the whole command line (--nosoftwareattrib).
    edits_queued: list[str] = []

    def attr(name: str, words: str, *edits: str, source: Path = base) -> None:
        edits_queued.extend(["-i", str(source), *edits, "-o", str(out / name)])
        expect[name] = words

    def setf(key: str, value: str) -> tuple[str, ...]:
        return ("--attrib:type=float", f"ecoat:{key}", value)

    def seti(key: str, value: str) -> tuple[str, ...]:
        return ("--attrib:type=int", f"ecoat:{key}", value)

    def sets(key: str, value: str) -> tuple[str, ...]:
        return ("--attrib:type=string", f"ecoat:{key}", value)

    # The grid: steps that hang, overflow or make no sense.
    for label, value in [
        ("0.001", "0.001"),
        ("0.005", "0.005"),
        ("1e-9", "1e-9"),
        ("-5", "-5"),
        ("0", "0"),
        ("nan", "nan"),
        ("inf", "inf"),
        ("100", "100"),
    ]:
        attr(f"step-theta-h-{label}.exr", "ecoat:step_theta_h", *setf("step_theta_h", value))
    attr("step-theta-d-1e-9.exr", "ecoat:step_theta_d", *setf("step_theta_d", "1e-9"))
    attr("step-phi-d-nan.exr", "ecoat:step_phi_d", *sets("representation", "isotropic"), *setf("step_phi_d", "nan"))
    attr("step-phi-h-25.exr", "ecoat:step_phi_h", *sets("representation", "anisotropic"), *setf("step_phi_h", "25"))
    if not fuzz_seeds:  # a legal 1 degree grid: 0.3 s to plan, ten times that under the sanitizers
        attr(
            "grid-one-degree.exr",
            "ecoat:slot_count",
            *sets("representation", "isotropic"),
            *setf("step_theta_h", "1"),
            *setf("step_theta_d", "1"),
            *setf("step_phi_d", "1"),
        )
    attr(
        "grid-too-many-cells.exr",
        "cells",
        *sets("representation", "isotropic"),
        *setf("step_theta_h", "0.1"),
        *setf("step_theta_d", "0.1"),
        *setf("step_phi_d", "0.1"),
    )
    for label, value in [("0", "0"), ("95", "95"), ("nan", "nan")]:
        attr(f"max-elevation-{label}.exr", "ecoat:max_elevation", *setf("max_elevation", value))
    attr("max-elevation-tiny.exr", "ecoat:slot_count", *setf("max_elevation", "0.001"))
    attr("phi-d-120.exr", "ecoat:phi_d", *setf("phi_d", "120"))
    attr("refraction-ior-7.exr", "ecoat:refraction_ior", *setf("refraction_ior", "7"))
    attr("refraction-ior-nan.exr", "ecoat:refraction_ior", *setf("refraction_ior", "nan"))
    attr("azimuth-separation-200.exr", "ecoat:azimuth_separation", *setf("azimuth_separation", "200"))
    # Counts and sizes.
    for label, value in [("0", "0"), ("-1", "-1"), ("huge", "2147483647"), ("84", "84")]:
        attr(f"slot-count-{label}.exr", "ecoat:slot_count", *seti("slot_count", value))
    attr("tile-width-0.exr", "ecoat:tile_width", *seti("tile_width", "0"))
    attr("tile-width-5000.exr", "ecoat:tile_width", *seti("tile_width", "5000"))
    attr("tile-4096.exr", "image is", *seti("tile_width", "4096"), *seti("tile_height", "4096"))
    attr("atlas-columns-0.exr", "ecoat:atlas_columns", *seti("atlas_columns", "0"))
    attr("atlas-columns-huge.exr", "ecoat:atlas_columns", *seti("atlas_columns", "1000000000"))
    for label, value in [("0", "0"), ("nan", "nan"), ("-1", "-1")]:
        attr(f"tile-size-mm-{label}.exr", "ecoat:tile_size_mm", *setf("tile_size_mm", value))
    # Identity and meaning.
    attr("format-version-2.exr", "version 2", *seti("format_version", "2"))
    attr("representation-unknown.exr", "spherical", *sets("representation", "spherical"))
    attr("colorspace-acescg.exr", "acescg", *sets("colorspace", "acescg"))
    attr("quantity-radiance.exr", "radiance", *sets("quantity", "radiance"))
    # Wrong types are wrong types, not missing attributes.
    attr("type-step-string.exr", "ecoat:step_theta_h is a string", *sets("step_theta_h", "five"))
    attr("type-slots-float.exr", "ecoat:slot_count is a float", *setf("slot_count", "83.5"))
    attr("type-tile-string.exr", "ecoat:tile_width is a string", *sets("tile_width", "8"))
    attr("type-version-string.exr", "ecoat:format_version is a string", *sets("format_version", "1"))
    attr("type-representation-int.exr", "ecoat:representation is an int", *seti("representation", "3"))
    for key in REQUIRED:
        words = "not an ecoat dataset" if key == "ecoat:format_version" else key
        attr(f"missing-{key[6:].replace('_', '-')}.exr", words, "--eraseattrib", key)
    # The BTF's specular lobe: NaN, infinite or negative colours are refused.
    for label, value in [("nan", "nan"), ("inf", "inf"), ("-50", "-50")]:
        attr(f"btf-specular-color-{label}.exr", "ecoat:specular_color_r", *setf("specular_color_r", value), source=btf)
    attr("btf-specular-alpha-0.exr", "ecoat:specular_alpha", *setf("specular_alpha", "0"), source=btf)
    attr("btf-specular-k-negative.exr", "ecoat:specular_k", *setf("specular_k", "-1"), source=btf)
    attr("btf-specular-lacks-alpha.exr", "ecoat:specular_alpha", "--eraseattrib", "ecoat:specular_alpha", source=btf)
    # Pixels of the wrong kind.
    attr("pixels-deep.exr", "deep", "--ch", "R,G,B,Z=0.5", "--deepen")
    attr("pixels-xyz.exr", "xyz", "--chnames", "X,Y,Z")
    attr("pixels-grey.exr", "channels", "--ch", "R")
    attr("pixels-layer.exr", "channels", "--chnames", "diffuse.R,diffuse.G,diffuse.B")
    attr("pixels-nan.exr", "nan", "--mulc", "nan")
    attr("pixels-negative.exr", "-", "--mulc", "-1")
    attr("pixels-inf.exr", "inf", "--mulc", "inf")
    attr("data-window-offset.exr", "data window", "--origin", "+5+5")
    # Other formats under an .exr name, and another pixel type.
    edits_queued.extend(["-i", str(base), "-o", str(out / "renamed.tif")])
    edits_queued.extend(["-i", str(base), "-d", "uint32", "-o", str(out / "pixels-uint.exr")])
    expect["pixels-uint.exr"] = "uint"
    edits_queued.extend(["-i", str(base), "-d", "uint8", "-o", str(out / "renamed.png")])
    oiiotool("--nosoftwareattrib", *edits_queued)
    (out / "renamed.png").rename(out / "renamed-png.exr")
    expect["renamed-png.exr"] = "png"
    (out / "renamed.tif").rename(out / "renamed-tiff.exr")
    expect["renamed-tiff.exr"] = "tiff"

    # Bytes: truncated, corrupt, replaced, renamed.
    data = base.read_bytes()
    attrs, header_end = exr_header(data)

    def raw(name: str, words: str, content: bytes) -> None:
        (out / name).write_bytes(content)
        expect[name] = words

    raw("empty.exr", "not an openexr file", b"")
    raw("one-byte.exr", "not an openexr file", data[:1])
    raw("header-only.exr", "", data[:header_end])
    for percent in (10, 50, 90, 99):
        raw(f"truncated-{percent}.exr", "", data[: len(data) * percent // 100])
    rng = random.Random(14)
    raw("random-8k.exr", "not an openexr file", bytes(rng.randrange(256) for _ in range(8192)))
    raw("zeros-8k.exr", "not an openexr file", bytes(8192))
    flipped = bytearray(data)
    for at in range(header_end + 200, len(flipped), 97):
        flipped[at] ^= 0x5A
    raw("corrupt-chunks.exr", "", bytes(flipped))
    offsets = bytearray(data)
    for at in range(header_end, header_end + 8 * 5):  # the line offset table, pointed off the end
        offsets[at] = 0x7F
    raw("offset-table-off-end.exr", "", bytes(offsets))

    # Headers that claim far more than the file holds: 83 tiles of 4096^2 px
    # in a few kilobytes (the data window and the tile size patched together).
    def patched(changes: dict[str, bytes]) -> bytes:
        return with_header(data, [(n, t, changes.get(n, v)) for n, t, v in attrs])

    box = struct.pack("<4i", 0, 0, 10 * 4096 - 1, 9 * 4096 - 1)
    raw(
        "claims-16gb.exr",
        "",
        patched(
            {
                "dataWindow": box,
                "displayWindow": box,
                "ecoat:tile_width": struct.pack("<i", 4096),
                "ecoat:tile_height": struct.pack("<i", 4096),
            }
        ),
    )
    raw("claims-2g-lines.exr", "", patched({"dataWindow": struct.pack("<4i", 0, 0, 79, 2**31 - 2)}))
    # An attribute declaring 2 GB: OpenEXR allocates what it declares before reading.
    at = data.index(b"ecoat:source\0string\0") + len(b"ecoat:source\0string\0")
    raw("attribute-declares-2gb.exr", "bytes declared", data[:at] + struct.pack("<i", 2**31 - 1) + data[at + 4 :])
    return expect


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ecoat", required=True, help="the ecoat binary")
    parser.add_argument("--out", required=True, help="folder to write the corpus into")
    parser.add_argument("--fuzz-seeds", action="store_true", help="leave out the inputs that are slow to read")
    args = parser.parse_args(argv)
    out = Path(args.out)
    expect = make(args.ecoat, out, args.fuzz_seeds)
    (out / "corpus.json").write_text(json.dumps(expect, indent=1, sort_keys=True) + "\n")
    print(f"make_corpus: {len(expect)} malformed files in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
