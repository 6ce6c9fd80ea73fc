"""Tests of the gtonyk stage: files written, their contents, and the error contract."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import cli
from pipeline import tiltdrift as td
from pipeline.commands import dmetoo as dmetoo_cmd
from pipeline.commands import fltst, simulate
from tetradcore.earth import ecef_to_geodetic, geodetic_to_ecef, mat_en
from tetradcore.io import provenance, write_parquet
from tetradcore.units import DEG_PER_HR_RAD_PER_S as DPH
from tetradcore.units import DEG_RAD, NAV_HZ

TRUE = {"wn": 0.02 * DPH, "tn": -0.002 * DEG_RAD, "we": -0.03 * DPH, "te": 0.004 * DEG_RAD}
ICD_AXIS_KEYS = {"drift_deg_per_hr", "tilt_deg", "drift_sigma_deg_per_hr", "tilt_sigma_deg"}
ICD_KEYS = {"north", "east", "error_growth_knots", "error_growth_sigma_knots", "n_samples", "residual_rms_m"}
LAT0, LON0 = 37.4158, -122.0547
DATA = Path(__file__).parents[1] / "data"


def _write_flight(d, nav_s=5400.0, noise_m=60.0, seed=3, state=True, residuals=True, sigma=True):
    rng = np.random.default_rng(seed)
    t = np.arange(-240.0, nav_s + 0.5, 1.0)
    tn = np.clip(t, 0.0, None)
    dn = td.model_error(tn, TRUE["we"], TRUE["te"], "north") + rng.normal(0, noise_m, t.size)
    de = td.model_error(tn, TRUE["wn"], TRUE["tn"], "east") + rng.normal(0, noise_m, t.size)
    if residuals:
        cols = {"t_s": t, "dn_m": dn, "de_m": de}
        if sigma:
            cols |= {"sigma_n_m": np.full(t.size, noise_m), "sigma_e_m": np.full(t.size, noise_m)}
        write_parquet(d / "residuals.parquet", cols, {k: ("s" if k == "t_s" else "m") for k in cols},
                      provenance("test", []))
    if state:
        vn = td.model_error(tn, TRUE["we"], TRUE["te"], "north", "velocity") + rng.normal(0, 0.003, t.size)
        ve = td.model_error(tn, TRUE["wn"], TRUE["tn"], "east", "velocity") + rng.normal(0, 0.003, t.size)
        # a static run's recorded position: the site displaced by the model's position error
        r0 = geodetic_to_ecef(np.deg2rad(LAT0), np.deg2rad(LON0), 10.0)
        ned = np.stack([td.model_error(tn, TRUE["we"], TRUE["te"], "north"),
                        td.model_error(tn, TRUE["wn"], TRUE["tn"], "east"), np.zeros(t.size)], axis=1)
        lat, lon, alt = ecef_to_geodetic(r0 + ned @ mat_en(np.deg2rad(LAT0), np.deg2rad(LON0)).T)
        gp = rng.integers(-3, 4, t.size)
        cols = {"t_s": t, "utc": pd.Timestamp("1979-06-05 17:00:00", tz="UTC") + pd.to_timedelta(t, "s"),
                "nav": t >= 0, "lat_deg": np.rad2deg(lat), "lon_deg": np.rad2deg(lon), "alt_m": alt,
                "vn_mps": vn, "ve_mps": ve, "gpmax_counts": np.abs(gp), "gpmin_counts": -np.abs(gp),
                "apmax_counts": np.full(t.size, 1), "apmin_counts": np.full(t.size, -2)}
        cols["gpmax_counts"][5] = 9        # an alignment row: must not count
        cols["gpmin_counts"][300] = -4     # a navigation row
        write_parquet(d / "state.parquet", cols, {k: "1" for k in cols}, provenance("test", []))
        tt = np.arange(t[0], t[-1] + 0.01, 0.1)        # truth at rest on the site, 10 Hz
        tcols = {"t_s": tt, "lat_deg": np.full(tt.size, LAT0), "lon_deg": np.full(tt.size, LON0),
                 "alt_m": np.full(tt.size, 10.0)}
        write_parquet(d / "truth.parquet", tcols, {k: "1" for k in tcols}, provenance("test", []))
    return t, dn, de


def _run(argv, capsys):
    rc = cli.main(["gtonyk", *map(str, argv)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_outputs_position_mode(tmp_path, capsys):
    t, dn, de = _write_flight(tmp_path)
    rc, out, err = _run([tmp_path], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert ICD_KEYS <= set(doc)
    assert set(doc["north"]) == ICD_AXIS_KEYS and set(doc["east"]) == ICD_AXIS_KEYS
    # the same fit, made by hand on the 60-s samples of the navigation part
    keep = t >= 0
    idx = td.sample_times(t[keep], 60.0)
    ts = t[keep][idx]
    assert doc["n_samples"] == ts.size == 90 and ts[0] == 60.0
    ref = td.fit_tilt_drift(ts, dn[keep][idx], de[keep][idx])
    assert doc["north"]["drift_deg_per_hr"] == pytest.approx(ref.north.drift_deg_per_hr, rel=1e-12)
    assert doc["east"]["tilt_sigma_deg"] == pytest.approx(ref.east.tilt_sigma_deg, rel=1e-12)
    assert doc["error_growth_knots"] == pytest.approx(ref.error_growth_knots, rel=1e-12)
    assert doc["residual_rms_m"] == pytest.approx(60.0, rel=0.15)
    # and close to the truth
    for axis, w in (("north", "wn"), ("east", "we")):
        assert abs(doc[axis]["drift_deg_per_hr"] - TRUE[w] / DPH) < 3 * doc[axis]["drift_sigma_deg_per_hr"]
    assert "separate" in doc["tilt_note"] and doc["mode"] == "position" and doc["model"] == "classical"
    assert doc["parity_counts"] == {"gpmax_counts": 3.0, "gpmin_counts": -4.0, "apmax_counts": 1.0, "apmin_counts": -2.0}
    assert doc["provenance"]["stage"] == "gtonyk" and "residuals" in doc["provenance"]["inputs"]
    # the table line in the report's columns
    txt = (tmp_path / "gtonyk.txt").read_text()
    line = next(ln for ln in txt.splitlines() if ln.startswith("6/05/79"))
    f = line.split()
    assert f[:3] == ["6/05/79", "pos", "classical"]
    assert float(f[3]) == pytest.approx(doc["error_growth_knots"], abs=0.006)
    assert float(f[4]) == pytest.approx(doc["north"]["drift_deg_per_hr"], abs=6e-5)
    assert float(f[5]) == pytest.approx(doc["north"]["tilt_deg"], abs=6e-5)
    assert float(f[6]) == pytest.approx(doc["east"]["drift_deg_per_hr"], abs=6e-5)
    assert float(f[7]) == pytest.approx(doc["east"]["tilt_deg"], abs=6e-5)
    assert f[8:] == ["3", "-4", "1", "-2"]
    assert "1-sigma" in txt and "theta_E - a_N/g" in txt and "Apparent" in txt
    png = (tmp_path / "plots" / "gtonyk.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000
    assert "error growth" in out and out.count("\n") == 1


def test_weighted_every_and_no_state(tmp_path, capsys):
    _write_flight(tmp_path, state=False)
    rc, _, err = _run([tmp_path, "--weighted", "--every", "120"], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert doc["weighted"] and doc["every_s"] == 120.0 and doc["n_samples"] == 45
    assert all(v is None for v in doc["parity_counts"].values())
    txt = (tmp_path / "gtonyk.txt").read_text()
    assert "pos classical W" in txt and "---" in txt


def test_velocity_both_and_extended(tmp_path, capsys):
    _write_flight(tmp_path)
    rc, _, err = _run([tmp_path, "--mode", "both", "--model", "extended"], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert doc["mode"] == "position" and doc["model"] == "extended"
    assert set(doc["classical"]["north"]) == ICD_AXIS_KEYS
    assert "azimuth_deg" in doc["extended"] and "accel_bias_ug" in doc["extended"]["north"]
    v = doc["velocity"]
    assert v["n_samples"] == 90
    # velocity noise 3 mm/s: the velocity fit pins the drifts to a few 1e-5 deg/hr
    assert v["north"]["drift_deg_per_hr"] == pytest.approx(TRUE["wn"] / DPH, abs=5 * v["north"]["drift_sigma_deg_per_hr"])
    assert v["residual_rms_mps"] == pytest.approx(0.003, rel=0.2)
    assert v["residual_rms_m"] == pytest.approx(60.0, rel=0.15)   # velocity-fitted model vs the residuals
    txt = (tmp_path / "gtonyk.txt").read_text()
    for label in ("pos classical", "pos extended", "vel classical", "vel extended"):
        assert label in txt


def test_velocity_and_static_modes(tmp_path, capsys):
    _write_flight(tmp_path, residuals=False)
    rc, _, err = _run([tmp_path, "--mode", "velocity"], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert doc["mode"] == "velocity" and doc["residual_rms_m"] is None
    assert doc["east"]["tilt_deg"] == pytest.approx(TRUE["te"] / DEG_RAD, abs=5 * doc["east"]["tilt_sigma_deg"])
    rc, _, err = _run([tmp_path, "--reference", "static"], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    # the position from STATE is the model's error exactly (to the geodesy round trip)
    assert doc["residual_rms_m"] < 0.01
    assert doc["north"]["drift_deg_per_hr"] == pytest.approx(TRUE["wn"] / DPH, rel=1e-6)
    assert doc["east"]["tilt_deg"] == pytest.approx(TRUE["te"] / DEG_RAD, rel=1e-5)
    static = doc
    rc, _, err = _run([tmp_path, "--mode", "velocity", "--reference", "static"], capsys)
    assert rc == 0, err
    vdoc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert vdoc["residual_rms_m"] < 20.0     # velocity-fitted model against the static position errors
    rc, _, err = _run([tmp_path, "--reference", "truth"], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift-truth.json").read_text())
    assert doc["reference"] == "truth" and "truth" in doc["provenance"]["inputs"]
    for axis in ("north", "east"):
        for k in ("drift_deg_per_hr", "tilt_deg"):
            assert doc[axis][k] == pytest.approx(static[axis][k], rel=1e-6)


@pytest.mark.parametrize("setup,argv,message", [
    ("short", [], "residuals.parquet: north position error: too few samples: 2 (need at least 3)"),
    ("none", [], "residuals.parquet: no such file"),
    ("nosigma", ["--weighted"], "residuals.parquet: missing column 'sigma_n_m'"),
    ("full", ["--every", "0"], "--every must be a positive number of seconds"),
    ("full", ["--mode", "sideways"], "invalid choice"),
    ("full", ["--mode", "velocity", "--weighted"], "--weighted uses DMETOO's sigmas"),
    ("nostate", ["--mode", "velocity"], "state.parquet: no such file"),
    ("nostate", ["--model", "extended"], "the extended model needs the latitude"),
    ("nostate", ["--reference", "truth"], "state.parquet: no such file"),
    ("full", ["--reference", "static", "--weighted"], "--weighted uses DMETOO's sigmas"),
    ("full", ["--model", "physical"], "the physical model needs column 'roll_deg' (recorded motion)"),
    ("full", ["--model", "physical", "--mode", "velocity"], "--model physical fits a flight's position errors"),
    ("nostate", ["--model", "physical"], "state.parquet: no such file"),
])
def test_errors_one_line_exit_2(tmp_path, capsys, setup, argv, message):
    if setup == "short":
        _write_flight(tmp_path, nav_s=100.0)
    elif setup == "nosigma":
        _write_flight(tmp_path, sigma=False)
    elif setup == "nostate":
        _write_flight(tmp_path, state=False)
    elif setup == "full":
        _write_flight(tmp_path)
    rc, out, err = _run([tmp_path, *argv], capsys)
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("tetrad gtonyk: ") and message in err, err
    assert "Traceback" not in err and not (tmp_path / "tiltdrift.json").exists()


def test_nan_rows_do_not_take_sample_places(tmp_path, capsys):
    t, dn, de = _write_flight(tmp_path, state=False)
    dn[np.isin(t, np.arange(60.0, 5401.0, 60.0))] = np.nan      # no DME fix at the sample instants
    cols = {"t_s": t, "dn_m": dn, "de_m": de}
    write_parquet(tmp_path / "residuals.parquet", cols, {k: "m" for k in cols}, provenance("test", []))
    rc, _, err = _run([tmp_path], capsys)
    assert rc == 0, err
    assert json.loads((tmp_path / "tiltdrift.json").read_text())["n_samples"] == 90


# ------------------------------------------------------------------------------------------
# a 2-hour static laboratory run through CPU1 (navsim.cpu1: gyrocompass alignment, navigation)
# ------------------------------------------------------------------------------------------

def _static_lab_run(tmp_path, mode, gyro, bias_deg_per_hr, hours=2.0, align_s=300.0):
    """CPU1 at rest on Moffett benchmark A, level, heading north, one biased gyro.

    Inputs: tests.support.navsynth.stationary_counts (exact increments of a body at rest, as
    cumulative counts along the four input axes, the bias added to gyro ``gyro``).
    Writes state.parquet (1-Hz navigation rows) and returns the site (lat, lon) in rad.
    """
    from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1
    from tests.support.navsynth import MOFFETT_ALT_M, MOFFETT_LAT_RAD, MOFFETT_LON_RAD, stationary_counts
    from tetradcore.assembly.calibration import Calibration

    gb = np.zeros(4)
    gb[gyro - 1] = bias_deg_per_hr * DPH
    t, counts = stationary_counts(align_s + hours * 3600.0 + 1.0, gbias_rad_s=gb)
    out = run_cpu1(counts, t, Calibration(), InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M),
                   Cpu1Config(mode=mode, align_s=align_s), baro_alt_m=np.full(t.size, MOFFETT_ALT_M))
    nav = out.nav
    # one row per second of navigation, as STATE has (and the last alignment frame at t = 0)
    keep = np.flatnonzero(nav)[int(NAV_HZ) - 1::int(NAV_HZ)]
    keep = np.concatenate([[np.flatnonzero(~nav)[-1]], keep])
    cols = {"t_s": np.round(out.t_s[keep], 6), "nav": np.ones(keep.size, bool),
            "lat_deg": np.rad2deg(out.lat_rad[keep]), "lon_deg": np.rad2deg(out.lon_rad[keep]),
            "alt_m": out.alt_m[keep], "vn_mps": out.vn_mps[keep], "ve_mps": out.ve_mps[keep]}
    cols["t_s"][0] = 0.0
    write_parquet(tmp_path / "state.parquet", cols, {k: "1" for k in cols}, provenance("test", []))
    return MOFFETT_LAT_RAD, MOFFETT_LON_RAD


def _predicted_classical(lat_rad, drift_n_deg_per_hr, kind):
    """The classical fit to the error-state model's response to a north drift (no noise)."""
    x0 = np.zeros(td.N_STATES)
    x0[td.STATE_NAMES.index("drift_n_rad_s")] = drift_n_deg_per_hr * DPH
    ts = np.arange(60.0, 7201.0, 60.0)
    xs = td.transition_matrices(td.error_state_matrix(lat_rad), ts) @ x0
    rows = (0, 1) if kind == "position" else (2, 3)
    return td.fit_tilt_drift(ts, xs[:, rows[0]], xs[:, rows[1]], kind)


def test_static_lab_run_tetrad_cpu1(tmp_path, capsys):
    """CPU1 in tetrad mode, 0.01 deg/hr on gyro 1, exact unquantised inputs.

    The least-squares solution of the four gyros puts (H^T H)^-1 h_1 = (5/6, -1/6, -1/6)
    of the bias on x, y, z; the east part is absorbed by gyrocompassing (an azimuth
    error), the north part, 5/6 of the bias, remains: classical fit within 5 % in both
    modes, extended within 2 % with the east drift consistent with zero.
    """
    bias = 0.01
    _static_lab_run(tmp_path, "tetrad", 1, bias)
    rc, _, err = _run([tmp_path, "--mode", "both", "--reference", "static", "--model", "extended"], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    for kind, fit, ext in (("position", doc["classical"], doc["extended"]),
                           ("velocity", doc["velocity"], doc["velocity"]["extended"])):
        assert fit["n_samples"] == 120
        assert fit["north"]["drift_deg_per_hr"] == pytest.approx(bias * 5 / 6, rel=0.05), kind
        assert ext["north"]["drift_deg_per_hr"] == pytest.approx(bias * 5 / 6, rel=0.02), kind
        assert abs(ext["east"]["drift_deg_per_hr"]) < 3 * ext["east"]["drift_sigma_deg_per_hr"], kind


def test_static_lab_run_through_the_tape(tmp_path, capsys):
    """tetrad simulate (sensor model, CPU1, recorder) -> fltst -> gtonyk on a 2-hour static
    laboratory run, triad, a single 0.05 deg/hr bias on gyro 1 (x, north), heading north.

    The north drift within 5 % in position and velocity mode.  The east axis is not zero
    for the classical model: the Earth-rate coupling it ignores shows as an apparent east
    drift of about 12 % of the north drift, equal within 10 % to what the error-state
    model predicts; the extended model puts the east drift at zero within its sigma and
    the north drift within 1 %.
    """

    bias = 0.05
    d = tmp_path / "lab"
    assert simulate.main([str(DATA / "lab-gyro1-bias.toml"), "-o", str(d), "--faults", "none"]) == 0
    assert fltst.main([str(d / "tape.tap"), "-o", str(d)]) == 0
    capsys.readouterr()
    rc, _, err = _run([d, "--mode", "both", "--reference", "static", "--model", "extended"], capsys)
    assert rc == 0, err
    doc = json.loads((d / "tiltdrift.json").read_text())
    lat = np.deg2rad(doc["extended"]["latitude_deg"])
    for kind, fit, ext in (("position", doc["classical"], doc["extended"]),
                           ("velocity", doc["velocity"], doc["velocity"]["extended"])):
        assert fit["n_samples"] >= 120
        assert fit["north"]["drift_deg_per_hr"] == pytest.approx(bias, rel=0.05), kind
        pred = _predicted_classical(lat, bias, kind)
        assert fit["east"]["drift_deg_per_hr"] == pytest.approx(pred.east.drift_deg_per_hr, rel=0.1), kind
        assert ext["north"]["drift_deg_per_hr"] == pytest.approx(bias, rel=0.01), kind
        assert abs(ext["east"]["drift_deg_per_hr"]) < 3 * ext["east"]["drift_sigma_deg_per_hr"], kind
    assert doc["parity_counts"]["gpmax_counts"] is not None


# ------------------------------------------------------------------------------------------
# the default simulated flight through the whole chain: simulate -> fltst -> dmetoo -> gtonyk
# ------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_default_flight_dme_reference_good_enough(tmp_path, capsys):
    """Error growth fitted to the DME residuals within 10 % of the one fitted to the
    navigator's true position error (STATE minus truth) on the default flight."""

    d = tmp_path / "triangle"
    assert simulate.main(["triangle", "-o", str(d)]) == 0      # make's default: seed 1, typical tape faults
    assert fltst.main([str(d / "tape.tap"), "-o", str(d)]) == 1   # typical faults lose a few records
    assert dmetoo_cmd.main([str(d)]) == 0
    capsys.readouterr()
    growth = {}
    for ref in ("dme", "truth"):
        rc, _, err = _run([d, "--reference", ref], capsys)
        assert rc == 0, err
        doc = json.loads((d / ("tiltdrift-truth.json" if ref == "truth" else "tiltdrift.json")).read_text())
        growth[ref] = doc["error_growth_knots"]
        assert doc["n_samples"] >= 60
    assert growth["dme"] == pytest.approx(growth["truth"], rel=0.10), growth
    assert growth["truth"] > 0.3            # a flight with a visible error growth


def test_velocity_mode_on_a_moving_run_warns_exit_1(tmp_path, capsys):
    _write_flight(tmp_path)
    st = pd.read_parquet(tmp_path / "state.parquet")
    st["ve_mps"] = st["ve_mps"] + 40.0            # a flight: the recorded velocity is not the error
    write_parquet(tmp_path / "state.parquet", {c: st[c].to_numpy() for c in st.columns},
                  {c: "1" for c in st.columns}, provenance("test", []))
    rc, out, err = _run([tmp_path, "--mode", "velocity"], capsys)
    assert rc == 1
    assert err.count("\n") == 1 and "warning" in err and "recorded speed reaches" in err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert len(doc["warnings"]) == 1
    assert "WARNING" in (tmp_path / "gtonyk.txt").read_text()


def _add_attitude(d, heading_deg=0.0):
    st = pd.read_parquet(d / "state.parquet")
    for c, v in (("roll_deg", 0.0), ("pitch_deg", 0.0), ("heading_deg", heading_deg), ("vu_mps", 0.0)):
        st[c] = v
    write_parquet(d / "state.parquet", {c: st[c].to_numpy() for c in st.columns}, {c: "1" for c in st.columns},
                  provenance("test", []))


def test_truth_reference_writes_its_own_files(tmp_path, capsys):
    """``--reference truth`` never replaces the fit of the DME residuals: its
    outputs are named -truth, and every JSON product names the flight."""
    _write_flight(tmp_path)
    assert _run([tmp_path], capsys)[0] == 0
    dme_doc = (tmp_path / "tiltdrift.json").read_text()
    dme_txt = (tmp_path / "gtonyk.txt").read_text()
    rc, out, err = _run([tmp_path, "--reference", "truth"], capsys)
    assert rc == 0, err
    assert (tmp_path / "tiltdrift.json").read_text() == dme_doc
    assert (tmp_path / "gtonyk.txt").read_text() == dme_txt
    truth = json.loads((tmp_path / "tiltdrift-truth.json").read_text())
    assert truth["reference"] == "truth" and json.loads(dme_doc)["reference"] == "dme"
    assert (tmp_path / "gtonyk-truth.txt").exists() and (tmp_path / "plots" / "gtonyk-truth.png").exists()
    for doc in (truth, json.loads(dme_doc)):
        assert doc["flight_id"] == doc["folder"] == tmp_path.resolve().name      # no header.json: the folder


def test_physical_model_outputs(tmp_path, capsys):
    """``--model physical``: the section 10 keys from the physical fit (mean level drift, its
    sigma), the classical fit kept under ``classical``, a row of each in gtonyk.txt."""
    _write_flight(tmp_path)
    _add_attitude(tmp_path)
    rc, out, err = _run([tmp_path, "--model", "physical"], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert ICD_KEYS <= set(doc) and doc["model"] == "physical"
    assert set(doc["north"]) == ICD_AXIS_KEYS
    ph = doc["physical"]
    assert doc["north"]["drift_deg_per_hr"] == ph["north"]["drift_deg_per_hr"]
    assert doc["error_growth_knots"] == ph["error_growth_knots"]
    assert doc["classical"]["north"]["drift_deg_per_hr"] != ph["north"]["drift_deg_per_hr"]
    assert 0 < ph["north"]["drift_sigma_deg_per_hr"] < 0.05
    table = (tmp_path / "gtonyk.txt").read_text()
    assert "pos classical" in table and "pos physical" in table and "mean level drift" in table
