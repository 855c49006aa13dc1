"""The fidelity report (tools/report): its metrics, and `ecoat-report --quick`
end to end (under 2 minutes)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from ecoat_report.metrics import psnr, pu21, pu21_psnr

from conftest import ECOAT, run_ecoat


def test_pu21_encodes_the_display_range():
    # PU21 is scaled so that 100 cd/m^2 lands near 256, as 8-bit sRGB white does.
    assert pu21(np.array(100.0)) == pytest.approx(256.0, abs=1.0)
    assert pu21(np.array(1000.0)) > pu21(np.array(100.0))
    assert pu21(np.array(1e6)) == pu21(np.array(10000.0))  # clamped to the encoding's range
    y = 0.005 * 1.5 ** np.arange(30)
    assert np.all(np.diff(pu21(y)) > 0), "PU21 must rise with luminance"


def test_psnr_of_noise_falls_with_its_size():
    k = np.arange(300)
    ref = (0.2 + 0.001 * k).reshape(100, 3)
    small = ref * np.where(k % 2, 1.001, 0.999).reshape(100, 3)
    big = ref * np.where(k % 2, 1.1, 0.9).reshape(100, 3)
    assert math.isinf(psnr(ref, ref)) and math.isinf(pu21_psnr(ref, ref))
    # 100x the error is 40 dB less, within 10 dB either way for the
    # percentile-based PU21 white and the unequal channel weights.
    assert psnr(small, ref) > psnr(big, ref) + 30.0
    assert pu21_psnr(small, ref) > pu21_psnr(big, ref) + 30.0
    assert pu21_psnr(small, ref) > 45.0


def test_quick_report_writes_every_section(tmp_path):
    out = tmp_path / "report"
    command = [sys.executable, "-m", "ecoat_report", "--out", str(out), "--quick", "--ecoat", str(ECOAT)]
    r = subprocess.run(command, capture_output=True, text=True, check=False, timeout=600)
    assert r.returncode == 0, r.stderr
    report = json.loads((out / "report.json").read_text())
    labels = {
        "BTF raw",
        "BTF + Fresnel fix",
        "isotropic",
        "bivariate isotropic 2°/2°",
        "bivariate isotropic 5°/15°",
        "anisotropic",
        "bivariate anisotropic",
    }
    for preset in report["presets"]:
        row = report["static"][preset]
        assert set(row) == labels
        assert all(math.isfinite(v["psnr"]) and math.isfinite(v["pu21_psnr"]) for v in row.values())
        assert row["bivariate isotropic 5°/15°"]["images"] == 83 and row["BTF raw"]["images"] == 6561
        # The fix moves the BTF's leaked highlight back: closer to the truth than raw.
        assert row["BTF + Fresnel fix"]["psnr"] > row["BTF raw"]["psnr"]
        assert report["dynamics"]["variance_ratio"][preset]["ground truth"] == 1.0
        assert set(report["phi_d_cost_pu21_psnr"][preset]) == {"0", "45", "90"}
        model_only = report["phi_d_cost_model_pu21_psnr"][preset]
        assert set(model_only) == {"0", "45", "90"} and all(math.isfinite(v) for v in model_only.values())
        assert len(report["sampling_steps_pu21_psnr"][preset]) == 6
        refraction = report["refraction"][preset]
        assert [r["images"] for r in refraction.values()] == [83, 83]
        assert all(math.isfinite(r["brdf_pu21_psnr"]) for r in refraction.values())
    # Mirror flakes glint by the half vector: without the coat's refraction,
    # replacing phi_d (theta_h, phi_h, theta_d kept) costs next to nothing.
    flat = report["phi_d_cost_model_without_refraction_pu21_psnr"]["silverdollar"]
    assert flat > report["phi_d_cost_model_pu21_psnr"]["silverdollar"]["90"] + 20
    life = report["lifetime"]["presets"]
    assert set(life) == {"silverdollar", "utp", "polychromatic"}
    assert all(5 <= row["median_lifetime_deg"] <= 10 for row in life.values())
    assert 45 in report["lifetime"]["theta_h_grid_light_deg"]  # theta_h = 0: the mirror direction
    assert len(report["findings"]) == 6
    assert "wider and smoother for polychromatic) — agrees" in report["findings"][-1]
    page = (out / "index.html").read_text()
    plots = "static-silverdollar variance-polychromatic phi-d-cost sampling-steps images-vs-error lifetime"
    for name in (f"{plot}.png" for plot in plots.split()):
        assert (out / name).read_bytes()[:4] == b"\x89PNG" and name in page


def test_report_names_a_missing_command_line(tmp_path):
    missing = tmp_path / "no-ecoat"
    command = [sys.executable, "-m", "ecoat_report", "--out", str(tmp_path / "x"), "--ecoat", str(missing)]
    r = subprocess.run(command, capture_output=True, text=True, check=False, timeout=60)
    assert r.returncode == 1 and str(missing) in r.stderr
    assert not (tmp_path / "x").exists(), "nothing is written when the command line is missing"


def test_report_moves_phi_d_as_the_plans_do():
    """The report's phi_d replacement (numpy) against the C++ plan: an isotropic
    grid's pairs, given their own phi_d, come back unchanged."""
    from ecoat_report import fidelity as report

    plan = json.loads(run_ecoat("plan", "--representation", "isotropic").stdout)["samples"]
    picked = [s for s in plan if s["theta_h"] > 1 and s["theta_d"] > 1 and 0 < s["phi_d"] < 180][::25]
    assert len(picked) > 50
    for phi_d in sorted({s["phi_d"] for s in picked})[::4]:
        group = [s for s in picked if s["phi_d"] == phi_d]
        cols = [np.array([s[k] for s in group]) for k in ("theta_i", "phi_i", "theta_v", "phi_v")]
        moved = report.with_phi_d(*cols, phi_d)
        for got, want, azimuth in zip(moved, cols, (False, True, False, True), strict=True):
            diff = (got - want + 180) % 360 - 180 if azimuth else got - want
            assert np.abs(diff).max() < 1e-6, phi_d
    # Another phi_d keeps theta_h and theta_d: the same half vector, the same angle to it.
    s = picked[0]
    ti, pi, tv, pv = report.with_phi_d(*[np.array([s[k]]) for k in ("theta_i", "phi_i", "theta_v", "phi_v")], 90.0)
    wi, wv = report._direction(*np.radians([ti, pi])), report._direction(*np.radians([tv, pv]))
    h = (wi + wv) / np.linalg.norm(wi + wv)
    assert math.degrees(math.acos(h[0, 2])) == pytest.approx(s["theta_h"], abs=1e-6)
    assert math.degrees(math.acos(float(np.sum(wi * h)))) == pytest.approx(s["theta_d"], abs=1e-6)
