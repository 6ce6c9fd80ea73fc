"""Plot helpers shared by the plotting stages (no stage imports another).

- :func:`flight_title`: the one title convention, flight id, run and date from the
  folder's ``header.json``, then what the plot shows;
- :data:`TIME_LABEL`, :func:`minutes`: every time axis is navigation time in minutes;
- :func:`minmax_bins`, :func:`plot_envelope`: a 40-Hz series drawn as its minimum/maximum
  band per pixel-wide bin with the bin mean over it (a line through 100 000 samples on
  1 000 pixels is a solid block that hides both the trend and the spikes);
- :func:`envelope`: the older line form of the same reduction (alternating min/max points);
- :func:`fixed_layout`: margins and gaps given in inches, set once (no layout engine: a
  constrained or tight layout measures every tick label of every axes at each draw,
  which was half the cost of a plotting stage);
- :func:`figure_style`, :func:`lean_ticks`: titles placed without measuring the axes'
  decorations, and no tick objects built for locations outside the view (the same pixels).

Nothing here sets the matplotlib backend; matplotlib is imported only by the functions
that draw.
"""

from __future__ import annotations

import json
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

log = logging.getLogger(__name__)

#: Above this many points a time history is drawn as its min/max envelope.
PLOT_MAX_POINTS = 20000

#: The label of every time axis (the values are ``t_s / 60``, :func:`minutes`).
TIME_LABEL = "navigation time, min"

#: Below this many samples per bin a series is drawn as a plain line (an envelope of
#: one or two samples per pixel is the line itself, only harder to read).
ENVELOPE_MIN_SAMPLES_PER_BIN = 3.0

#: What the legend says an envelope is.
ENVELOPE_LEGEND = "band: min/max per pixel, line: mean"

#: Pixel width of the bins when the axes' width is not known yet.
DEFAULT_WIDTH_PX = 1000


def minutes(t_s) -> np.ndarray:
    """Navigation time in minutes (the unit of every time axis), from seconds."""
    return np.asarray(t_s, dtype=float) / 60.0


# --------------------------------------------------------------------------- titles


def _header_of(source: Any) -> tuple[dict | None, str]:
    """(header dict or None, fallback name) from a folder path, a header dict or a Flight."""
    if source is None:
        return None, ""
    if isinstance(source, Mapping):
        return dict(source), ""
    header = getattr(source, "header", None)
    path = getattr(source, "path", None)
    if path is not None and not isinstance(source, (str, Path)):     # a pipeline.flightdir.Flight
        return (header if isinstance(header, dict) else None), Path(path).name
    folder = Path(source)
    hp = folder / "header.json" if folder.is_dir() or folder.suffix != ".json" else folder
    name = folder.name if hp.parent == folder else folder.parent.name
    if not hp.exists():
        return None, name
    try:
        h = json.loads(hp.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        h = None
    if not isinstance(h, dict):             # the header only names the plot
        log.warning("%s: not a readable header (a JSON object); the plot is titled by the folder name", hp)
        return None, name
    return h, name


def flight_name(source: Any) -> str:
    """``"<flight> run <n>, <date>"`` from a flight folder (its header.json), a header
    dict or a :class:`pipeline.flightdir.Flight`; the parts the header lacks are left
    out, and without a usable header the folder's name (``""`` for a bare dict)."""
    h, fallback = _header_of(source)
    if not h:
        return fallback
    flight = str(h.get("flight", "") or "").strip()
    run = h.get("run")
    date = str(h.get("date", "") or "").strip()
    who = flight or fallback
    if who and run is not None:
        who = f"{who} run {run}"
    return ", ".join(p for p in (who, date) if p)


def flight_title(source: Any, what: str) -> str:
    """The title of a plot: the flight (:func:`flight_name`) then what the plot shows,
    e.g. ``"TRI-790814 run 1, 1979-08-14: YPRGRF attitude and its error"``."""
    name = flight_name(source)
    return f"{name}: {what}" if name and what else (name or what)


# --------------------------------------------------------------------------- envelopes


@dataclass(frozen=True)
class Bins:
    """A series reduced to fixed-width time bins (:func:`minmax_bins`).

    Attributes
    ----------
    t : bin centres, in the unit of the input times.
    lo, hi, mean : minimum, maximum and mean of the finite samples of each bin
        (NaN for a bin without one: a gap stays a gap).
    count : finite samples in each bin.
    """

    t: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    mean: np.ndarray
    count: np.ndarray


def minmax_bins(t, y, n_bins: int, t_range: tuple[float, float] | None = None) -> Bins:
    """Minimum, maximum and mean of ``y`` in ``n_bins`` equal bins of ``t``.

    Bin ``k`` holds the samples with ``t0 + k w <= t < t0 + (k + 1) w``, ``w = (t1 -
    t0) / n_bins`` (the last bin also holds ``t = t1``); samples outside ``t_range``
    (default: the finite times' span) and non-finite samples are left out. Vectorised:
    the samples are ordered by bin and reduced with ``np.minimum.reduceat`` and friends.

    Parameters
    ----------
    t, y : sample times and values (same length; times need not be sorted).
    n_bins : number of bins (>= 1), typically the axes' width in pixels.
    t_range : (t0, t1) the bins span, or None.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape:
        raise ValueError(f"t and y differ in shape: {t.shape} and {y.shape}")
    n_bins = int(n_bins)
    if n_bins < 1:
        raise ValueError(f"n_bins must be at least 1 (got {n_bins})")
    if t_range is None:
        tf = t[np.isfinite(t)]
        t0, t1 = (float(tf.min()), float(tf.max())) if tf.size else (0.0, 1.0)
    else:
        t0, t1 = float(t_range[0]), float(t_range[1])
    if not t1 > t0:
        t1 = t0 + 1.0
    width = (t1 - t0) / n_bins
    centres = t0 + (np.arange(n_bins) + 0.5) * width
    lo = np.full(n_bins, np.nan)
    hi = np.full(n_bins, np.nan)
    mean = np.full(n_bins, np.nan)
    count = np.zeros(n_bins, dtype=np.int64)
    ok = np.isfinite(t) & np.isfinite(y) & (t >= t0) & (t <= t1)
    if ok.any():
        ts, ys = t[ok], y[ok]
        b = np.minimum(((ts - t0) / width).astype(np.int64), n_bins - 1)
        if np.any(np.diff(b) < 0):
            order = np.argsort(b, kind="stable")
            b, ys = b[order], ys[order]
        starts = np.flatnonzero(np.concatenate([[True], np.diff(b) != 0]))
        which = b[starts]
        n = np.diff(np.concatenate([starts, [b.size]]))
        lo[which] = np.minimum.reduceat(ys, starts)
        hi[which] = np.maximum.reduceat(ys, starts)
        mean[which] = np.add.reduceat(ys, starts) / n
        count[which] = n
    return Bins(centres, lo, hi, mean, count)


def _axes_width_px(ax) -> int:
    try:
        width = ax.get_window_extent().width
    except (AttributeError, RuntimeError):
        width = 0.0
    return int(width) if width and width > 10 else DEFAULT_WIDTH_PX


def plot_envelope(ax, t, y, *, color=None, label: str | None = None, n_bins: int | None = None,
                  lw: float = 0.7, alpha: float = 0.35, zorder: float = 2.0) -> dict:
    """Draw a dense series on ``ax`` as its min/max band per pixel-wide bin with the
    bin mean over it; a series with fewer than :data:`ENVELOPE_MIN_SAMPLES_PER_BIN`
    samples per bin is drawn as a plain line instead.

    Parameters
    ----------
    ax : matplotlib Axes.
    t, y : times (already in the axis unit, e.g. :func:`minutes`) and values.
    color, label, lw, alpha, zorder : the style; an enveloped series is labelled once,
        on its band, ``"<label> (band: min/max per pixel, line: mean)"``; a plain line
        carries ``label`` itself.
    n_bins : number of bins; default the axes' width in pixels.

    Returns
    -------
    dict
        ``mode`` (``"envelope"`` or ``"line"``), ``n_bins`` and the drawn ``bins``
        (:class:`Bins`, None for a line), for tests.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n_bins = int(n_bins) if n_bins else _axes_width_px(ax)
    finite = int(np.count_nonzero(np.isfinite(y) & np.isfinite(t)))
    if finite < ENVELOPE_MIN_SAMPLES_PER_BIN * n_bins:
        (line,) = ax.plot(t, y, color=color, lw=lw, label=label, zorder=zorder)
        return {"mode": "line", "n_bins": n_bins, "bins": None, "color": line.get_color()}
    bins = minmax_bins(t, y, n_bins)
    (line,) = ax.plot(bins.t, bins.mean, color=color, lw=lw, zorder=zorder + 0.1)
    c = line.get_color()
    ax.fill_between(bins.t, bins.lo, bins.hi, color=c, alpha=alpha, lw=0, zorder=zorder,
                    label=f"{label} ({ENVELOPE_LEGEND})" if label else None, step="mid")
    return {"mode": "envelope", "n_bins": n_bins, "bins": bins, "color": c}


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = PLOT_MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """A long series reduced for plotting to the minimum and maximum of each of
    ``max_points / 2`` bins (so spikes stay visible); short series unchanged."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(y) <= max_points:
        return t, y
    k = int(np.ceil(2 * len(y) / max_points))
    n = len(y) // k * k
    yb = y[:n].reshape(-1, k)
    tb = t[:n].reshape(-1, k)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN bins (gaps) stay NaN
        lo, hi = np.nanmin(yb, axis=1), np.nanmax(yb, axis=1)
    tt = np.repeat(tb.mean(axis=1), 2)
    yy = np.column_stack([lo, hi]).ravel()
    return np.concatenate([tt, t[n:]]), np.concatenate([yy, y[n:]])


def figure_style():
    """The rc settings the stages draw their figures under (a context manager).

    ``axes.titley = 1``: every title sits on the top of its axes, where matplotlib's
    automatic placement puts it when no tick labels are on top (none of the stages'
    axes has any), without measuring every axes' decorations at each draw (a tenth of a
    plotting stage). Wrap the creation of a figure and its titles, not only the draw: an
    axes reads the setting when it is made and when a title is set.
    """
    import matplotlib

    return matplotlib.rc_context({"axes.titley": 1.0})


_IN_VIEW_LOCATOR = None


def _in_view_locator_class():
    """The :class:`matplotlib.ticker.Locator` of :func:`lean_ticks` (made once, on first use:
    matplotlib is imported only where a figure is drawn)."""
    global _IN_VIEW_LOCATOR
    if _IN_VIEW_LOCATOR is None:
        import matplotlib.ticker as mticker

        class InViewLocator(mticker.Locator):
            """The locations of another locator that lie inside the axis' view interval.

            A tick outside the view is never drawn, but matplotlib builds a tick object
            (tick lines, grid line, two labels; about 1.2 ms) for every location its
            locator returns, and the default locators return one or two beyond each end.
            With fewer than two locations inside, all are kept (the formatter then reads
            the precision from them as before).
            """

            def __init__(self, base):
                self.base = base

            def set_axis(self, axis):
                super().set_axis(axis)
                self.base.set_axis(axis)

            def __call__(self):
                locs = np.asarray(self.base())
                vmin, vmax = sorted(self.axis.get_view_interval())
                tol = 1e-9 * (vmax - vmin)
                inside = locs[(locs >= vmin - tol) & (locs <= vmax + tol)]
                return inside if inside.size >= 2 else locs

            def tick_values(self, vmin, vmax):
                return self.base.tick_values(vmin, vmax)

            def view_limits(self, vmin, vmax):
                return self.base.view_limits(vmin, vmax)

            def nonsingular(self, v0, v1):
                return self.base.nonsingular(v0, v1)

        _IN_VIEW_LOCATOR = InViewLocator
    return _IN_VIEW_LOCATOR


def lean_ticks(fig) -> None:
    """Give every axis of ``fig`` (child axes too) only the ticks inside its view.

    Wraps each axis' major and minor locator (a :class:`matplotlib.ticker.NullLocator`
    excepted) in one that drops the locations outside the view interval: the same ticks
    are drawn, a fifth fewer tick objects are built (a tenth of a stacked-panel figure's
    drawing). Call it when the axes are final, just before saving: a later
    ``set_*scale`` or ``set_major_locator`` installs a new locator. An axis' "default
    locator" flag is kept, so units and scales treat the axis as before. (A secondary axis
    resets its locators at each draw: it keeps all its ticks.)
    """
    import matplotlib.ticker as mticker

    cls = _in_view_locator_class()
    todo = list(fig.axes)
    while todo:
        ax = todo.pop()
        todo.extend(ax.child_axes)
        for axis in (ax.xaxis, ax.yaxis):
            for which in ("major", "minor"):
                loc = getattr(axis, f"get_{which}_locator")()
                if isinstance(loc, (cls, mticker.NullLocator)):
                    continue                  # a shared axis' ticker, wrapped already
                default = getattr(axis, f"isDefault_{which[:3]}loc")
                getattr(axis, f"set_{which}_locator")(cls(loc))
                setattr(axis, f"isDefault_{which[:3]}loc", default)


def fixed_layout(fig, *, left_in: float = 0.9, right_in: float = 0.25, top_in: float = 0.4,
                 bottom_in: float = 0.55, hspace_in: float = 0.35, wspace_in: float = 0.6) -> None:
    """Place a figure's grid of subplots by fixed margins and gaps, in inches.

    ``Figure.subplots_adjust`` takes the margins as fractions of the figure and the gaps
    as fractions of the mean axes size: with figure width ``W``, ``ncols`` columns and a
    gap ``g`` (inches) between them, the axes width is ``a = (W (right - left) - (ncols -
    1) g) / ncols`` and ``wspace = g / a`` (rows alike with the height). Stating the
    layout in inches keeps the text clear of the axes whatever the figure's size, without
    the layout engine's per-draw measuring of every label.

    Parameters
    ----------
    fig : matplotlib Figure whose axes come from one grid (``plt.subplots``).
    left_in, right_in, top_in, bottom_in : margins, inches (room for the tick labels,
        axis labels, title and a right-hand secondary axis).
    hspace_in, wspace_in : gaps between rows and between columns, inches.
    """
    w_in, h_in = fig.get_size_inches()
    grid = next((ax.get_subplotspec().get_gridspec() for ax in fig.axes if ax.get_subplotspec() is not None), None)
    nrows, ncols = grid.get_geometry() if grid is not None else (1, 1)
    left, right = left_in / w_in, 1.0 - right_in / w_in
    bottom, top = bottom_in / h_in, 1.0 - top_in / h_in
    axes_w = (w_in * (right - left) - (ncols - 1) * wspace_in) / ncols
    axes_h = (h_in * (top - bottom) - (nrows - 1) * hspace_in) / nrows
    if axes_w <= 0 or axes_h <= 0:
        raise ValueError(f"margins and gaps leave no room for the axes in a {w_in:g} x {h_in:g} in figure")
    fig.set_layout_engine(None)
    fig.subplots_adjust(left=left, right=right, bottom=bottom, top=top,
                        wspace=wspace_in / axes_w, hspace=hspace_in / axes_h)


def run_of_folder(folder) -> int | None:
    """The run a flight folder holds (``header.json`` ``run``), or None when unknown."""
    h, _ = _header_of(folder)
    try:
        return int(h["run"]) if h and h.get("run") is not None else None
    except (TypeError, ValueError):
        return None


def truth_of_run(truth, folder):
    """The rows of ``truth.parquet`` (a pandas frame) for the run of the flight folder.

    A simulated tape of several runs has one truth table with a ``run`` column (1, 2, ...),
    each run's ``t_s`` counted from its own start, so the runs overlap in time; the
    folder's run is that of its ``header.json`` (fltst), else the first run. A table
    without the column is returned whole.
    """
    if truth is None or "run" not in truth.columns:
        return truth
    runs = truth["run"].to_numpy()
    want = run_of_folder(folder)
    if want is None or not np.any(runs == want):
        want = int(np.min(runs)) if runs.size else None
    return truth[runs == want] if want is not None else truth


# --------------------------------------------------------------------------- truth, row group by row group
#
# truth.parquet holds the simulator's trajectory at 40 Hz (docs/format.md section 9):
# 144 000 rows an hour, one row group an hour. Read whole it grows with the flight (a
# 24-h table is 3.5 million rows); the readers below go through it one row group at a
# time, only the columns asked for, as arrays, and keep only what a plot draws.


def _frame(columns: dict, names):
    """A DataFrame of ``names`` from arrays (an empty float column for a name missing)."""
    import pandas as pd

    return pd.DataFrame({c: columns.get(c, np.empty(0)) for c in names})


def truth_run_wanted(path, folder) -> int | None:
    """The run :func:`truth_of_run` selects from ``path`` (truth.parquet), or None when
    the table has no ``run`` column (every row is kept).

    The runs present come from each row group's statistics when they give one run
    (minimum = maximum), else from its ``run`` column.
    """
    from tetradcore.io import iter_parquet_row_groups, open_parquet

    runs: set[int] = set()
    unsure = False
    with open_parquet(path, required=("t_s",)) as pf:
        k = pf.schema_arrow.get_field_index("run")
        if k < 0:
            return None
        for i in range(pf.num_row_groups):
            st = pf.metadata.row_group(i).column(k).statistics
            if st is not None and st.has_min_max and st.min == st.max:
                runs.add(int(st.min))
            else:
                unsure = True
    if unsure:                 # a row group of several runs, or no statistics: read the column
        runs = set()
        for table in iter_parquet_row_groups(path, columns=["run"]):
            runs.update(int(v) for v in np.unique(table.column("run").to_numpy()))
    want = run_of_folder(folder)
    if want is None or want not in runs:
        want = min(runs) if runs else None
    return want


def _truth_chunks(path, want, columns, t_min_s, t_max_s, required):
    """:func:`iter_truth_of_run` for a known run ``want`` (None: every row)."""
    from tetradcore.io import iter_parquet_row_groups

    cols = ["t_s", *(c for c in columns if c not in ("t_s", "run"))]
    for table in iter_parquet_row_groups(path, required=("t_s", *required), columns=[*cols, "run"]):
        t = table.column("t_s").to_numpy().astype(float, copy=False)
        keep = np.ones(t.size, bool) if want is None else table.column("run").to_numpy() == want
        if t_min_s is not None:
            keep &= t >= t_min_s
        if t_max_s is not None:
            keep &= t <= t_max_s
        out = {}
        for c in cols:
            if c in table.column_names:
                a = t if c == "t_s" else table.column(c).to_numpy()
                out[c] = a if keep.all() else a[keep]
        yield out


def iter_truth_of_run(path, folder, columns, *, t_min_s: float | None = None, t_max_s: float | None = None,
                      required=()):
    """The rows of ``path`` (truth.parquet) of the folder's run (the run of
    :func:`truth_of_run`) with ``t_min_s <= t_s <= t_max_s``, one row group at a time.

    Parameters
    ----------
    path : truth.parquet.
    folder : the flight folder (its ``header.json`` names the run).
    columns : the columns wanted besides ``t_s`` (those the file lacks are left out).
    t_min_s, t_max_s : the time interval kept (either bound optional).
    required : columns besides ``t_s`` the file must have (a :class:`TetradError` otherwise).

    Yields
    ------
    dict
        Column name -> array (``t_s`` first, float) of one row group's kept rows (possibly none).
    """
    yield from _truth_chunks(path, truth_run_wanted(path, folder), columns, t_min_s, t_max_s, required)


def truth_near_times(path, folder, t_s, columns, *, t_min_s: float | None = None,
                     t_max_s: float | None = None):
    """The rows of the run's truth (:func:`iter_truth_of_run`) that interpolating it at
    the instants ``t_s`` uses: for each column, the finite samples just before and at
    or after each instant, and each row group's first and last, read row group by row
    group (memory: one row group and the rows kept, at most four per instant).

    Linear interpolation of the whole table at ``t_s`` (``np.interp`` after a stable sort
    by time, the first of equal times kept, non-finite samples of a column left out) and
    of the rows returned give the same values: the predecessor of an instant in the
    whole table is the latest of its predecessors in the row groups, each of which is
    kept (its bracket, or its group's last row when the instant lies past the group),
    and likewise the successor; of equal times the first is kept; the whole table's
    first and last finite times are kept, so the span is the same. An angle unwrapped
    over the rows returned differs from the same angle unwrapped over the whole table
    by whole turns only (each kept pair of neighbours is adjacent in both).

    Parameters
    ----------
    path, folder, columns, t_min_s, t_max_s : as for :func:`iter_truth_of_run`.
    t_s : the instants (s; any order; non-finite ones are ignored).

    Returns
    -------
    pandas.DataFrame
        ``t_s`` and the columns present, the kept rows in file order.
    """
    q = np.asarray(t_s, dtype=float)
    q = np.sort(q[np.isfinite(q)])
    kept: list[dict] = []
    names = ["t_s", *(c for c in columns if c not in ("t_s", "run"))]
    for chunk in iter_truth_of_run(path, folder, columns, t_min_s=t_min_s, t_max_s=t_max_s):
        names = list(chunk)
        t = chunk["t_s"]
        mark = np.zeros(t.size, bool)
        for col in names[1:]:
            idx = np.flatnonzero(np.isfinite(t) & np.isfinite(chunk[col].astype(float, copy=False)))
            if idx.size == 0:
                continue
            tt = t[idx]
            if np.any(np.diff(tt) < 0):
                order = np.argsort(tt, kind="stable")
                idx, tt = idx[order], tt[order]
            # instants outside the group's span use its first or last row, kept anyway
            qq = q[np.searchsorted(q, tt[0], side="left"):np.searchsorted(q, tt[-1], side="right")]
            pos = np.searchsorted(tt, qq, side="left")
            near = np.concatenate([pos, pos - 1, [0, tt.size - 1]])
            near = near[(near >= 0) & (near < tt.size)]
            mark[idx[np.searchsorted(tt, tt[near], side="left")]] = True     # the first of equal times
        if mark.any():
            kept.append({c: a[mark] for c, a in chunk.items()})
    return _frame({c: np.concatenate([k[c] for k in kept]) for c in names} if kept else {}, names)


def truth_every(path, folder, columns, n_max: int, *, t_min_s: float | None = None, required=()):
    """Every ``step``-th row of the run's truth from ``t_min_s`` on (:func:`iter_truth_of_run`),
    ``step = max(1, n // n_max)`` with ``n`` the number of such rows: the rows
    ``frame.iloc[::step]`` of the whole selection, read row group by row group (two
    passes: the count, then the rows; memory: one row group and the rows kept).
    ``required`` as for :func:`iter_truth_of_run`.

    Returns
    -------
    pandas.DataFrame
        ``t_s`` and the columns present, about ``n_max`` rows (fewer than ``2 n_max``).
    """
    want = truth_run_wanted(path, folder)
    n = sum(c["t_s"].size for c in _truth_chunks(path, want, [], t_min_s, None, required))
    step = max(1, n // int(n_max))
    kept: list[dict] = []
    start = 0
    names = ["t_s", *(c for c in columns if c not in ("t_s", "run"))]
    for chunk in _truth_chunks(path, want, columns, t_min_s, None, required):
        names = list(chunk)
        size = chunk["t_s"].size
        first = (-start) % step                  # the first global multiple of step in this chunk
        if first < size:
            kept.append({c: a[first::step].copy() for c, a in chunk.items()})   # not a view holding the group
        start += size
    return _frame({c: np.concatenate([k[c] for k in kept]) for c in names} if kept else {}, names)
