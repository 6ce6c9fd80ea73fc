"""The failure study itself: every case of every level on every segment.

:func:`study` reruns the cases and returns the tables; :func:`pipeline.faultstudy.run`
loads the folders, calls it and writes the outputs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pipeline.faultstudy.cases import (
    AXIS_COLUMNS,
    LEVEL_UNITS,
    ORTHOGONAL_AXES,
    draw_cases,
    environment_rng,
    failure_counts,
    level_counts_per_s,
    study_levels,
)
from pipeline.faultstudy.detection import (
    HORIZON_FRAMES,
    ONSET_FRACTION,
    case_residuals,
    case_windows,
    detect_cases,
    first_detection,
    onset_estimate,
)
from pipeline.faultstudy.isolation import ASSEMBLIES, isolation_cases, parity_weights, synthesize_counts
from pipeline.faultstudy.noise import noise_budget
from pipeline.faultstudy.segments import Segment
from pipeline.faultstudy.trade import trade_table
from tetradcore.assembly.compensation import count_weights_si
from tetradcore.assembly.parity import count_parity_weights

if TYPE_CHECKING:
    import pandas as pd

#: Onset-estimate error bins of the tables, frames late.
ONSET_BINS = (0, 1, 2)


@dataclass
class StudyOptions:
    """The parameters of a study (see :func:`pipeline.faultstudy.run`)."""

    threshold_counts: float = 5.0
    cases: int = 80
    sensor: str = "gyro"
    frames: int = 10
    seed: int = 1
    horizon_frames: int = HORIZON_FRAMES
    onset_fraction: float = ONSET_FRACTION
    levels: tuple[float, ...] | None = None
    isolation: bool = True
    trade: bool = True

    def study_levels(self) -> tuple[float, ...]:
        return tuple(self.levels) if self.levels is not None else study_levels(self.sensor)


@dataclass
class StudyTables:
    """The results of a study.

    Attributes
    ----------
    detection : the faultstudy.csv table (one row per environment, axis and level;
        level 0 is the run without failure: false detections).
    onset : onset-estimate errors per environment, axis group and level.
    trade : threshold trade (closed-form and measured detection times).
    isolation : five- and six-sensor detection and isolation counts: per level, cases
        detected (and correctly isolated) within the first ``frames`` frames, detected
        within the horizon, correctly and falsely isolated.
    weights : parity weight of each axis per environment.
    noise : the parity-noise budget of each environment (no failure).
    timing : seconds spent, and cases run, by part.
    """

    detection: pd.DataFrame
    onset: pd.DataFrame
    trade: pd.DataFrame
    isolation: pd.DataFrame
    weights: pd.DataFrame
    noise: pd.DataFrame
    timing: dict = field(default_factory=dict)


def _detection_rows(env: str, sensor: str, axis: str, levels, det: np.ndarray, frames: int, level_col: str) -> list[dict]:
    """Rows of faultstudy.csv from detection frames (levels, cases) (0 = never)."""
    rows = []
    for lv, d in zip(levels, det):
        row = {"environment": env, "sensor": sensor, "axis": axis, level_col: float(lv), "cases": int(d.size)}
        for k in range(1, frames + 1):
            row[f"frame{k}"] = int((d == k).sum())
        row["later"] = int((d > frames).sum())
        row["never"] = int((d == 0).sum())
        rows.append(row)
    return rows


def _onset_rows(env: str, axis: str, levels, err: np.ndarray) -> list[dict]:
    rows = []
    for lv, e in zip(levels, err):
        e = e[np.isfinite(e)]
        row = {"environment": env, "axis": axis, "level": float(lv), "detected": int(e.size)}
        for b in ONSET_BINS:
            row[f"late{b}"] = int((e == b).sum())
        row[f"late{ONSET_BINS[-1] + 1}plus"] = int((e > ONSET_BINS[-1]).sum())
        row["mean_late_frames"] = float(e.mean()) if e.size else np.nan
        row["max_late_frames"] = float(e.max()) if e.size else np.nan
        rows.append(row)
    return rows


def segment_cases(seg: Segment, opts: StudyOptions):
    """The case draw of a segment (onsets and phases) for the options' seed."""
    return draw_cases(seg.n_frames, opts.cases, opts.horizon_frames, environment_rng(opts.seed, seg.environment))


def study(segments: list[Segment], opts: StudyOptions) -> StudyTables:
    """Run the study on the segments.

    For each segment and axis (x, y, z, skew) all levels are rerun at once on the same
    cases (common onsets and phases: differences between levels are the levels'), plus
    level 0 (no failure) for the false detections.
    """
    import pandas as pd  # the tables (pandas is imported when the study runs, not with the stage)

    levels = opts.study_levels()
    all_levels = (0.0, *levels)
    level_col = LEVEL_UNITS[opts.sensor][1]
    det_rows, onset_rows, weight_rows, trades, iso_rows, noise_rows = [], [], [], [], [], []
    timing = {"detection_s": 0.0, "detection_cases": 0, "isolation_s": 0.0, "isolation_cases": 0, "trade_s": 0.0}
    for seg in segments:
        draw = segment_cases(seg, opts)
        rates = level_counts_per_s(all_levels, opts.sensor, seg.cal)
        weights = count_parity_weights(seg.cal, opts.sensor)
        weight_rows.append({"environment": seg.environment, **{a: float(weights[c]) for a, c in AXIS_COLUMNS.items()}})
        noise_rows.append(noise_budget(seg, opts.sensor, opts.horizon_frames))
        t0 = time.perf_counter()
        det_by_axis, err_by_axis = {}, {}
        for axis, col in AXIS_COLUMNS.items():
            found = detect_cases(seg, sensor=opts.sensor, column=col, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates,
                                 frames=opts.horizon_frames, threshold_counts=opts.threshold_counts, fraction=opts.onset_fraction)
            det_by_axis[axis] = found.frames
            err_by_axis[axis] = found.onset_late
        timing["detection_s"] += time.perf_counter() - t0
        timing["detection_cases"] += len(AXIS_COLUMNS) * len(levels) * opts.cases
        for axis in AXIS_COLUMNS:
            det_rows += _detection_rows(seg.environment, opts.sensor, axis, all_levels, det_by_axis[axis], opts.frames, level_col)
            if axis == "z":
                pooled = np.concatenate([det_by_axis[a] for a in ORTHOGONAL_AXES], axis=1)
                det_rows += _detection_rows(seg.environment, opts.sensor, "orthogonal", all_levels, pooled, opts.frames, level_col)
        onset_rows += _onset_rows(seg.environment, "orthogonal", levels, np.concatenate([err_by_axis[a][1:] for a in ORTHOGONAL_AXES], axis=1))
        onset_rows += _onset_rows(seg.environment, "skew", levels, err_by_axis["skew"][1:])
        if opts.trade:
            t0 = time.perf_counter()
            trades.append(trade_table(seg, opts.sensor))
            timing["trade_s"] += time.perf_counter() - t0
        if opts.isolation and opts.sensor == "gyro":
            t0 = time.perf_counter()
            iso_rows += _isolation_rows(seg, opts, draw, all_levels, rates)
            timing["isolation_s"] += time.perf_counter() - t0
            timing["isolation_cases"] += len(ASSEMBLIES) * len(levels) * opts.cases
    detection = pd.DataFrame(det_rows)
    order = ["environment", "sensor", "axis", level_col, "cases", *[f"frame{k}" for k in range(1, opts.frames + 1)], "later", "never"]
    detection = detection[order]
    return StudyTables(
        detection=detection,
        onset=pd.DataFrame(onset_rows),
        trade=pd.concat(trades, ignore_index=True) if trades else pd.DataFrame(),
        isolation=pd.DataFrame(iso_rows),
        weights=pd.DataFrame(weight_rows),
        noise=pd.DataFrame(noise_rows),
        timing=timing,
    )


def _isolation_rows(seg: Segment, opts: StudyOptions, draw, all_levels, rates) -> list[dict]:
    rows = []
    wg, _ = count_weights_si(seg.cal)
    for name, axes in ASSEMBLIES.items():
        rng = environment_rng(opts.seed + 1000 * len(axes), seg.environment)
        counts = synthesize_counts(seg.gyro_counts, seg.dt_s, seg.cal, axes, rng)
        out, failed = isolation_cases(counts, seg.dt_s, axes, wg, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates,
                                      frames=opts.horizon_frames, threshold_counts=opts.threshold_counts)
        w = parity_weights(axes)
        for i, lv in enumerate(all_levels):
            d, iso = out.detected[i], out.isolated[i]
            hit = d > 0
            rows.append({
                "environment": seg.environment, "assembly": name, "sensors": len(axes), "level": float(lv),
                "parity_weight": float(w.mean()), "cases": int(d.size),
                "detected_first_frames": int(((d > 0) & (d <= opts.frames)).sum()),
                "correct_first_frames": int(((d > 0) & (d <= opts.frames) & (iso == failed)).sum()), "detected": int(hit.sum()),
                "correct": int((hit & (iso == failed)).sum()), "false_isolation": int((hit & (iso != failed)).sum()),
            })
    return rows


def case_trace(seg: Segment, opts: StudyOptions, axis: str, level: float, case: int = 0) -> pd.DataFrame:
    """One case frame by frame: residual, parity sum, threshold and the onset estimate.

    Returns
    -------
    DataFrame with ``frame`` (1 = onset), ``t_s``, ``failure_counts``, ``residual_counts``,
    ``sum_counts``, ``threshold_counts``, ``detected`` (True in the detection frame) and
    ``onset_estimate`` (True in the estimated onset frame); the frames recorded before
    onset (up to ten) have ``frame`` ≤ 0 and the residual without failure.
    """
    draw = segment_cases(seg, opts)
    onset, phase = draw.onsets[case : case + 1], draw.phases[case : case + 1]
    col = AXIS_COLUMNS[axis]
    rate = level_counts_per_s([level], opts.sensor, seg.cal)
    res = case_residuals(seg, sensor=opts.sensor, column=col, onsets=onset, phases=phase, rates_counts_per_s=rate, frames=opts.horizon_frames)[0, 0]
    fail = failure_counts(rate, case_windows(seg.dt_s, onset, opts.horizon_frames), phase)[0, 0]
    det = int(first_detection(res[None], opts.threshold_counts)[0])
    est = onset_estimate(res[None], np.array([det]), opts.threshold_counts, opts.onset_fraction)[0]
    before = min(10, int(onset[0]))
    pre_idx = np.arange(int(onset[0]) - before, int(onset[0]))
    pre = (case_residuals(seg, sensor=opts.sensor, column=col, onsets=pre_idx[:1], phases=phase, rates_counts_per_s=np.zeros(1), frames=before)[0, 0]
           if before else np.zeros(0))
    frame = np.arange(1 - before, opts.horizon_frames + 1)
    r = np.concatenate([pre, res])
    s = np.concatenate([np.full(before, np.nan), np.cumsum(res)])
    idx = np.arange(int(onset[0]) - before, int(onset[0]) + opts.horizon_frames)
    import pandas as pd

    return pd.DataFrame({
        "frame": frame,
        "t_s": seg.t_s[idx],
        "failure_counts": np.concatenate([np.zeros(before), fail]),
        "residual_counts": r,
        "sum_counts": s,
        "threshold_counts": np.full(len(frame), opts.threshold_counts),
        "detected": frame == det,
        "onset_estimate": frame == (int(est) + 1 if np.isfinite(est) else -10**9),
    })
