"""Writing the failure study: the CSV tables, the text report (report Tables 15 and 16
layout) and the figures."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

from pipeline.faultstudy.cases import LEVEL_UNITS
from pipeline.faultstudy.study import StudyOptions, StudyTables
from tetradcore.units import ARCSEC_RAD, DEG_PER_HR_RAD_PER_S, GYRO_COUNT_ARCSEC, NAV_FRAME_S

if TYPE_CHECKING:                   # matplotlib and pandas are imported where they are used
    import pandas as pd

#: Levels per count per frame: a gyro count of 1.57 arcsec every 25 ms is 62.8 deg/hr.
DEG_PER_HR_PER_COUNT_PER_FRAME = GYRO_COUNT_ARCSEC * ARCSEC_RAD / NAV_FRAME_S / DEG_PER_HR_RAD_PER_S


def csv_text(df: pd.DataFrame) -> str:
    """A table as CSV text (floats without spurious digits)."""
    buf = io.StringIO()
    df.to_csv(buf, index=False, float_format="%.6g", lineterminator="\n")
    return buf.getvalue()


def cumulative_detection(detection: pd.DataFrame, environment: str, axis: str, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Levels and the fraction of cases detected within 1..frames frames, (levels, frames)."""
    level_col = next(c for c in detection.columns if c.startswith("level_"))
    d = detection[(detection["environment"] == environment) & (detection["axis"] == axis) & (detection[level_col] > 0)]
    cols = [f"frame{k}" for k in range(1, frames + 1)]
    counts = d[cols].to_numpy(float).cumsum(axis=1)
    return d[level_col].to_numpy(float), counts / d["cases"].to_numpy(float)[:, None]


def level_at_half(detection: pd.DataFrame, environment: str, axis: str, frame: int = 1) -> float:
    """The level at which half the cases are detected within ``frame`` frames
    (linear interpolation between levels; NaN if never reached)."""
    lv, p = cumulative_detection(detection, environment, axis, frame)
    p = p[:, frame - 1]
    above = np.flatnonzero(p >= 0.5)
    if not len(above):
        return float("nan")
    i = above[0]
    if i == 0:
        return float(lv[0])
    return float(np.interp(0.5, [p[i - 1], p[i]], [lv[i - 1], lv[i]]))


#: Levels shown in the text's summaries (onset estimate, isolation), in units of the
#: gyro levels (deg/hr; × 200 for µg), where studied.
_SUMMARY_LEVELS_DEG_PER_HR = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 100.0, 200.0, 300.0, 500.0, 1000.0)


def _summary_rows(sel: pd.DataFrame, sensor: str) -> pd.DataFrame:
    """The rows of a per-level table shown in a summary line."""
    scale = 1.0 if sensor == "gyro" else 200.0
    pick = sel[sel["level"].isin([v * scale for v in _SUMMARY_LEVELS_DEG_PER_HR])]
    return pick if len(pick) >= 3 else sel[sel["level"].isin(sel["level"].to_numpy()[:: max(1, len(sel) // 8)])]


def _table_15_16(det: pd.DataFrame, axis: str, environments, level_col: str, unit: str, per_count: float, cases: int) -> list[str]:
    head = f"{'level':>8} {'≈ counts':>8} |" + "".join(f" {e[:14]:^14} |" for e in environments)
    sub = f"{unit:>8} {'/frame':>8} |" + "".join(f" {'1':>4}{'2':>5}{'3':>5} |" for _ in environments)
    lines = [head, sub, "-" * len(head)]
    for lv in sorted(det.loc[det[level_col] > 0, level_col].unique()):
        cells = []
        for e in environments:
            r = det[(det["environment"] == e) & (det["axis"] == axis) & (det[level_col] == lv)]
            if r.empty:
                cells.append(f" {'':>14} |")
                continue
            r = r.iloc[0]
            scale = cases / r["cases"]
            vals = [r[f"frame{k}"] * scale if f"frame{k}" in r else 0 for k in (1, 2, 3)]
            fmt = "{:5.0f}" if scale == 1 else "{:5.1f}"
            cells.append(" " + "".join(fmt.format(v) for v in vals)[1:] + " |")
        lines.append(f"{lv:8g} {lv / per_count:8.2f} |" + "".join(cells))
    return lines


def report_text(tables: StudyTables, opts: StudyOptions, folders: dict) -> str:
    """The faultstudy.txt report."""
    det = tables.detection
    unit, level_col = LEVEL_UNITS[opts.sensor]
    per_count = DEG_PER_HR_PER_COUNT_PER_FRAME if opts.sensor == "gyro" else 200.0 * DEG_PER_HR_PER_COUNT_PER_FRAME
    envs = list(dict.fromkeys(det["environment"]))
    kind = "gyro" if opts.sensor == "gyro" else "accelerometer"
    out = [
        f"FAULTSTUDY: off-line parity-residual failure detection ({kind} step-bias failures)",
        f"threshold {opts.threshold_counts:g} counts on the parity sum since onset; {opts.cases} cases per level and axis; "
        f"horizon {opts.horizon_frames} frames; seed {opts.seed}",
        "environments: " + "; ".join(f"{e} ({folders[e]})" for e in envs),
        f"one count per 25-ms frame = {per_count:.4g} {unit}",
        "",
    ]
    w = tables.weights
    out.append("parity weight (residual counts per failure count):")
    for _, r in w.iterrows():
        out.append(f"  {r['environment']:<14} x {r['x']:+.4f}  y {r['y']:+.4f}  z {r['z']:+.4f}  skew {r['skew']:+.4f}")
    out.append("")
    for num, axis, title in (("15", "orthogonal", "orthogonal sensing axis (x, y, z pooled, per 80 cases)"), ("16", "skew", "ortho-skew sensing axis")):
        out.append(f"Table {num}. Cases out of {opts.cases} detected in the first, second and third frame: {title}")
        out += _table_15_16(det, axis, envs, level_col, unit, per_count, opts.cases)
        out.append("")
    out.append(f"Level of 50 % first-frame detection ({unit}) and its orthogonal/skew ratio (√3 = 1.732 expected):")
    for e in envs:
        lo, ls = level_at_half(det, e, "orthogonal"), level_at_half(det, e, "skew")
        out.append(f"  {e:<14} orthogonal {lo:8.1f}  skew {ls:8.1f}  ratio {lo / ls:6.3f}")
    out.append("")
    out.append(f"False detections (no failure, {opts.cases} windows of {opts.horizon_frames} frames per environment): detected in frame 1..{opts.frames}, later, never")
    for e in envs:
        r = det[(det["environment"] == e) & (det["axis"] == "skew") & (det[level_col] == 0)].iloc[0]
        vals = " ".join(f"{int(r[f'frame{k}'])}" for k in range(1, opts.frames + 1))
        out.append(f"  {e:<14} {vals} | later {int(r['later'])} | never {int(r['never'])}")
    out.append("")
    nz = tables.noise
    if not nz.empty:
        out.append(f"Parity noise without failure, counts: per frame rms / max, 2/rev band rms; {opts.horizon_frames}-frame sums rms / max "
                   "(quantisation bound 1 + √3); the accumulated sum split into drift / rotation / remainder (rms), drift counts/s")
        for _, r in nz.iterrows():
            out.append(f"  {r['environment']:<14} {r['rms_counts']:.3f} / {r['max_abs_counts']:.2f}, {r['two_per_rev_rms_counts']:.3f}; "
                       f"{r['window_rms_counts']:.2f} / {r['window_max_abs_counts']:.2f} ({r['quantisation_bound_counts']:.2f}); "
                       f"{r['drift_rms_counts']:.2f} / {r['rotation_rms_counts']:.2f} / {r['remainder_rms_counts']:.2f}, {r['drift_counts_per_s']:+.4f} counts/s over {r['duration_s']:.0f} s")
        out.append("")
    on = tables.onset
    if not on.empty:
        out.append(f"Failure-time estimate (backward sum from detection within {opts.onset_fraction:g} × threshold of the sum): cases late by 0, 1, 2, ≥3 frames, mean")
        for e in envs:
            for axis in ("orthogonal", "skew"):
                pick = _summary_rows(on[(on["environment"] == e) & (on["axis"] == axis)], opts.sensor)
                cells = "; ".join(f"{r['level']:g}: {int(r['late0'])}/{int(r['late1'])}/{int(r['late2'])}/{int(r['late3plus'])} ({r['mean_late_frames']:.2f})" for _, r in pick.iterrows())
                out.append(f"  {e:<14} {axis:<10} {cells}")
        out.append("")
    tr = tables.trade
    if not tr.empty:
        out.append("Threshold trade: detection time of a small failure, s (closed form d / (counts/s × |weight|); measured on the segment, '-' beyond it)")
        for e in envs:
            sel = tr[tr["environment"] == e]
            for axis in dict.fromkeys(sel["axis"]):
                for d in dict.fromkeys(sel["threshold_counts"]):
                    s = sel[(sel["axis"] == axis) & (sel["threshold_counts"] == d)]
                    fa = s["false_alarm_s"].iloc[0]
                    cells = "  ".join(f"{r['level']:g}: {r['closed_form_s']:.4g}/{'-' if not np.isfinite(r['measured_s']) else format(r['measured_s'], '.4g')}" for _, r in s.iterrows())
                    out.append(f"  {e:<14} {axis:<5} {d:>4g} counts (no failure crosses at {'-' if not np.isfinite(fa) else format(fa, '.4g')} s): {cells}")
        if opts.sensor == "gyro":
            pt = tr[(tr["level"] == 0.01) & (tr["threshold_counts"] == 8.0)]
            if not pt.empty:
                sk = pt[pt["axis"] == "skew"]["closed_form_s"].iloc[0]
                ox = pt[pt["axis"] == "x"]["closed_form_s"].iloc[0]
                out.append(f"  the report's point: 0.01 deg/hr, 8 counts: {sk / 60:.1f} min on the skew gyro, {ox / 60:.1f} min on an orthogonal one (report: about 19 min)")
        out.append("")
    iso = tables.isolation
    out.append("Isolation: with four sensors the parity residual is one number, the same direction for every sensor's failure: the Tetrad can detect, never isolate.")
    if not iso.empty:
        out.append(f"Five- and six-gyro assemblies (synthesised counts), of {opts.cases} cases: detected within {opts.frames} frames / "
                   f"within {opts.horizon_frames} frames / correctly isolated / falsely isolated")
        for e in envs:
            for name in dict.fromkeys(iso["assembly"]):
                pick = _summary_rows(iso[(iso["environment"] == e) & (iso["assembly"] == name)], opts.sensor)
                cells = "; ".join(f"{r['level']:g}: {int(r['detected_first_frames'])}/{int(r['detected'])}/{int(r['correct'])}/{int(r['false_isolation'])}" for _, r in pick.iterrows())
                out.append(f"  {e:<14} {name:<5} {cells}")
    return "\n".join(out) + "\n"


def plot_detection(det: pd.DataFrame, environment: str, unit: str):
    """Cumulative detection probability against level within 1, 2 and 3 frames,
    orthogonal (pooled) and skew on one figure."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    for axis, ls in (("orthogonal", "-"), ("skew", "--")):
        lv, p = cumulative_detection(det, environment, axis, 3)
        for k in range(3):
            ax.plot(lv, p[:, k], ls=ls, color=f"C{k}", marker=".", ms=3, label=f"{axis}, within {k + 1} frame{'s' if k else ''}")
    ax.set_xlabel(f"step failure, {unit}")
    ax.set_ylabel("fraction of cases detected")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"{environment}: cumulative detection probability")
    return fig


def plot_onset(onset: pd.DataFrame, unit: str):
    """Mean and maximum onset-estimate error (frames late) against level."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    for i, e in enumerate(dict.fromkeys(onset["environment"])):
        for axis, ls in (("orthogonal", "-"), ("skew", "--")):
            s = onset[(onset["environment"] == e) & (onset["axis"] == axis)]
            ax.plot(s["level"], s["mean_late_frames"], ls=ls, color=f"C{i}", label=f"{e}, {axis}: mean")
            ax.plot(s["level"], s["max_late_frames"], ls=ls, color=f"C{i}", lw=0.6, alpha=0.6)
    ax.set_xscale("log")
    ax.set_xlabel(f"step failure, {unit}")
    ax.set_ylabel("onset estimate, frames after the true onset\n(thick: mean, thin: maximum)")
    ax.grid(True, lw=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("failure-time estimate error")
    return fig


def plot_trade(trade: pd.DataFrame, unit: str):
    """Detection time against level for each threshold: closed form (lines) and
    measured on each segment (markers)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 5), sharey=True, constrained_layout=True)
    marks = "osd^v<>"
    for ax, axis in zip(axes, dict.fromkeys(trade["axis"])):
        s = trade[trade["axis"] == axis]
        for j, d in enumerate(dict.fromkeys(s["threshold_counts"])):
            sd = s[s["threshold_counts"] == d]
            first = sd[sd["environment"] == sd["environment"].iloc[0]]
            ax.plot(first["level"], first["closed_form_s"], color=f"C{j}", label=f"{d:g} counts, closed form")
            for i, e in enumerate(dict.fromkeys(sd["environment"])):
                se = sd[sd["environment"] == e]
                ax.plot(se["level"], se["measured_s"], ls="none", marker=marks[i % len(marks)], mfc="none", color=f"C{j}",
                        label=f"{d:g} counts, {e}" if j == 0 else None)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axhline(19 * 60, color="0.5", lw=0.6, ls=":")
        ax.set_xlabel(f"step failure, {unit}")
        ax.set_title(f"{'orthogonal (x)' if axis == 'x' else axis} gyro" if unit == "deg/hr" else f"{axis} accelerometer")
        ax.grid(True, lw=0.3, which="both")
    axes[0].set_ylabel("time to detection, s (dotted: 19 min)")
    axes[0].legend(fontsize=7)
    return fig


def plot_isolation(iso: pd.DataFrame, frames: int):
    """Fractions detected and correctly isolated within the first ``frames`` frames
    against level, five and six sensors."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    for i, e in enumerate(dict.fromkeys(iso["environment"])):
        for name, ls in (("five", "-"), ("six", "--")):
            s = iso[(iso["environment"] == e) & (iso["assembly"] == name) & (iso["level"] > 0)]
            ax.plot(s["level"], s["detected_first_frames"] / s["cases"], ls=ls, color=f"C{i}", label=f"{e}, {name}: detected")
            ax.plot(s["level"], s["correct_first_frames"] / s["cases"], ls="none", color=f"C{i}", marker="o" if name == "five" else "x",
                    ms=4, mfc="none", label=f"{e}, {name}: correctly isolated")
    ax.set_xscale("log")
    ax.set_xlabel("gyro step failure, deg/hr")
    ax.set_ylabel(f"fraction of cases, within {frames} frames of onset")
    ax.grid(True, lw=0.3, which="both")
    ax.legend(fontsize=6, ncol=2)
    ax.set_title("five- and six-gyro assemblies: detection (lines) and correct isolation (markers)")
    return fig
