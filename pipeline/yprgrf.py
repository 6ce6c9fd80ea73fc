"""``tetrad yprgrf DIR``: the navigation history against time (the report's Figures 23-24).

Six panels over navigation time: north velocity and east velocity (ft/s), altitude
(ft), yaw (true heading), pitch and roll (deg), from ``DIR/state.parquet`` (fltst).
The alignment is shaded, the fast-data window is shaded in another tone, observer marks
are drawn as vertical lines labelled with their landmark's short name, and the true
trajectory of ``DIR/truth.parquet`` (docs/format.md section 9) is overlaid when that file exists.
A column missing from STATE costs its panel only (the panel says which column).
Writes ``DIR/plots/yprgrf.png``.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.backend_bases import FigureCanvasBase  # noqa: E402

from pipeline.flightdir import flight_file, open_folder, select_time  # noqa: E402
from pipeline.results import StageResult
from pipeline.suspects import value_suspect_rows  # noqa: E402
from reference.catalog import landmark  # noqa: E402
from tetradcore.errors import EXIT_DEGRADED, TetradError  # noqa: E402
from tetradcore.io import read_parquet, savefig_atomic  # noqa: E402
from tetradcore.units import FT_M, FTPS_MPS  # noqa: E402

log = logging.getLogger(__name__)

STAGE = "yprgrf"
TRUTH_LABEL = "truth (at the navigator's samples)"

#: (panel label, STATE column, truth column, scale to plotted unit, is an angle that wraps)
PANELS: tuple[tuple[str, str, str, float, bool], ...] = (
    ("north velocity, ft/s", "vn_mps", "vn_mps", 1.0 / FTPS_MPS, False),
    ("east velocity, ft/s", "ve_mps", "ve_mps", 1.0 / FTPS_MPS, False),
    ("altitude, ft", "alt_m", "alt_m", 1.0 / FT_M, False),
    ("yaw (true heading), deg", "heading_deg", "heading_deg", 1.0, True),   # shown 0-360
    ("pitch, deg", "pitch_deg", "pitch_deg", 1.0, False),
    ("roll, deg", "roll_deg", "roll_deg", 1.0, False),
)


def _break_wraps(t: np.ndarray, y: np.ndarray, period: float = 360.0) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN where an angle jumps by more than half a period (no vertical lines)."""
    if y.size < 2:
        return t, y
    jump = np.flatnonzero(np.abs(np.diff(y)) > period / 2) + 1
    if jump.size == 0:
        return t, y
    return np.insert(t.astype(float), jump, np.nan), np.insert(y.astype(float), jump, np.nan)


def _break_gaps(t: np.ndarray, y: np.ndarray, max_dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN across time gaps longer than ``max_dt_s`` (lost records are not bridged)."""
    if t.size < 2:
        return t, y
    gap = np.flatnonzero(np.diff(t) > max_dt_s) + 1
    if gap.size == 0:
        return t, y
    return np.insert(t.astype(float), gap, np.nan), np.insert(y.astype(float), gap, np.nan)


def _truth_at(t_nav: np.ndarray, t_truth: np.ndarray, y: np.ndarray, wraps: bool) -> np.ndarray:
    """Truth at the navigator's sample instants (NaN outside the truth's time span).

    The navigator records instantaneous values once a second, so rotor vibration and
    table motion appear in STATE aliased; the truth is compared at the same instants
    (a 1-s mean would show a 2-Hz table oscillation sampled at 1 Hz as a navigator error).
    Angles are interpolated unwrapped.
    """
    ok = np.isfinite(t_truth) & np.isfinite(y)
    tt, yy = t_truth[ok], y[ok]
    out = np.full(t_nav.shape, np.nan)
    if tt.size < 2:
        return out
    if np.any(np.diff(tt) <= 0):
        order = np.argsort(tt, kind="stable")
        tt, yy = tt[order], yy[order]
        keep = np.concatenate([[True], np.diff(tt) > 0])
        tt, yy = tt[keep], yy[keep]
    if wraps:
        yy = np.unwrap(yy, period=360.0)
    inside = (t_nav >= tt[0]) & (t_nav <= tt[-1])
    out[inside] = np.interp(t_nav[inside], tt, yy)
    return out


def _heading_display(*series: np.ndarray) -> float:
    """Lower end of the heading axis: 0 (shown 0-360 deg), or -180 when no heading lies
    between 90 and 270 deg (a run about north would otherwise flicker between 0 and 360)."""
    vals = np.concatenate([np.mod(np.asarray(s, float), 360.0) for s in series]) if series else np.empty(0)
    vals = vals[np.isfinite(vals)]
    if vals.size and not np.any((vals > 90.0) & (vals < 270.0)):
        return -180.0
    return 0.0


def _wrap_display(y: np.ndarray, lo: float) -> np.ndarray:
    return np.mod(y - lo, 360.0) + lo


def _landmark_short(number: int) -> str:
    try:
        return landmark(int(number)).short
    except KeyError:
        return f"#{int(number)}"


def plot_yprgrf(
    state: pd.DataFrame,
    truth: pd.DataFrame | None = None,
    fast_window_s: tuple[float, float] | None = None,
    title: str = "",
):
    """The six-panel figure.

    Parameters
    ----------
    state : STATE rows (docs/files.md); columns used: ``t_s``, the PANELS columns,
        ``nav`` (alignment when False, else ``t_s < 0``), ``event``.
    truth : truth rows (docs/format.md section 9) to overlay, or None.
    fast_window_s : (first, last) navigation time of the fast data, or None.
    title : figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Axes in PANELS order; an axis whose column is missing shows a note and no data.
    """
    fig, axes = plt.subplots(len(PANELS), 1, figsize=(9.0, 11.5), sharex=True)
    t = state["t_s"].to_numpy(dtype=float)
    if "nav" in state.columns:
        align = ~state["nav"].to_numpy(dtype=bool)
    else:
        align = t < 0
    align_span = (float(t[align].min()), float(t[align].max())) if align.any() else None
    dt_nominal = np.median(np.diff(t)) if t.size > 2 else 1.0
    suspect = value_suspect_rows(state, ~align)
    marks = []
    if "event" in state.columns:
        ev = state["event"].to_numpy()
        marks = [(float(t[i]), int(ev[i])) for i in np.flatnonzero(ev != 0)]
    for ax, (label, col, tcol, scale, wraps) in zip(axes, PANELS):
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        if align_span:
            ax.axvspan(align_span[0], max(align_span[1], 0.0), color="0.85", lw=0, label="alignment")
        if fast_window_s:
            ax.axvspan(fast_window_s[0], fast_window_s[1], color="tab:olive", alpha=0.15, lw=0, label="fast data")
        for tm, _ in marks:
            ax.axvline(tm, color="tab:red", lw=0.7, ls="--")
        if col not in state.columns:
            ax.text(0.5, 0.5, f"no data: column {col!r} missing from state.parquet", ha="center",
                    va="center", transform=ax.transAxes, fontsize=8, color="tab:red")
            continue
        y = state[col].to_numpy(dtype=float) * scale
        y[suspect] = np.nan              # a one-row value spike is not drawn: the line breaks there
        yt = None
        if truth is not None and tcol in truth.columns:
            yt = _truth_at(t, truth["t_s"].to_numpy(dtype=float), truth[tcol].to_numpy(dtype=float) * scale, wraps)
        if wraps:
            lo = _heading_display(y, *(() if yt is None else (yt,)))
            y = _wrap_display(y, lo)
            if lo < 0:
                ax.set_ylabel(label.replace("deg", "deg (±180)"), fontsize=8)
        tt, yy = _break_gaps(t, y, 2.5 * max(dt_nominal, 1.0))
        if wraps:
            tt, yy = _break_wraps(tt, yy)
        ax.plot(tt, yy, color="tab:blue", lw=0.9, label="navigator", zorder=3)
        if yt is not None and np.isfinite(yt).any():
            if wraps:
                yt = _wrap_display(yt, lo)
            tv, yv = _break_gaps(t, yt, 2.5 * max(dt_nominal, 1.0))
            if wraps:
                tv, yv = _break_wraps(tv, yv)
            ax.plot(tv, yv, color="k", lw=0.7, ls="--", label=TRUTH_LABEL, zorder=4)
    top = axes[0]
    if marks:
        for tm, n in marks:
            top.annotate(_landmark_short(n), (tm, 1.0), xycoords=("data", "axes fraction"), fontsize=6,
                         rotation=90, va="bottom", ha="center", color="tab:red")
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    axes[-1].set_xlabel("navigation time, s")
    if title:
        fig.suptitle(title, fontsize=10, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.975))
    if handles:
        fig.legend(handles, labels, loc="upper right", fontsize=7, ncol=len(labels), frameon=False)
    return fig


def _title(folder: Path) -> str:
    path = folder / "header.json"
    if not path.exists():
        return folder.name
    try:
        h = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        h = None
    if not isinstance(h, dict):          # the header only names the plot
        log.warning("%s: not a readable header (a JSON object); the plot is titled by the folder name", path)
        return folder.name
    parts = [str(h.get("flight", "")).strip(), str(h.get("aircraft", "")).strip(), str(h.get("date", ""))]
    run = h.get("run")
    text = " ".join(p for p in parts if p)
    return f"{text} run {run}" if run is not None else (text or folder.name)


@dataclass
class YprgrfResult(StageResult):
    """What ``tetrad yprgrf`` drew and printed.

    Attributes
    ----------
    image : the plot written.
    rows : STATE rows plotted (after ``start_s``/``end_s``).
    missing_columns : STATE columns of PANELS that are absent (their panels are empty).
    truth_overlaid : whether truth.parquet was drawn.
    fast_window_s : (first, last) time of the fast data shaded, or None.
    stdout, stderr : the text the command prints on each stream.
    paths : files written, by name (``plot``).
    exit_code : 0, or 1 (``EXIT_DEGRADED``) when a panel's column is missing.
    """

    image: Path
    rows: int
    missing_columns: list[str]
    truth_overlaid: bool
    fast_window_s: tuple[float, float] | None


def _checked_output(folder: Path, output: str | Path | None) -> Path:
    """The plot's path (default DIR/plots/yprgrf.png), its format checked with matplotlib's."""
    out = Path(output) if output else folder / "plots" / "yprgrf.png"
    fmt = out.suffix.lower().lstrip(".")
    supported = FigureCanvasBase.get_supported_filetypes()
    if fmt not in supported:
        raise TetradError(f"{out}: unknown image format {out.suffix or '(no suffix)'!r} "
                          f"(use one of .{', .'.join(sorted(supported))})")
    return out


def _fast_window(folder: Path, start_s: float | None, end_s: float | None) -> tuple[float, float] | None:
    """(first, last) navigation time of fast.parquet within the plotted interval, or None."""
    fast = folder / "fast.parquet"
    if not fast.exists():
        return None
    ft = read_parquet(fast, required=("t_s",), columns=["t_s"])["t_s"].to_numpy()
    if not ft.size:
        return None
    lo, hi = float(ft.min()), float(ft.max())
    if start_s is not None:
        lo = max(lo, start_s)
    if end_s is not None:
        hi = min(hi, end_s)
    return (lo, hi) if hi > lo else None


def run(
    folder: str | Path,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    overlay_truth: bool = True,
    output: str | Path | None = None,
    argv: list[str] | None = None,
) -> YprgrfResult:
    """Draw the six-panel navigation history of a flight folder.

    Parameters
    ----------
    folder : the flight folder (state.parquet; truth.parquet and fast.parquet if present).
    start_s, end_s : first and last navigation time plotted (``--start``, ``--end``).
    overlay_truth : overlay truth.parquet when it exists (``--no-truth`` turns it off).
    output : the image (``-o``; default DIR/plots/yprgrf.png; the suffix picks the format).
    argv : the command line, for the record (a plot carries no provenance).

    Returns
    -------
    YprgrfResult

    Raises
    ------
    TetradError : no such folder or state.parquet, unusable STATE, bad interval or format.
    """
    del argv                                  # an image holds no provenance record
    folder = open_folder(folder)
    for name, value in (("--start", start_s), ("--end", end_s)):
        if value is not None and not math.isfinite(value):
            raise TetradError(f"{name} {value}: must be a finite navigation time, s")
    out = _checked_output(folder, output)
    state_path = flight_file(folder, "state.parquet")
    state = read_parquet(state_path, required=("t_s",))
    if len(state) == 0:
        raise TetradError(f"{state_path}: no rows (the tape held no slow blocks for this run)")
    missing = [col for _, col, _, _, _ in PANELS if col not in state.columns]
    if len(missing) == len(PANELS):
        raise TetradError(f"{state_path}: none of the plotted columns ({', '.join(missing)}); "
                          "not a STATE file?")
    state = select_time(state, start_s, end_s, what="state")
    truth = None
    if overlay_truth and (folder / "truth.parquet").exists():
        truth = read_parquet(folder / "truth.parquet", required=("t_s",))
        t = truth["t_s"].to_numpy()
        keep = np.ones(len(t), bool)
        if start_s is not None:
            keep &= t >= start_s
        if end_s is not None:
            keep &= t <= end_s
        truth = truth.loc[keep]
    fast_window = _fast_window(folder, start_s, end_s)
    fig = plot_yprgrf(state, truth, fast_window, title=_title(folder))
    try:
        savefig_atomic(fig, out, dpi=110)
    except OSError as exc:
        raise TetradError(f"{out}: cannot write the plot ({exc.strerror or exc})") from None
    plt.close(fig)
    result = YprgrfResult(image=out, rows=len(state), missing_columns=missing, truth_overlaid=truth is not None,
                          fast_window_s=fast_window, stdout=f"wrote {out}\n", paths={"plot": out})
    if missing:
        result.stderr = (f"tetrad yprgrf: warning: {state_path}: no column {', '.join(missing)}; "
                         "those panels are empty\n")
        result.exit_code = EXIT_DEGRADED
    return result
