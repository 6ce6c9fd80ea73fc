"""Threshold trade: how long the accumulated parity residual takes to reveal a small failure.

For a step of r counts per second on a sensor of parity weight w (counts of residual
per count, :func:`tetradcore.assembly.parity.count_parity_weights`), the noise-free
parity sum grows as w·r·t, so it crosses a threshold d after

    t = d / (r·|w|)

(the report's 8 counts for 0.01 deg/hr: 0.00637 count/s on the skew gyro, 1256 s ≈ 21
min; 36 min on an orthogonal one).  The measured time is that of the recorded
segment: the failure starts in its first frame (accumulator phase 0) and the recorded
residuals, accumulated from the same frame, are added, so the segment's own parity
drift (bias-compensation residuals, misalignment acting on the motion, the 2/rev in
flight) speeds or slows the detection, or raises a false alarm by itself.  Where the
closed-form time exceeds the segment, the measured time is absent.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.faultstudy.cases import AXIS_COLUMNS, level_counts_per_s
from pipeline.faultstudy.detection import case_residuals, first_detection
from pipeline.faultstudy.segments import Segment
from tetradcore.assembly.parity import count_parity_weights

if TYPE_CHECKING:
    import pandas as pd

#: Failure levels of the trade, deg/hr (gyro); an accelerometer uses 200 µg per deg/hr.
TRADE_LEVELS_DEG_PER_HR = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
#: Thresholds of the trade, counts on the accumulated residual.
TRADE_THRESHOLDS_COUNTS = (5.0, 8.0, 16.0)
#: Axes of the trade: an orthogonal sensor (x) and the skew one.
TRADE_AXES = ("x", "skew")


def trade_levels(sensor: str) -> tuple[float, ...]:
    """Levels of the trade in the sensor's unit (deg/hr, or µg = 200 × deg/hr)."""
    return TRADE_LEVELS_DEG_PER_HR if sensor == "gyro" else tuple(200.0 * v for v in TRADE_LEVELS_DEG_PER_HR)


def trade_table(seg: Segment, sensor: str = "gyro", thresholds=TRADE_THRESHOLDS_COUNTS) -> pd.DataFrame:
    """Closed-form and measured detection times on one segment.

    Returns
    -------
    DataFrame with ``environment``, ``axis``, ``level`` (deg/hr or µg), ``threshold_counts``,
    ``closed_form_s``, ``measured_s`` (NaN: not detected within the segment) and
    ``false_alarm_s`` (the segment without failure crossing the threshold, NaN: never).
    """
    levels = np.asarray(trade_levels(sensor))
    rates = level_counts_per_s(levels, sensor, seg.cal)
    weights = count_parity_weights(seg.cal, sensor)
    n = seg.n_frames
    t_end = np.cumsum(seg.dt_s)
    rows = []
    for axis in TRADE_AXES:
        col = AXIS_COLUMNS[axis]
        res = case_residuals(seg, sensor=sensor, column=col, onsets=np.array([0]), phases=np.array([0.0]),
                             rates_counts_per_s=np.concatenate([[0.0], rates]), frames=n)[:, 0, :]
        for d in thresholds:
            k = first_detection(res, d)
            false_s = float(t_end[k[0] - 1]) if k[0] else np.nan
            for i, lv in enumerate(levels):
                ki = k[i + 1]
                rows.append({
                    "environment": seg.environment, "axis": axis, "level": float(lv), "threshold_counts": float(d),
                    "closed_form_s": float(d / (rates[i] * abs(weights[col]))),
                    "measured_s": float(t_end[ki - 1]) if ki else np.nan,
                    "false_alarm_s": false_s,
                })
    import pandas as pd  # imported when the table is made, not with the stage

    return pd.DataFrame(rows)
