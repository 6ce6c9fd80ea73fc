"""Detection kernel of the failure study: rerun the navigator's parity on the recorded
counts with a failure added, find the frame of detection, estimate the onset.

Definitions (docs/faultstudy.md):

* frame: one 25-ms navigation interval, the increment of one fast.parquet row;
* onset: the first frame the failure acts in (frame 1 of the case);
* parity sum after k frames: the sum of the parity residuals (counts) of frames 1..k;
* detected in frame k: the magnitude of the parity sum first exceeds the threshold
  (by more than :data:`EXCEED_TOL_COUNTS`) after k frames;
* onset estimate: from the detection frame, the residuals are summed backward; the
  estimated onset is the earliest frame whose backward sum still falls short of the
  parity sum at detection by more than the preset level (a fraction of the
  threshold), i.e. the last frame before which the parity sum since onset was within
  the preset level of zero.  On noise-free counts it is the first frame carrying a
  failure count (the onset itself when the failure adds at least one count per frame),
  provided the preset level is below one count times the axis's parity weight.

The kernels are vectorised over cases (and levels); :func:`first_detection_reference`
and :func:`onset_estimate_reference` are the plain loops they are tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.faultstudy.cases import failure_counts
from pipeline.faultstudy.segments import Segment
from tetradcore.assembly.parity import frame_parity_counts

#: A parity sum exceeds the threshold when it is larger by more than this many counts
#: (guards the ties of integer sums against a last-bit rounding of the compensation).
EXCEED_TOL_COUNTS = 1e-9

#: Default preset level of the onset estimate, a fraction of the detection threshold.
ONSET_FRACTION = 0.1

#: Frames of a case (from onset on) within which a failure must be detected; later is "never".
HORIZON_FRAMES = 200

#: Cases × frames rerun in one call of the compensation (bounds the memory used).
_BATCH_FRAMES = 400_000


def case_windows(values: np.ndarray, onsets: np.ndarray, frames: int) -> np.ndarray:
    """(cases, frames, ...) windows ``values[onset : onset + frames]`` of each case."""
    idx = np.asarray(onsets, np.int64)[:, None] + np.arange(frames)
    return np.asarray(values)[idx]


def case_residuals(seg: Segment, *, sensor: str, column: int, onsets: np.ndarray, phases: np.ndarray, rates_counts_per_s,
                   frames: int) -> np.ndarray:
    """Parity residuals (counts) of every case at every level, failure included.

    The recorded counts of segment ``seg`` (its gyro and accelerometer count increments,
    frame durations and calibration) in each case's ``frames`` frames from onset get the failure's
    whole counts (:func:`pipeline.faultstudy.cases.failure_counts`) on sensor
    ``column`` (0-3) of ``sensor``, and the frame residuals are recomputed by
    :func:`tetradcore.assembly.parity.frame_parity_counts`, the navigator's
    compensation and parity.

    Returns
    -------
    (levels, cases, frames) residuals of the ``sensor`` kind, counts.
    """
    cal = seg.cal
    g = case_windows(seg.gyro_counts, onsets, frames)        # (cases, frames, 4)
    a = case_windows(seg.accel_counts, onsets, frames)
    dt = case_windows(seg.dt_s, onsets, frames)              # (cases, frames)
    rates = np.atleast_1d(np.asarray(rates_counts_per_s, float))
    fail = failure_counts(rates, dt, phases)                 # (levels, cases, frames)
    out = np.empty(fail.shape)
    per = max(1, _BATCH_FRAMES // max(1, g.shape[0] * frames))
    for lo in range(0, len(rates), per):
        f = fail[lo : lo + per]
        nl = f.shape[0]
        gg = np.broadcast_to(g, (nl, *g.shape)).copy()
        aa = np.broadcast_to(a, (nl, *a.shape)).copy()
        (gg if sensor == "gyro" else aa)[..., column] += f
        gp, ap = frame_parity_counts(gg.reshape(-1, 4), aa.reshape(-1, 4), np.broadcast_to(dt, f.shape).reshape(-1), cal)
        out[lo : lo + nl] = (gp if sensor == "gyro" else ap).reshape(f.shape)
    return out


@dataclass
class Detections:
    """Detection frame (1-based, 0 = never within the horizon) and onset estimate
    (frames after the true onset, NaN where not detected) of each case, (levels, cases)."""

    frames: np.ndarray
    onset_late: np.ndarray


def detect_cases(seg: Segment, *, sensor: str, column: int, onsets: np.ndarray, phases: np.ndarray, rates_counts_per_s,
                 frames: int, threshold_counts: float, fraction: float = ONSET_FRACTION, first_block: int = 8) -> Detections:
    """Detection frame and onset estimate of every case at every level.

    The same rerun as :func:`case_residuals` followed by :func:`first_detection` and
    :func:`onset_estimate`, done in blocks of frames from onset (8, 16, 32, ... frames):
    after each block only the cases not yet detected are carried on, so a large
    failure costs a few frames and only the small ones run to the horizon.  The
    running sum is carried exactly as one cumulative sum would form it.
    """
    rates = np.atleast_1d(np.asarray(rates_counts_per_s, float))
    onsets = np.asarray(onsets, np.int64)
    gyro_counts, accel_counts, dt_s = seg.gyro_counts, seg.accel_counts, seg.dt_s
    dt_win = case_windows(dt_s, onsets, frames)
    fail = failure_counts(rates, dt_win, phases)                      # (levels, cases, frames)
    shape = fail.shape[:2]
    res = np.zeros(fail.shape)
    det = np.zeros(shape, np.int64)
    running = np.zeros(shape)
    active = np.ones(shape, bool)
    start, block = 0, max(1, int(first_block))
    while start < frames and active.any():
        stop = min(frames, start + block)
        li, ci = np.nonzero(active)
        idx = onsets[ci][:, None] + np.arange(start, stop)
        g, a = gyro_counts[idx], accel_counts[idx]                   # (pairs, block, 4)
        (g if sensor == "gyro" else a)[..., column] += fail[li, ci, start:stop]
        gp, ap = frame_parity_counts(g.reshape(-1, 4), a.reshape(-1, 4), dt_s[idx].reshape(-1), seg.cal)
        r = (gp if sensor == "gyro" else ap).reshape(idx.shape)
        res[li, ci, start:stop] = r
        s = np.cumsum(np.concatenate([running[li, ci][:, None], r], axis=1), axis=1)[:, 1:]
        hit = np.abs(s) > threshold_counts + EXCEED_TOL_COUNTS
        found = hit.any(axis=1)
        det[li[found], ci[found]] = start + np.argmax(hit[found], axis=1) + 1
        active[li[found], ci[found]] = False
        running[li, ci] = s[:, -1]
        start, block = stop, 2 * block
    return Detections(det, onset_estimate(res, det, threshold_counts, fraction))


def first_detection(residuals: np.ndarray, threshold_counts: float) -> np.ndarray:
    """Frame of detection (1-based) of each case, 0 where the parity sum never exceeds
    the threshold within the frames given; residuals (..., frames)."""
    s = np.cumsum(residuals, axis=-1)
    hit = np.abs(s) > threshold_counts + EXCEED_TOL_COUNTS
    k = np.argmax(hit, axis=-1) + 1
    return np.where(hit.any(axis=-1), k, 0)


def onset_estimate(residuals: np.ndarray, detected: np.ndarray, threshold_counts: float, fraction: float = ONSET_FRACTION) -> np.ndarray:
    """Estimated onset of each detected case, in frames after the true onset (≥ 0),
    NaN where not detected.

    Summing backward from the detection frame k, the backward sum of frames j..k falls
    short of the parity sum at detection S_k by the sum of frames 1..j−1; the estimate
    is the earliest j at which that shortfall (sign of S_k) exceeds ``fraction ×
    threshold`` no more: the last j ≤ k with sign(S_k)·S_{j−1} ≤ fraction·threshold.
    """
    r = np.asarray(residuals, float)
    k = np.asarray(detected)
    c = np.cumsum(r, axis=-1)
    prev = np.concatenate([np.zeros((*r.shape[:-1], 1)), c[..., :-1]], axis=-1)   # S_{j-1}, j = 1..frames
    kk = np.maximum(k, 1)
    s_k = np.take_along_axis(c, (kk - 1)[..., None], axis=-1)[..., 0]
    sign = np.where(s_k < 0, -1.0, 1.0)[..., None]
    j = np.arange(1, r.shape[-1] + 1)
    ok = (sign * prev <= fraction * threshold_counts) & (j <= kk[..., None])
    last = r.shape[-1] - 1 - np.argmax(ok[..., ::-1], axis=-1)        # index of the last True (0-based j − 1)
    return np.where(k > 0, last.astype(float), np.nan)


def first_detection_reference(residuals, threshold_counts: float) -> int:
    """Plain-loop reference of :func:`first_detection` for one case."""
    total = 0.0
    for k, r in enumerate(residuals, start=1):
        total += float(r)
        if abs(total) > threshold_counts + EXCEED_TOL_COUNTS:
            return k
    return 0


def onset_estimate_reference(residuals, detected: int, threshold_counts: float, fraction: float = ONSET_FRACTION) -> float:
    """Plain-loop reference of :func:`onset_estimate` for one case: sum the residuals
    backward from the detection frame until the backward sum comes within the preset
    level (``fraction × threshold``) of the parity sum at detection; the frame reached
    is the estimate, in frames after the true onset."""
    if detected <= 0:
        return float("nan")
    total = float(sum(float(x) for x in residuals[:detected]))
    sign = -1.0 if total < 0 else 1.0
    back = 0.0
    for j in range(detected - 1, -1, -1):
        back += float(residuals[j])
        if sign * back >= sign * total - fraction * threshold_counts:
            return float(j)
    return 0.0
