"""`ecoat report --quick`: the fidelity report, end to end (under 2 minutes)."""

from __future__ import annotations

import json
import math

import pytest

from conftest import run_ecoat


def test_quick_report_writes_every_section(tmp_path):
    out = tmp_path / "report"
    r = run_ecoat("report", "--out", str(out), "--quick")
    assert r.returncode == 0, r.stderr
    report = json.loads((out / "report.json").read_text())
    labels = {"BTF raw", "BTF + Fresnel fix", "isotropic", "bivariate isotropic 2°/2°", "bivariate isotropic 5°/15°",
              "anisotropic", "bivariate anisotropic"}  # fmt: skip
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
    for name in ("static-silverdollar.png", "variance-polychromatic.png", "phi-d-cost.png", "sampling-steps.png",
                 "images-vs-error.png", "lifetime.png"):  # fmt: skip
        assert (out / name).read_bytes()[:4] == b"\x89PNG" and name in page


def test_report_names_a_missing_python(tmp_path, monkeypatch):
    monkeypatch.setenv("ECOAT_PYTHON", str(tmp_path / "no-python"))
    r = run_ecoat("report", "--out", str(tmp_path / "x"))
    assert r.returncode == 1 and "no-python" in r.stderr


def test_report_moves_phi_d_as_the_plans_do():
    """The report's phi_d replacement (numpy) against the C++ plan: an isotropic
    grid's pairs, given their own phi_d, come back unchanged."""
    import importlib.util
    from pathlib import Path

    import numpy as np

    path = Path(__file__).resolve().parents[2] / "plugin" / "report" / "fidelity_report.py"
    spec = importlib.util.spec_from_file_location("fidelity_report", path)
    report = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(report)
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
