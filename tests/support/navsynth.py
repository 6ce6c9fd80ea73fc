"""Closed-form sensor inputs for CPU1's own tests and benchmark (not a sensor model).

Exact increments of simple motions (stationary on the Earth, classical coning) and
their projection onto the four input axes as cumulative counts; optional
quantization of the running counts (cumulative floor).  The project's sensor model
is navsim.sensors; this module only builds inputs whose answer is known in closed form.
"""

from __future__ import annotations

import math

import numpy as np

from navsim.cpu1.align import euler_to_mat
from tetradcore import earth
from tetradcore.assembly.calibration import NOMINAL_AXES, Calibration
from tetradcore.assembly.compensation import count_weights_si
from tetradcore.units import SAMPLE_HZ

MOFFETT_LAT_RAD = math.radians(37.0 + 24.0 / 60 + 57.0 / 3600)      # benchmark A
MOFFETT_LON_RAD = -math.radians(122.0 + 3.0 / 60 + 17.0 / 3600)
MOFFETT_ALT_M = 13.31 * 0.3048


def mat_nb(roll, pitch, heading):
    """Body-to-NED direction cosines (z-y-x Euler angles), (3, 3)."""
    out = np.empty((3, 3))
    euler_to_mat(roll, pitch, heading, out)
    return out


def stationary_rates(lat_rad, alt_m, roll=0.0, pitch=0.0, heading=0.0):
    """(ω_ib^b rad/s, f^b m/s²) of an aircraft at rest: Earth rate and gravity reaction."""
    c_bn = mat_nb(roll, pitch, heading).T
    w_n = np.array(earth.earth_rate_ned_rad_s(lat_rad), float)
    g = float(earth.gravity_mps2(lat_rad, alt_m))
    return c_bn @ w_n, c_bn @ np.array([0.0, 0.0, -g])


def coning_increments(n, h, alpha_rad, omega_rad_s, t0=0.0):
    """Exact body rotation increments (n, 3) of classical coning, interval h.

    Δθ = [−2Ωh sin²(α/2), −2 sin α sin(Ωh/2) sin Ω(t+h/2), 2 sin α sin(Ωh/2) cos Ω(t+h/2)];
    the body attitude is the rotation by α about (0, cos Ωt, sin Ωt).
    """
    t = t0 + np.arange(n) * h
    d = np.empty((n, 3))
    d[:, 0] = -2.0 * omega_rad_s * h * math.sin(alpha_rad / 2) ** 2
    d[:, 1] = -2.0 * math.sin(alpha_rad) * math.sin(omega_rad_s * h / 2) * np.sin(omega_rad_s * (t + h / 2))
    d[:, 2] = 2.0 * math.sin(alpha_rad) * math.sin(omega_rad_s * h / 2) * np.cos(omega_rad_s * (t + h / 2))
    return d


def counts_from_increments(dtheta_b, dv_b, cal: Calibration | None = None,
                           gaxes=NOMINAL_AXES, aaxes=NOMINAL_AXES, quantize=False,
                           gbias_rad_s=None, abias_mps2=None, h=1.0 / SAMPLE_HZ):
    """Cumulative counts (n+1, 8) of ideal sensors along ``gaxes``/``aaxes``.

    Increments are projected on the axes, divided by the calibration's count weights
    (so that compensation with ``cal`` recovers them exactly), per-sensor biases
    (4,) are added, and with ``quantize`` the running totals are floored.
    """
    cal = cal or Calibration()
    wg, wa = count_weights_si(cal)
    mg = np.asarray(dtheta_b, float) @ np.asarray(gaxes, float).T
    ma = np.asarray(dv_b, float) @ np.asarray(aaxes, float).T
    if gbias_rad_s is not None:
        mg = mg + np.asarray(gbias_rad_s, float) * h
    if abias_mps2 is not None:
        ma = ma + np.asarray(abias_mps2, float) * h
    inc = np.concatenate([mg / (wg * (1 + cal.gsf)), ma / (wa * (1 + cal.asf))], axis=1)
    cum = np.zeros((inc.shape[0] + 1, 8))
    np.cumsum(inc, axis=0, out=cum[1:])
    if quantize:
        cum = np.floor(cum)            # running totals truncated by the counter
    return cum


def stationary_counts(duration_s, lat_rad=MOFFETT_LAT_RAD, alt_m=MOFFETT_ALT_M,
                      roll=0.0, pitch=0.0, heading=0.0, rate_err_b=None,
                      accel_err_b=None, **kw):
    """(t_s, counts) of a stationary aircraft for ``duration_s`` at 160 Hz.

    ``rate_err_b`` (rad/s) and ``accel_err_b`` (m/s²) are orthogonal body-frame
    errors added to every sample (e.g. a level gyro drift for the Schuler tests).
    """
    h = 1.0 / SAMPLE_HZ
    n = int(round(duration_s * SAMPLE_HZ))
    w_b, f_b = stationary_rates(lat_rad, alt_m, roll, pitch, heading)
    if rate_err_b is not None:
        w_b = w_b + np.asarray(rate_err_b, float)
    if accel_err_b is not None:
        f_b = f_b + np.asarray(accel_err_b, float)
    dth = np.broadcast_to(w_b * h, (n, 3))
    dv = np.broadcast_to(f_b * h, (n, 3))
    return np.arange(n + 1) * h, counts_from_increments(dth, dv, h=h, **kw)
