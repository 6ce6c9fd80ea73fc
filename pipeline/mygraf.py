"""MYGRAF: raw sensor increments and parity residuals from FAST (report Figures 7, 8, 29).

``tetrad mygraf DIR [--start S --end S] [--threshold COUNTS --window FRAMES]``

From the unwrapped raw sums of fast.parquet and the header's calibration:

* the per-frame increments of the four gyros (counts per frame, and deg/s) and the four
  accelerometers (counts per frame, and ft/s²): ``plots/mygraf-gyro.png``,
  ``plots/mygraf-accel.png``;
* the gyro and accelerometer parity residual of every frame and its moving-window sum
  against the ± threshold, the recorded residual (GPAR/APAR) overlaid where it was
  recorded, and the slow blocks' parity-sum extrema (GPMAX ... APMIN) over the whole
  flight: ``plots/mygraf-parity.png``;
* ``parity.parquet``: ``t_s``, ``block``, ``frame``, ``gpar_counts``, ``apar_counts``
  (computed), ``gpar_sum_counts``, ``apar_sum_counts`` (window sums),
  ``gpar_rec_counts``, ``apar_rec_counts`` (recorded, NaN where not recorded),
  ``gyro_alarm``, ``accel_alarm`` (|sum| > threshold).

The residual is computed by the navigator's own code (:func:`tetradcore.assembly.parity.frame_parity_counts`), on
the compensated increments, so that it equals CPU1's for the same frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.flightdir import ASUM_COLUMNS, GSUM_COLUMNS, Flight, load_flight, select_time
from pipeline.increments import SENSOR_AXES, Increments, sensor_increments, window_rows
from pipeline.options import MYGRAF_THRESHOLD_COUNTS, MYGRAF_WINDOW_FRAMES
from pipeline.plotting import TIME_LABEL, figure_style, fixed_layout, flight_title, lean_ticks, minutes, plot_envelope
from pipeline.results import StageResult
from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.parity import frame_parity_counts
from tetradcore.assembly.redundancy import window_sums
from tetradcore.errors import TetradError
from tetradcore.io import provenance, savefig_atomic, write_parquet
from tetradcore.units import ARCSEC_RAD, DEG_RAD

STAGE = "mygraf"

#: Report defaults: detection threshold 8 counts (report p. 12), CPU1's 10-frame window.
DEFAULT_THRESHOLD_COUNTS = MYGRAF_THRESHOLD_COUNTS
DEFAULT_WINDOW_FRAMES = MYGRAF_WINDOW_FRAMES



# --------------------------------------------------------------------------- compute


def window_sum(r: np.ndarray, window: int) -> np.ndarray:
    """Sum of the last ``window`` residuals, this frame included, by CPU1's
    :func:`tetradcore.assembly.redundancy.window_sums` over each stretch of frames without a gap;
    NaN for the first ``window − 1`` frames of each stretch (CPU1's partial sums at the
    start of its run are not reproducible from a segment)."""
    r = np.asarray(r, dtype=float)
    out = np.full(len(r), np.nan)
    ok = np.isfinite(r)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    for start, stop in zip(edges[::2], edges[1::2]):
        if stop - start >= window:
            s = window_sums(r[start:stop], window)
            out[start + window - 1 : stop] = s[window - 1 :]
    return out


def lag1_autocorrelation(r: np.ndarray) -> float | None:
    """Lag-1 autocorrelation of a residual series over its consecutive finite pairs.

    ``Σ (r_k − r̄)(r_{k+1} − r̄) / Σ (r_k − r̄)²`` with r̄ the mean of the finite values;
    None with fewer than three pairs.  −½ for a residual made of independent reading
    errors differenced frame to frame (quantisation, readout-time jitter), near −1 for an
    alias near 20 Hz (dither-stripping residual), > 0 for a slowly varying residual.
    """
    x = np.asarray(r, float)
    ok = np.isfinite(x)
    if ok.sum() < 4:
        return None
    d = x - np.mean(x[ok])
    pair = ok[:-1] & ok[1:]
    if pair.sum() < 3:
        return None
    den = float(np.sum(d[ok] ** 2))
    return float(np.sum(d[:-1][pair] * d[1:][pair]) / den) if den > 0 else None


def first_crossing(sums: np.ndarray, threshold: float) -> int | None:
    """Index of the first row whose |window sum| exceeds the threshold, or None."""
    hit = np.flatnonzero(np.abs(np.nan_to_num(sums)) > threshold)
    return int(hit[0]) if len(hit) else None


def compute_parity(inc: Increments, cal: Calibration, window: int, threshold: float, fast: pd.DataFrame | None = None) -> pd.DataFrame:
    """Parity residuals, window sums and alarms of every row (the parity.parquet table).

    With decimated fast data (D > 1) a row's increment spans D navigation frames, so
    its residual is the sum of CPU1's D frame residuals (the parity is linear) and the
    window of ``window`` frames is :func:`window_rows` rows. Rows whose increment spans
    a lost record get NaN residuals (and NaN sums for the windows holding them).
    """
    dt = np.where(inc.valid, inc.dt_s, inc.spacing_s)
    gpar, apar = frame_parity_counts(np.nan_to_num(inc.gyro_counts), np.nan_to_num(inc.accel_counts), dt, cal)
    gpar = np.where(inc.valid, gpar, np.nan)
    apar = np.where(inc.valid, apar, np.nan)
    rows = window_rows(inc, window)
    gsum, asum = window_sum(gpar, rows), window_sum(apar, rows)
    n = len(inc.t_s)
    rec = {}
    for name in ("gpar", "apar"):
        col = f"{name}_counts"
        rec[name] = fast[col].to_numpy(float) if fast is not None and col in fast.columns else np.full(n, np.nan)
    return pd.DataFrame(
        {
            "t_s": inc.t_s,
            "block": inc.block,
            "frame": inc.frame,
            "gpar_counts": gpar,
            "apar_counts": apar,
            "gpar_sum_counts": gsum,
            "apar_sum_counts": asum,
            "gpar_rec_counts": rec["gpar"],
            "apar_rec_counts": rec["apar"],
            "gyro_alarm": np.abs(np.nan_to_num(gsum)) > threshold,
            "accel_alarm": np.abs(np.nan_to_num(asum)) > threshold,
        }
    )


PARITY_UNITS = {
    "t_s": "s",
    "block": "1",
    "frame": "1",
    "gpar_counts": "count",
    "apar_counts": "count",
    "gpar_sum_counts": "count",
    "apar_sum_counts": "count",
    "gpar_rec_counts": "count",
    "apar_rec_counts": "count",
    "gyro_alarm": "bool",
    "accel_alarm": "bool",
}


# --------------------------------------------------------------------------- plots


def _title(flight: Flight | None, text: str) -> str:
    """The plot's title: the flight and date (:func:`pipeline.plotting.flight_title`), then ``text``."""
    return flight_title(flight, text)


def plot_sensors(inc: Increments, cal: Calibration, kind: str = "gyro", flight: Flight | None = None):
    """Four panels, one per sensor of ``kind`` (``gyro`` or ``accel``): counts per frame
    on the left axis, deg/s (gyros) or ft/s² (accelerometers) on the right.

    Returns the matplotlib Figure.
    """
    if kind not in ("gyro", "accel"):
        raise ValueError(f"kind must be 'gyro' or 'accel', not {kind!r}")
    counts = inc.gyro_counts if kind == "gyro" else inc.accel_counts
    if kind == "gyro":
        per_count = cal.gweight_arcsec * ARCSEC_RAD / DEG_RAD / inc.spacing_s   # deg/s per count/frame
        unit, name = "deg/s", "gyro"
    else:
        per_count = cal.aweight_ftps / inc.spacing_s                             # ft/s² per count/frame
        unit, name = "ft/s²", "accelerometer"
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    fixed_layout(fig, left_in=0.95, right_in=0.9, top_in=0.3, bottom_in=0.5, hspace_in=0.15)
    for i, ax in enumerate(axes):
        y = np.where(inc.valid, counts[:, i], np.nan)
        plot_envelope(ax, minutes(inc.t_s), y, color=f"C{i}", lw=0.6)
        ax.set_ylabel(f"{name} {i + 1} ({SENSOR_AXES[i]}),\ncounts/frame")
        ax.grid(True, lw=0.3)
        sec = ax.secondary_yaxis("right", functions=(lambda c, k=per_count: c * k, lambda v, k=per_count: v / k))
        sec.set_ylabel(unit)
    axes[-1].set_xlabel(TIME_LABEL)
    axes[0].set_title(_title(flight, f"{name} increments per {inc.spacing_s * 1000:g}-ms frame"))
    lean_ticks(fig)
    return fig


def plot_parity(par: pd.DataFrame, threshold: float, window: int, state: pd.DataFrame | None = None, flight: Flight | None = None, decimation: int = 1):
    """Parity panels (Figures 7 and 8): gyro residual, gyro window sum, accelerometer
    residual, accelerometer window sum, each with the recorded values where present and
    the ± threshold on the sums; and, when STATE is given, the slow blocks' parity-sum
    extrema over the whole flight. ``window`` is the window summed, in frames;
    ``decimation`` the frames per row (D > 1: each computed residual spans D frames
    while a recorded GPAR/APAR is one frame's).

    Returns the matplotlib Figure.
    """
    extrema = state is not None and any(c in state.columns for c in ("gpmax_counts", "apmax_counts"))
    n = 5 if extrema else 4
    fig, axes = plt.subplots(n, 1, figsize=(10, 2.2 * n + 1))
    fixed_layout(fig, left_in=0.95, right_in=0.3, top_in=0.3, bottom_in=0.5, hspace_in=0.6)
    t = minutes(par["t_s"].to_numpy())
    for k, (sensor, key) in enumerate((("gyro", "gpar"), ("accelerometer", "apar"))):
        ax_r, ax_s = axes[2 * k], axes[2 * k + 1]
        per = "computed" if decimation == 1 else f"computed, per {decimation} frames"
        plot_envelope(ax_r, t, par[f"{key}_counts"], lw=0.6, color="C0", label=per)
        rec = par[f"{key}_rec_counts"].to_numpy(float)
        if np.isfinite(rec).any():
            one = "" if decimation == 1 else f" (one frame in {decimation})"
            plot_envelope(ax_r, t, rec, lw=0.6, color="C1", alpha=0.25, zorder=3, label=f"recorded {key.upper()}{one}")
        ax_r.set_ylabel(f"{sensor} parity\nresidual, counts")
        ax_r.legend(loc="upper right", fontsize=7)
        plot_envelope(ax_s, t, par[f"{key}_sum_counts"], lw=0.7, color="C2", label=f"{window}-frame sum")
        for sgn in (1, -1):
            ax_s.axhline(sgn * threshold, color="r", lw=0.8, ls=":", label="threshold" if sgn > 0 else None)
        ax_s.set_ylabel(f"{sensor} parity\nsum, counts")
        ax_s.legend(loc="upper right", fontsize=7)
        for ax in (ax_r, ax_s):
            ax.set_xlabel(TIME_LABEL)
            ax.grid(True, lw=0.3)
            ax.set_xlim(t[0], t[-1])
    every = "frame" if decimation == 1 else f"{decimation} frames"
    axes[0].set_title(_title(flight, f"parity residual per {every} and its {window}-frame sum, threshold ±{threshold:g} counts"))
    if extrema:
        ax = axes[-1]
        ts = minutes(state["t_s"].to_numpy())
        for col, lab, c in (("gpmax_counts", "GPMAX", "C0"), ("gpmin_counts", "GPMIN", "C0"), ("apmax_counts", "APMAX", "C3"), ("apmin_counts", "APMIN", "C3")):
            if col in state.columns:
                ax.plot(ts, state[col], lw=0.6, color=c, ls="-" if "max" in col else "--", label=lab)
        ax.axvspan(t[0], t[-1], color="0.85", zorder=0, label="segment above")
        ax.set_ylabel("slow-block parity\nsum extrema, counts")
        ax.set_xlabel(f"{TIME_LABEL} (whole flight)")
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=5)
    lean_ticks(fig)
    return fig


# --------------------------------------------------------------------------- command


@dataclass
class MygrafResult(StageResult):
    """What ``tetrad mygraf`` computed, wrote and printed.

    Attributes
    ----------
    parity : the parity.parquet table.
    window_frames_summed : frames in each window sum (a whole number of rows of D frames).
    decimation : D, navigation frames per fast row.
    quality : the counts recorded in parity.parquet's provenance (frames, gaps, first
        threshold crossings, largest residuals).
    stdout, stderr : the text the command prints on each stream.
    paths : files written, by name (``parity``, ``gyro``, ``accel``, ``parity_plot``).
    exit_code : 0.
    """

    parity: pd.DataFrame
    window_frames_summed: int
    decimation: int
    quality: dict


def run(
    folder,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    threshold_counts: float = DEFAULT_THRESHOLD_COUNTS,
    window_frames: int = DEFAULT_WINDOW_FRAMES,
    argv: list[str] | None = None,
) -> MygrafResult:
    """Increments and parity of a flight folder's FAST segment: three plots and parity.parquet.

    Parameters
    ----------
    folder : the flight folder (fast.parquet, header.json; state.parquet optional).
    start_s, end_s : the segment, s of navigation (``--start``, ``--end``; None: all).
    threshold_counts : parity-sum detection threshold, counts (``--threshold``).
    window_frames : parity-sum window, frames (``--window``).
    argv : the command line, recorded in parity.parquet's provenance.

    Returns
    -------
    MygrafResult

    Raises
    ------
    TetradError : no such folder or file, bad options, or an empty segment.
    """
    if window_frames < 1:
        raise TetradError(f"--window must be at least 1 frame (got {window_frames})")
    if not threshold_counts > 0:
        raise TetradError(f"--threshold must be positive (got {threshold_counts:g})")
    flight = load_flight(folder, need=("fast", "header"), want=("state",), fast_columns=(*GSUM_COLUMNS, *ASUM_COLUMNS))
    fast = select_time(flight.fast, start_s, end_s, what="fast")
    inc = sensor_increments(fast, str(flight.files["fast"]))
    par = compute_parity(inc, flight.calibration, window_frames, threshold_counts, fast)
    window = window_rows(inc, window_frames) * inc.d          # frames actually summed
    lines = []
    if window != window_frames:
        lines.append(f"fast data every {inc.d} frames: the parity window is {window} frames "
                     f"({window // inc.d} rows), not {window_frames}")
    out = flight.path
    paths = {}
    for kind in ("gyro", "accel"):
        with figure_style():
            fig = plot_sensors(inc, flight.calibration, kind, flight)
        paths[kind] = out / "plots" / f"mygraf-{kind}.png"
        savefig_atomic(fig, paths[kind], dpi=110)
        plt.close(fig)
    with figure_style():
        fig = plot_parity(par, threshold_counts, window, flight.state, flight, inc.d)
    paths["parity_plot"] = out / "plots" / "mygraf-parity.png"
    savefig_atomic(fig, paths["parity_plot"], dpi=110)
    plt.close(fig)
    g_hit = first_crossing(par["gpar_sum_counts"].to_numpy(), threshold_counts)
    a_hit = first_crossing(par["apar_sum_counts"].to_numpy(), threshold_counts)
    quality = {
        "frames": len(par),
        "frames_across_gaps": int((~inc.valid[1:]).sum()),
        "gyro_first_crossing_frame": None if g_hit is None else int(par["frame"].iloc[g_hit]),
        "accel_first_crossing_frame": None if a_hit is None else int(par["frame"].iloc[a_hit]),
        "gpar_abs_max_counts": float(np.nanmax(np.abs(par["gpar_counts"]))) if np.isfinite(par["gpar_counts"]).any() else None,
        "apar_abs_max_counts": float(np.nanmax(np.abs(par["apar_counts"]))) if np.isfinite(par["apar_counts"]).any() else None,
        "gpar_lag1_autocorrelation": lag1_autocorrelation(par["gpar_counts"].to_numpy()),
    }
    inputs = {k: flight.files[k] for k in ("fast", "header", "state") if k in flight.files}
    params = {"start_s": start_s, "end_s": end_s, "threshold_counts": threshold_counts, "window_frames": window_frames,
              "window_frames_summed": window, "decimation": inc.d}
    paths["parity"] = out / "parity.parquet"
    write_parquet(paths["parity"], par, PARITY_UNITS, provenance(STAGE, argv, inputs, params, quality))
    rho = quality["gpar_lag1_autocorrelation"]
    if rho is not None:
        lines.append(f"gyro parity: per-frame residual rms {np.nanstd(par['gpar_counts']):.2f} counts, "
                     f"lag-1 autocorrelation {rho:+.2f}")
    for sensor, hit in (("gyro", g_hit), ("accelerometer", a_hit)):
        if hit is None:
            lines.append(f"{sensor} parity: {window}-frame sum stays within ±{threshold_counts:g} counts "
                         f"over {len(par)} rows")
        else:
            lines.append(f"{sensor} parity: {window}-frame sum first exceeds ±{threshold_counts:g} counts at "
                         f"frame {par['frame'].iloc[hit]} (t = {par['t_s'].iloc[hit]:.3f} s)")
    return MygrafResult(parity=par, window_frames_summed=window, decimation=inc.d, quality=quality,
                        stdout="".join(line + "\n" for line in lines), paths=paths)
