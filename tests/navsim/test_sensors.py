"""Sensor assembly: exact increments against closed forms, quantisation, Allan
deviation, calibration convention, size effect, faults, seeds, default budget."""

import math

import allantools
import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

from navsim.plans import load_plan
from navsim.sensors import (
    SensorErrors,
    SensorFault,
    _gm_recursion,
    _quantise,
    draw_truth,
    exact_increments,
    simulate_sensors,
)
from navsim.truth import build_trajectory
from navsim.truth.motion_table import coning_trajectory, stationary_trajectory
from reference.catalog import landmark
from tetradcore import earth
from tetradcore.assembly.calibration import NOMINAL_AXES
from tetradcore.units import ACCEL_COUNT_MPS, DEG_PER_HR_RAD_PER_S, DEG_RAD, GYRO_COUNT_RAD, KNOT_MPS

H = 1.0 / 160.0
MOFFETT = landmark("MOFFETT-A")
LAT, LON, ALT = MOFFETT.lat_deg * DEG_RAD, MOFFETT.lon_deg * DEG_RAD, MOFFETT.alt_m


def _gauss(fn, edges, npts=8):
    """Gauss-Legendre quadrature of fn(t) (n, 3) over each interval (reference)."""
    x, w = leggauss(npts)
    a, b = edges[:-1], edges[1:]
    return sum(wi * fn(a + (b - a) * (xi + 1) / 2) for xi, wi in zip(x, w)) * ((b - a) / 2)[:, None]


def test_coning_closed_form():
    alpha, omega = np.deg2rad(2.0), 2 * np.pi * 4.0
    traj = coning_trajectory(alpha, omega, LAT, LON, ALT, duration_s=20.0, heading_rad=0.7)
    edges = 3.0 + H * np.arange(801)
    dth, _ = exact_increments(traj, edges)
    t = edges[:-1]
    closed = np.stack([-2 * omega * H * np.sin(alpha / 2) ** 2 * np.ones_like(t),
                       -2 * np.sin(alpha) * np.sin(omega * H / 2) * np.sin(omega * (t + H / 2)),
                       2 * np.sin(alpha) * np.sin(omega * H / 2) * np.cos(omega * (t + H / 2))], 1)
    w_ie = earth.earth_rate_ned(LAT)
    earth_part = _gauss(lambda tt: np.einsum("nji,j->ni", traj.sample(tt).mat_nb, w_ie), edges)
    err = np.max(np.abs(dth - closed - earth_part))
    assert err < 1e-12, err
    # the coning itself is visible: a net drift of −Ω(1 − cos α) about x
    assert np.mean(closed[:, 0]) / H < -1e-3


def test_stationary_counts_earth_rate_and_gravity():
    roll, pitch, hdg = 0.01, -0.02, np.deg2rad(33.0)
    traj = stationary_trajectory(LAT, LON, ALT + 1.0, 120.0, roll, pitch, hdg)
    edges = H * np.arange(160 * 60 + 1)
    dth, dv = exact_increments(traj, edges)
    s = traj.sample([10.0])
    C_bn = s.mat_nb[0].T
    w_b = C_bn @ earth.earth_rate_ned(LAT)
    f_b = -C_bn @ earth.gravity_ned(LAT, ALT + 1.0)
    assert np.max(np.abs(dth - w_b * H)) / (np.linalg.norm(w_b) * H) < 1e-9
    assert np.max(np.abs(dv - f_b * H)) / (np.linalg.norm(f_b) * H) < 1e-9
    # error-free sensors count the projections (within the one-count quantisation)
    rec = simulate_sensors(traj, SensorErrors.perfect(), np.random.default_rng(1), 0.0, 60.0)
    T = rec.t_s - rec.t_s[0]
    want_g = np.outer(T, NOMINAL_AXES @ w_b) / GYRO_COUNT_RAD
    want_a = np.outer(T, NOMINAL_AXES @ f_b) / ACCEL_COUNT_MPS
    r0 = np.array(rec.true_errors["initial_remainder_counts"])
    err = np.hstack([want_g, want_a]) + r0 - rec.counts
    assert err.min() >= -1e-6 and err.max() < 1.0


def test_quantisation_error_below_one_count():
    traj = build_trajectory(load_plan("triangle"), np.random.default_rng(3))
    rec = simulate_sensors(traj, None, np.random.default_rng(4), 100.0, 160.0, keep_sensed=True)
    w = np.r_[np.full(4, GYRO_COUNT_RAD), np.full(4, ACCEL_COUNT_MPS)]
    acc = np.vstack([np.zeros(8), np.cumsum(rec.sensed, 0)]) / w
    r0 = np.array(rec.true_errors["initial_remainder_counts"])
    err = acc + r0 - rec.counts
    assert err.min() > -1e-6 and err.max() < 1.0
    assert np.ptp(rec.counts[:, 0]) > 100      # the gyros did turn


def test_quantise_matches_python_reference():
    rng = np.random.default_rng(0)
    m = rng.standard_normal((50, 3)) * 2.3
    w = np.array([1.0, 0.7, 3.0])
    r0 = rng.uniform(0, 1, 3)
    out = np.empty((51, 3), dtype=np.int64)
    _quantise(m, w, r0, out)
    for s in range(3):
        acc, rem, count = 0.0, r0[s], 0
        for k in range(50):
            rem += m[k, s] / w[s]          # one step: add the increment, emit whole counts
            emit = math.floor(rem)
            rem -= emit
            count += emit
            acc += m[k, s]
            assert out[k + 1, s] == count
            assert 0.0 <= acc / w[s] + r0[s] - count < 1.0
    phi, q, sig = 0.9, 0.3, 0.5
    x = rng.standard_normal(20)
    b = _gm_recursion(x, phi, q, sig)
    ref = [sig * x[0]]
    for j in range(1, 20):
        ref.append(phi * ref[-1] + q * x[j])
    assert np.allclose(b, ref, rtol=0, atol=1e-14)


def test_allan_deviation_recovers_arw_and_quantisation():
    """Angle random walk N and quantisation Q = w/√12 from the overlapping Allan
    variance σ²(τ) = 3Q²/τ² + N²/τ of a stationary gyro (1 h at 160 Hz)."""
    arw_deg_rthr = 0.2      # enough noise per sample (0.5 count) to randomise the quantiser
    errs = SensorErrors.perfect()
    errs.gyro_arw_deg_per_rthr = arw_deg_rthr
    traj = stationary_trajectory(LAT, LON, ALT, 3600.0)
    rec = simulate_sensors(traj, errs, np.random.default_rng(11), 0.0, 3600.0)
    taus_n = 2 ** np.arange(0, 13)
    N_true = arw_deg_rthr * DEG_RAD / 60.0
    Q_true = GYRO_COUNT_RAD / math.sqrt(12.0)
    for s in (0, 3):
        phase = rec.counts[:, s] * GYRO_COUNT_RAD
        taus, adev, _, _ = allantools.oadev(phase, rate=160.0, data_type="phase", taus=taus_n / 160.0)
        A = np.stack([3.0 / taus**2, 1.0 / taus], 1) / adev[:, None] ** 2
        coef, *_ = np.linalg.lstsq(A, np.ones_like(taus), rcond=None)
        Q, N = math.sqrt(coef[0]), math.sqrt(coef[1])
        assert abs(N / N_true - 1) < 0.10, (s, N / N_true)
        assert abs(Q / Q_true - 1) < 0.10, (s, Q / Q_true)


def test_seeds():
    traj = build_trajectory(load_plan("triangle"), np.random.default_rng(3))
    a = simulate_sensors(traj, None, np.random.default_rng(5), 0.0, 20.0)
    b = simulate_sensors(traj, None, np.random.default_rng(5), 0.0, 20.0)
    c = simulate_sensors(traj, None, np.random.default_rng(6), 0.0, 20.0)
    assert np.array_equal(a.counts, b.counts) and a.counts.dtype == np.int64
    assert a.counts.shape == (3201, 8) and np.all(a.counts[0] == 0)
    assert not np.array_equal(a.counts, c.counts)
    assert a.true_errors == b.true_errors


def test_calibration_is_truth_minus_residuals():
    """With zero residuals the navigator's compensation exactly undoes the sensor
    errors: counts·w·(1 + sf) − bias·dt along the calibrated axes."""
    errs = SensorErrors.perfect()
    errs.gyro_bias_cal_deg_per_hr = (0.5, -0.3, 0.2, 0.1)
    errs.gyro_sf_cal_ppm, errs.accel_sf_cal_ppm = 300.0, 500.0
    errs.accel_bias_cal_ug = 2000.0
    errs.gyro_misalign_cal_arcsec = errs.accel_misalign_cal_arcsec = 120.0
    traj = build_trajectory(load_plan("lab-sine-2hz"), None)
    rec = simulate_sensors(traj, errs, np.random.default_rng(2), 40.0, 50.0)
    cal = rec.calibration
    assert np.any(np.abs(cal.gaxes - NOMINAL_AXES) > 1e-4) and np.all(cal.asf != 0)
    dth, dv = exact_increments(traj, rec.t_s)
    T = rec.t_s - rec.t_s[0]
    g = rec.counts[:, :4] * GYRO_COUNT_RAD * (1 + cal.gsf) - np.outer(T, cal.gbias_deg_per_hr * DEG_PER_HR_RAD_PER_S)
    a = rec.counts[:, 4:] * ACCEL_COUNT_MPS * (1 + cal.asf) - np.outer(T, cal.abias_ftps2 * 0.3048)
    want_g = np.vstack([np.zeros(4), np.cumsum(dth @ cal.gaxes.T, 0)])
    want_a = np.vstack([np.zeros(4), np.cumsum(dv @ cal.aaxes.T, 0)])
    assert np.max(np.abs(g - want_g)) < 1.01 * GYRO_COUNT_RAD
    assert np.max(np.abs(a - want_a)) < 1.01 * ACCEL_COUNT_MPS
    assert np.allclose(rec.true_errors["gyro_bias_residual_deg_per_hr"], 0.0, atol=1e-12)


def test_residuals_are_recorded():
    errs = SensorErrors()
    tr = draw_truth(errs, np.random.default_rng(1))
    tr2 = draw_truth(errs, np.random.default_rng(2))
    # the calibration is the instrument's, the same on every run; the truth is not
    assert np.array_equal(tr.calibration.gaxes, tr2.calibration.gaxes)
    assert not np.array_equal(tr.gyro_bias_rad_s, tr2.gyro_bias_rad_s)
    resid = tr.gyro_bias_rad_s / DEG_PER_HR_RAD_PER_S - tr.calibration.gbias_deg_per_hr
    assert np.all(np.abs(resid) < 5 * 0.03) and np.any(resid != 0)
    assert np.allclose(np.linalg.norm(tr.gyro_axes, axis=1), 1.0)


def test_size_effect():
    """Accelerometer i senses the specific force at its own point:
    Δv_i = Δv_ref + (ω₁ − ω₀) × l + ∫ ω × (ω × l) dt (along its axis)."""
    errs = SensorErrors.perfect()
    L = np.array([[0.05, 0.01, -0.02], [0.0, 0.06, 0.0], [0.02, 0.02, 0.05], [-0.04, -0.03, -0.03]])
    errs.lever_arms_m = L
    traj = build_trajectory(load_plan("lab-sweep"), None)
    rec = simulate_sensors(traj, errs, np.random.default_rng(2), 1000.0, 1002.0, keep_sensed=True)
    dth, dv = exact_increments(traj, rec.t_s)
    axes = rec.calibration.aaxes       # perfect: true axes = calibrated axes
    w = traj.sample(rec.t_s).omega_ib_b_rad_s
    for i in range(4):
        cen = _gauss(lambda tt: np.cross(traj.sample(tt).omega_ib_b_rad_s,
                                         np.cross(traj.sample(tt).omega_ib_b_rad_s, L[i])), rec.t_s)
        want = (dv + np.cross(w[1:] - w[:-1], L[i]) + cen) @ axes[i]
        assert np.max(np.abs(rec.sensed[:, 4 + i] - want)) < 1e-10   # quadrature, 20-Hz terms
        # and the effect is there (the table shakes at 10 Hz)
        assert np.max(np.abs(want - dv @ axes[i])) > 1e-5


def test_faults():
    traj = stationary_trajectory(LAT, LON, ALT, 60.0, heading_rad=0.3)
    errs = SensorErrors.perfect()
    base = simulate_sensors(traj, errs, np.random.default_rng(9), 0.0, 20.0)
    errs.faults = [SensorFault("open", "gyro", 2, onset_s=5.0),
                   SensorFault("hardover", "accel", 1, onset_s=10.0, magnitude=100.0),
                   SensorFault("bias", "gyro", 1, onset_s=2.0, magnitude=1000.0),
                   SensorFault("scale", "accel", 3, onset_s=0.0, magnitude=0.01),
                   SensorFault("erratic", "accel", 4, onset_s=1.0, magnitude=0.05, rate_per_hr=3600.0)]
    rec = simulate_sensors(traj, errs, np.random.default_rng(9), 0.0, 20.0)
    k5, k10 = 5 * 160, 10 * 160
    assert np.all(rec.counts[k5:, 1] == rec.counts[k5, 1])                     # open
    assert np.all(np.diff(rec.counts[k10:, 4]) == 25)                           # 100 counts/frame
    extra = (rec.counts[-1, 0] - base.counts[-1, 0]) * GYRO_COUNT_RAD
    assert abs(extra - 1000.0 * DEG_PER_HR_RAD_PER_S * 18.0) < 2 * GYRO_COUNT_RAD   # bias step
    ratio = rec.counts[-1, 6] / base.counts[-1, 6]
    assert abs(ratio - 1.01) < 1e-3                                             # scale step
    assert len(rec.true_errors["faults"][4]["jump_times_s"]) > 3                # erratic
    assert np.array_equal(rec.counts[:, [2, 3]], base.counts[:, [2, 3]])        # others untouched


def test_default_budget_error_growth():
    """The default gyro residuals give the 1-3 knot error growth the Tetrad was
    specified for: R·|horizontal drift| of the least-squares (tetrad) combination."""
    errs = SensorErrors()
    U = NOMINAL_AXES
    P = np.linalg.solve(U.T @ U, U.T)
    growth = []
    for seed in range(200):
        tr = draw_truth(errs, np.random.default_rng(seed))
        resid = tr.gyro_bias_rad_s - tr.calibration.gbias_deg_per_hr * DEG_PER_HR_RAD_PER_S
        drift_b = P @ resid
        growth.append(earth.MEAN_RADIUS_M * np.hypot(drift_b[0], drift_b[1]) / KNOT_MPS)
    med = float(np.median(growth))
    assert 1.0 <= med <= 3.0, med


@pytest.mark.parametrize("bad", [dict(kind="melt", sensor="gyro", index=1, onset_s=0.0),
                                 dict(kind="bias", sensor="gyro", index=5, onset_s=0.0, magnitude=1.0),
                                 dict(kind="bias", sensor="gyro", index=1, onset_s=0.0)])
def test_parse_fault_rejects(bad):
    from navsim.sensors import parse_fault

    with pytest.raises(ValueError):
        parse_fault(bad)


def test_bias_and_thermal_transient_integrals():
    """Turn-on bias plus the start-up transient A·exp(−(t − t_on)/τ), integrated
    exactly; scale factor divides the sensed sum."""
    errs = SensorErrors.perfect()
    errs.gyro_bias_cal_deg_per_hr = 2.0
    errs.gyro_thermal_deg_per_hr, errs.gyro_thermal_tau_s = 5.0, 40.0
    errs.accel_thermal_ug, errs.accel_thermal_tau_s = 500.0, 25.0
    errs.gyro_sf_cal_ppm = 1000.0
    errs.warmup_s = 10.0
    traj = stationary_trajectory(LAT, LON, ALT, 60.0)
    rec = simulate_sensors(traj, errs, np.random.default_rng(0), 5.0, 35.0, keep_sensed=True)
    dth, dv = exact_increments(traj, rec.t_s)
    cal = rec.calibration
    t_on = traj.t_start_s - 10.0
    T0, T1 = rec.t_s[0] - t_on, rec.t_s[-1] - t_on
    g_th = 5.0 * DEG_PER_HR_RAD_PER_S * 40.0 * (np.exp(-T0 / 40.0) - np.exp(-T1 / 40.0))
    a_th = 500e-6 * 9.80665 * 25.0 * (np.exp(-T0 / 25.0) - np.exp(-T1 / 25.0))
    span = rec.t_s[-1] - rec.t_s[0]
    g_sum = rec.sensed[:, :4].sum(0) * (1 + cal.gsf)
    want_g = (dth @ cal.gaxes.T).sum(0) + 2.0 * DEG_PER_HR_RAD_PER_S * span + g_th
    assert np.allclose(g_sum, want_g, rtol=0, atol=1e-13)
    a_sum = rec.sensed[:, 4:].sum(0) * (1 + cal.asf)
    want_a = (dv @ cal.aaxes.T).sum(0) + a_th
    assert np.allclose(a_sum, want_a, rtol=0, atol=1e-10)


def test_chunking_does_not_change_counts(monkeypatch):
    import navsim.sensors as ns

    traj = build_trajectory(load_plan("triangle"), np.random.default_rng(3))
    a = simulate_sensors(traj, None, np.random.default_rng(5), 200.0, 230.0, keep_sensed=True)
    monkeypatch.setattr(ns, "CHUNK_SAMPLES", 777)
    b = simulate_sensors(traj, None, np.random.default_rng(5), 200.0, 230.0, keep_sensed=True)
    assert np.max(np.abs(a.sensed - b.sensed)) < 1e-12     # rounding of the sinusoid phases
    assert np.max(np.abs(a.counts - b.counts)) <= 1 and np.mean(a.counts == b.counts) > 0.999
