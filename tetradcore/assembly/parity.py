"""Parity of a frame's sensor increments, in counts, by the navigator's own code.

Two views of the same relation:

* the Tetrad's four sensors of a kind: :func:`frame_parity_counts` compensates the
  frame's raw count increments with CPU1's compensation and takes CPU1's parity
  residual r = vᵀm (v_4 = 1, :func:`tetradcore.assembly.redundancy.parity_vector`),
  expressed in counts of the count weight, as MYGRAF and the failure study do;
  :func:`count_parity_weights` is the change of r per count added to each sensor;
* an assembly of n ≥ 4 sensors of one kind (five on a cone, six on the faces of a
  dodecahedron): :func:`parity_matrix` is the left null space of the n × 3 axes matrix
  (orthonormal rows V, VA = 0), :func:`parity_vectors_counts` the parity vector V m of
  each frame in counts, the same compensation generalised to n sensors.

For the Tetrad the one row of :func:`parity_matrix` is ``parity_vector / |parity_vector|``
(up to sign): the four-sensor residual is the n-sensor parity vector scaled so that
the skew sensor's coefficient is 1.
"""

from __future__ import annotations

import numpy as np

from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.compensation import compensate, count_weights_si
from tetradcore.assembly.redundancy import parity_residual, parity_vector


def frame_parity_counts(gyro_counts: np.ndarray, accel_counts: np.ndarray, dt_s: np.ndarray, cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Gyro and accelerometer parity residual of each frame, counts.

    The frame's count increments are compensated with
    :func:`tetradcore.assembly.compensation.compensate` and the residual taken with
    :func:`tetradcore.assembly.redundancy.parity_residual` on the estimated axes, then
    expressed in counts of the count weight, as CPU1 does.

    Parameters
    ----------
    gyro_counts, accel_counts : (n, 4) raw count increments of each frame, sensors 1-4.
    dt_s : (n,) frame durations.
    cal : the header's calibration.

    Returns
    -------
    gpar_counts, apar_counts : (n,) residuals, counts.
    """
    m = compensate(np.concatenate([gyro_counts, accel_counts], axis=1), dt_s, cal)
    wg, wa = count_weights_si(cal)
    return parity_residual(m[:, :4], cal.gaxes) / wg, parity_residual(m[:, 4:], cal.aaxes) / wa


def count_parity_weights(cal: Calibration, sensor: str = "gyro") -> np.ndarray:
    """Change of the frame parity residual (counts) per count added to each sensor, (4,).

    The compensation is linear in the counts, m_i = c_i·w·(1 + sf_i) − b_i·dt, and the
    residual r = Σ v_i m_i / w, so one more count on sensor i moves r by
    ``v_i·(1 + sf_i)``: 1 for the skew sensor and −1/√3 for an orthogonal one on the
    nominal axes (the report's "a bias of one unit in sensor 4 equals √3 units in any
    other").  The sign is that of the parity coefficient.

    Parameters
    ----------
    cal : the calibration (estimated axes and scale-factor corrections).
    sensor : ``"gyro"`` or ``"accel"``.
    """
    if sensor == "gyro":
        return parity_vector(cal.gaxes) * (1.0 + cal.gsf)
    if sensor == "accel":
        return parity_vector(cal.aaxes) * (1.0 + cal.asf)
    raise ValueError(f"sensor must be 'gyro' or 'accel', not {sensor!r}")


def parity_matrix(axes) -> np.ndarray:
    """Orthonormal left null space of an n-sensor assembly's axes, (n − 3, n).

    Parameters
    ----------
    axes : (n, 3) input-axis unit vectors, n ≥ 4, any three of them independent.

    Returns
    -------
    V : rows orthonormal, ``V @ axes == 0``; column k is the parity direction of a
        failure of sensor k, of length √(1 − h_kk) (h the hat matrix A(AᵀA)⁻¹Aᵀ).
    """
    a = np.asarray(axes, float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 4:
        raise ValueError(f"axes must be (n, 3) with n >= 4, got shape {a.shape}")
    u, s, _ = np.linalg.svd(a, full_matrices=True)
    if s[-1] < 1e-9 * s[0]:
        raise ValueError("axes do not span three dimensions")
    return u[:, 3:].T.copy()


def parity_vectors_counts(counts: np.ndarray, dt_s, axes, weight_si: float, sf=None, bias_si_per_s=None) -> np.ndarray:
    """Parity vector of each frame of an n-sensor assembly, counts, (frames, n − 3).

    The compensation of :func:`tetradcore.assembly.compensation.compensate` for n
    sensors of one kind, m_i = c_i·w·(1 + sf_i) − b_i·dt, then V m / w with V the
    :func:`parity_matrix` of the axes.

    Parameters
    ----------
    counts : (frames, n) raw count increments.
    dt_s : float or (frames,) frame durations, s.
    axes : (n, 3) estimated input axes.
    weight_si : SI units (rad or m/s) per count.
    sf : (n,) scale-factor corrections (default zero).
    bias_si_per_s : (n,) bias compensation, SI per second (default zero).
    """
    c = np.asarray(counts, float)
    n = c.shape[-1]
    sf = np.zeros(n) if sf is None else np.asarray(sf, float)
    bias = np.zeros(n) if bias_si_per_s is None else np.asarray(bias_si_per_s, float)
    dt = np.asarray(dt_s, float)
    if dt.ndim:
        dt = dt[..., None]
    m = c * (weight_si * (1.0 + sf)) - bias * dt
    return m @ parity_matrix(axes).T / weight_si
