"""CPU1 sensor compensation: counts to SI increments along the estimated input axes.

Convention (tetradcore.assembly.calibration, docs/format.md section 4): for sensor i over a sample interval h,

    m_i = counts_i × weight × (1 + sf_i) − bias_i × h

in rad (gyros) or m/s (accelerometers), along the estimated axis ``axes[i]``.
Two further corrections run inside the CPU1 recursion (navsim.cpu1):

* quantization (readout hysteresis) compensation, optional: an up/down pulse counter
  that emits a pulse only after a full count of motion in the current direction lags
  the true angle by ½ count on average, in the direction of motion.  When the sign
  of a sensor's increment reverses the lag reverses, so CPU1 adds ``(s_k − s_{k−1})/2``
  counts (s = sign of the last non-zero increment).  Off by default: a counter that
  simply truncates the running phase (no hysteresis) needs no correction.
* accelerometer size effect: accelerometer i sits at lever arm r_i from the reference
  point and senses u_i·(ω̇×r_i + ω×(ω×r_i)) in addition to the reference specific
  force; CPU1 removes it using the orthogonal rate of the previous frame (centripetal)
  and the change of that rate between frames (tangential), as the report describes.
"""

from __future__ import annotations

import numpy as np

from tetradcore.assembly.calibration import Calibration
from tetradcore.units import ARCSEC_RAD, DEG_PER_HR_RAD_PER_S, FT_M


def count_weights_si(cal: Calibration) -> tuple[float, float]:
    """(gyro rad per count, accelerometer m/s per count) of a calibration."""
    return cal.gweight_arcsec * ARCSEC_RAD, cal.aweight_ftps * FT_M


def compensation_coefficients(cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Per-sensor scale (SI per count) and bias rate (SI per second), shape (8,).

    Columns: gyro 1-4 (rad/count, rad/s), accelerometer 1-4 (m/s per count, m/s²).
    """
    wg, wa = count_weights_si(cal)
    scale = np.concatenate([wg * (1.0 + cal.gsf), wa * (1.0 + cal.asf)])
    bias = np.concatenate([cal.gbias_deg_per_hr * DEG_PER_HR_RAD_PER_S, cal.abias_ftps2 * FT_M])
    return scale, bias


def compensate(dcounts, dt_s, cal: Calibration) -> np.ndarray:
    """Compensated increments (n, 8) from count increments (n, 8) over intervals dt_s.

    Parameters
    ----------
    dcounts : (n, 8) array of count increments (any numeric type).
    dt_s : float or (n,) interval lengths, s.
    cal : the calibration believed by the navigator.

    Returns
    -------
    (n, 8) float: gyro rad, accelerometer m/s, along the estimated axes.
    """
    scale, bias = compensation_coefficients(cal)
    dt = np.asarray(dt_s, float)
    if dt.ndim:
        dt = dt[:, None]
    return np.asarray(dcounts, float) * scale - bias * dt


def size_effect_increment(lever_m, axes, rate_prev_b, rate_now_b, dt_s) -> np.ndarray:
    """Size-effect velocity increments (4,) sensed by the four accelerometers over dt.

    u_i · [(ω_now − ω_prev) × r_i + ω×(ω×r_i) dt] with ω = ω_prev: what CPU1 removes.
    """
    lever = np.asarray(lever_m, float)
    w = np.asarray(rate_prev_b, float)
    dw = np.asarray(rate_now_b, float) - w
    acc = np.cross(dw, lever) + np.cross(w, np.cross(w, lever)) * dt_s
    return np.einsum("ij,ij->i", np.asarray(axes, float), acc)
