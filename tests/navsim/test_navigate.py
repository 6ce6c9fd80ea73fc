"""CPU1 navigation: closed forms (stationary, Schuler, baro loop, coning) and the
njit step against its plain-numpy reference."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1
from navsim.cpu1.kernel import CONING_ORDER, attitude_sequence
from navsim.cpu1.navigate import mat_ew_init, nav_step, nav_step_reference, vertical_gains
from tests.support.navsynth import MOFFETT_ALT_M, MOFFETT_LAT_RAD, MOFFETT_LON_RAD, coning_increments, stationary_counts
from tetradcore import earth
from tetradcore.assembly.calibration import Calibration
from tetradcore.units import DEG_PER_HR_RAD_PER_S, G0_MPS2

LAT, LON, ALT = MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M


def _nav_stationary(duration_s, heading=0.0, baro_bias_m=0.0, **kw):
    """Navigate a stationary aircraft from true initial conditions; baro = truth +
    bias (None: pure inertial vertical channel)."""
    t, c = stationary_counts(duration_s, heading=heading, **kw)
    init = InitialConditions(LAT, LON, ALT, heading_rad=heading)
    baro = None if baro_bias_m is None else np.full(t.size, ALT + baro_bias_m)
    out = run_cpu1(c, t, Calibration(), init, Cpu1Config(align_s=0), baro_alt_m=baro)
    d = earth.ned_displacement_m(LAT, LON, ALT, out.lat_rad, out.lon_rad, out.alt_m)
    return out, d


def test_numba_step_matches_reference():
    rng = np.random.default_rng(7)
    for _ in range(3):
        c_wb = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        c_ew = np.empty((3, 3))
        mat_ew_init(rng.uniform(-1.2, 1.2), rng.uniform(-3, 3), rng.uniform(-3, 3), c_ew)
        vel = rng.normal(size=3) * [60, 60, 3]
        vc = np.array([rng.uniform(0, 1500), rng.normal() * 1e-3])
        dth = rng.normal(size=(4, 3)) * 5e-3
        dv = rng.normal(size=(4, 3)) * 0.05 + [0, 0, -0.0613]
        k = vertical_gains(60.0)
        ref = nav_step_reference(c_wb, c_ew, vel, vc, dth, dv, 0.025, vc[0] + 3.0, True, *k)
        got = [x.copy() for x in (c_wb, c_ew, vel, vc)]
        nav_step(*got, dth, dv, 0.025, vc[0] + 3.0, True, *k, True,
                 np.empty((4, 3, 3)), np.empty((4, 3)))
        for g, r in zip(got, ref):
            assert np.max(np.abs(g - r)) < 1e-12


def test_stationary_perfect_one_hour():
    out, d = _nav_stationary(3600.0, heading=math.radians(30.0))
    assert len(out) == 144000
    horiz = np.hypot(d[:, 0], d[:, 1]).max()
    vel = np.hypot(out.vn_mps, out.ve_mps).max()
    assert horiz < 0.01, horiz          # reached: 2.8e-5 m
    assert vel < 1e-5, vel              # reached: 2.3e-8 m/s
    assert np.abs(np.degrees(out.heading_rad) - 30.0).max() < 1e-6


def _schuler(lat=LAT, alt=ALT):
    rm, _ = earth.radii_m(lat)
    g = float(earth.gravity_mps2(lat, alt))
    return rm + alt, math.sqrt(g / (rm + alt))


def _linear_error_model(t_s, eps_ned, acc_ned, lat=LAT, alt=ALT):
    """North/east position errors of a stationary INS from the full linear (φ-angle)
    error model in NED, with Earth-rate coupling: φ̇ = −Ω×φ + δΩ + δρ − ε,
    δv̇ = −φ×f − 2Ω×δv + δa (f = (0, 0, −g)).  Solved exactly with expm."""
    from scipy.linalg import expm

    rm, rn = earth.radii_m(lat)
    rm, rn = rm + alt, rn + alt
    g = float(earth.gravity_mps2(lat, alt))
    w = earth.OMEGA_IE_RAD_S
    wn, wd = w * math.cos(lat), -w * math.sin(lat)
    # x = [dN, dE, dvN, dvE, phiN, phiE, phiD, 1]
    a = np.zeros((8, 8))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 5], a[2, 3], a[2, 7] = g, 2 * wd, acc_ned[0]
    a[3, 4], a[3, 2], a[3, 7] = -g, -2 * wd, acc_ned[1]
    a[4, 5], a[4, 0], a[4, 3], a[4, 7] = wd, -w * math.sin(lat) / rm, 1 / rn, -eps_ned[0]
    a[5, 4], a[5, 6], a[5, 2], a[5, 7] = -wd, wn, -1 / rm, -eps_ned[1]
    a[6, 5], a[6, 0], a[6, 3], a[6, 7] = -wn, -w * math.cos(lat) / rm, -math.tan(lat) / rn, -eps_ned[2]
    x0 = np.zeros(8)
    x0[7] = 1.0
    step = expm(a * (t_s[1] - t_s[0]))
    out = np.empty((len(t_s), 2))
    x = expm(a * t_s[0]) @ x0
    for k in range(len(t_s)):
        out[k] = x[:2]
        x = step @ x
    return out


def test_schuler_east_gyro_drift_two_hours():
    eps = 0.01 * DEG_PER_HR_RAD_PER_S
    out, d = _nav_stationary(7200.0, rate_err_b=[0.0, eps, 0.0])
    r, ws = _schuler()
    assert 2 * math.pi / ws / 60 == pytest.approx(84.4, abs=0.2)
    t = out.t_s
    closed = -r * eps * (t - np.sin(ws * t) / ws)
    # the one-axis Schuler form: within 2 % of its peak over the first hour; over two
    # hours the Earth-rate coupling it neglects reaches 3.8 % (2024 m against 2104 m)
    first = t <= 3600.0
    assert np.abs(d[first, 0] - closed[first]).max() < 0.02 * np.abs(closed[first]).max()
    assert np.abs(d[:, 0] - closed).max() < 0.05 * np.abs(closed).max()
    # the full linear error model (with Earth-rate coupling): within 0.1 % of the peak over 2 hours
    sel = slice(0, None, 400)
    lin = _linear_error_model(t[sel], [0.0, eps, 0.0], [0.0, 0.0])
    assert np.abs(d[sel, :2] - lin).max() < 0.001 * np.abs(lin[:, 0]).max()
    # north velocity error -Rε(1 - cos ω_s t) returns to zero after one Schuler period
    win = (t > 60 * 60) & (t < 110 * 60)
    t_zero = t[win][np.argmax(out.vn_mps[win])]
    assert t_zero / 60 == pytest.approx(2 * math.pi / ws / 60, rel=0.01)


def test_schuler_north_accelerometer_bias_two_hours():
    b = 100e-6 * G0_MPS2
    out, d = _nav_stationary(7200.0, accel_err_b=[b, 0.0, 0.0])
    r, ws = _schuler()
    t = out.t_s
    closed = b / ws ** 2 * (1 - np.cos(ws * t))
    i = np.argmax(d[:, 0])
    assert d[i, 0] == pytest.approx(1274.0, rel=0.02)
    assert t[i] / 60 == pytest.approx(42.2, rel=0.02)
    half = t <= 42.2 * 60
    assert np.abs(d[half, 0] - closed[half]).max() < 0.02 * closed.max()
    sel = slice(0, None, 400)
    lin = _linear_error_model(t[sel], [0.0, 0.0, 0.0], [b, 0.0])
    assert np.abs(d[sel, :2] - lin).max() < 0.001 * closed.max()


def test_baro_bias_bounds_altitude_error():
    out, d = _nav_stationary(7200.0, baro_bias_m=30.0,
                             accel_err_b=[0.0, 0.0, 50e-6 * G0_MPS2])
    err = out.alt_m - ALT
    assert np.abs(err).max() < 1.25 * 30.0          # triple-pole step overshoot 21 %
    assert err[-40 * 600:] == pytest.approx(30.0, abs=0.6)
    assert np.abs(out.vu_mps[-40 * 600:]).max() < 1e-3
    # without baro the pure inertial channel diverges from the same 50 µg
    out2, _ = _nav_stationary(7200.0, baro_bias_m=None,
                              accel_err_b=[0.0, 0.0, 50e-6 * G0_MPS2])
    assert abs(out2.alt_m[-1] - ALT) > 1000.0


def _coning_drift(f_hz, alpha_deg, coning, seconds=60.0, h=1 / 160):
    a = math.radians(alpha_deg)
    w = 2 * math.pi * f_hz
    nf = int(seconds * 40)
    d = coning_increments(nf * 4, h, a, w)
    c = attitude_sequence(d.reshape(nf, 4, 3), coning)
    tk = np.arange(nf + 1) * 4 * h
    u = np.stack([0 * tk, np.cos(w * tk), np.sin(w * tk)], 1) * a
    ct = Rotation.from_rotvec(u).as_matrix()
    e = np.einsum("kji,jl,klm->kim", ct, ct[0], c)
    return np.polyfit(tk, Rotation.from_matrix(e).as_rotvec()[:, 0], 1)[0]


def _closed_form(alpha_deg, f_hz, h, n):
    a = math.radians(alpha_deg)
    w = 2 * math.pi * f_hz
    dfact = np.prod(np.arange(1, 2 * n + 2, 2, dtype=float))
    return a * a * w * (w * h) ** (2 * n) * math.factorial(n) / (2 ** (n + 1) * dfact)


def test_coning_uncompensated_matches_first_order_form():
    # Ωh = 0.31 with h = 1/40 s
    drift = _coning_drift(2.0, 1.0, coning=False)
    assert -drift == pytest.approx(_closed_form(1.0, 2.0, 1 / 40, 1), rel=0.10)


def test_coning_compensated_matches_order_n_form():
    # 10 Hz, Ωh = 0.39: the α² part of the drift (separated with α = 1° and 0.5°:
    # the O(α⁴) remainder of the rotation-vector equation is 2e-8 rad/s at 1°)
    assert CONING_ORDER == 4
    d1 = _coning_drift(10.0, 1.0, coning=True)
    d2 = _coning_drift(10.0, 0.5, coning=True)
    alpha2_part = (16 * d2 - d1) / 3
    assert -alpha2_part == pytest.approx(_closed_form(1.0, 10.0, 1 / 160, 4), rel=0.10)
    # at 2 Hz the closed form is 4e-15 rad/s: only round-off remains
    assert abs(_coning_drift(2.0, 1.0, coning=True)) < 1e-12
    # and compensation beats the uncompensated algorithm by more than 1e5 at 10 Hz
    assert abs(_coning_drift(10.0, 1.0, coning=False)) > 1e5 * abs(d1)
