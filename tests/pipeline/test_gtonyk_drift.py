"""GTONYK prints DMETOO's smoother's mean level drift (residuals.parquet's provenance)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import cli
from pipeline import tiltdrift as td
from tests.support.dmeflight import build_flight
from tetradcore.earth import MEAN_RADIUS_M
from tetradcore.io import provenance, read_provenance, write_parquet
from tetradcore.units import DEG_PER_HR_RAD_PER_S as DPH
from tetradcore.units import KNOT_MPS


def _run(argv, capsys):
    rc = cli.main([*map(str, argv)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_level_drift_growth_closed_form():
    # R|w| and the delta method along w; with magnitude_bias, across w the magnitude's bias
    # σ⊥²/(2|w|) in quadrature
    w = np.array([0.003, -0.004]) * DPH
    cov = np.diag([0.001, 0.002]) ** 2 * DPH**2
    g, gs = td.level_drift_growth_knots(w, cov)
    assert g == pytest.approx(MEAN_RADIUS_M * 0.005 * DPH / KNOT_MPS, rel=1e-12)
    u = np.array([0.6, -0.8])
    var1 = u @ cov @ u
    var_perp = np.trace(cov) - var1
    bias = var_perp / (2 * 0.005 * DPH)
    assert gs == pytest.approx(MEAN_RADIUS_M * np.sqrt(var1 + bias**2) / KNOT_MPS, rel=1e-12)
    g0, gs0 = td.level_drift_growth_knots(w, cov, magnitude_bias=False)
    assert g0 == g and gs0 == pytest.approx(MEAN_RADIUS_M * np.sqrt(var1) / KNOT_MPS, rel=1e-12)
    # correlated drifts: the full covariance enters (a correlation along w widens the sigma)
    c = np.array([[1.0, -0.9], [-0.9, 1.0]]) * (0.002 * DPH) ** 2
    assert td.level_drift_growth_knots(np.array([1.0, -1.0]) * 0.004 * DPH, c)[1] > \
        td.level_drift_growth_knots(np.array([1.0, -1.0]) * 0.004 * DPH, np.diag(np.diag(c)))[1]


def test_dmetoo_records_and_gtonyk_prints_the_navigator_drift(tmp_path, capsys):
    fl = build_flight(tmp_path, duration_s=1200.0, seed=62)
    assert _run(["dmetoo", fl.dir], capsys)[0] == 0
    nd = read_provenance(fl.dir / "residuals.parquet")["quality"]["navigator_drift"]
    assert nd == read_provenance(fl.dir / "dme.parquet")["quality"]["navigator_drift"]
    assert nd["gyro_model"] == "components" and nd["t_end_s"] > nd["t_start_s"] >= 0.0
    assert 0.0 < nd["north_sigma_deg_per_hr"] < 0.03 and -1.0 < nd["correlation"] < 1.0
    line = (f"navigator's mean level drift over the navigation time (smoother): north "
            f"{nd['north_deg_per_hr']:+.4f} ± {nd['north_sigma_deg_per_hr']:.4f}, east {nd['east_deg_per_hr']:+.4f} "
            f"± {nd['east_sigma_deg_per_hr']:.4f} deg/hr")
    assert line in (fl.dir / "dmetoo.txt").read_text()

    rc, out, err = _run(["gtonyk", fl.dir], capsys)
    assert rc == 0, err
    doc = json.loads((fl.dir / "tiltdrift.json").read_text())
    g = doc["navigator_drift"]
    assert g["north"]["drift_deg_per_hr"] == nd["north_deg_per_hr"]
    assert g["east"]["drift_sigma_deg_per_hr"] == nd["east_sigma_deg_per_hr"]
    sn, se, r = nd["north_sigma_deg_per_hr"], nd["east_sigma_deg_per_hr"], nd["correlation"]
    cov = np.array([[sn * sn, r * sn * se], [r * sn * se, se * se]]) * DPH**2
    gk, gsk = td.level_drift_growth_knots(np.array([nd["north_deg_per_hr"], nd["east_deg_per_hr"]]) * DPH, cov,
                                          magnitude_bias=False)
    assert (g["error_growth_knots"], g["error_growth_sigma_knots"]) == (gk, gsk)
    # the section 10 keys stay the classical fit's
    assert doc["model"] == "classical" and "classical" not in doc and "physical" not in doc
    assert "north" in doc and "drift_sigma_deg_per_hr" in doc["north"]
    assert (f"navigator drift (DMETOO's smoother, the rates to trust): north {nd['north_deg_per_hr']:+.4f} ± "
            f"{sn:.4f}, east {nd['east_deg_per_hr']:+.4f} ± {se:.4f} deg/hr, error growth {gk:.2f} ± {gsk:.2f} kn"
            in out)
    table = (fl.dir / "gtonyk.txt").read_text().splitlines()
    row = next(k for k, t in enumerate(table) if "DMETOO drift" in t)
    assert table[row].split()[3:7] == [f"{gk:.2f}", f"{nd['north_deg_per_hr']:.4f}", "---",
                                       f"{nd['east_deg_per_hr']:.4f}"]
    assert table[row + 1].split()[1:5] == [f"{gsk:.2f}", f"{sn:.4f}", "---", f"{se:.4f}"]
    assert any(t.startswith("Note: DMETOO drift: ") for t in table)


def _residuals(d, quality):
    t = np.arange(0.0, 3600.0, 1.0)
    cols = {"t_s": t, "dn_m": 1e-3 * t, "de_m": -2e-3 * t}
    write_parquet(d / "residuals.parquet", cols, {"t_s": "s", "dn_m": "m", "de_m": "m"},
                  provenance("dmetoo", [], quality=quality))


def test_without_navigator_drift_the_key_is_null(tmp_path, capsys):
    _residuals(tmp_path, {"source": "epoch"})
    rc, out, _ = _run(["gtonyk", tmp_path], capsys)
    assert rc == 0 and "navigator drift" not in out
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert doc["navigator_drift"] is None
    assert "DMETOO drift" not in (tmp_path / "gtonyk.txt").read_text()


def test_bad_navigator_drift_one_line_exit_2(tmp_path, capsys):
    nd = {"north_deg_per_hr": 0.001, "east_deg_per_hr": "x", "north_sigma_deg_per_hr": 0.001,
          "east_sigma_deg_per_hr": 0.001, "correlation": 0.0}
    _residuals(tmp_path, {"navigator_drift": nd})
    rc, out, err = _run(["gtonyk", tmp_path], capsys)
    assert rc == 2 and out == ""
    assert err == (f"tetrad gtonyk: {tmp_path / 'residuals.parquet'}: provenance "
                   "quality.navigator_drift.east_deg_per_hr: not a finite number ('x')\n")
