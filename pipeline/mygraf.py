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

The residual is computed by the navigator's own code (:func:`parity_residuals`), on
the compensated increments, so that it equals CPU1's for the same frames.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import matplotlib

if not matplotlib.get_backend().lower().startswith(("inline", "nbagg", "widget", "ipympl", "module://")):
    # Agg for the command line; a notebook keeps its inline backend
    matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from navsim.calibration import Calibration
from navsim.compensation import compensate, count_weights_si
from navsim.redundancy import parity_residual, window_sums
from pipeline.args import StageParser
from pipeline.errors import UserError
from pipeline.flightdir import ASUM_COLUMNS, GSUM_COLUMNS, Flight, load_flight, select_time
from pipeline.io import provenance, savefig_atomic, write_parquet
from tapeformat.units import ARCSEC_RAD, DEG_RAD, NAV_FRAME_S

STAGE = "mygraf"

#: Report defaults: detection threshold 8 counts (report p. 12), CPU1's 10-frame window.
DEFAULT_THRESHOLD_COUNTS = 8.0
DEFAULT_WINDOW_FRAMES = 10

#: Axis names of sensors 1-4 (ICD section 4): x, y, z, and the skew (1,1,1)/√3.
SENSOR_AXES = ("x", "y", "z", "skew")


# --------------------------------------------------------------------------- compute


def parity_residuals(gyro_counts: np.ndarray, accel_counts: np.ndarray, dt_s: np.ndarray, cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Gyro and accelerometer parity residual of each frame, counts.

    The one place MYGRAF computes parity, by CPU1's own code: the frame's count
    increments are compensated with :func:`navsim.compensation.compensate` and the
    residual taken with :func:`navsim.redundancy.parity_residual` on the estimated axes,
    then expressed in counts of the count weight, as CPU1 does.

    Parameters
    ----------
    gyro_counts, accel_counts : (n, 4) raw count increments of each frame, sensors 1-4.
    dt_s : (n,) frame durations.
    cal : the header's calibration.

    Returns
    -------
    gpar_counts, apar_counts : (n,) residuals, counts.
    """
    m = compensate(np.concatenate([gyro_counts, accel_counts], axis=1), dt_s, cal)
    wg, wa = count_weights_si(cal)
    return parity_residual(m[:, :4], cal.gaxes) / wg, parity_residual(m[:, 4:], cal.aaxes) / wa


def window_sum(r: np.ndarray, window: int) -> np.ndarray:
    """Sum of the last ``window`` residuals, this frame included, by CPU1's
    :func:`navsim.redundancy.window_sums` over each stretch of frames without a gap;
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


#: Fast-data decimations the ICD allows (FASTDESC).
DECIMATIONS = (1, 2, 4, 5, 8, 10, 20, 40)


def sensor_increments(fast: pd.DataFrame, what: str = "fast.parquet") -> Increments:
    """Frame increments of the raw sums of a FAST table.

    Raises
    ------
    UserError : a raw-sum column is missing or there are fewer than two frames.
    """
    missing = [c for c in (*GSUM_COLUMNS, *ASUM_COLUMNS) if c not in fast.columns]
    if missing:
        raise UserError(f"{what}: missing column {missing[0]!r} (the fast schedule did not record the raw sums)")
    if len(fast) < 2:
        raise UserError(f"{what}: {len(fast)} fast frame(s) in the segment, need at least 2")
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


def compute_parity(inc: Increments, cal: Calibration, window: int, threshold: float, fast: pd.DataFrame | None = None) -> pd.DataFrame:
    """Parity residuals, window sums and alarms of every row (the parity.parquet table).

    With decimated fast data (D > 1) a row's increment spans D navigation frames, so
    its residual is the sum of CPU1's D frame residuals (the parity is linear) and the
    window of ``window`` frames is :func:`window_rows` rows. Rows whose increment spans
    a lost record get NaN residuals (and NaN sums for the windows holding them).
    """
    dt = np.where(inc.valid, inc.dt_s, inc.spacing_s)
    gpar, apar = parity_residuals(np.nan_to_num(inc.gyro_counts), np.nan_to_num(inc.accel_counts), dt, cal)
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


#: Above this many points a time history is drawn as its min/max envelope.
PLOT_MAX_POINTS = 20000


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


def _title(flight: Flight | None, text: str) -> str:
    return f"{flight.name}: {text}" if flight is not None else text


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
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True, constrained_layout=True)
    for i, ax in enumerate(axes):
        y = np.where(inc.valid, counts[:, i], np.nan)
        ax.plot(*envelope(inc.t_s, y), lw=0.5, color=f"C{i}")
        ax.set_ylabel(f"{name} {i + 1} ({SENSOR_AXES[i]}),\ncounts/frame")
        ax.grid(True, lw=0.3)
        sec = ax.secondary_yaxis("right", functions=(lambda c, k=per_count: c * k, lambda v, k=per_count: v / k))
        sec.set_ylabel(unit)
    axes[-1].set_xlabel("navigation time, s")
    axes[0].set_title(_title(flight, f"{name} increments per {inc.spacing_s * 1000:g}-ms frame"))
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
    fig, axes = plt.subplots(n, 1, figsize=(10, 2.2 * n + 1), constrained_layout=True)
    t = par["t_s"].to_numpy()
    for k, (sensor, key) in enumerate((("gyro", "gpar"), ("accelerometer", "apar"))):
        ax_r, ax_s = axes[2 * k], axes[2 * k + 1]
        per = "computed" if decimation == 1 else f"computed, per {decimation} frames"
        ax_r.plot(*envelope(t, par[f"{key}_counts"]), lw=0.6, color="C0", label=per)
        rec = par[f"{key}_rec_counts"].to_numpy(float)
        if np.isfinite(rec).any():
            one = "" if decimation == 1 else f" (one frame in {decimation})"
            ax_r.plot(*envelope(t, rec), lw=0.6, ls="--", color="C1", label=f"recorded {key.upper()}{one}")
        ax_r.set_ylabel(f"{sensor} parity\nresidual, counts")
        ax_r.legend(loc="upper right", fontsize=7)
        ax_s.plot(*envelope(t, par[f"{key}_sum_counts"]), lw=0.7, color="C2", label=f"{window}-frame sum")
        for sgn in (1, -1):
            ax_s.axhline(sgn * threshold, color="r", lw=0.8, ls=":", label="threshold" if sgn > 0 else None)
        ax_s.set_ylabel(f"{sensor} parity\nsum, counts")
        ax_s.legend(loc="upper right", fontsize=7)
        for ax in (ax_r, ax_s):
            ax.set_xlabel("navigation time, s")
            ax.grid(True, lw=0.3)
            ax.set_xlim(t[0], t[-1])
    every = "frame" if decimation == 1 else f"{decimation} frames"
    axes[0].set_title(_title(flight, f"parity residual per {every} and its {window}-frame sum, threshold ±{threshold:g} counts"))
    if extrema:
        ax = axes[-1]
        ts = state["t_s"].to_numpy()
        for col, lab, c in (("gpmax_counts", "GPMAX", "C0"), ("gpmin_counts", "GPMIN", "C0"), ("apmax_counts", "APMAX", "C3"), ("apmin_counts", "APMIN", "C3")):
            if col in state.columns:
                ax.plot(ts, state[col], lw=0.6, color=c, ls="-" if "max" in col else "--", label=lab)
        ax.axvspan(t[0], t[-1], color="0.85", zorder=0, label="segment above")
        ax.set_ylabel("slow-block parity\nsum extrema, counts")
        ax.set_xlabel("navigation time, s (whole flight)")
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=5)
    return fig


# --------------------------------------------------------------------------- command


def build_parser() -> StageParser:
    p = StageParser(STAGE, description="Raw sensor increments and parity residuals from a flight folder's FAST data.")
    p.add_argument("dir", help="flight folder (fast.parquet, header.json; state.parquet optional)")
    p.add_argument("--start", type=float, default=None, help="segment start, s of navigation")
    p.add_argument("--end", type=float, default=None, help="segment end, s of navigation")
    p.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD_COUNTS, help="parity-sum detection threshold, counts (default %(default)s)")
    p.add_argument("--window", type=int, default=DEFAULT_WINDOW_FRAMES, help="parity-sum window, frames (default %(default)s)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.window < 1:
        raise UserError(f"--window must be at least 1 frame (got {args.window})")
    if not args.threshold > 0:
        raise UserError(f"--threshold must be positive (got {args.threshold:g})")
    flight = load_flight(args.dir, need=("fast", "header"), want=("state",), fast_columns=(*GSUM_COLUMNS, *ASUM_COLUMNS))
    fast = select_time(flight.fast, args.start, args.end, what="fast")
    inc = sensor_increments(fast, str(flight.files["fast"]))
    par = compute_parity(inc, flight.calibration, args.window, args.threshold, fast)
    window = window_rows(inc, args.window) * inc.d          # frames actually summed
    if window != args.window:
        print(f"fast data every {inc.d} frames: the parity window is {window} frames ({window // inc.d} rows), not {args.window}")
    out = flight.path
    for kind in ("gyro", "accel"):
        fig = plot_sensors(inc, flight.calibration, kind, flight)
        savefig_atomic(fig, out / "plots" / f"mygraf-{kind}.png", dpi=110)
        plt.close(fig)
    fig = plot_parity(par, args.threshold, window, flight.state, flight, inc.d)
    savefig_atomic(fig, out / "plots" / "mygraf-parity.png", dpi=110)
    plt.close(fig)
    g_hit, a_hit = first_crossing(par["gpar_sum_counts"].to_numpy(), args.threshold), first_crossing(par["apar_sum_counts"].to_numpy(), args.threshold)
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
    prov = provenance(STAGE, argv, inputs, {"start_s": args.start, "end_s": args.end, "threshold_counts": args.threshold, "window_frames": args.window, "window_frames_summed": window, "decimation": inc.d}, quality)
    write_parquet(out / "parity.parquet", par, PARITY_UNITS, prov)
    rho = quality["gpar_lag1_autocorrelation"]
    if rho is not None:
        print(f"gyro parity: per-frame residual rms {np.nanstd(par['gpar_counts']):.2f} counts, "
              f"lag-1 autocorrelation {rho:+.2f}")
    for sensor, hit in (("gyro", g_hit), ("accelerometer", a_hit)):
        if hit is None:
            print(f"{sensor} parity: {window}-frame sum stays within ±{args.threshold:g} counts over {len(par)} rows")
        else:
            print(f"{sensor} parity: {window}-frame sum first exceeds ±{args.threshold:g} counts at frame {par['frame'].iloc[hit]} (t = {par['t_s'].iloc[hit]:.3f} s)")
    return 0
