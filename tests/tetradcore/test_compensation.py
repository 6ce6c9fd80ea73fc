"""CPU1 sensor compensation: the header convention, misalignment and scale factor,
accelerometer size effect, readout-hysteresis quantization compensation."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1
from navsim.cpu1.loop import _frame_subsamples
from tests.support.navsynth import (
    MOFFETT_ALT_M,
    MOFFETT_LAT_RAD,
    MOFFETT_LON_RAD,
    counts_from_increments,
    stationary_rates,
)
from tetradcore import earth
from tetradcore.assembly.calibration import NOMINAL_AXES, Calibration
from tetradcore.assembly.compensation import (
    compensate,
    compensation_coefficients,
    count_weights_si,
    size_effect_increment,
)
from tetradcore.units import ARCSEC_RAD, DEG_PER_HR_RAD_PER_S, FT_M

INIT = InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M, heading_rad=0.3)


def _cal(seed=1):
    rng = np.random.default_rng(seed)
    return Calibration(
        gbias_deg_per_hr=rng.normal(0, 0.1, 4), abias_ftps2=rng.normal(0, 1e-2, 4),
        gsf=rng.normal(0, 3e-5, 4), asf=rng.normal(0, 2e-4, 4),
        gaxes=Rotation.from_rotvec(rng.normal(0, 60 * ARCSEC_RAD, (4, 3))).apply(NOMINAL_AXES),
        aaxes=Rotation.from_rotvec(rng.normal(0, 60 * ARCSEC_RAD, (4, 3))).apply(NOMINAL_AXES))


def test_compensate_follows_header_convention():
    cal = _cal()
    dc = np.array([[100, -3, 7, 55, 3200, -12, 40, 1800]], float)
    got = compensate(dc, 1 / 160, cal)[0]
    wg, wa = count_weights_si(cal)
    assert got[1] == pytest.approx(-3 * wg * (1 + cal.gsf[1])
                                   - cal.gbias_deg_per_hr[1] * DEG_PER_HR_RAD_PER_S / 160, rel=1e-15)
    assert got[4] == pytest.approx(3200 * wa * (1 + cal.asf[0]) - cal.abias_ftps2[0] * FT_M / 160,
                                   rel=1e-15)
    scale, bias = compensation_coefficients(cal)
    assert got == pytest.approx(dc[0] * scale - bias / 160, rel=1e-15)


def test_calibrated_errors_are_removed_in_navigation():
    """Sensors with biases, scale factors and misaligned axes exactly as calibrated:
    CPU1 navigates as with ideal sensors (stationary, 10 minutes)."""
    cal = _cal()
    scale, bias = compensation_coefficients(cal)
    w_b, f_b = stationary_rates(MOFFETT_LAT_RAD, MOFFETT_ALT_M, heading=0.3)
    n = 160 * 600
    h = 1 / 160
    m = np.concatenate([cal.gaxes @ w_b, cal.aaxes @ f_b]) * h + bias * h
    counts = np.zeros((n + 1, 8))
    counts[1:] = np.cumsum(np.broadcast_to(m / scale, (n, 8)), axis=0)
    t = np.arange(n + 1) * h
    out = run_cpu1(counts, t, cal, INIT, Cpu1Config(align_s=0),
                   baro_alt_m=np.full(n + 1, MOFFETT_ALT_M))
    d = earth.ned_displacement_m(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M,
                                 out.lat_rad, out.lon_rad, out.alt_m)
    assert np.hypot(d[:, 0], d[:, 1]).max() < 1e-3
    assert np.abs(out.gpar_counts).max() < 1e-6 and np.abs(out.apar_counts).max() < 1e-6
    # the same counts compensated with the nominal calibration do not navigate
    bad = run_cpu1(counts, t, Calibration(), INIT, Cpu1Config(align_s=0),
                   baro_alt_m=np.full(n + 1, MOFFETT_ALT_M))
    assert np.abs(bad.gpar_sum_counts[-1]) > 10.0
    d_bad = earth.ned_displacement_m(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M,
                                     bad.lat_rad, bad.lon_rad, bad.alt_m)
    assert np.hypot(d_bad[:, 0], d_bad[:, 1]).max() > 1.0


def _lever_counts(omega0, alpha, lever, seconds=2.0):
    """Counts of a body with rate ω0 + α t, accelerometers at ``lever`` sensing
    f_ref + ω̇×r + ω×(ω×r) (Simpson's rule, exact for the quadratic integrand)."""
    h = 1 / 160
    n = int(seconds * 160)
    t0 = np.arange(n) * h
    w = lambda t: omega0 + np.outer(t, alpha)
    dth = omega0 * h + np.outer(t0 * h + h * h / 2, alpha)
    f_ref = np.array([0.3, -0.2, -9.8])

    def sensed(t):
        ww = w(t)
        return np.stack([np.cross(ww, np.cross(ww, r)) for r in lever], axis=1)  # (n, 4, 3)

    cent = (sensed(t0) + 4 * sensed(t0 + h / 2) + sensed(t0 + h)) * h / 6
    dw = w(t0 + h) - w(t0)
    tang = np.stack([np.cross(dw, r) for r in lever], axis=1)
    acc = f_ref * h + cent + tang                                     # (n, 4, 3)
    ma = np.einsum("ij,nij->ni", NOMINAL_AXES, acc)
    c = counts_from_increments(dth, np.zeros((n, 3)))
    _, wa = count_weights_si(Calibration())
    c[1:, 4:] = np.cumsum(ma / wa, axis=0)
    return np.arange(n + 1) * h, c, f_ref


def test_size_effect_compensation():
    lever = np.array([[0.045, -0.020, 0.015], [-0.020, 0.045, 0.015],
                      [0.015, 0.020, 0.045], [-0.030, -0.030, -0.025]])
    omega0 = np.array([0.8, -0.5, 0.6])
    alpha = np.array([0.4, 0.3, -0.5])
    t, c, f_ref = _lever_counts(omega0, alpha, lever)
    on = run_cpu1(c, t, Calibration(), INIT, Cpu1Config(align_s=0, baro=False, accel_lever_m=lever))
    off = run_cpu1(c, t, Calibration(), INIT, Cpu1Config(align_s=0, baro=False))
    assert np.abs(on.f_b_mps2[1:] - f_ref).max() < 1e-5
    assert np.abs(off.f_b_mps2[1:] - f_ref).max() > 0.01           # ω²r ≈ 0.06 m/s²
    assert np.abs(on.apar_counts[1:]).max() < 1e-3 < np.abs(off.apar_counts[1:]).max()
    # the helper gives what the accelerometers sense beyond the reference point
    got = size_effect_increment(lever, NOMINAL_AXES, omega0, omega0 + alpha * 0.1, 0.1)
    exp = [NOMINAL_AXES[i] @ (np.cross(alpha * 0.1, lever[i])
                             + np.cross(omega0, np.cross(omega0, lever[i])) * 0.1)
           for i in range(4)]
    assert got == pytest.approx(exp, rel=1e-12)


def _hysteresis_counter(phase):
    """Up/down readout that moves only after a full count in the current direction."""
    out = np.zeros(phase.size)
    n = 0.0
    for k, p in enumerate(phase):
        if p >= n + 1:
            n = np.floor(p)
        elif p <= n - 1:
            n = np.ceil(p)
        out[k] = n
    return out


@pytest.mark.parametrize("rate", [3.7, -3.7])
def test_quantization_compensation_removes_half_count_lag(rate):
    t = np.arange(160 * 20 + 1) / 160
    phase = 0.3 + rate * np.minimum(t, 20.0 - t)                   # counts; reverses at 10 s
    counts = np.zeros((t.size, 8))
    counts[:, 0] = _hysteresis_counter(phase)
    cal = Calibration()
    scale, bias = compensation_coefficients(cal)
    res = {}
    for quant in (False, True):
        qsign = np.zeros(8)
        sub = np.zeros((4, 8))
        msum = np.zeros(8)
        total = [0.0]
        for i0 in range(0, t.size - 1, 4):
            _frame_subsamples(counts, i0, 4, 1 / 160, scale, bias, -1, 0, 0.0, 0, quant,
                              qsign, sub, msum)
            total.append(total[-1] + msum[0] / scale[0])
        err = np.array(total) - phase[::4]
        res[quant] = err
    # the uncompensated counter lags the phase by half a count in the direction of
    # motion; compensated, the error is centred in both directions (away from the
    # reversal, where the counter needs one count of motion to notice it)
    tf = t[::4]
    for sel, sign in (((tf > 1) & (tf < 10), 1.0), (tf > 11, -1.0)):
        assert res[False][sel].mean() == pytest.approx(-0.5 * sign * np.sign(rate), abs=0.05)
        assert abs(res[True][sel].mean()) < 0.05
    assert np.abs(res[True]).max() < 1.5
