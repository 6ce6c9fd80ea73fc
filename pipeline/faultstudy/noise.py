"""Where the parity noise of a segment comes from (no failure).

The accumulated parity residual S(t) of a recorded segment is split by least squares
into

* a drift a·t: the bias-compensation residuals (the parity of the four residual biases,
  constant over minutes);
* a rotation term b·Θ(t), Θ the body-axis angle turned since the segment start (the
  integrated least-squares body increments) less its uniform part (Earth rate, which
  goes with the drift): misalignment and scale-factor residuals turn every rotation of
  the assembly (a turn, a table swing) into parity, in proportion to the angle;
* the remainder: quantisation (the sum of quantised residuals telescopes: bounded by
  Σ|v_i| = 1 + √3 counts), the vibration (periodic, its sum bounded) and the sensor
  noise (random walk).

Per frame, the residual's content in the rotor's 2/rev band (:data:`TWO_PER_REV_BAND_HZ`)
is given apart.  For an accelerometer the same split uses the integrated velocity
increments in place of the angles.
"""

from __future__ import annotations

import numpy as np

from pipeline.faultstudy.segments import Segment
from tetradcore.assembly.compensation import compensate
from tetradcore.assembly.parity import count_parity_weights, frame_parity_counts

#: The 2/rev band of the UH-1H (10.5 Hz), Hz.
TWO_PER_REV_BAND_HZ = (9.5, 11.5)


def _band_rms(r: np.ndarray, dt_s: float, band) -> float:
    spec = np.fft.rfft(r - r.mean())
    f = np.fft.rfftfreq(len(r), dt_s)
    keep = (f >= band[0]) & (f <= band[1])
    power = np.abs(spec[keep]) ** 2
    scale = 2.0 / len(r) ** 2
    return float(np.sqrt(power.sum() * scale))


def window_sums(r: np.ndarray, frames: int) -> np.ndarray:
    """Sums of every run of ``frames`` consecutive residuals."""
    c = np.concatenate([[0.0], np.cumsum(r)])
    return c[frames:] - c[:-frames]


def noise_budget(seg: Segment, sensor: str, window_frames: int) -> dict:
    """The parity-noise budget of a segment (one row of faultstudy-noise.csv).

    Returns
    -------
    dict: ``environment``, ``frames``, ``duration_s``, ``rms_counts`` and
    ``max_abs_counts`` (per-frame residual), ``two_per_rev_rms_counts``,
    ``window_rms_counts`` and ``window_max_abs_counts`` (sums over ``window_frames``),
    ``quantisation_bound_counts`` (Σ|v_i|), ``drift_counts_per_s``, ``drift_rms_counts``,
    ``rotation_rms_counts``, ``remainder_rms_counts`` and ``remainder_max_abs_counts``
    (the split of the accumulated sum), ``turned_rad`` (largest departure of a body
    angle from the uniform rotation), ``total_sum_counts``.
    """
    gp, ap = frame_parity_counts(seg.gyro_counts, seg.accel_counts, seg.dt_s, seg.cal)
    r = gp if sensor == "gyro" else ap
    m = compensate(np.concatenate([seg.gyro_counts, seg.accel_counts], axis=1), seg.dt_s, seg.cal)
    mk = m[:, :4] if sensor == "gyro" else m[:, 4:]
    axes = seg.cal.gaxes if sensor == "gyro" else seg.cal.aaxes
    theta = np.cumsum(mk @ np.linalg.pinv(axes).T, axis=0)
    t = np.cumsum(seg.dt_s)
    s = np.cumsum(r)
    # a uniform rotation (Earth rate) or a steady specific force (gravity) integrates
    # like t and goes with the drift; the rotation term keeps the departures from it
    tt = np.column_stack([np.ones_like(t), t])
    theta = theta - tt @ np.linalg.lstsq(tt, theta, rcond=None)[0]
    x = np.column_stack([np.ones_like(t), t - t.mean(), theta])
    coef, *_ = np.linalg.lstsq(x, s, rcond=None)
    drift = x[:, 1] * coef[1]
    rot = x[:, 2:] @ coef[2:]
    rem = s - x @ coef
    w = window_sums(r, window_frames) if len(r) >= window_frames else np.zeros(1)
    dt = float(np.median(seg.dt_s))
    return {
        "environment": seg.environment,
        "frames": int(len(r)),
        "duration_s": float(t[-1]),
        "rms_counts": float(np.sqrt(np.mean(r ** 2))),
        "max_abs_counts": float(np.abs(r).max()),
        "two_per_rev_rms_counts": _band_rms(r, dt, TWO_PER_REV_BAND_HZ),
        "window_frames": int(window_frames),
        "window_rms_counts": float(np.sqrt(np.mean(w ** 2))),
        "window_max_abs_counts": float(np.abs(w).max()),
        "quantisation_bound_counts": float(np.abs(count_parity_weights(seg.cal, sensor)).sum()),
        "drift_counts_per_s": float(coef[1]),
        "drift_rms_counts": float(np.std(drift)),
        "rotation_rms_counts": float(np.std(rot)),
        "turned_rad": float(np.abs(theta - theta[0]).max()),   # departure from the uniform rotation
        "remainder_rms_counts": float(np.std(rem)),
        "remainder_max_abs_counts": float(np.abs(rem).max()),
        "total_sum_counts": float(s[-1]),
    }
