"""The recorded segments the failure study reruns: one per flight folder.

A segment is the longest stretch of consecutive 40-Hz frames of a folder's
fast.parquet (unwrapped and repaired by FLTST) without a lost record, restricted for a
flight (aircraft other than ``LAB``) to the cruise: the frames at which the
navigator's ground speed (state.parquet, when present) exceeds
:data:`CRUISE_SPEED_MPS`.  Only fast.parquet, header.json, plan.toml and state.parquet
are read; never the truth.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.flightdir import ASUM_COLUMNS, GSUM_COLUMNS, load_flight
from pipeline.increments import sensor_increments
from tetradcore.assembly.calibration import Calibration
from tetradcore.errors import TetradError

#: Ground speed above which a flight's frame counts as cruise, m/s (about 39 kt).
CRUISE_SPEED_MPS = 20.0

#: Environment names of the report's four samples, recognised in the plan name, the
#: header's flight identifier or the folder name (first match wins).
_ENVIRONMENT_PATTERNS = (
    ("sine-0.1hz", re.compile(r"sine[-_ ]?0?\.?1[-_ ]?hz|sine01|0\.1hz", re.I)),
    ("sine-2hz", re.compile(r"sine[-_ ]?2[-_ ]?hz|sine2\b|2hz", re.I)),
    ("stationary", re.compile(r"static|stationary", re.I)),
)


@dataclass
class Segment:
    """The frames of one environment the study reruns.

    Attributes
    ----------
    environment : ``stationary``, ``sine-0.1hz``, ``sine-2hz``, ``flight`` or the folder name.
    folder : the flight folder.
    t_s : (n,) frame end times, s of navigation.
    dt_s : (n,) frame durations, s.
    gyro_counts, accel_counts : (n, 4) raw count increments of each frame.
    cal : the header's calibration.
    lost_records : rows of the folder's fast data whose increment spans a lost record.
    """

    environment: str
    folder: Path
    t_s: np.ndarray
    dt_s: np.ndarray
    gyro_counts: np.ndarray
    accel_counts: np.ndarray
    cal: Calibration
    lost_records: int = 0

    @property
    def n_frames(self) -> int:
        return len(self.t_s)

    def counts(self, sensor: str) -> np.ndarray:
        """The (n, 4) count increments of ``gyro`` or ``accel``."""
        return self.gyro_counts if sensor == "gyro" else self.accel_counts


def _plan_name(folder: Path) -> str:
    plan = folder / "plan.toml"
    if not plan.exists():
        return ""
    try:
        return str(tomllib.loads(plan.read_text(encoding="utf-8")).get("name", ""))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return ""


def environment_name(folder: Path, header: dict | None) -> str:
    """The environment of a folder: ``flight`` for an aircraft (UH-1H, UH-1B), else the
    laboratory profile recognised in the plan name (plan.toml), the header's flight
    identifier or the folder name; else the folder name."""
    header = header or {}
    aircraft = str(header.get("aircraft", "")).strip().upper()
    if aircraft.startswith("UH-1"):
        return "flight"
    for text in (_plan_name(folder), str(header.get("flight", "")), folder.name):
        for name, pattern in _ENVIRONMENT_PATTERNS:
            if text and pattern.search(text):
                return name
    return folder.name


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, stop) of the longest run of True in a boolean array ((0, 0) if none)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    if not len(edges):
        return 0, 0
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


def load_segment(folder, sensor: str = "gyro") -> Segment:
    """The study segment of a flight folder.

    Raises
    ------
    TetradError : no folder, no fast.parquet or header.json, a missing raw sum of the
        sensor kind studied, fast data decimated (the study needs every 40-Hz frame),
        or no frame left.
    """
    folder = Path(folder)
    needed = GSUM_COLUMNS if sensor == "gyro" else ASUM_COLUMNS
    flight = load_flight(folder, need=("fast", "header"), want=("state",))
    fast = flight.fast
    missing = [c for c in needed if c not in fast.columns]
    if missing:
        kind = "gyro" if sensor == "gyro" else "accelerometer"
        raise TetradError(f"{flight.files['fast']}: no column {missing[0]!r}: the study needs all four {kind} raw sums")
    fast = fast.copy()
    for col in (*GSUM_COLUMNS, *ASUM_COLUMNS):   # the other kind may be absent: zero counts
        if col not in fast.columns:
            fast[col] = 0
    inc = sensor_increments(fast, str(flight.files["fast"]))
    if inc.d != 1:
        raise TetradError(f"{flight.files['fast']}: fast data every {inc.d} frames; the study needs the raw sums of every 40-Hz frame (decimation 1)")
    ok = inc.valid & (inc.decimation == 1)
    lost = int((~inc.valid[1:]).sum())
    environment = environment_name(folder, flight.header)
    if flight.aircraft.startswith("UH-1") and flight.state is not None and {"vn_mps", "ve_mps"} <= set(flight.state.columns):
        st = flight.state
        speed = np.hypot(st["vn_mps"].to_numpy(float), st["ve_mps"].to_numpy(float))
        speed_at = np.interp(inc.t_s, st["t_s"].to_numpy(float), speed)
        ok &= speed_at > CRUISE_SPEED_MPS
    start, stop = _longest_run(ok)
    if stop - start < 1:
        raise TetradError(f"{flight.files['fast']}: no frame of 40-Hz raw sums to study")
    sl = slice(start, stop)
    return Segment(
        environment=environment,
        folder=folder,
        t_s=inc.t_s[sl].copy(),
        dt_s=inc.dt_s[sl].copy(),
        gyro_counts=inc.gyro_counts[sl].copy(),
        accel_counts=inc.accel_counts[sl].copy(),
        cal=flight.calibration,
        lost_records=lost,
    )
