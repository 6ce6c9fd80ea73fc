"""Raw-sum frame increments of a FAST table: what MYGRAF, FOOREA and the off-line
studies start from.

The raw sums of fast.parquet are unwrapped cumulative counts; an increment is the
difference of two consecutive recorded rows, valid when the rows are one fast-frame
spacing apart (D x 25 ms for a schedule decimation D; a lost record makes a gap).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.flightdir import ASUM_COLUMNS, GSUM_COLUMNS
from tapeformat.layout import DECIMATIONS
from tetradcore.errors import TetradError
from tetradcore.units import NAV_FRAME_S

if TYPE_CHECKING:
    import pandas as pd

#: Axis names of sensors 1-4 (docs/format.md section 4): x, y, z, and the skew (1,1,1)/√3.
SENSOR_AXES = ("x", "y", "z", "skew")


@dataclass
class Increments:
    """Per-frame raw increments of the eight sensors (row 0 has none: NaN).

    Attributes
    ----------
    t_s, block, frame : frame end time, slow block, navigation frame number.
    dt_s : frame duration (time since the previous row).
    gyro_counts, accel_counts : (n, 4) float raw count increments.
    valid : rows whose increment spans one fast-frame spacing, D × 25 ms for a
        schedule decimation D (a lost record makes it 40 or more frames longer).
    decimation : (n,) D of each row's increment (0 where not valid).
    spacing_s : the segment's dominant fast-frame spacing (D × 0.025 s).
    """

    t_s: np.ndarray
    block: np.ndarray
    frame: np.ndarray
    dt_s: np.ndarray
    gyro_counts: np.ndarray
    accel_counts: np.ndarray
    valid: np.ndarray
    spacing_s: float
    decimation: np.ndarray | None = None

    @property
    def d(self) -> int:
        """The segment's dominant decimation D (frames per row)."""
        return max(1, int(round(self.spacing_s / NAV_FRAME_S)))


def sensor_increments(fast: pd.DataFrame, what: str = "fast.parquet") -> Increments:
    """Frame increments of the raw sums of a FAST table.

    Raises
    ------
    TetradError : a raw-sum column is missing or there are fewer than two frames.
    """
    missing = [c for c in (*GSUM_COLUMNS, *ASUM_COLUMNS) if c not in fast.columns]
    if missing:
        raise TetradError(f"{what}: missing column {missing[0]!r} (the fast schedule did not record the raw sums)")
    if len(fast) < 2:
        raise TetradError(f"{what}: {len(fast)} fast frame(s) in the segment, need at least 2")
    t = fast["t_s"].to_numpy(float)
    sums_g = fast[list(GSUM_COLUMNS)].to_numpy(np.int64)
    sums_a = fast[list(ASUM_COLUMNS)].to_numpy(np.int64)
    dt = np.diff(t, prepend=np.nan)
    d_row = np.round(np.nan_to_num(dt, nan=-1.0) / NAV_FRAME_S).astype(np.int64)
    valid = np.isin(d_row, DECIMATIONS) & (np.abs(dt - d_row * NAV_FRAME_S) < 0.1 * NAV_FRAME_S)
    d_row = np.where(valid, d_row, 0)
    spacing = float(np.median(dt[1:][valid[1:]])) if valid[1:].any() else float(np.median(dt[1:]))
    g = np.full(sums_g.shape, np.nan)
    a = np.full(sums_a.shape, np.nan)
    g[1:] = np.diff(sums_g, axis=0)
    a[1:] = np.diff(sums_a, axis=0)
    block = fast["block"].to_numpy(np.int64) if "block" in fast.columns else np.zeros(len(t), np.int64)
    frame = np.round(t / NAV_FRAME_S).astype(np.int64)
    return Increments(t, block, frame, dt, g, a, valid, spacing, d_row)


def window_rows(inc: Increments, window_frames: int) -> int:
    """Rows of a segment that make the parity window: ``window_frames / D`` rounded
    (at least one); the window actually summed is that times D frames."""
    return max(1, int(round(window_frames / inc.d)))
