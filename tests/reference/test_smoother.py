"""reference.smoother: the smoothed reference against the simulator's truth."""

import numpy as np
import pytest

from pipeline.dmetoo import nav_track
from reference import catalog, geodesy, multilat, smoother
from reference.readings import extract_readings
from tests.support.dmeflight import build_flight, schuler_error
from tetradcore.io import read_parquet

SEEDS = tuple(range(51, 59))    # eight one-hour flights


def _run(tmp, seed):
    fl = build_flight(tmp, duration_s=3600.0, seed=seed, false_lock_prob=0.01)
    state = read_parquet(fl.dir / "state.parquet")
    nav = nav_track(state)
    rd = extract_readings(state)
    rd = rd.subset(rd.t_s >= nav.t_s[0])
    fx = multilat.epoch_fixes(nav, rd)
    ev = state[(state.event > 0) & state.nav]
    lms = smoother.landmark_fixes(nav, ev.t_s.to_numpy(), ev.event.to_numpy())
    sm = smoother.smooth(nav, rd, lms, fx.t_s, fx.dn_m, fx.de_m, exclude=fx.reading_rejected)
    tr = fl.traj.sample(sm.t_s)
    dn, de = geodesy.ne_offset_m(sm.lat_deg, sm.lon_deg, np.degrees(tr.lat_rad), np.degrees(tr.lon_rad))
    return fl, sm, dn, de


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return [_run(tmp_path_factory.mktemp(f"sm{s}"), s) for s in SEEDS]


@pytest.mark.slow
def test_smoothed_rms_at_most_100_m(runs):
    for fl, sm, dn, de in runs:
        rms = np.sqrt(np.mean(dn**2 + de**2))
        assert rms <= 100.0, rms
        assert len(sm.landmarks) == 5 and sm.counts["ranges_used"] > 4000


def test_sigmas_honest_share_within_one_sigma(runs):
    # The reference error of one flight is dominated by its six station-bias estimates
    # (errors correlated over the whole flight), so the share of one flight scatters
    # widely (0.1 to 1.0); it is pooled over eight one-hour flights.
    zn = np.concatenate([dn / sm.sigma_n_m for fl, sm, dn, de in runs])
    ze = np.concatenate([de / sm.sigma_e_m for fl, sm, dn, de in runs])
    share_n, share_e = np.mean(np.abs(zn) < 1), np.mean(np.abs(ze) < 1)
    assert 0.60 <= share_n <= 0.76, share_n
    assert 0.60 <= share_e <= 0.76, share_e
    assert 0.8 < np.sqrt(np.mean(zn**2)) < 1.2 and 0.8 < np.sqrt(np.mean(ze**2)) < 1.2


def test_station_biases_recovered_within_sigmas(runs):
    z = []
    for fl, sm, dn, de in runs:
        for i, b, s in zip(sm.station, sm.bias_m, sm.bias_sigma_m):
            true = fl.readings.station_bias_m[catalog.stations()[i].name]
            z.append((b - true) / s)
            assert s < 0.3 * smoother.SmootherConfig().errors.bias_sigma_m   # informative: well below the prior
    z = np.array(z)
    assert np.all(np.abs(z) < 3.0), z
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.3


def test_residuals_are_the_navigator_error(runs):
    fl, sm, dn, de = runs[0]
    en, ee = schuler_error(sm.t_s)
    # navigator minus reference = navigator error - reference error
    assert np.allclose(sm.dn_m - en, -dn, atol=0.5) and np.allclose(sm.de_m - ee, -de, atol=0.5)


@pytest.mark.parametrize("model", ["kinematic", "physical"])
def test_numba_filter_matches_reference_step(model):
    # the kernel's series transition against the matrix exponential (Van Loan), one step
    rng = np.random.default_rng(0)
    if model == "kinematic":
        fk = smoother.kinematic_dynamics(1)[0]
        qc = np.array([0.0, 0.0, 1e-3, 2e-3, 1e-8, 3e-8])
    else:
        c = smoother.body_to_ned(np.radians(20.0), np.radians(3.0), np.radians(130.0))
        inputs = {"lat_rad": np.radians([37.4]), "vn_mps": np.array([30.0]), "ve_mps": np.array([-40.0]),
                  "f_ned_mps2": np.array([[1.2, 2.5, -9.9]]), "c_bn": c[None]}
        fk = smoother.physical_dynamics(inputs)[0]
        qc, _ = smoother.model_noise(smoother.SmootherConfig())
    nk = fk.shape[0]
    n = nk + 2
    # states of their physical size (the prior sigmas), so that the step is a realistic one
    sig = np.concatenate([smoother.model_noise(smoother.SmootherConfig(model=model))[1], [100.0, 100.0]])
    a = rng.normal(size=(n, n))
    p0 = (a @ a.T + n * np.eye(n)) * np.outer(sig, sig)
    x0 = rng.normal(size=n) * sig
    h = rng.normal(size=n) / sig
    t = np.array([0.0, 0.7])
    hrow = np.stack([np.zeros(n), h])
    fks = np.stack([np.zeros((nk, nk)), fk])
    xs, ps, gated, innov, ll = smoother.kalman_rts(t, fks, qc, hrow, np.array([0.0, 1.3]), np.array([0.0, 0.5]),
                                                   x0, p0, 1e9, False)
    xr, pr = smoother.kalman_step_reference(x0, p0, 0.7, fk, qc, h, 1.3, 0.5)
    assert np.allclose(xs[1] / sig, xr / sig, rtol=1e-9, atol=1e-12)
    assert np.allclose(ps[1] / np.outer(sig, sig), pr / np.outer(sig, sig), rtol=1e-9, atol=1e-12)
    assert not gated.any()


@pytest.mark.parametrize("which", ["physical-block", "kinematic", "dense"])
def test_sparse_discretisation_is_the_dense_series(which):
    # the kernel's series over F's non-zeros against the same series with dense products
    rng = np.random.default_rng(4)
    cfg = smoother.SmootherConfig()
    if which == "physical-block":           # the smoother's 21 states, F from a banked turn
        c = smoother.body_to_ned(np.radians(25.0), np.radians(-2.0), np.radians(290.0))
        inputs = {"lat_rad": np.radians([36.9]), "vn_mps": np.array([-35.0]), "ve_mps": np.array([22.0]),
                  "f_ned_mps2": np.array([[-0.8, 3.1, -10.2]]), "c_bn": c[None]}
        fk = smoother.physical_block(inputs, cfg)[0]
        qc, _ = smoother.physical_block_noise(cfg)
        assert 40 < np.count_nonzero(fk) < fk.size / 3          # sparse indeed
    elif which == "kinematic":
        fk = smoother.kinematic_dynamics(1)[0]
        qc = np.array([0.0, 0.0, 1e-3, 2e-3, 1e-8, 3e-8])
    else:
        fk = rng.normal(size=(9, 9)) * 1e-2
        qc = rng.uniform(0.0, 1.0, 9)
    rc, fv = smoother.dynamics_nonzeros(fk[None])
    tspan, mspan = smoother.series_spans(rc, qc)
    full = np.tile([0, fk.shape[0]], (fk.shape[0], 1))
    if which != "dense":
        assert np.diff(tspan).sum() < 0.6 * fk.size and np.diff(mspan).sum() < fk.size   # rows left out
    for dt in (0.0, 0.013, 0.7, 2.5):
        phi, q = smoother._discretise(fk, qc, dt)
        phi_d, q_d = smoother._discretise_dense(fk, qc, dt)
        # the spans leave out exact zeros only: the full products' figures bit for bit
        phi_f, q_f = smoother._discretise_spans(rc, fv[0], qc, dt, full, full)
        assert np.array_equal(phi, phi_f) and np.array_equal(q, q_f)
        assert np.allclose(phi, phi_d, rtol=1e-14, atol=1e-15 * np.abs(phi_d).max())
        assert np.allclose(q, q_d, rtol=1e-13, atol=1e-14 * max(np.abs(q_d).max(), 1e-300))
        if dt == 0.0:
            assert np.array_equal(phi, np.eye(fk.shape[0])) and not q.any()


def test_dynamics_built_in_chunks_are_the_dense_ones():
    # F as its non-zeros, 7 instants at a time, against physical_block at all instants at once
    from reference.multilat import NavTrack

    rng = np.random.default_rng(5)
    t = np.arange(60.0)
    nav = NavTrack(t, 37.4 + 1e-4 * t, -122.0 + 2e-4 * t, 300.0 + t, 30.0 * np.cos(t / 9.0),
                   30.0 * np.sin(t / 9.0), np.zeros(60), 20.0 * np.sin(t / 7.0), np.ones(60), 10.0 * t)
    cfg = smoother.SmootherConfig()
    t_mid = np.sort(rng.uniform(0.0, 59.0, 40))
    fk = smoother.physical_block(smoother.navigator_inputs(nav, t_mid), cfg)
    rc, vals = smoother.physical_block_nonzeros(nav, t_mid, cfg, chunk=7)
    dense = np.zeros_like(fk)
    dense[:, rc[:, 0], rc[:, 1]] = vals
    assert np.array_equal(dense, fk)
    assert np.array_equal(rc, smoother.dynamics_nonzeros(fk)[0])


def test_physical_model_turn_couples_azimuth_into_velocity():
    # δv' = -φ × f: an azimuth error ψ in a turn (horizontal specific force f_h) drives the
    # velocity error at ψ f_h at right angles to f_h; a tilt drives it at g
    inputs = {"lat_rad": np.array([0.6]), "vn_mps": np.array([0.0]), "ve_mps": np.array([0.0]),
              "f_ned_mps2": np.array([[0.0, 2.0, -9.8]]), "c_bn": np.eye(3)[None]}
    f = smoother.physical_dynamics(inputs)[0]
    i = {name: k for k, name in enumerate(smoother.PHYSICAL_STATES)}
    assert f[i["dvn_mps"], i["psi_rad"]] == 2.0 and f[i["dve_mps"], i["psi_rad"]] == 0.0
    assert f[i["dvn_mps"], i["phi_e_rad"]] == pytest.approx(9.8) and f[i["dve_mps"], i["phi_n_rad"]] == pytest.approx(-9.8)
    # Schuler loop: the tilt follows the velocity error with 1/R, and the loop is stable
    assert f[i["phi_e_rad"], i["dvn_mps"]] < 0 and f[i["phi_n_rad"], i["dve_mps"]] > 0


def test_error_budget_is_the_sensor_assemblys():
    # the physical model's noise and priors are navsim's default error budget, not tuned
    from navsim.sensors import SensorErrors

    se, nm = SensorErrors(), smoother.NavigatorErrorModel()
    assert nm.gyro_bias_deg_per_hr == se.gyro_bias_residual_deg_per_hr
    for name in ("gyro_drift_deg_per_hr", "gyro_drift_tau_s", "gyro_thermal_deg_per_hr", "gyro_thermal_tau_s",
                 "gyro_arw_deg_per_rthr", "accel_drift_ug", "accel_drift_tau_s", "accel_thermal_ug",
                 "accel_thermal_tau_s", "accel_noise_ug_per_rthz"):
        assert getattr(nm, name) == getattr(se, name), name
    assert nm.accel_bias_ug == se.accel_bias_residual_ug


def test_kinematic_model_and_psd_estimate_still_available(tmp_path):
    # the earlier model, kept for comparison (docs/dmetoo.md), with its maximum-likelihood PSDs
    fl = build_flight(tmp_path, duration_s=1800.0, seed=60)
    state = read_parquet(fl.dir / "state.parquet")
    nav = nav_track(state)
    rd = extract_readings(state)
    rd = rd.subset(rd.t_s >= nav.t_s[0])
    fx = multilat.epoch_fixes(nav, rd)
    cfg = smoother.SmootherConfig(model="kinematic", estimate_psd=True)
    sm = smoother.smooth(nav, rd, [], fx.t_s, fx.dn_m, fx.de_m, exclude=fx.reading_rejected, config=cfg)
    tr = fl.traj.sample(sm.t_s)
    dn, de = geodesy.ne_offset_m(sm.lat_deg, sm.lon_deg, np.degrees(tr.lat_rad), np.degrees(tr.lon_rad))
    assert np.sqrt(np.mean(dn**2 + de**2)) < 100.0
    assert sm.counts["model"] == "kinematic" and sm.counts["accel_psd_n_m2_s3"] in cfg.psd_grid_m2_s3
    assert sm.azimuth_rad is None
    with pytest.raises(ValueError, match="unknown smoother model"):
        smoother.model_noise(smoother.SmootherConfig(model="smooth"))
