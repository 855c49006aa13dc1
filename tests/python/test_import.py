"""Captures to datasets through the command line: simulate-capture, import
images|merl|utia, and the refusals of bad input (exit 1, a message naming the
file and the row, nothing written).

References come from `ecoat lookup` on synth:NAME or on a synth dataset, not
from the importer.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from conftest import leftovers, run_ecoat


def simulate(out: Path, *opts: str) -> Path:
    r = run_ecoat("--log-level", "warning", "simulate-capture", "--out", str(out), *opts)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def lambert_capture(tmp_path_factory) -> Path:
    """A small 8-bit capture of the white Lambertian: 83 photos and their white reference."""
    return simulate(
        tmp_path_factory.mktemp("capture") / "lambert",
        *"--preset lambert --camera 96x72 --format png --exposure-jitter 1".split(),
    )


def texel_values(dataset: Path, tile: int, samples: list[dict]) -> np.ndarray:
    """Every texel centre of every sample, looked up through the CLI: [sample, texel, rgb]."""
    lines = []
    for s in samples:
        for y in range(tile):
            for x in range(tile):
                lines.append(
                    f"{s['theta_i']} {s['phi_i']} {s['theta_v']} {s['phi_v']} {(x + 0.5) / tile} {(y + 0.5) / tile}"
                )
    r = run_ecoat("lookup", "--dataset", str(dataset), stdin="\n".join(lines) + "\n")
    assert r.returncode == 0, r.stderr
    v = np.array([[float(t) for t in line.split()] for line in r.stdout.splitlines()])
    return v.reshape(len(samples), tile * tile, 3)


def read_rows(table: Path) -> list[dict]:
    with table.open() as f:
        return list(csv.DictReader(f))


def write_rows(table: Path, rows: list[dict]) -> Path:
    with table.open("w", newline="", encoding="utf-8", errors="surrogateescape") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    return table


def import_images(table: Path, out: Path, *opts: str):
    return run_ecoat("import", "images", str(table), "--out", str(out), *opts)


def test_round_trip_of_the_white_lambertian(lambert_capture, tmp_path):
    """Markers, 8-bit sRGB, exposure jitter and the white reference give 1/pi
    everywhere: each texel within 2% (8-bit noise), the mean within 0.5%."""
    out = tmp_path / "lambert.exr"
    r = import_images(
        lambert_capture / "captures.csv",
        out,
        *"--markers auto --white-reference".split(),
        str(lambert_capture / "white.csv"),
        "--tile-size",
        "4",
    )
    assert r.returncode == 0, r.stderr
    samples = [
        {k: float(v) for k, v in row.items() if k.startswith(("theta", "phi"))}
        for row in read_rows(lambert_capture / "captures.csv")
    ]
    got = texel_values(out, 4, samples[::7])
    truth = 1.0 / np.pi  # the lambert preset (synth:lambert)
    assert np.all(np.abs(got / truth - 1.0) < 0.02), np.abs(got / truth - 1).max()
    assert abs(got.mean() / truth - 1.0) < 0.005


def test_round_trip_of_a_flaky_coating_keeps_the_mean(tmp_path):
    """polychromatic through 320 x 240 linear EXR photos, the camera 20 m and
    the light 10 m away, the tile found by its markers and resampled to 8 px,
    against synth of the same preset with texels integrated as
    densely as a camera's footprint (24 x 24 sub-points 0.133 of a flake
    apart: 3.2 flakes across, as 32 x 32 a tenth apart gave, at 0.44 of its
    time and within 0.6 dB of it), both read back by `ecoat lookup` at the texel centres. The
    issue's bounds: each tile at >= 30 dB PSNR (its own peak), the mean BRDF
    within 2%."""
    cap = simulate(
        tmp_path / "poly",
        *"--preset polychromatic --camera 320x240 --format exr --camera-distance 20000 --light-distance 10000".split(),
    )
    out = tmp_path / "poly.exr"
    r = import_images(
        cap / "captures.csv",
        out,
        *"--markers auto --white-reference".split(),
        str(cap / "white.csv"),
        "--tile-size",
        "8",
    )
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref.exr"
    r = run_ecoat(
        *"synth --preset polychromatic --representation bivariate-isotropic --tile-size 8".split(),
        *"--param pixel_samples=24 --param sample_spacing=0.1333 --out".split(),
        str(ref),
    )
    assert r.returncode == 0, r.stderr
    samples = [
        {k: float(v) for k, v in row.items() if k.startswith(("theta", "phi"))}
        for row in read_rows(cap / "captures.csv")
    ]
    got, want = texel_values(out, 8, samples), texel_values(ref, 8, samples)
    mse = ((got - want) ** 2).mean(axis=(1, 2))
    psnr = 10 * np.log10(want.max(axis=(1, 2)) ** 2 / np.maximum(mse, 1e-30))
    assert psnr.min() >= 30.0, (psnr.min(), samples[int(psnr.argmin())])
    assert abs(got.mean() / want.mean() - 1.0) < 0.02


def test_merl_file_of_a_white_lambertian(tmp_path):
    """A MERL file written from the published layout (int32 90 90 180, then R,
    G, B float64 planes, scaled by 1/1500, 1.15/1500, 1.66/1500) holding 1/pi
    imports to 1/pi (half-float storage: 1e-3)."""
    n = 90 * 90 * 180
    path = tmp_path / "white.binary"
    with path.open("wb") as f:
        f.write(struct.pack("<3i", 90, 90, 180))
        for scale in (1.0 / 1500, 1.15 / 1500, 1.66 / 1500):
            f.write(np.full(n, (1 / np.pi) / scale, dtype="<f8").tobytes())
    out = tmp_path / "merl.exr"
    r = run_ecoat("import", "merl", str(path), "--representation", "bivariate-isotropic", "--out", str(out))
    assert r.returncode == 0, r.stderr
    v = texel_values(out, 1, [{"theta_i": 30, "phi_i": 0, "theta_v": 40, "phi_v": 180}])
    assert np.allclose(v, 1 / np.pi, rtol=1e-3)


# ---- Bad input: exit 1, the file and the row named, nothing written ----------


def corrupt(capture: Path, tmp_path: Path, change) -> Path:
    """A copy of the capture's table, edited by `change(rows, folder)`."""
    folder = tmp_path / "bad"
    shutil.copytree(capture, folder)
    rows = read_rows(folder / "captures.csv")
    change(rows, folder)
    return write_rows(folder / "captures.csv", rows)


def unreadable(rows, folder):
    (folder / "photos" / "broken.png").write_bytes(b"not a png at all")
    rows[2]["file"] = "photos/broken.png"


def out_of_range(rows, folder):
    rows[3]["theta_i"] = "95"


def not_a_number(rows, folder):
    rows[4]["theta_v"] = "abc"


def same_pair_twice(rows, folder):
    shutil.copy(folder / rows[5]["file"], folder / "photos" / "again.png")
    rows.append(dict(rows[5], file="photos/again.png"))


def fits_no_plan(rows, folder):
    for k, row in enumerate(rows):
        row["theta_i"], row["phi_i"] = str(7.3 + 0.61 * k % 60), str(13.7 * k % 360)
        row["theta_v"], row["phi_v"] = str(3.1 + 0.43 * k % 70), str(29.3 * k % 360)


def not_utf8_name(rows, folder):
    """A photo whose name is not UTF-8 (Latin-1's é), named so in the table
    too: it would reach the dataset's provenance and the messages as bytes."""
    name = b"photos/caf\xe9.png"
    os.rename(folder / rows[1]["file"], os.path.join(os.fsencode(folder), name))
    rows[1]["file"] = os.fsdecode(name)


def no_markers(rows, folder):
    r = run_ecoat(
        "synth", "--preset", "lambert", "--representation", "btf", "--tile-size", "1", "--out", str(folder / "x.exr")
    )
    assert r.returncode == 0, r.stderr
    # A plain grey photo: no markers in it.
    shutil.copy(folder / "x.exr", folder / "photos" / "grey.exr")
    rows[6]["file"] = "photos/grey.exr"


def undefined_exr_channel_type(rows, folder):
    """An OpenEXR photo whose channel list gives a pixel type OpenEXR does not
    define: OpenImageIO aborts the process on it, so it is refused first."""
    r = run_ecoat(
        "synth", "--preset", "lambert", "--representation", "btf", "--tile-size", "1", "--out", str(folder / "x.exr")
    )
    assert r.returncode == 0, r.stderr
    data = bytearray((folder / "x.exr").read_bytes())
    name = data.index(b"chlist") + 7 + 4  # "chlist\0", then the attribute's int32 size
    data[data.index(b"\0", name) + 1] = 3  # after the first channel's name: its pixel type
    (folder / "photos" / "forged.exr").write_bytes(bytes(data))
    rows[8]["file"] = "photos/forged.exr"


BAD = [
    (unreadable, "broken.png", "row 3"),
    (undefined_exr_channel_type, "pixel type 3", "row 9"),
    (out_of_range, "theta_i = 95", "row 4"),
    (not_a_number, "'abc' is not a number", "row 5"),
    (same_pair_twice, "again.png", "row 84"),
    (fits_no_plan, "fit no plan", "the first photo off it is row"),
    (no_markers, "markers cannot be found", "row 7"),
    (not_utf8_name, "'photos/caf\\xe9.png' is not UTF-8 text", "row 2"),
]


@pytest.mark.parametrize(("change", "says", "row"), BAD, ids=[b[0].__name__ for b in BAD])
def test_bad_input_is_refused(lambert_capture, tmp_path, change, says, row):
    table = corrupt(lambert_capture, tmp_path, change)
    out = tmp_path / "out.exr"
    r = import_images(table, out, "--markers", "auto", "--tile-size", "4")
    assert r.returncode == 1, r.stderr
    assert says in r.stderr and row in r.stderr and "captures.csv" in r.stderr, r.stderr
    assert not out.exists() and not leftovers(tmp_path)


def test_white_reference_darker_than_the_sample_is_refused(lambert_capture, tmp_path):
    """The white photos' exposures said 8x longer than they were: the white
    then reads 8x darker than the white Lambertian it is compared with."""
    rows = read_rows(lambert_capture / "white.csv")
    for row in rows:
        row["exposure"] = str(float(row["exposure"]) * 8)
    white = write_rows(tmp_path / "white.csv", [dict(r, file=str(lambert_capture / r["file"])) for r in rows])
    out = tmp_path / "out.exr"
    r = import_images(
        lambert_capture / "captures.csv", out, "--markers", "auto", "--white-reference", str(white), "--tile-size", "4"
    )
    assert r.returncode == 1, r.stderr
    assert "darker than the sample" in r.stderr and "white.csv' row" in r.stderr, r.stderr
    assert not out.exists()


def test_no_rectification_is_refused_unless_the_whole_photo_is_asked_for(lambert_capture, tmp_path):
    """Without --markers, --crop or --corners the import once averaged the
    whole photo (board, markers and tile) silently: now a usage error (exit 2)
    naming the ways out, nothing written; --whole-photo means it."""
    out = tmp_path / "out.exr"
    r = import_images(lambert_capture / "captures.csv", out, "--tile-size", "2", "--calibration", "1")
    assert r.returncode == 2, r.stderr
    assert "no rectification" in r.stderr and "captures.csv" in r.stderr, r.stderr
    for option in ("--markers", "--crop", "--corners", "--whole-photo"):
        assert option in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists()
    r = import_images(lambert_capture / "captures.csv", out, "--tile-size", "2", "--calibration", "1", "--whole-photo")
    assert r.returncode == 0, r.stderr
    assert out.is_file()
    r = import_images(lambert_capture / "captures.csv", out, "--whole-photo", "--markers", "auto")
    assert r.returncode == 2 and "excludes" in r.stderr, r.stderr


@pytest.fixture(scope="module")
def glossy_capture(tmp_path_factory) -> Path:
    """A glossy coating (GGX, roughness 0.2: no diffuse base) at the bivariate plan, and its white reference."""
    return simulate(
        tmp_path_factory.mktemp("glossy") / "ggx",
        *"--preset ggx --param roughness=0.2 --camera 96x72 --format exr".split(),
    )


def half_angle(row: dict) -> float:
    """Degrees between the half vector of a row's light and view directions and the normal."""

    def d(theta, phi):
        t, p = np.radians(float(theta)), np.radians(float(phi))
        return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])

    h = d(row["theta_i"], row["phi_i"]) + d(row["theta_v"], row["phi_v"])
    return float(np.degrees(np.arccos(h[2] / np.linalg.norm(h))))


def test_glossy_coating_brighter_than_white_near_the_highlight_imports(glossy_capture, tmp_path):
    """A capture that photographs mostly around the highlight (every bivariate
    sample within 15 degrees of it, and a third as many diffuse ones, half
    angle >= 45 degrees; the rest filled): there a glossy coating beats a
    white reference in most rows, which says nothing about the white, and the
    import goes through (it was refused as 'darker than the sample'). The
    highlight survives: each photographed sample's mean within 10% of
    synth:ggx (the model itself) where it is above 10% of a perfect white."""
    rows = read_rows(glossy_capture / "captures.csv")
    near = [r for r in rows if half_angle(r) < 15.0]
    diffuse = [r for r in rows if half_angle(r) >= 45.0]
    picked = near + diffuse[: len(near) // 3]
    table = write_rows(tmp_path / "highlight.csv", [dict(r, file=str(glossy_capture / r["file"])) for r in picked])
    out = tmp_path / "ggx.exr"
    r = import_images(
        table,
        out,
        *"--markers auto --tile-size 2 --representation bivariate-isotropic --allow-missing --white-reference".split(),
        str(glossy_capture / "white.csv"),
    )
    assert r.returncode == 0, r.stderr
    samples = [{k: float(v) for k, v in row.items() if k.startswith(("theta", "phi"))} for row in picked]
    got = texel_values(out, 2, samples).mean(axis=(1, 2))  # [sample]
    brighter = (got > 1.0 / np.pi).mean()
    assert brighter > 0.5, brighter  # the case: most rows brighter than white
    lines = "".join(f"{s['theta_i']} {s['phi_i']} {s['theta_v']} {s['phi_v']} 0.5 0.5\n" for s in samples)
    ref = run_ecoat("lookup", "--dataset", "synth:ggx", "--param", "roughness=0.2", stdin=lines)
    assert ref.returncode == 0, ref.stderr
    truth = np.array([[float(t) for t in line.split()] for line in ref.stdout.splitlines()]).mean(axis=1)
    lit = truth > 0.1 / np.pi  # darker, the grey board around the tile bleeds in at this camera size
    assert lit.sum() >= len(near) // 2, (lit.sum(), len(near))
    assert np.all(np.abs(got[lit] / truth[lit] - 1.0) < 0.10), got[lit] / truth[lit]


def test_missing_white_reference_table_names_the_option(lambert_capture, tmp_path):
    out = tmp_path / "out.exr"
    missing = tmp_path / "nowhere" / "white.csv"
    r = import_images(lambert_capture / "captures.csv", out, "--markers", "auto", "--white-reference", str(missing))
    assert r.returncode == 1, r.stderr
    assert f"--white-reference: cannot read table '{missing}': no such file" in r.stderr, r.stderr
    assert not out.exists()


def test_log_level_is_taken_after_a_subcommand(lambert_capture, tmp_path):
    """--log-level is global: before the subcommand, and after it, at any depth."""
    args = ("synth", "--preset", "lambert", "--representation", "isotropic", "--tile-size", "1")
    default = run_ecoat(*args, "--out", str(tmp_path / "a.exr"))
    assert default.returncode == 0 and "info:" in default.stderr, default.stderr
    quiet = run_ecoat(*args, "--log-level", "warning", "--out", str(tmp_path / "b.exr"))
    assert quiet.returncode == 0, quiet.stderr
    assert "info:" not in quiet.stderr, quiet.stderr
    debug = run_ecoat(*args[:1], "--log-level", "debug", *args[1:], "--out", str(tmp_path / "c.exr"))
    assert debug.returncode == 0, debug.stderr
    out = tmp_path / "d.exr"
    nested = import_images(
        lambert_capture / "captures.csv", out, "--markers", "auto", "--tile-size", "2", "--log-level", "warning"
    )
    assert nested.returncode == 0, nested.stderr
    assert "info:" not in nested.stderr and out.is_file(), nested.stderr
    bad = run_ecoat(*args, "--log-level", "loud", "--out", str(tmp_path / "e.exr"))
    assert bad.returncode == 2 and "--log-level" in bad.stderr, bad.stderr


def test_missing_samples_are_named_unless_allowed(lambert_capture, tmp_path):
    """A plan given explicitly with a photo removed: refused, naming the
    sample; --allow-missing fills it from the nearest and writes the file."""
    rows = read_rows(lambert_capture / "captures.csv")
    del rows[10]
    table = write_rows(tmp_path / "t.csv", [dict(r, file=str(lambert_capture / r["file"])) for r in rows])
    out = tmp_path / "out.exr"
    opts = ("--representation", "bivariate-isotropic", "--tile-size", "2", "--calibration", "1", "--whole-photo")
    r = import_images(table, out, *opts)
    assert r.returncode == 1 and "sample 10 " in r.stderr and "t.csv" in r.stderr, r.stderr
    assert not out.exists()
    r = import_images(table, out, *opts, "--allow-missing")
    assert r.returncode == 0, r.stderr
    assert out.exists() and "filled from the nearest" in r.stderr


# ---- The add-on: "Import Captures…" -----------------------------------------


def test_import_job_reports_progress_and_writes_the_dataset(lambert_capture, tmp_path):
    """captures.ImportJob (no bpy) runs `ecoat import images` in the background."""
    from ecoat import captures

    out = tmp_path / "job.exr"
    job = captures.start_import(
        lambert_capture / "captures.csv",
        out,
        captures.CaptureOptions(white_reference=lambert_capture / "white.csv", tile_size=2),
    )
    assert job.result() == out and out.is_file()
    assert job.progress() == pytest.approx(1.0)  # both passes seen to the end


def test_cancelled_import_job_leaves_nothing(lambert_capture, tmp_path):
    from ecoat import captures

    out = tmp_path / "cancelled.exr"
    job = captures.start_import(lambert_capture / "captures.csv", out, captures.CaptureOptions(tile_size=2))
    job.cancel()
    assert not out.exists() and not leftovers(tmp_path)


def test_import_captures_operator(scene, lambert_capture, tmp_path):
    """The operator (no window: it waits) adds the dataset and selects it; a
    bad table is reported with its name."""
    import bpy

    table = tmp_path / "captures.csv"
    rows = read_rows(lambert_capture / "captures.csv")
    write_rows(table, [dict(r, file=str(lambert_capture / r["file"])) for r in rows])
    assert bpy.ops.ecoat.import_captures(
        filepath=str(table), white_reference=str(lambert_capture / "white.csv"), tile_size=2
    ) == {"FINISHED"}
    assert scene.ecoat.dataset == str(tmp_path / "captures.exr")
    bad = write_rows(tmp_path / "bad.csv", [dict(rows[0], theta_i="95", file="x.png")])
    with pytest.raises(RuntimeError, match="bad.csv"):
        bpy.ops.ecoat.import_captures(filepath=str(bad))


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_plan_output_with_a_file_column_is_a_table(lambert_capture, tmp_path, fmt):
    """`ecoat plan` (CSV or JSON) plus a file per sample imports as it is: the
    simulated photos are in plan order, so sample k is photos/k."""
    r = run_ecoat("plan", "--representation", "bivariate-isotropic", "--format", fmt)
    assert r.returncode == 0, r.stderr
    files = [str(lambert_capture / row["file"]) for row in read_rows(lambert_capture / "captures.csv")]
    table = tmp_path / f"plan.{fmt}"
    if fmt == "csv":
        lines = r.stdout.splitlines()
        table.write_text(
            "\n".join([lines[0] + ",file"] + [f"{ln},{f}" for ln, f in zip(lines[1:], files, strict=True)])
        )
    else:
        plan = json.loads(r.stdout)
        for sample, f in zip(plan["samples"], files, strict=True):
            sample["file"] = f
        table.write_text(json.dumps(plan))
    out = tmp_path / "plan.exr"
    r = import_images(table, out, "--tile-size", "2", "--markers", "auto")
    assert r.returncode == 0, r.stderr
    assert "83 of 83 samples photographed" in r.stderr


def test_coaxial_capture_takes_the_shifted_light_from_the_table(tmp_path):
    """Bivariate anisotropic (light and camera together): a real setup puts
    the light beside the camera. Shifting each row's light 1 degree up and
    the camera 1 degree down keeps the half vector, and every sample still
    finds its photo (default tolerance 0.5 degrees)."""
    cap = simulate(
        tmp_path / "coax",
        *"--preset lambert --representation bivariate-anisotropic".split(),
        *"--camera 48x36 --format exr --no-white-reference".split(),
    )
    rows = read_rows(cap / "captures.csv")
    for row in rows:
        if 1.0 <= float(row["theta_i"]) <= 74.0:
            row["theta_i"] = str(float(row["theta_i"]) + 1.0)
            row["theta_v"] = str(float(row["theta_v"]) - 1.0)
    table = write_rows(cap / "shifted.csv", rows)
    out = tmp_path / "coax.exr"
    r = import_images(table, out, "--corners", "--tile-size", "2", "--calibration", "1")
    assert r.returncode == 0, r.stderr
    assert "bivariate-anisotropic" in r.stderr and "360 of 360 samples photographed" in r.stderr, r.stderr


def test_extra_photos_are_reported(lambert_capture, tmp_path):
    """A photo at a pair the plan does not have is named as extra; the import
    goes on."""
    rows = read_rows(lambert_capture / "captures.csv")
    rows = [dict(r, file=str(lambert_capture / r["file"])) for r in rows]
    rows.append(dict(rows[3], theta_i="50", phi_i="10", theta_v="20", phi_v="200"))
    table = write_rows(tmp_path / "extra.csv", rows)
    out = tmp_path / "extra.exr"
    r = import_images(table, out, "--markers", "auto", "--tile-size", "2", "--calibration", "1")
    assert r.returncode == 0, r.stderr
    assert "extra.csv' row 84" in r.stderr and "is extra" in r.stderr, r.stderr
