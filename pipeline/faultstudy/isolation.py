"""Beyond the report: failure isolation with five and six redundant gyros.

Four sensors of a kind give one parity residual: a failure of any sensor moves it
along the same (one-dimensional) direction, so the Tetrad can detect but never isolate
a failure (docs/cpu1.md).  With n ≥ 5 sensors the parity vector p = V m (V the
orthonormal left null space of the n × 3 axes, :func:`tetradcore.assembly.parity.parity_matrix`)
has n − 3 ≥ 2 components and a failure of sensor k moves it along column V_k, a
direction of its own.

Assemblies: :data:`FIVE_AXES`, five gyros on a cone about z (half-angle 54.74°, 72°
apart); :data:`SIX_AXES`, six gyros normal to the faces of a dodecahedron (NASA's
SIRU), any two 63.4° apart.

Counts.  The study has no recording of such an assembly, so its counts are synthesised
from the recorded Tetrad: the frame's compensated Tetrad increments give the
least-squares body increment x = (AᵀA)⁻¹Aᵀm, projected on the new axes (u_k·x) and
accumulated in counts with the remainder carried (a floor of the running angle from a
random initial phase per sensor), the way the real counters quantise.  The
synthesised assembly thus sees the recorded motion (the table's sinusoids, the
rotor's 2/rev) and its own quantisation; the Tetrad's quantisation noise lies in the
body increment it is given but not in its parity (V u = 0).

Isolation.  The generalised likelihood ratio for "sensor k failed" given the
accumulated parity vector P (white parity noise, V orthonormal) is (V_kᵀP)²/|V_k|²;
the case is detected when max_k |V_kᵀP|/|V_k| first exceeds the threshold, and the
failed sensor declared is the k of that maximum.  Noise-free, P = N·V_k after N
failure counts, the statistic of the true sensor is N·|V_k| (Cauchy-Schwarz: any other
is smaller, the columns being pairwise non-parallel), so detection happens in the
first frame with N·|V_k| > threshold and the isolation is always correct.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.faultstudy.cases import failure_counts
from pipeline.faultstudy.detection import EXCEED_TOL_COUNTS, case_windows
from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.compensation import compensate, count_weights_si
from tetradcore.assembly.parity import parity_matrix, parity_vectors_counts

_GOLDEN = (1.0 + 5.0 ** 0.5) / 2.0
_CONE_HALF_ANGLE_RAD = np.arccos(1.0 / np.sqrt(3.0))

#: Five gyros on a cone about z, half-angle arccos(1/√3) = 54.74°, 72° apart in azimuth.
FIVE_AXES = np.array([[np.sin(_CONE_HALF_ANGLE_RAD) * np.cos(2 * np.pi * k / 5), np.sin(_CONE_HALF_ANGLE_RAD) * np.sin(2 * np.pi * k / 5), np.cos(_CONE_HALF_ANGLE_RAD)] for k in range(5)])

#: Six gyros normal to the faces of a regular dodecahedron (NASA's SIRU): (0, ±1, φ),
#: (±1, φ, 0), (φ, 0, ±1) normalised, φ the golden ratio; any two are 63.43° apart.
SIX_AXES = np.array([[0.0, 1.0, _GOLDEN], [0.0, -1.0, _GOLDEN], [1.0, _GOLDEN, 0.0], [-1.0, _GOLDEN, 0.0], [_GOLDEN, 0.0, 1.0], [_GOLDEN, 0.0, -1.0]]) / np.sqrt(1.0 + _GOLDEN ** 2)

#: The redundant assemblies studied, by name.
ASSEMBLIES = {"five": FIVE_AXES, "six": SIX_AXES}

def parity_weights(axes) -> np.ndarray:
    """|V_k|, the detection statistic per failure count of each sensor: √(1 − h_kk)."""
    return np.linalg.norm(parity_matrix(axes), axis=0)


def synthesize_counts(gyro_counts: np.ndarray, dt_s: np.ndarray, cal: Calibration, axes, rng: np.random.Generator) -> np.ndarray:
    """Count increments (frames, n) of an n-gyro assembly flown through the recorded motion.

    Parameters
    ----------
    gyro_counts : (frames, 4) recorded Tetrad gyro count increments.
    dt_s : (frames,) frame durations.
    cal : the recording's calibration (its estimated axes, scale factors and biases
        give the compensated increments).
    axes : (n, 3) input axes of the synthesised assembly.
    rng : draws the initial phase of each counter (uniform [0, 1)).
    """
    frames = len(gyro_counts)
    m = compensate(np.concatenate([gyro_counts, np.zeros((frames, 4))], axis=1), dt_s, cal)[:, :4]
    x = m @ np.linalg.pinv(cal.gaxes).T                     # least-squares body increment, rad
    wg, _ = count_weights_si(cal)
    y = x @ np.asarray(axes, float).T / wg                   # counts, real
    phase = rng.uniform(0.0, 1.0, y.shape[1])
    running = np.floor(phase + np.cumsum(y, axis=0))
    return np.diff(running, axis=0, prepend=np.zeros((1, y.shape[1])))


@dataclass
class IsolationOutcome:
    """Per case: frame of detection (1-based, 0 never) and the sensor declared failed
    (0-based, −1 where not detected)."""

    detected: np.ndarray
    isolated: np.ndarray


def glr_isolate(parity: np.ndarray, axes, threshold_counts: float) -> IsolationOutcome:
    """Detection and isolation on accumulated parity vectors.

    Parameters
    ----------
    parity : (..., frames, n − 3) parity vectors of each frame from onset, counts.
    axes : (n, 3) the assembly's axes.
    threshold_counts : detection threshold on max_k |V_kᵀP| / |V_k|.
    """
    v = parity_matrix(axes)
    unit = v / np.linalg.norm(v, axis=0)                     # columns V_k / |V_k|
    p = np.cumsum(np.asarray(parity, float), axis=-2)
    stat = np.abs(p @ unit)                                  # (..., frames, n)
    best = stat.max(axis=-1)
    hit = best > threshold_counts + EXCEED_TOL_COUNTS
    k = np.where(hit.any(axis=-1), np.argmax(hit, axis=-1) + 1, 0)
    at = np.take_along_axis(stat, np.maximum(k - 1, 0)[..., None, None], axis=-2)[..., 0, :]
    iso = np.where(k > 0, np.argmax(at, axis=-1), -1)
    return IsolationOutcome(k, iso)


def isolation_cases(counts: np.ndarray, dt_s: np.ndarray, axes, weight_si: float, *, onsets: np.ndarray, phases: np.ndarray,
                    rates_counts_per_s, frames: int, threshold_counts: float, first_block: int = 8) -> tuple[IsolationOutcome, np.ndarray]:
    """Rerun every case of every level on a synthesised n-sensor assembly.

    Case c fails sensor ``c mod n``, from its onset, with the accumulator counts of
    :func:`pipeline.faultstudy.cases.failure_counts`; the parity vectors are recomputed
    with :func:`tetradcore.assembly.parity.parity_vectors_counts` and tested by
    :func:`glr_isolate`, in blocks of frames from onset (8, 16, 32, ...) carrying on
    only the cases not yet detected.

    Returns
    -------
    outcome : detection and isolation, arrays (levels, cases).
    failed : (cases,) the sensor failed in each case.
    """
    n = counts.shape[1]
    onsets = np.asarray(onsets, np.int64)
    dt_win = case_windows(dt_s, onsets, frames)
    failed = np.arange(len(onsets)) % n
    rates = np.atleast_1d(np.asarray(rates_counts_per_s, float))
    fail = failure_counts(rates, dt_win, phases)                 # (levels, cases, frames)
    shape = fail.shape[:2]
    det = np.zeros(shape, np.int64)
    iso = np.full(shape, -1, np.int64)
    running = np.zeros((*shape, n - 3))
    active = np.ones(shape, bool)
    start, block = 0, max(1, int(first_block))
    while start < frames and active.any():
        stop = min(frames, start + block)
        li, ci = np.nonzero(active)
        idx = onsets[ci][:, None] + np.arange(start, stop)
        c = counts[idx]                                          # (pairs, block, n)
        c[np.arange(len(ci)), :, failed[ci]] += fail[li, ci, start:stop]
        par = parity_vectors_counts(c, dt_s[idx], axes, weight_si)
        par[:, 0, :] += running[li, ci]                          # carry the parity accumulated so far
        out = glr_isolate(par, axes, threshold_counts)
        found = out.detected > 0
        det[li[found], ci[found]] = start + out.detected[found]
        iso[li[found], ci[found]] = out.isolated[found]
        active[li[found], ci[found]] = False
        running[li, ci] = np.cumsum(par, axis=1)[:, -1]
        start, block = stop, 2 * block
    return IsolationOutcome(det, iso), failed
