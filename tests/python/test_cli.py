"""The ecoat command line: plans, lookups, packing and its error handling."""

from __future__ import annotations

import csv
import io
import json
import math
import re
import struct
import subprocess

import pytest

from conftest import ECOAT, run_ecoat, synth

PAPER_COUNTS = [
    (["--representation", "btf"], 6561),
    (["--representation", "isotropic"], 3485),
    (["--representation", "bivariate-isotropic"], 83),
    (["--representation", "bivariate-isotropic", "--step-theta-d", "5"], 243),
    (["--representation", "bivariate-isotropic", "--step-theta-h", "2", "--step-theta-d", "2"], 1471),
    (["--representation", "anisotropic"], 1992),
    (["--representation", "bivariate-anisotropic"], 360),
]


@pytest.mark.parametrize(("args", "count"), PAPER_COUNTS)
def test_plan_json_counts(args, count):
    r = run_ecoat("plan", *args)
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)
    assert plan["count"] == count
    assert len(plan["samples"]) == count
    keys = {"theta_i", "phi_i", "theta_v", "phi_v", "theta_h", "theta_d", "phi_h", "phi_d"}
    assert set(plan["samples"][0]) == keys
    assert max(max(s["theta_i"], s["theta_v"]) for s in plan["samples"]) <= 75.0 + 1e-6


def test_plan_csv_matches_json():
    j = json.loads(run_ecoat("plan", "--representation", "bivariate-isotropic").stdout)
    rows = list(
        csv.DictReader(
            io.StringIO(run_ecoat("plan", "--representation", "bivariate-isotropic", "--format", "csv").stdout)
        )
    )
    assert len(rows) == j["count"] == 83
    for row, sample in zip(rows, j["samples"], strict=True):
        assert float(row["theta_h"]) == pytest.approx(sample["theta_h"], abs=1e-5)
        assert float(row["phi_v"]) == pytest.approx(sample["phi_v"], abs=1e-5)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--representation", "bivariate-isotropic", "--step-theta-h", "0"], "--step-theta-h"),
        (["--representation", "anisotropic", "--step-phi-h", "25"], "--step-phi-h"),
        (["--representation", "spherical"], "allowed"),
        (["--representation", "isotropic", "--max-elevation", "100"], "--max-elevation"),
        (["--representation", "isotropic", "--format", "xml"], "--format"),
    ],
)
def test_plan_bad_options_exit_2(args, message):
    r = run_ecoat("plan", *args)
    assert r.returncode == 2
    assert message in r.stderr


def test_lookup_single_and_batch_agree(metallic_dataset):
    one = run_ecoat("lookup", "--dataset", str(metallic_dataset), "--wi", "30,10", "--wv", "20,200", "--uv", "0.3,0.6")
    assert one.returncode == 0, one.stderr
    batch = run_ecoat(
        "lookup", "--dataset", str(metallic_dataset), stdin="30 10 20 200 0.3 0.6\n\n45 0 45 180 0.1 0.1\n"
    )
    assert batch.returncode == 0, batch.stderr
    lines = batch.stdout.strip().splitlines()
    assert len(lines) == 2
    assert lines[0] == one.stdout.strip()


def test_lookup_lambert_is_one_over_pi(lambert_dataset):
    r = run_ecoat("lookup", "--dataset", str(lambert_dataset), "--wi", "60,0", "--wv", "10,90")
    values = [float(v) for v in r.stdout.split()]
    assert values == pytest.approx([1 / math.pi] * 3, rel=1e-3)  # half-float storage


def test_lookup_synth_is_the_exact_model():
    queries = "".join(f"35 0 10 180 {k / 20} {k / 40}\n" for k in range(20))
    a = run_ecoat("lookup", "--dataset", "synth:metallic", stdin=queries)
    a2 = run_ecoat("lookup", "--dataset", "synth:metallic", stdin=queries)
    b = run_ecoat("lookup", "--dataset", "synth:metallic", "--seed", "2", stdin=queries)
    assert a.returncode == b.returncode == 0
    assert a.stdout == a2.stdout  # deterministic for a seed
    differing = sum(x != y for x, y in zip(a.stdout.splitlines(), b.stdout.splitlines(), strict=True))
    assert differing >= 5  # another seed places other flakes


def test_lookup_bad_stdin_line_is_named(metallic_dataset):
    r = run_ecoat("lookup", "--dataset", str(metallic_dataset), stdin="30 0 30 180 0.5 0.5\n1 2 three\n")
    assert r.returncode == 2
    assert "line 2" in r.stderr


def test_missing_dataset(tmp_path):
    missing = tmp_path / "none.exr"
    for args in (
        ["lookup", "--dataset", str(missing), "--wi", "0,0", "--wv", "0,0"],
        ["pack", str(missing), "--out", str(tmp_path / "p")],
    ):
        r = run_ecoat(*args)
        assert r.returncode == 1
        assert str(missing) in r.stderr and "not found" in r.stderr
    assert not (tmp_path / "p").exists()


def test_truncated_dataset(tmp_path, metallic_dataset):
    data = metallic_dataset.read_bytes()
    cut = tmp_path / "cut.exr"
    cut.write_bytes(data[: len(data) // 3])
    r = run_ecoat("pack", str(cut), "--out", str(tmp_path / "p"))
    assert r.returncode == 1
    assert str(cut) in r.stderr
    assert not (tmp_path / "p" / "ecoat_pack.json").exists()


def test_inconsistent_dataset(tmp_path):
    # A 5/5 grid's header with the pixels of a 5/15 one: the image is too small.
    small = synth(tmp_path / "small.exr", "lambert", tile=4)
    data = bytearray(small.read_bytes())
    marker = b"ecoat:step_theta_d\x00float\x00\x04\x00\x00\x00"
    at = data.find(marker)
    assert at > 0
    data[at + len(marker) : at + len(marker) + 4] = struct.pack("<f", 5.0)
    bad = tmp_path / "bad.exr"
    bad.write_bytes(bytes(data))
    r = run_ecoat("lookup", "--dataset", str(bad), "--wi", "0,0", "--wv", "0,0")
    assert r.returncode == 1
    assert str(bad) in r.stderr and "243" in r.stderr


def test_pack_writes_the_fixed_files(tmp_path, metallic_dataset):
    r = run_ecoat("pack", str(metallic_dataset), "--out", str(tmp_path / "pack"))
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in (tmp_path / "pack").iterdir())
    assert names == [
        "ecoat_atlas_0.exr",
        "ecoat_cells.exr",
        "ecoat_corners.exr",
        "ecoat_flake_color.exr",
        "ecoat_flake_normal.exr",
        "ecoat_flake_roughness.exr",
        "ecoat_means.exr",
        "ecoat_pack.json",
        "ecoat_pattern.exr",
        "ecoat_view_color.exr",
    ]
    manifest = json.loads((tmp_path / "pack" / "ecoat_pack.json").read_text())
    assert manifest["slot_count"] == 83 and manifest["shader_inputs"]["tile_width"] == 32


def test_synth_wrong_option(tmp_path):
    r = run_ecoat("synth", "--preset", "chrome", "--out", str(tmp_path / "x.exr"))
    assert r.returncode == 2 and "chrome" in r.stderr
    assert not list(tmp_path.iterdir())


def test_physical_presets_take_parameter_overrides(tmp_path):
    queries = "".join(f"20 0 20 180 {k / 37} {k / 53}\n" for k in range(40))
    base = run_ecoat("lookup", "--dataset", "synth:utp", stdin=queries)
    bare = run_ecoat("lookup", "--dataset", "synth:utp", "--param", "coverage=0", stdin=queries)
    assert base.returncode == bare.returncode == 0
    assert len(set(bare.stdout.splitlines())) == 1  # no flakes: the same everywhere
    assert len(set(base.stdout.splitlines())) > 2  # flakes here and there
    params = tmp_path / "p.json"
    params.write_text('{"coverage": 0.2, "flake": [1, 0.5, 0.2]}')
    r = run_ecoat(
        *"--log-level warning synth --preset utp --params".split(),
        str(params),
        *"--tile-size 4 --out".split(),
        str(tmp_path / "utp.exr"),
    )
    assert r.returncode == 0, r.stderr
    bad = run_ecoat("synth", "--preset", "utp", "--param", "cover=0", "--out", str(tmp_path / "x.exr"))
    assert bad.returncode == 2 and "allowed: type, coat_ior" in bad.stderr
    assert not (tmp_path / "x.exr").exists()


def tile_size_mm(path) -> float:
    info = subprocess.run(["oiiotool", "--info", "-v", str(path)], capture_output=True, text=True, check=True).stdout
    return float(re.search(r"ecoat:tile_size_mm: ([0-9.]+)", info).group(1))


def test_synth_pixel_pitch_in_dpi_or_micrometres_sets_the_tile_size(tmp_path):
    def make(name, *opts):
        r = run_ecoat(
            *"--log-level warning synth --preset utp --tile-size 8".split(),
            *opts,
            *"--step-theta-h 15 --step-theta-d 30 --out".split(),
            str(tmp_path / name),
        )
        assert r.returncode == 0, r.stderr
        return tmp_path / name

    dpi, um, default = make("dpi.exr", "--dpi", "254"), make("um.exr", "--pixel-um", "100"), make("default.exr")
    assert tile_size_mm(dpi) == pytest.approx(0.8, rel=1e-4)  # 8 px of 0.1 mm
    assert tile_size_mm(um) == pytest.approx(0.8, rel=1e-4)
    assert tile_size_mm(default) == pytest.approx(5.0)  # the preset's own
    queries = "".join(f"20 0 20 180 {k / 37} {k / 53}\n" for k in range(30))
    a, b = (run_ecoat("lookup", "--dataset", str(p), stdin=queries) for p in (dpi, um))
    assert a.returncode == 0 and a.stdout == b.stdout  # the same pitch, the same coating
    for opts, message in (
        (["--dpi", "350", "--pixel-um", "50"], "excludes"),
        (["--dpi", "0"], "--dpi"),
        (["--dpi", "350", "--param", "tile_mm=2"], "tile_mm"),
    ):
        r = run_ecoat("synth", "--preset", "utp", "--out", str(tmp_path / "x.exr"), *opts)
        assert r.returncode == 2 and message in r.stderr, r.stderr
    r = run_ecoat("synth", "--preset", "lambert", "--dpi", "350", "--out", str(tmp_path / "x.exr"))
    assert r.returncode == 2 and "tile_mm" in r.stderr
    assert not (tmp_path / "x.exr").exists()


def test_lifetime_runs_the_papers_pixel_experiment(tmp_path):
    r = run_ecoat("lifetime", "--dataset", "synth:polychromatic", "--patch", "12", "--top", "4")
    assert r.returncode == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["pixel_um"] == pytest.approx(25400 / 350)  # the paper's 350 DPI by default
    assert len(j["curve"]) == len(j["light_deg"]) == 161  # -80 to 80 degrees in 1 degree steps
    assert 5 <= j["median_lifetime_deg"] <= 12 and 0 <= j["median_irregularity"] < 0.1
    assert j["curve"][j["light_deg"].index(j["peak"]["at_deg"])] == max(j["curve"])
    # A sampled dataset at the same pitch: its pixels light up over the mirror direction too.
    r = run_ecoat(
        *"--log-level warning synth --preset utp --tile-size 16 --dpi 350 --out".split(),
        str(tmp_path / "utp.exr"),
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(run_ecoat("lifetime", "--dataset", str(tmp_path / "utp.exr"), "--patch", "16").stdout)
    assert d["median_lifetime_deg"] > 2 and 20 <= d["peak"]["at_deg"] <= 70
    missing = run_ecoat("lifetime", "--dataset", str(tmp_path / "none.exr"))
    assert missing.returncode == 1 and "none.exr" in missing.stderr
    bad = run_ecoat("lifetime", "--dataset", str(tmp_path / "utp.exr"), "--param", "coverage=0.1")
    assert bad.returncode == 2 and "synth:NAME" in bad.stderr


def test_lookup_binary_batch_agrees_with_text(metallic_dataset):
    import numpy as np

    rng = np.random.default_rng(3)
    q = np.column_stack(
        [
            rng.uniform(0, 70, 50),
            rng.uniform(0, 360, 50),
            rng.uniform(0, 70, 50),
            rng.uniform(0, 360, 50),
            rng.uniform(0, 1, 50),
            rng.uniform(0, 1, 50),
        ]
    )
    text = "".join(" ".join(f"{x:.17g}" for x in row) + "\n" for row in q)
    for dataset in (str(metallic_dataset), "synth:utp"):
        t = run_ecoat("lookup", "--dataset", dataset, stdin=text)
        b = subprocess.run(
            [str(ECOAT), "lookup", "--binary", "--dataset", dataset],
            input=q.astype("<f8").tobytes(),
            capture_output=True,
            check=False,
        )
        assert t.returncode == 0 and b.returncode == 0, b.stderr
        got = np.frombuffer(b.stdout, dtype="<f4").reshape(-1, 3)
        want = np.array(t.stdout.split(), dtype=np.float64).reshape(-1, 3)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)
    for payload, message in (
        (q.astype("<f8").tobytes()[:-5], b"not a whole number"),
        (np.full((1, 6), np.nan).tobytes(), b"query 1 holds a non-finite value"),
    ):
        r = subprocess.run(
            [str(ECOAT), "lookup", "--binary", "--dataset", "synth:utp"],
            input=payload,
            capture_output=True,
            check=False,
        )
        assert r.returncode == 2 and message in r.stderr


def test_world_writes_its_map_and_refuses_targets_it_must_not_touch(tmp_path):
    """`ecoat world --map`: the table and the map both written (and written
    again over themselves); one path for both is a wrong option (exit 2); a
    file ecoat did not write is left as it was (exit 1); a missing folder for
    the map is named before the table is written (exit 1, no table)."""
    table, world_map = tmp_path / "w.exr", tmp_path / "w_map.exr"
    for _ in range(2):
        r = run_ecoat("world", "--color", "0.5,0.5,0.5", "--out", str(table), "--map", str(world_map))
        assert r.returncode == 0, r.stderr
        assert table.is_file() and world_map.is_file()
    r = run_ecoat("world", "--color", "1,1,1", "--out", str(tmp_path / "x.exr"), "--map", str(tmp_path / "." / "x.exr"))
    assert r.returncode == 2 and "two files" in r.stderr, r.stderr
    foreign = tmp_path / "photo.exr"
    foreign.write_bytes(b"not ecoat's")
    r = run_ecoat("world", "--color", "1,1,1", "--out", str(tmp_path / "y.exr"), "--map", str(foreign))
    assert r.returncode == 1 and "photo.exr" in r.stderr and "not an ecoat world map" in r.stderr, r.stderr
    assert foreign.read_bytes() == b"not ecoat's"
    missing = tmp_path / "gone" / "m.exr"
    r = run_ecoat("world", "--color", "1,1,1", "--out", str(tmp_path / "z.exr"), "--map", str(missing))
    assert r.returncode == 1 and "does not exist" in r.stderr, r.stderr
    assert not (tmp_path / "z.exr").exists()


def test_json_log_lines_carry_the_progress_and_the_errors_the_add_on_reads(tmp_path, metallic_dataset):
    import os
    import sys

    sys.path.insert(0, str(ECOAT.parents[2] / "addon"))
    from ecoat import cli_log

    env = cli_log.environment()
    r = subprocess.run(
        [str(ECOAT), "pack", str(metallic_dataset), "--out", str(tmp_path / "pack"), "--page-size", "256"],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    records = [json.loads(line) for line in lines]  # every line is one JSON object
    progress = [rec["progress"] for rec in records if "progress" in rec]
    assert progress and progress[-1]["what"] == "packing" and progress[-1]["done"] == progress[-1]["total"]
    assert all(rec["level"] in ("debug", "info", "warning", "error") for rec in records)
    # A failure's message arrives as an error record, as the add-on reports it.
    r = subprocess.run(
        [str(ECOAT), "pack", str(tmp_path / "missing.exr"), "--out", str(tmp_path / "p2")],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert r.returncode == 1
    error = cli_log.last_error(r.stderr, "none")
    assert "missing.exr" in error and not error.startswith("ecoat:")
    # Without the variable the lines stay text for people.
    plain = subprocess.run(
        [str(ECOAT), "pack", str(tmp_path / "missing.exr"), "--out", str(tmp_path / "p3")],
        capture_output=True,
        text=True,
        env={k: v for k, v in os.environ.items() if k != "ECOAT_LOG_FORMAT"},
        check=False,
    )
    assert plain.stderr.startswith("ecoat: error: ")
