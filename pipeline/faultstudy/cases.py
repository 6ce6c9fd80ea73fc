"""The cases of the failure study: failure levels, onset frames, accumulator phases and
the failure's counts.

A case is one simulated step-bias failure of one sensor: a level (deg/hr for a gyro,
µg for an accelerometer), an onset frame in the recorded segment and the phase of the
failed sensor's count accumulator at onset.  The failure enters the recorded counts as
the real pulse counter would have produced it: the failure's angle (or velocity) is
accumulated frame by frame in counts and only whole counts are emitted, the fractional
remainder carried to the next frame, so a 10 deg/hr step (0.159 count per frame) adds
one count every six or seven frames.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.compensation import count_weights_si
from tetradcore.units import DEG_PER_HR_RAD_PER_S, G0_MPS2

#: Gyro failure levels of the study, deg/hr: 10 to 400 in steps of 10, then the report's
#: larger steps up to 1000 deg/hr (16 counts per frame).
GYRO_LEVELS_DEG_PER_HR: tuple[float, ...] = tuple(float(v) for v in range(10, 401, 10)) + (420.0, 430.0, 450.0, 500.0, 600.0, 700.0, 770.0, 850.0, 1000.0)

#: µg of an accelerometer bias step per deg/hr of a gyro step giving the same counts per
#: frame: one gyro count per 25-ms frame is 1.57 arcsec / 0.025 s = 62.8 deg/hr, one
#: accelerometer count per frame 0.01 ft/s / 0.025 s = 12 430 µg; 12 430 / 62.8 ≈ 198,
#: rounded to 200.
ACCEL_UG_PER_GYRO_DEG_PER_HR = 200.0

#: Accelerometer failure levels, µg: the gyro levels × 200 µg (2 000 to 200 000 µg), so
#: that both studies span the same 0.16 to 16 counts per frame.
ACCEL_LEVELS_UG: tuple[float, ...] = tuple(v * ACCEL_UG_PER_GYRO_DEG_PER_HR for v in GYRO_LEVELS_DEG_PER_HR)

#: Axes of the study, the failed sensor's column (0-based, sensors 1-4) for each.
AXIS_COLUMNS = {"x": 0, "y": 1, "z": 2, "skew": 3}
#: The orthogonal axes pooled into the ``orthogonal`` rows.
ORTHOGONAL_AXES = ("x", "y", "z")

#: Unit and CSV column of the level of each sensor kind.
LEVEL_UNITS = {"gyro": ("deg/hr", "level_deg_per_hr"), "accel": ("µg", "level_ug")}


#: An accumulator this close below a whole count has reached it, counts.
ACCUMULATOR_TOL_COUNTS = 1e-9


def study_levels(sensor: str) -> tuple[float, ...]:
    """The failure levels of a sensor kind (deg/hr for ``gyro``, µg for ``accel``)."""
    if sensor == "gyro":
        return GYRO_LEVELS_DEG_PER_HR
    if sensor == "accel":
        return ACCEL_LEVELS_UG
    raise ValueError(f"sensor must be 'gyro' or 'accel', not {sensor!r}")


def level_counts_per_s(levels, sensor: str, cal: Calibration) -> np.ndarray:
    """Counts per second that failure levels add to the failed sensor.

    A gyro bias step of b deg/hr turns the sensor by b·(π/180)/3600 rad/s, that is
    b·DEG_PER_HR_RAD_PER_S / w_g counts per second with w_g the count weight (1.57 arcsec);
    an accelerometer step of a µg adds a·10⁻⁶·g₀ / w_a counts per second (w_a = 0.01 ft/s).
    """
    wg, wa = count_weights_si(cal)
    lv = np.asarray(levels, float)
    if sensor == "gyro":
        return lv * DEG_PER_HR_RAD_PER_S / wg
    if sensor == "accel":
        return lv * 1e-6 * G0_MPS2 / wa
    raise ValueError(f"sensor must be 'gyro' or 'accel', not {sensor!r}")


@dataclass
class CaseDraw:
    """Onset frames and accumulator phases of the cases of one environment.

    Attributes
    ----------
    onsets : (cases,) index of the onset frame in the segment (the first frame the
        failure acts in), increasing.
    phases : (cases,) fractional count of the failed sensor's accumulator at onset, [0, 1).
    """

    onsets: np.ndarray
    phases: np.ndarray


def environment_rng(seed: int, environment: str) -> np.random.Generator:
    """The numpy Generator of an environment's draws: PCG64 seeded with
    ``(seed, crc32(environment))``, so an environment's cases do not depend on the
    order or number of folders studied."""
    return np.random.default_rng([int(seed), zlib.crc32(environment.encode("utf-8"))])


def draw_cases(n_frames: int, cases: int, horizon_frames: int, rng: np.random.Generator, first_frame: int = 0) -> CaseDraw:
    """Onset frames spread over a segment, one in each of ``cases`` equal strata.

    The usable onsets are ``first_frame`` to ``n_frames − horizon_frames`` (every case
    needs ``horizon_frames`` frames from its onset on); they are cut into ``cases``
    equal strata and one onset drawn uniformly in each, so the cases cover the whole
    segment (its manoeuvres, its vibration) rather than clustering.  The phases are
    uniform on [0, 1).  Draws: onsets first, then phases, from ``rng``.
    """
    lo, hi = int(first_frame), int(n_frames) - int(horizon_frames)
    if hi - lo + 1 < cases:
        raise ValueError(f"{hi - lo + 1} usable onset frames for {cases} cases")
    edges = np.linspace(lo, hi + 1, cases + 1)
    u = rng.uniform(0.0, 1.0, cases)
    onsets = np.floor(edges[:-1] + u * np.diff(edges)).astype(np.int64)
    onsets = np.clip(onsets, lo, hi)
    phases = rng.uniform(0.0, 1.0, cases)
    return CaseDraw(onsets, phases)


def failure_counts(rate_counts_per_s, dt_s, phases) -> np.ndarray:
    """Whole counts a step failure adds to each frame from onset, the remainder carried.

    The accumulator holds ``phase + rate × (time since onset)`` counts; the counts of
    frame j (1-based) are ``floor(acc_j) − floor(acc_{j−1})``, so after k frames the
    failure has added ``floor(phase + rate·t_k)`` counts in all.

    Parameters
    ----------
    rate_counts_per_s : (levels,) failure rates, counts per second (≥ 0).
    dt_s : (cases, frames) durations of the frames from onset on.
    phases : (cases,) accumulator phase at onset, [0, 1).

    Returns
    -------
    (levels, cases, frames) float array of whole counts.

    An accumulator within :data:`ACCUMULATOR_TOL_COUNTS` below a whole count has reached
    it (the sum of the frame durations is not exactly k × 25 ms in floating point).
    """
    rate = np.asarray(rate_counts_per_s, float)[:, None, None]
    t = np.cumsum(np.asarray(dt_s, float), axis=-1)[None]
    acc = np.floor(np.asarray(phases, float)[None, :, None] + rate * t + ACCUMULATOR_TOL_COUNTS)
    return np.diff(acc, axis=-1, prepend=0.0)
