"""FOOREA: power spectrum (report Figure 30) and Allan deviation of FAST channels.

``tetrad foorea DIR [--channel NAME] [--start S --end S] [--resolution HZ] [--allan]``

Spectrum: the segment's time history and its Welch power spectral density (window and
resolution stated on the plot), log scale, with the dominant peaks found and labelled
with frequency, power and, when the header's aircraft is a helicopter, the rotor
harmonic each matches (:mod:`pipeline.spectra`). Writes ``plots/foorea-<channel>.png``
and ``foorea-<channel>.csv`` (the peaks), both named by the channel, so that the spectra
of several channels sit side by side.

Channels: ``gyro1`` ... ``gyro4`` (deg/s, from the raw sums and the header's count
weight and calibration), ``accel1`` ... ``accel4`` (ft/s²), the aliases
``roll-gyro``/``pitch-gyro``/``yaw-gyro``/``skew-gyro`` for gyros 1-4, or any numeric
fast.parquet column by name (``q_deg_s``, ``gpar_counts``, ...). Default: the pitch
gyro (gyro 2, along the Tetrad y axis).

``--allan``: overlapping Allan deviation of each gyro over the (static) segment, with
angle random walk, bias instability and quantization read off and their slope lines
drawn; ``plots/foorea-allan.png`` and ``foorea-allan.csv``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline import spectra
from pipeline.flightdir import ASUM_COLUMNS, GSUM_COLUMNS, Flight, load_flight, select_time
from pipeline.increments import SENSOR_AXES, sensor_increments
from pipeline.options import FOOREA_CHANNEL, FOOREA_RESOLUTION_HZ
from pipeline.plotting import TIME_LABEL, figure_style, fixed_layout, flight_title, lean_ticks, minutes, plot_envelope
from pipeline.results import StageResult
from tetradcore.assembly.calibration import Calibration
from tetradcore.errors import TetradError
from tetradcore.io import atomic_write_text, savefig_atomic
from tetradcore.units import ARCSEC_RAD, DEG_PER_HR_RAD_PER_S, DEG_RAD

STAGE = "foorea"

ALIASES = {"roll-gyro": "gyro1", "pitch-gyro": "gyro2", "yaw-gyro": "gyro3", "skew-gyro": "gyro4"}
DEFAULT_CHANNEL = FOOREA_CHANNEL
DEFAULT_RESOLUTION_HZ = FOOREA_RESOLUTION_HZ
_GYRO_ROLE = ("roll", "pitch", "yaw", "skew")


def channel_series(fast: pd.DataFrame, cal: Calibration, name: str, what: str = "fast.parquet") -> tuple[np.ndarray, np.ndarray, str, str]:
    """One channel of a FAST segment as an evenly spaced series.

    Returns
    -------
    t_s, values, unit, label : the frame times (the first frame has no increment and is
        dropped for sensor channels), the values (NaN across lost records), the unit
        and a readable label.

    Raises
    ------
    TetradError : unknown channel, or its raw sums are not in the file.
    """
    key = ALIASES.get(name, name)
    if key[:-1] in ("gyro", "accel") and key[-1:] in "1234" and len(key) in (5, 6):
        i = int(key[-1]) - 1
        cols = GSUM_COLUMNS if key.startswith("gyro") else ASUM_COLUMNS
        if cols[i] not in fast.columns:
            raise TetradError(f"{what}: channel {name!r} needs column {cols[i]!r}, which the fast schedule did not record")
        inc = sensor_increments(fast, what)
        ok = uniform_rows(inc)
        dt = np.where(ok, inc.dt_s, np.nan)
        if key.startswith("gyro"):
            ang_rad = inc.gyro_counts[:, i] * cal.gweight_arcsec * ARCSEC_RAD * (1 + cal.gsf[i])
            rate = ang_rad / dt - cal.gbias_deg_per_hr[i] * DEG_PER_HR_RAD_PER_S
            values, unit = rate / DEG_RAD, "deg/s"
            label = f"gyro {i + 1} ({_GYRO_ROLE[i]}, {SENSOR_AXES[i]} axis)"
        else:
            values = inc.accel_counts[:, i] * cal.aweight_ftps * (1 + cal.asf[i]) / dt - cal.abias_ftps2[i]
            unit, label = "ft/s²", f"accelerometer {i + 1} ({SENSOR_AXES[i]} axis)"
        return inc.t_s[1:], values[1:], unit, label
    if key not in fast.columns or key in ("t_s", "block"):
        known = ["gyro1..gyro4", "accel1..accel4", *ALIASES] + [c for c in fast.columns if c not in ("t_s", "block") and not c.startswith(("gsum", "asum"))]
        raise TetradError(f"{what}: unknown channel {name!r}; choose one of {', '.join(known)}")
    col = key
    unit = col.rsplit("_", 1)[-1].replace("deg_s", "deg/s") if "_" in col else "1"
    unit = {"s": "deg/s", "g": "g", "deg": "deg", "mps": "m/s", "counts": "count"}.get(unit, unit)
    return fast["t_s"].to_numpy(float), fast[col].to_numpy(float), unit, col


def uniform_rows(inc) -> np.ndarray:
    """Rows whose increment is one fast frame at the segment's dominant rate: not across
    a lost record, and not in a part of the run recorded at another decimation."""
    return inc.valid & (inc.decimation == inc.d)


def longest_stretch(ok: np.ndarray) -> tuple[int, int]:
    """First and last index of the longest run of True in ``ok``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(ok, np.int8), [0]])))
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k] - 1)


def count_gaps(bad: np.ndarray) -> int:
    """Number of runs of True in ``bad``."""
    b = np.asarray(bad, np.int8)
    return int(np.sum(np.diff(np.concatenate([[0], b])) == 1))


def clean_segment(fast: pd.DataFrame) -> tuple[float, float]:
    """``(start_s, end_s)`` of the longest stretch of a FAST table without a lost record."""
    inc = sensor_increments(fast)
    ok = uniform_rows(inc)
    ok[0] = True
    # a row after a gap starts a new stretch: its own increment is the invalid one
    i0, i1 = longest_stretch(ok)
    return float(inc.t_s[i0]), float(inc.t_s[i1])


def fast_rate_hz(t_s: np.ndarray) -> float:
    """The sampling rate of a FAST series: 1 / the median frame spacing."""
    if len(t_s) < 2:
        raise TetradError(f"segment holds {len(t_s)} frame(s); a spectrum needs many")
    return 1.0 / float(np.median(np.diff(t_s)))


# --------------------------------------------------------------------------- plots


LABEL_CLEAR_FRACTION = 0.12         #: peaks closer than this fraction of the frequency axis: labels stacked
LABEL_STEP_POINTS = 22              #: vertical step of stacked labels, points (a two-line label is ~17)


def _make_room_for_labels(fig, ax) -> None:
    """Raise the top of a log axis until its (stacked) labels end inside it.

    The figure's layout is fixed (:func:`pipeline.plotting.fixed_layout`), so the labels'
    extents are measured with the canvas's renderer without drawing the figure (an
    annotation's ``get_window_extent`` places it first).
    """
    for _ in range(4):
        r = fig.canvas.get_renderer()
        box = ax.get_window_extent(r)
        over = max(a.get_window_extent(r).y1 for a in ax.texts) - box.y1 + 12.0
        if over <= 0:
            return
        lo, hi = ax.get_ylim()
        decades_per_px = (np.log10(hi) - np.log10(lo)) / max(box.height, 1.0)
        ax.set_ylim(lo, hi * 10 ** (1.3 * over * decades_per_px))


def _room_on_the_right(fig, ax, layout: dict, clear_in: float = 0.1) -> None:
    """Widen the right margin of a fixed layout until the peak labels of ``ax`` (which
    run to the right of their peaks) end ``clear_in`` inside the figure."""
    if not ax.texts:
        return
    right_in = layout["right_in"]
    for _ in range(6):                     # a label moves left with its axes' right edge: repeat
        r = fig.canvas.get_renderer()
        right_px = max(a.get_window_extent(r).x1 for a in ax.texts)
        over_in = (right_px - fig.bbox.width) / fig.dpi + clear_in
        if over_in <= 0.01:
            return
        right_in += over_in
        fixed_layout(fig, **{**layout, "right_in": right_in})


def plot_spectrum(t_s, values, psd: spectra.Psd, peaks: pd.DataFrame, unit: str, label: str, flight: Flight | None = None):
    """Figure 30: time history (top) and PSD on a log scale with labelled peaks (bottom)."""
    fig, (ax_t, ax_f) = plt.subplots(2, 1, figsize=(10, 8))
    layout = {"left_in": 1.0, "right_in": 0.3, "top_in": 0.35, "bottom_in": 0.55, "hspace_in": 0.9}
    fixed_layout(fig, **layout)
    plot_envelope(ax_t, minutes(t_s), values, lw=0.6)
    ax_t.set_xlabel(TIME_LABEL)
    ax_t.set_ylabel(f"{label},\n{unit}")
    ax_t.grid(True, lw=0.3)
    ax_t.set_title(flight_title(flight, f"FOOREA {label}, {t_s[0] / 60:.2f} to {t_s[-1] / 60:.2f} min "
                                        f"({t_s[-1] - t_s[0]:.1f} s)"))
    ax_f.semilogy(psd.freq_hz, psd.psd, lw=0.7)
    # labels of peaks closer than LABEL_CLEAR_FRACTION of the axis are stacked above the
    # cluster's highest peak, LABEL_STEP_DECADES apart, instead of printed over each other
    # (0.67 and 0.86 Hz on a 20-Hz axis)
    clear_hz = LABEL_CLEAR_FRACTION * psd.fs_hz / 2
    place, last_hz, level, top = {}, -np.inf, 0, 0.0
    for k, row in peaks.sort_values("freq_hz").iterrows():
        if row.freq_hz - last_hz < clear_hz:
            level, top = level + 1, max(top, row.power)
        else:
            level, top = 0, row.power
        last_hz = row.freq_hz
        place[k] = (level, top)
    for k, row in peaks.iterrows():              # largest peak first, as listed
        level, top = place[k]
        text = f"{row.freq_hz:.2f} Hz" + (f" {row.label}" if row.label else "") + f"\n{row.power:.3g}"
        ax_f.plot(row.freq_hz, row.power, "v", color="r", ms=5)
        if level == 0:
            ax_f.annotate(text, (row.freq_hz, row.power), textcoords="offset points", xytext=(4, 6), fontsize=7)
        else:
            from matplotlib.text import OffsetFrom

            ax_f.annotate(text, (row.freq_hz, row.power), xytext=(4, 6 + LABEL_STEP_POINTS * level),
                          textcoords=OffsetFrom(ax_f.transData, (row.freq_hz, top), unit="points"),
                          fontsize=7, arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "0.5"})
    ax_f.set_xlabel("frequency, Hz")
    ax_f.set_ylabel(f"power spectral density,\n({unit})²/Hz")
    ax_f.set_xlim(0, psd.fs_hz / 2)
    ax_f.set_ylim(top=float(np.max(psd.psd)) * 30)   # room for the labels
    _room_on_the_right(fig, ax_f, layout)
    if any(lv for lv, _ in place.values()):
        _make_room_for_labels(fig, ax_f)
    ax_f.grid(True, which="both", lw=0.3)
    ax_f.set_title(psd.describe(), fontsize=8)
    lean_ticks(fig)
    return fig


def plot_allan(results: list[dict], flight: Flight | None = None):
    """Allan deviation of each gyro, deg/hr against averaging time, with the read-off
    slope lines (quantization −1, angle random walk −1/2, bias instability 0)."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 8), sharex=True, sharey=True)
    fixed_layout(fig, left_in=0.8, right_in=0.2, top_in=0.65, bottom_in=0.55, hspace_in=0.6, wspace_in=0.45)
    for ax, res in zip(axes.flat, results):
        tau, adev = res["tau_s"], res["adev_deg_s"] * 3600
        ax.loglog(tau, adev, "o-", ms=3, lw=1, label="overlapping Allan deviation")
        ro = res["readoff"]
        for (name, line), style in zip(ro.terms(tau).items(), (":", "--", "-.")):
            ax.loglog(tau, line * 3600, style, lw=0.9, label=name)
        ax.set_title(
            f"{res['label']}: ARW {res['arw_deg_per_sqrt_hr']:.4f} deg/√hr, "
            f"BI {'≤ ' if ro.b_is_bound else ''}{res['bias_instability_deg_per_hr']:.4f} deg/hr, "
            f"Q {res['quantization_arcsec']:.3f} arcsec",
            fontsize=8,
        )
        ax.grid(True, which="both", lw=0.3)
        ax.set_xlabel("averaging time τ, s")
        ax.set_ylabel("Allan deviation, deg/hr")
        ax.set_ylim(max(adev.min() / 5, 1e-5), adev.max() * 3)
    axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(flight_title(flight, "FOOREA gyro Allan deviation"))
    lean_ticks(fig)
    return fig


# --------------------------------------------------------------------------- compute


def allan_of_gyros(fast: pd.DataFrame, cal: Calibration, what: str = "fast.parquet") -> list[dict]:
    """Allan deviation and read-off of each gyro over a FAST segment without gaps."""
    inc = sensor_increments(fast, what)
    ok = uniform_rows(inc)[1:]
    if not ok.all():
        raise TetradError(f"{what}: the segment holds {count_gaps(~ok)} lost-record gap(s) or change(s) of fast rate; choose a static segment without them")
    fs = 1.0 / inc.spacing_s
    record_s = inc.spacing_s * (len(inc.t_s) - 1)
    out = []
    for i in range(4):
        counts = fast[GSUM_COLUMNS[i]].to_numpy(np.int64)
        weight_deg = cal.gweight_arcsec * (1 + cal.gsf[i]) / 3600.0
        angle_deg = (counts - counts[0]) * weight_deg
        tau, adev = spectra.allan_deviation(angle_deg, fs)
        ro = spectra.allan_readoff(tau, adev, record_s, quantum=weight_deg)
        out.append(
            {
                "gyro": i + 1,
                "label": f"gyro {i + 1} ({SENSOR_AXES[i]})",
                "tau_s": tau,
                "adev_deg_s": adev,
                "readoff": ro,
                "arw_deg_per_sqrt_hr": ro.n * 60.0,
                "bias_instability_deg_per_hr": ro.b * 3600.0,
                "bias_instability_tau_s": ro.tau_b_s,
                "bias_instability_is_bound": ro.b_is_bound,
                "quantization_arcsec": ro.q * 3600.0,
                "record_s": record_s,
            }
        )
    return out


def spectrum_of(fast: pd.DataFrame, cal: Calibration, channel: str, aircraft: str, resolution_hz: float, n_peaks: int, fmin_hz: float | None, what: str = "fast.parquet"):
    """The channel's series, PSD and labelled peaks: ``(t_s, values, unit, label, psd, peaks)``."""
    t, x, unit, label = channel_series(fast, cal, channel, what)
    fs = fast_rate_hz(t)
    bad = ~np.isfinite(x)
    if bad.any():
        i0, i1 = longest_stretch(~bad)
        raise TetradError(
            f"{what}: the segment of channel {channel!r} holds {count_gaps(bad)} lost-record gap(s) or change(s) of fast rate; "
            f"the longest stretch without one is --start {t[i0]:.3f} --end {t[i1]:.3f} ({t[i1] - t[i0]:.1f} s)"
        )
    psd = spectra.welch_psd(x, fs, resolution_hz, what=f"{what}: segment of channel {channel!r}")
    peaks = spectra.find_spectral_peaks(psd, n_peaks=n_peaks, fmin_hz=fmin_hz, rotor=spectra.rotor_for(aircraft))
    return t, x, unit, label, psd, peaks


# --------------------------------------------------------------------------- command


@dataclass
class FooreaResult(StageResult):
    """What ``tetrad foorea`` computed, wrote and printed.

    Attributes
    ----------
    channel : the channel analysed, as asked for.
    label, unit : its readable name and unit.
    segment_s : (first, last) time of the series analysed.
    spectrum : the one-line description of the PSD (window, segments, resolution).
    peaks : the foorea-<channel>.csv table (rank, frequency, power, SNR, harmonic label, ...).
    allan : with ``allan=True``, each gyro's Allan deviation and read-off; else empty.
    stdout, stderr : the text the command prints on each stream.
    paths : files written, by name (``plot``, ``peaks``; ``allan_plot``, ``allan`` with ``allan=True``).
    exit_code : 0.
    """

    channel: str
    label: str
    unit: str
    segment_s: tuple[float, float]
    spectrum: str
    peaks: pd.DataFrame
    allan: list[dict] = field(default_factory=list)


def run(
    folder,
    *,
    channel: str = DEFAULT_CHANNEL,
    start_s: float | None = None,
    end_s: float | None = None,
    resolution_hz: float = DEFAULT_RESOLUTION_HZ,
    peaks: int = 6,
    fmin_hz: float | None = None,
    allan: bool = False,
    argv: list[str] | None = None,
) -> FooreaResult:
    """Power spectrum (and Allan deviation) of one channel of a flight folder's FAST data.

    Parameters
    ----------
    folder : the flight folder (fast.parquet, header.json).
    channel : gyro1-4, accel1-4, roll/pitch/yaw/skew-gyro or a fast column (``--channel``).
    start_s, end_s : the segment, s of navigation (``--start``, ``--end``); without
        either, all the fast data or its longest stretch without a gap.
    resolution_hz : frequency resolution, Hz (``--resolution``).
    peaks : number of peaks to find and label (``--peaks``).
    fmin_hz : ignore peaks below this frequency, Hz (``--fmin``; None: two bins).
    allan : also the Allan deviation of each gyro over the segment (``--allan``).
    argv : the command line, for the record (the outputs carry no provenance).

    Returns
    -------
    FooreaResult

    Raises
    ------
    TetradError : no such folder or file, an unknown channel, or an unusable segment.
    """
    del argv                                  # the csv and png outputs hold no provenance record
    if peaks < 1:
        raise TetradError(f"--peaks must be at least 1 (got {peaks})")
    if not (math.isfinite(resolution_hz) and resolution_hz > 0):
        raise TetradError(f"--resolution must be a positive number of Hz (got {resolution_hz:g})")
    if fmin_hz is not None and not (math.isfinite(fmin_hz) and fmin_hz >= 0):
        raise TetradError(f"--fmin must be a non-negative number of Hz (got {fmin_hz:g})")
    flight = load_flight(folder, need=("fast", "header"), want=())
    fast = select_time(flight.fast, start_s, end_s, what="fast")
    what = str(flight.files["fast"])
    lines = []
    if start_s is None and end_s is None:
        fast, note = _default_segment(fast, flight.calibration, channel, what)
        lines += [note] if note else []
    t, x, unit, label, psd, found = spectrum_of(fast, flight.calibration, channel, flight.aircraft, resolution_hz,
                                                peaks, fmin_hz, what)
    with figure_style():
        fig = plot_spectrum(t, x, psd, found, unit, label, flight)
    safe = channel.replace("/", "_")
    paths = {"plot": flight.path / "plots" / f"foorea-{safe}.png", "peaks": flight.path / f"foorea-{safe}.csv"}
    savefig_atomic(fig, paths["plot"], dpi=110)
    plt.close(fig)
    table = found.assign(channel=channel, rank=np.arange(1, len(found) + 1), power_unit=f"({unit})^2/Hz",
                         resolution_hz=psd.resolution_hz)
    table = table[["channel", "rank", "freq_hz", "power", "power_unit", "snr_db", "harmonic", "label", "resolution_hz"]]
    atomic_write_text(paths["peaks"], table.to_csv(index=False, float_format="%.6g"))
    lines.append(f"{label}: {psd.describe()}")
    for _, row in table.iterrows():
        lines.append(f"  peak {row['rank']}: {row.freq_hz:8.3f} Hz  {row.power:.4g} {row.power_unit}  {row.label}")
    res = []
    if allan:
        res = spectrum_allan(flight, fast, what)
        paths["allan_plot"] = flight.path / "plots" / "foorea-allan.png"
        paths["allan"] = flight.path / "foorea-allan.csv"
        for r in res:
            b = ("<= " if r["bias_instability_is_bound"] else "") + f"{r['bias_instability_deg_per_hr']:.4f}"
            lines.append(f"  {r['label']}: ARW {r['arw_deg_per_sqrt_hr']:.5f} deg/sqrt(hr), bias instability {b} "
                         f"deg/hr, quantization {r['quantization_arcsec']:.3f} arcsec")
    return FooreaResult(channel=channel, label=label, unit=unit, segment_s=(float(t[0]), float(t[-1])),
                        spectrum=psd.describe(), peaks=table, allan=res,
                        stdout="".join(line + "\n" for line in lines), paths=paths)


def _default_segment(fast: pd.DataFrame, cal: Calibration, channel: str, what: str) -> tuple[pd.DataFrame, str]:
    """Without ``--start/--end``: all the fast data, or, when lost records or a change of
    fast rate break it, the longest stretch without one, and the line that says so (else
    ``""``).  A segment the user chose is never shortened: a gap in it is an error that
    names this stretch."""
    t, x, _, _ = channel_series(fast, cal, channel, what)
    bad = ~np.isfinite(x)
    if not bad.any():
        return fast, ""
    i0, i1 = longest_stretch(~bad)
    # series sample k is the increment into fast row k + 1: keep the row before the
    # stretch, whose sums start its first increment
    note = (f"foorea: {count_gaps(bad)} lost-record gap(s) or change(s) of fast rate in the fast data; "
            f"using the longest stretch without one, --start {t[i0]:.3f} --end {t[i1]:.3f} ({t[i1] - t[i0]:.1f} s)")
    return fast.iloc[i0 : i1 + 2], note


def spectrum_allan(flight: Flight, fast: pd.DataFrame, what: str) -> list[dict]:
    """Allan deviation of the four gyros: writes ``plots/foorea-allan.png`` and ``foorea-allan.csv``."""
    res = allan_of_gyros(fast, flight.calibration, what)
    with figure_style():
        fig = plot_allan(res, flight)
    savefig_atomic(fig, flight.path / "plots" / "foorea-allan.png", dpi=110)
    plt.close(fig)
    keys = ["gyro", "arw_deg_per_sqrt_hr", "bias_instability_deg_per_hr", "bias_instability_tau_s", "bias_instability_is_bound", "quantization_arcsec", "record_s"]
    atomic_write_text(flight.path / "foorea-allan.csv", pd.DataFrame([{k: r[k] for k in keys} for r in res]).to_csv(index=False, float_format="%.6g"))
    return res
