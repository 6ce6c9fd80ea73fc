"""``tetrad llplot DIR``: ground tracks (the report's Figures 25 and 26).

Draws the navigator's track from ``DIR/state.parquet`` (navigation blocks), the DME
reference from ``DIR/dme.parquet`` when present, and the true track from
``DIR/truth.parquet`` when present, on a local azimuthal equidistant projection about
the centre of the navigator's track (x = s sin(az), y = s cos(az) with s, az the WGS-84
geodesic distance and azimuth from the centre), with a scale bar in nautical miles; the
landmarks (docs/format.md section 8) and the DME stations inside the plotted area, and the DME
stations of the run's channel plan (``header.json``) within 100 n.mi., are labelled.
No map tiles.  Writes ``DIR/plots/llplot.png``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.flightdir import flight_file, open_folder
from pipeline.results import StageResult
from pipeline.suspects import row_suspects
from reference import catalog, geodesy
from tetradcore.errors import TetradError
from tetradcore.io import read_parquet, savefig_atomic
from tetradcore.units import NMI_M

STAGE = "llplot"
#: Channel-plan stations farther than this from the track centre are not drawn.
PLAN_STATION_MAX_NMI = 100.0


def project(lat_deg, lon_deg, lat0_deg, lon0_deg):
    """Azimuthal equidistant (x east, y north), n.mi., about (lat0, lon0)."""
    lat = np.atleast_1d(np.asarray(lat_deg, float))
    lon = np.atleast_1d(np.asarray(lon_deg, float))
    s, az = geodesy.geodesic(np.full(lat.size, lat0_deg), np.full(lat.size, lon0_deg), lat, lon)
    a = np.radians(az)
    return s * np.sin(a) / NMI_M, s * np.cos(a) / NMI_M


def _thin(df, n_max=1500):
    step = max(1, len(df) // n_max)
    return df.iloc[::step]


def _channel_codes(d: Path):
    try:
        hdr = json.loads((d / "header.json").read_text())
    except (OSError, ValueError):
        return set()
    if not isinstance(hdr, dict):        # the header only adds the channel plan's stations
        return set()
    for key in ("dmechan", "dme_channels", "dme_channel_codes"):
        v = hdr.get(key)
        if isinstance(v, list):
            out = set()
            for item in v:
                if isinstance(item, dict):
                    item = item.get("freq_code", item.get("code", 0))
                try:
                    out.add(int(item))
                except (TypeError, ValueError):
                    pass
            return out - {0}
    return set()


@dataclass
class LlplotResult(StageResult):
    """What ``tetrad llplot`` drew.

    Attributes
    ----------
    drawn : what the plot shows: ``tracks`` (labels in drawing order), each track's
        projected ``(x, y)`` n.mi. under its label, ``ends``, ``labels`` (landmarks and
        stations), ``station_label_sides``, ``center``, ``xlim``/``ylim``, axis labels
        and ``scale_bar_nmi``.
    image : the plot written.
    stdout, stderr : the text the command prints (none).
    paths : files written, by name (``plot``).
    exit_code : 0.
    """

    drawn: dict
    image: Path


def run(folder, *, argv: list[str] | None = None) -> LlplotResult:
    """Draw the ground tracks of a flight folder into DIR/plots/llplot.png.

    Parameters
    ----------
    folder : the flight folder (state.parquet; dme.parquet, truth.parquet, header.json if present).
    argv : the command line, for the record (a plot carries no provenance).

    Returns
    -------
    LlplotResult

    Raises
    ------
    TetradError : no such folder or state.parquet, or no navigation blocks.
    """
    del argv                                  # an image holds no provenance record
    d = open_folder(folder)
    image = d / "plots" / "llplot.png"
    drawn = _draw(d, image)
    return LlplotResult(drawn=drawn, image=image, paths={"plot": image})


def _draw(d: Path, image: Path) -> dict:
    """Draw the plot into ``image``; returns what was drawn (tracks, labels, extent)."""
    import matplotlib.pyplot as plt

    state = read_parquet(flight_file(d, "state.parquet"), required=("t_s", "lat_deg", "lon_deg", "nav"))
    nav = state[state["nav"].to_numpy(bool)]
    nav = nav[~row_suspects(nav)]
    if nav.empty:
        raise TetradError(f"{d / 'state.parquet'}: no navigation blocks to plot")
    nav = _thin(nav)
    lat0 = float(0.5 * (nav["lat_deg"].min() + nav["lat_deg"].max()))
    lon0 = float(0.5 * (nav["lon_deg"].min() + nav["lon_deg"].max()))
    fig, ax = plt.subplots(figsize=(8.5, 8.5))
    drawn = {"tracks": [], "labels": [], "center": (lat0, lon0)}
    xs_all, ys_all = [], []

    def track(df, label, marker="o", **kw):
        x, y = project(df["lat_deg"].to_numpy(float), df["lon_deg"].to_numpy(float), lat0, lon0)
        (line,) = ax.plot(x, y, label=label, **kw)
        # the end of the track: shows where the errors ended, and a track that does not
        # move (a laboratory run's truth) would otherwise be an invisible zero-length line
        ax.plot(x[-1:], y[-1:], marker, color=line.get_color(), mfc="none", ms=7, ls="none")
        drawn.setdefault("ends", {})[label] = (float(x[-1]), float(y[-1]), marker)
        xs_all.append(x)
        ys_all.append(y)
        drawn["tracks"].append(label)
        drawn[label] = (x, y)

    track(nav, "navigator (STATE)", color="C0", lw=1.4)
    if (d / "dme.parquet").exists():
        dme = read_parquet(d / "dme.parquet", required=("t_s", "lat_deg", "lon_deg"))
        dme = dme[np.isfinite(dme["lat_deg"]) & np.isfinite(dme["lon_deg"])]
        if len(dme):
            track(_thin(dme), "DME reference", marker="s", color="C1", lw=1.0, ls="--")
    if (d / "truth.parquet").exists():
        tru = read_parquet(d / "truth.parquet", required=("t_s", "lat_deg", "lon_deg"))
        tru = tru[tru["t_s"].to_numpy(float) >= float(nav["t_s"].min())]
        if len(tru):
            track(_thin(tru), "truth", marker="x", color="k", lw=0.8, ls=":")
    x_all, y_all = np.concatenate(xs_all), np.concatenate(ys_all)
    span = max(np.ptp(x_all), np.ptp(y_all), 2.0)
    pad = 0.12 * span + 1.0
    xlim = (x_all.min() - pad, x_all.max() + pad)
    ylim = (y_all.min() - pad, y_all.max() + pad)
    # landmarks in the area
    for lm in catalog.landmarks():
        x, y = project(lm.lat_deg, lm.lon_deg, lat0, lon0)
        if xlim[0] <= x[0] <= xlim[1] and ylim[0] <= y[0] <= ylim[1]:
            ax.plot(x, y, "^", color="C2", ms=6)
            ax.annotate(f"{lm.number}", (x[0], y[0]), xytext=(3, 3), textcoords="offset points", fontsize=7, color="C2")
            drawn["labels"].append(f"landmark {lm.number}")
    # stations: inside the area, or on the channel plan within PLAN_STATION_MAX_NMI
    plan = _channel_codes(d)
    station_notes = []
    for st in catalog.stations():
        x, y = project(st.lat_deg, st.lon_deg, lat0, lon0)
        inside = xlim[0] <= x[0] <= xlim[1] and ylim[0] <= y[0] <= ylim[1]
        if inside or (st.freq_code in plan and np.hypot(x[0], y[0]) <= PLAN_STATION_MAX_NMI):
            ax.plot(x, y, "D", color="C3", ms=6, mfc="none")
            station_notes.append(ax.annotate(f"{st.name} DME {st.freq_mhz:.1f}", (x[0], y[0]), xytext=(4, -9),
                                             textcoords="offset points", fontsize=7, color="C3"))
            drawn["labels"].append(st.name)
            xlim = (min(xlim[0], x[0] - 2), max(xlim[1], x[0] + 2))
            ylim = (min(ylim[0], y[0] - 2), max(ylim[1], y[0] + 2))
    # equal spans on both axes (a square plot), so equal scale without moving the limits
    half = 0.5 * max(xlim[1] - xlim[0], ylim[1] - ylim[0])
    xc, yc = 0.5 * (xlim[0] + xlim[1]), 0.5 * (ylim[0] + ylim[1])
    xlim, ylim = (xc - half, xc + half), (yc - half, yc + half)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    # a station in the right third is labelled to its left (its name would leave the plot)
    for note in station_notes:
        if note.xy[0] > xlim[0] + (2.0 / 3.0) * (xlim[1] - xlim[0]):
            note.set_horizontalalignment("right")
            note.xyann = (-4, -9)
    drawn["station_label_sides"] = {n.get_text(): n.get_horizontalalignment() for n in station_notes}
    ax.set_aspect("equal", adjustable="box")
    # scale bar: a round number of n.mi. about a fifth of the width
    width = xlim[1] - xlim[0]
    nice = [1, 2, 5, 10, 20, 25, 50, 100]
    bar = max([v for v in nice if v <= width / 4] or [1])
    bx, by = xlim[0] + 0.05 * width, ylim[0] + 0.05 * (ylim[1] - ylim[0])
    ax.plot([bx, bx + bar], [by, by], color="k", lw=3)
    ax.text(bx + bar / 2, by + 0.015 * (ylim[1] - ylim[0]), f"{bar} n.mi.", ha="center", fontsize=8)
    drawn["scale_bar_nmi"] = bar
    ax.set_xlabel("east, n.mi.")
    ax.set_ylabel("north, n.mi.")
    ax.set_title(f"LLPLOT: ground track (azimuthal equidistant about {lat0:.3f}°, {lon0:.3f}°)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    drawn["xlim"], drawn["ylim"] = ax.get_xlim(), ax.get_ylim()
    drawn["xlabel"], drawn["ylabel"] = ax.get_xlabel(), ax.get_ylabel()
    savefig_atomic(fig, image, dpi=110)
    plt.close(fig)
    return drawn
