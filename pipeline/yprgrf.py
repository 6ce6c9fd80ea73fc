"""``tetrad yprgrf DIR``: the navigation history against time (the report's Figures 23-24).

Six panels over navigation time (minutes): north velocity and east velocity (ft/s),
altitude (ft), yaw (true heading), pitch and roll (deg), from ``DIR/state.parquet``
(fltst), and beside each the navigator's error: navigator minus the true trajectory of
``DIR/truth.parquet`` (docs/format.md section 9) at the navigator's sample instants,
heading differences folded to +-180 deg, with the rms and largest error of the
navigation part in the panel's corner. The truth is also overlaid on the value panels.
Without truth.parquet the error panels say there is no reference (a flight records no
independent attitude or velocity reference). The alignment is shaded, the fast-data
window is shaded in another tone, observer marks are drawn as vertical lines labelled
with their landmark's short name; the title names the flight, run and date
(header.json). A column missing from STATE costs its panels only (they say which
column). Writes ``DIR/plots/yprgrf.png``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.backend_bases import FigureCanvasBase  # noqa: E402

from pipeline.flightdir import flight_file, open_folder, select_time  # noqa: E402
from pipeline.plotting import (
    TIME_LABEL,
    figure_style,
    fixed_layout,
    flight_title,
    lean_ticks,
    minutes,
    truth_near_times,
)
from pipeline.results import StageResult
from pipeline.suspects import value_suspect_rows  # noqa: E402
from reference.catalog import landmark  # noqa: E402
from tetradcore.errors import EXIT_DEGRADED, TetradError  # noqa: E402
from tetradcore.io import open_parquet, read_parquet, read_provenance, savefig_atomic  # noqa: E402
from tetradcore.units import FT_M, FTPS_MPS  # noqa: E402

log = logging.getLogger(__name__)

STAGE = "yprgrf"
TRUTH_LABEL = "truth (at the navigator's samples)"
ERROR_LABEL = "navigator − truth"
REFERENCE_LABEL = "navigator − DME reference (d/dt of residuals.parquet)"
TITLE = "YPRGRF navigation history (left) and navigator error (right)"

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


def wrap_180(d_deg: np.ndarray) -> np.ndarray:
    """An angle difference folded into [-180, 180) deg (359 deg minus 1 deg is -2 deg)."""
    return np.mod(np.asarray(d_deg, float) + 180.0, 360.0) - 180.0


def error_series(state: pd.DataFrame, truth: pd.DataFrame | None) -> dict[str, np.ndarray]:
    """Navigator minus truth of each PANELS column at the navigator's sample instants.

    The truth is interpolated to STATE's ``t_s`` (:func:`_truth_at`, angles unwrapped);
    heading differences are folded to +-180 deg (:func:`wrap_180`); value-spike rows
    (:func:`pipeline.suspects.value_suspect_rows`) and instants outside the truth's span
    are NaN. Units are those of the plot (ft/s, ft, deg).

    Returns
    -------
    dict
        ``t_s`` (STATE's times) and, for each PANELS column present in both frames, its
        error series; empty when ``truth`` is None.
    """
    if truth is None:
        return {}
    t = state["t_s"].to_numpy(dtype=float)
    align = ~state["nav"].to_numpy(dtype=bool) if "nav" in state.columns else t < 0
    suspect = value_suspect_rows(state, ~align)
    tt = truth["t_s"].to_numpy(dtype=float)
    out: dict[str, np.ndarray] = {"t_s": t}
    for _, col, tcol, scale, wraps in PANELS:
        if col not in state.columns or tcol not in truth.columns:
            continue
        y = state[col].to_numpy(dtype=float) * scale
        y[suspect] = np.nan
        yt = _truth_at(t, tt, truth[tcol].to_numpy(dtype=float) * scale, wraps)
        out[col] = wrap_180(y - yt) if wraps else y - yt
    return out


#: The residuals.parquet sources whose positions are smooth enough to differentiate.
DIFFERENTIABLE_SOURCES = ("smoothed",)
#: STATE columns that get a navigator-minus-DME-reference series, and the residual each differentiates.
REFERENCE_COLUMNS = {"vn_mps": "dn_m", "ve_mps": "de_m"}


def reference_velocity_error(residuals: pd.DataFrame, max_dt_s: float = 2.5) -> dict[str, np.ndarray]:
    """The navigator's velocity error against the DME reference, ft/s: the time
    derivative of the position residual (navigator minus reference, residuals.parquet).

    d(p_nav - p_ref)/dt = v_nav - v_ref, the velocity error seen by the reference; the
    derivative is a central difference (``np.gradient``) over each stretch of rows no
    more than ``max_dt_s`` apart, NaN at a row next to a longer gap. Meaningful for the
    smoothed reference (``DIFFERENTIABLE_SOURCES``), whose positions are smooth; epoch
    fixes would turn their scatter into a velocity noise of tens of ft/s.

    Returns
    -------
    dict
        ``t_s`` and, for each of REFERENCE_COLUMNS, the error series (ft/s).
    """
    t = residuals["t_s"].to_numpy(dtype=float)
    out: dict[str, np.ndarray] = {"t_s": t}
    if t.size < 3:
        return out
    gap = np.diff(t) > max_dt_s
    near_gap = np.concatenate([gap, [False]]) | np.concatenate([[False], gap])
    for col, rcol in REFERENCE_COLUMNS.items():
        if rcol in residuals.columns:
            v = np.gradient(residuals[rcol].to_numpy(dtype=float), t) / FTPS_MPS
            v[near_gap] = np.nan
            out[col] = v
    return out


def _error_label(label: str) -> str:
    """The error panel's label: "north velocity, ft/s" -> "north velocity error, ft/s"."""
    name, unit = label.rsplit(", ", 1)
    name = name.replace("yaw (true heading)", "heading")
    return f"{name} error, {unit}"


def _rms_note(ax, e: np.ndarray, unit: str, against: str, also: np.ndarray | None = None) -> None:
    """The rms and the largest magnitude of an error series (navigation part), as the
    panel's small title, and the y-limits set by it and by ``also`` (a second error
    series drawn; an alignment transient is clipped)."""
    e = e[np.isfinite(e)]
    if e.size:
        ax.set_title(f"{against}: rms {np.sqrt(np.mean(e ** 2)):.3g} {unit}, max |error| {np.abs(e).max():.3g} {unit}",
                     loc="right", fontsize=7, pad=2)
        both = e if also is None else np.concatenate([e, also[np.isfinite(also)]])
        lo, hi = float(min(both.min(), 0.0)), float(max(both.max(), 0.0))
        pad = 0.08 * (hi - lo) if hi > lo else 1.0
        ax.set_ylim(lo - pad, hi + pad)


def plot_yprgrf(
    state: pd.DataFrame,
    truth: pd.DataFrame | None = None,
    fast_window_s: tuple[float, float] | None = None,
    title: str = "",
    reference: pd.DataFrame | None = None,
):
    """The navigation history (left column) and the navigator's error (right column).

    Parameters
    ----------
    state : STATE rows (docs/files.md); columns used: ``t_s``, the PANELS columns,
        ``nav`` (alignment when False, else ``t_s < 0``), ``event``.
    truth : truth rows (docs/format.md section 9) to overlay and subtract, or None.
    fast_window_s : (first, last) navigation time of the fast data, s, or None.
    title : figure title.
    reference : residuals.parquet rows of a smoothed DME reference, or None: the velocity
        error panels then also show the navigator minus the reference
        (:func:`reference_velocity_error`).

    Returns
    -------
    matplotlib.figure.Figure
        ``fig.axes[:6]``: the value panels in PANELS order (navigator, truth overlaid);
        ``fig.axes[6:12]``: the error panels in the same order, navigator minus truth at
        the navigator's instants (:func:`error_series`; heading folded to +-180 deg), or a
        note when there is no truth. Time axes in minutes of navigation time.
        An axis whose column is missing shows a note and no data.
    """
    fig = plt.figure(figsize=(15.0, 12.0))
    gs = fig.add_gridspec(len(PANELS), 2, width_ratios=(1.15, 1.0))
    axes: list = []
    for i in range(len(PANELS)):
        axes.append(fig.add_subplot(gs[i, 0], sharex=axes[0] if axes else None))
    err_axes = [fig.add_subplot(gs[i, 1], sharex=axes[0]) for i in range(len(PANELS))]
    t = state["t_s"].to_numpy(dtype=float)
    if "nav" in state.columns:
        align = ~state["nav"].to_numpy(dtype=bool)
    else:
        align = t < 0
    align_span = (float(t[align].min()), float(t[align].max())) if align.any() else None
    dt_nominal = np.median(np.diff(t)) if t.size > 2 else 1.0
    max_dt_s = 2.5 * max(dt_nominal, 1.0)
    suspect = value_suspect_rows(state, ~align)
    errors = error_series(state, truth)
    ref_errors = reference_velocity_error(reference) if reference is not None else {}
    marks = []
    if "event" in state.columns:
        ev = state["event"].to_numpy()
        marks = [(float(t[i]), int(ev[i])) for i in np.flatnonzero(ev != 0)]
    for ax in axes + err_axes:
        ax.grid(True, alpha=0.3)
        if align_span:
            ax.axvspan(minutes(align_span[0]), minutes(max(align_span[1], 0.0)), color="0.85", lw=0,
                       label="alignment")
        if fast_window_s:
            ax.axvspan(minutes(fast_window_s[0]), minutes(fast_window_s[1]), color="tab:olive", alpha=0.15, lw=0,
                       label="fast data")
        if marks:                        # one collection of landmark lines per axes (not one artist each)
            ax.vlines(minutes([tm for tm, _ in marks]), 0.0, 1.0, transform=ax.get_xaxis_transform(),
                      colors="tab:red", lw=0.7, linestyles="--")
    for ax, eax, (label, col, tcol, scale, wraps) in zip(axes, err_axes, PANELS):
        ax.set_ylabel(label, fontsize=8)
        eax.set_ylabel(_error_label(label), fontsize=8)
        if col not in state.columns:
            for a in (ax, eax):
                a.text(0.5, 0.5, f"no data: column {col!r} missing from state.parquet", ha="center",
                       va="center", transform=a.transAxes, fontsize=8, color="tab:red")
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
        tt, yy = _break_gaps(t, y, max_dt_s)
        if wraps:
            tt, yy = _break_wraps(tt, yy)
        ax.plot(minutes(tt), yy, color="tab:blue", lw=0.9, label="navigator", zorder=3)
        if yt is not None and np.isfinite(yt).any():
            if wraps:
                yt = _wrap_display(yt, lo)
            tv, yv = _break_gaps(t, yt, max_dt_s)
            if wraps:
                tv, yv = _break_wraps(tv, yv)
            ax.plot(minutes(tv), yv, color="k", lw=0.7, ls="--", label=TRUTH_LABEL, zorder=4)
        unit = label.rsplit(", ", 1)[1]
        has_ref = col in ref_errors and np.isfinite(ref_errors[col]).any()
        if has_ref:
            tr_, yr_ = _break_gaps(ref_errors["t_s"], ref_errors[col], max_dt_s)
            eax.plot(minutes(tr_), yr_, color="tab:orange", lw=0.8, label=REFERENCE_LABEL, zorder=4)
        if col in errors and np.isfinite(errors[col]).any():
            te, ye = _break_gaps(t, errors[col], max_dt_s)
            eax.axhline(0.0, color="0.4", lw=0.6)
            eax.plot(minutes(te), ye, color="tab:purple", lw=0.8, label=ERROR_LABEL, zorder=3)
            _rms_note(eax, errors[col][~align], unit, "against truth",
                      ref_errors[col][ref_errors["t_s"] >= 0] if has_ref else None)
        elif has_ref:
            eax.axhline(0.0, color="0.4", lw=0.6)
            _rms_note(eax, ref_errors[col][ref_errors["t_s"] >= 0], unit, "against the DME reference")
        else:
            why = ("no reference: no truth.parquet (the flight records no independent attitude or "
                   "velocity reference)" if truth is None else f"no reference: truth has no column {tcol!r}")
            eax.text(0.5, 0.5, why, ha="center", va="center", transform=eax.transAxes, fontsize=8, color="0.3")
    for top in axes[:1]:
        for tm, n in marks:
            top.annotate(_landmark_short(n), (minutes(tm), 1.0), xycoords=("data", "axes fraction"), fontsize=6,
                         rotation=90, va="bottom", ha="center", color="tab:red")
    handles, labels = [], []
    for ax in axes + err_axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    for ax in axes[:-1] + err_axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel(TIME_LABEL)
    err_axes[-1].set_xlabel(TIME_LABEL)
    if title:
        fig.suptitle(title, fontsize=10, x=0.01, y=0.995, ha="left")
    # fixed margins: room at the top for the title, the figure legend and the landmark names
    fixed_layout(fig, left_in=0.75, right_in=0.2, top_in=1.45, bottom_in=0.55, hspace_in=0.3, wspace_in=0.95)
    if handles:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.975), fontsize=7,
                   ncol=len(labels), frameon=False)
    lean_ticks(fig)
    return fig


@dataclass
class YprgrfResult(StageResult):
    """What ``tetrad yprgrf`` drew and printed.

    Attributes
    ----------
    image : the plot written.
    rows : STATE rows plotted (after ``start_s``/``end_s``).
    missing_columns : STATE columns of PANELS that are absent (their panels are empty).
    truth_overlaid : whether truth.parquet was drawn.
    reference_overlaid : whether the DME reference's velocity error (residuals.parquet) was drawn.
    fast_window_s : (first, last) time of the fast data shaded, or None.
    stdout, stderr : the text the command prints on each stream.
    paths : files written, by name (``plot``).
    exit_code : 0, or 1 (``EXIT_DEGRADED``) when a panel's column is missing.
    """

    image: Path
    rows: int
    missing_columns: list[str]
    truth_overlaid: bool
    reference_overlaid: bool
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


def _reference(folder: Path, start_s: float | None, end_s: float | None) -> pd.DataFrame | None:
    """residuals.parquet (dmetoo) within the plotted interval when its reference is the
    smoothed one (``DIFFERENTIABLE_SOURCES``, from its provenance), else None."""
    path = folder / "residuals.parquet"
    if not path.exists():
        return None
    try:
        source = (read_provenance(path).get("quality") or {}).get("source")
    except (OSError, ValueError, TetradError):
        return None
    if source not in DIFFERENTIABLE_SOURCES:
        return None
    res = read_parquet(path, required=("t_s", *REFERENCE_COLUMNS.values()), columns=["t_s", *REFERENCE_COLUMNS.values()])
    t = res["t_s"].to_numpy(dtype=float)
    keep = np.ones(t.size, bool)
    if start_s is not None:
        keep &= t >= start_s
    if end_s is not None:
        keep &= t <= end_s
    return res.loc[keep] if keep.any() else None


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


def _state_columns(path: Path) -> list[str] | None:
    """The STATE columns the plot uses (None: every column, for a file without
    ``q_value_suspect``, whose spike test :func:`pipeline.suspects.value_suspect_rows`
    computes from the navigation columns)."""
    with open_parquet(path) as pf:
        names = pf.schema_arrow.names
    if "q_value_suspect" not in names:
        return None
    return ["t_s", "nav", "event", "q_value_suspect", *(p[1] for p in PANELS)]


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
    state = read_parquet(state_path, required=("t_s",), columns=_state_columns(state_path))
    if len(state) == 0:
        raise TetradError(f"{state_path}: no rows (the tape held no slow blocks for this run)")
    missing = [col for _, col, _, _, _ in PANELS if col not in state.columns]
    if len(missing) == len(PANELS):
        raise TetradError(f"{state_path}: none of the plotted columns ({', '.join(missing)}); "
                          "not a STATE file?")
    state = select_time(state, start_s, end_s, what="state")
    truth = None
    if overlay_truth and (folder / "truth.parquet").exists():
        # only the rows interpolating the truth at STATE's instants uses (the plot draws
        # and subtracts nothing else), read row group by row group: memory stays flat
        # in flight length (the 40-Hz table of a 24-h flight is 3.5 million rows)
        truth = truth_near_times(folder / "truth.parquet", folder, state["t_s"].to_numpy(dtype=float),
                                 [p[2] for p in PANELS], t_min_s=start_s, t_max_s=end_s)
    reference = _reference(folder, start_s, end_s)
    fast_window = _fast_window(folder, start_s, end_s)
    with figure_style():
        fig = plot_yprgrf(state, truth, fast_window, title=flight_title(folder, TITLE), reference=reference)
    try:
        savefig_atomic(fig, out, dpi=110)
    except OSError as exc:
        raise TetradError(f"{out}: cannot write the plot ({exc.strerror or exc})") from None
    plt.close(fig)
    result = YprgrfResult(image=out, rows=len(state), missing_columns=missing, truth_overlaid=truth is not None,
                          reference_overlaid=reference is not None, fast_window_s=fast_window, stdout=f"wrote {out}\n", paths={"plot": out})
    if missing:
        result.stderr = (f"tetrad yprgrf: warning: {state_path}: no column {', '.join(missing)}; "
                         "those panels are empty\n")
        result.exit_code = EXIT_DEGRADED
    return result
