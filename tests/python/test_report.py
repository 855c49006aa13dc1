"""`ecoat report --quick`: the fidelity report, end to end (under 2 minutes)."""

from __future__ import annotations

import json
import math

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
        assert len(report["sampling_steps_pu21_psnr"][preset]) == 6
        refraction = report["refraction"][preset]
        assert [r["images"] for r in refraction.values()] == [83, 83]
        assert all(math.isfinite(r["brdf_pu21_psnr"]) for r in refraction.values())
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
