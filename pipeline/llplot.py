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
from pipeline.plotting import figure_style, fixed_layout, flight_title, lean_ticks, truth_every
from pipeline.results import StageResult
from pipeline.suspects import row_suspects
from reference import catalog, geodesy
from tetradcore.errors import TetradError
from tetradcore.io import open_parquet, read_parquet, savefig_atomic
from tetradcore.units import NMI_M

STAGE = "llplot"
#: Channel-plan stations farther than this from the track centre are not drawn.
PLAN_STATION_MAX_NMI = 100.0
#: A landmark is labelled when it was marked by the observer or a track passed within this.
FLOWN_OVER_NMI = 0.5
#: Padding of the main axes around the tracks: this fraction of the larger span, plus 0.5 n.mi.
TRACK_PAD_FRACTION = 0.06
#: Candidate label offsets (points from the point labelled) and their alignments, tried in
#: order: the four corners next to the point, then above/below/beside it, then stacked
#: further up and down (those get a leader line to their point).
LABEL_OFFSETS = ((5, 4, "left", "bottom"), (5, -4, "left", "top"), (-5, 4, "right", "bottom"),
                 (-5, -4, "right", "top"), (0, 8, "center", "bottom"), (0, -8, "center", "top"),
                 (12, 0, "left", "center"), (-12, 0, "right", "center"),
                 *((sx * 8, sy * (4 + 13 * k), "left" if sx > 0 else "right", "bottom" if sy > 0 else "top")
                   for k in (1, 2, 3) for sy in (1, -1) for sx in (1, -1)))
#: A track is drawn through about this many of its rows (every step-th, at most twice as many).
TRACK_MAX_POINTS = 1500
#: Offsets farther than this (points) from their point get a leader line.
LEADER_MIN_POINTS = 12.0


def project(lat_deg, lon_deg, lat0_deg, lon0_deg):
    """Azimuthal equidistant (x east, y north), n.mi., about (lat0, lon0)."""
    lat = np.atleast_1d(np.asarray(lat_deg, float))
    lon = np.atleast_1d(np.asarray(lon_deg, float))
    s, az = geodesy.geodesic(np.full(lat.size, lat0_deg), np.full(lat.size, lon0_deg), lat, lon)
    a = np.radians(az)
    return s * np.sin(a) / NMI_M, s * np.cos(a) / NMI_M


def _thin(df, n_max=None):
    """Every step-th row, ``step = max(1, len(df) // n_max)`` (default :data:`TRACK_MAX_POINTS`)."""
    n_max = TRACK_MAX_POINTS if n_max is None else n_max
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
        stations), ``label_boxes`` (text, renderer box), ``figure_px``, ``center``, ``xlim``/``ylim``, axis labels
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


def _overlap_px2(a, b) -> float:
    """Overlap area of two display-space boxes (matplotlib Bbox), square pixels."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return float(w * h) if w > 0 and h > 0 else 0.0


def _outside_px2(box, frame) -> float:
    """Area of ``box`` lying outside ``frame``, square pixels."""
    return float(box.width * box.height) - _overlap_px2(box, frame)


def place_labels(ax, items, avoid=(), points=None) -> list:
    """Label points without collisions: a greedy placement.

    Each label in turn is tried at the offsets of :data:`LABEL_OFFSETS` and kept at the
    first where its box (from the renderer) overlaps no label placed before it, none of
    the boxes of ``avoid``, covers none of ``points`` and lies inside the axes; when no
    offset is free, at the one of least cost: first the area overlapping other labels or
    outside the axes, then the number of points covered (a label is never dropped).

    Parameters
    ----------
    ax : matplotlib Axes whose limits and aspect are final.
    items : sequence of ``(x, y, text, style)``, in data coordinates, most important first;
        ``style`` is a dict of Text properties (colour, size).
    avoid : display-space boxes no label should cover (the legend, a scale bar).
    points : (n, 2) data coordinates a label should not cover (track vertices, markers), or None.

    Returns
    -------
    list of matplotlib.text.Annotation, in the order of ``items``.
    """
    from matplotlib.text import Text

    fig = ax.figure
    # the layout is fixed and the limits and aspect are final (the caller applied them):
    # the boxes come from the renderer without drawing the figure
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    pts = np.empty((0, 2)) if points is None or not len(points) else ax.transData.transform(np.asarray(points, float))
    placed = list(avoid)
    out = []
    for x, y, text, style in items:
        best = None
        for dx, dy, ha, va in LABEL_OFFSETS:
            leader = ({"arrowprops": {"arrowstyle": "-", "lw": 0.4, "color": style.get("color", "0.4")}}
                      if np.hypot(dx, dy) > LEADER_MIN_POINTS else {})
            note = ax.annotate(text, (x, y), xytext=(dx, dy), textcoords="offset points", ha=ha, va=va,
                               **style, **leader)
            note.update_positions(renderer)                       # where the offset puts the text
            box = Text.get_window_extent(note, renderer)          # the text alone, not its leader
            covered = np.count_nonzero((pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1)
                                       & (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1))
            # labels and the frame first (a collision is worse than any line covered)
            cost = (sum(_overlap_px2(box, p) for p in placed) + _outside_px2(box, frame), covered)
            if best is None or cost < best[2]:
                if best is not None:
                    best[0].remove()
                best = (note, box, cost)
            else:
                note.remove()
            if cost == (0.0, 0):
                break
        placed.append(best[1])
        out.append(best[0])
    return out


def _square_limits(x, y, pad_fraction: float, pad_min: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Equal x and y spans holding every point, padded: (xlim, ylim), n.mi."""
    x0, x1, y0, y1 = float(np.min(x)), float(np.max(x)), float(np.min(y)), float(np.max(y))
    half = 0.5 * max(x1 - x0, y1 - y0, 1.0) * (1.0 + 2.0 * pad_fraction) + pad_min
    xc, yc = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return (xc - half, xc + half), (yc - half, yc + half)


def _fill_box(ax, xlim, ylim) -> tuple[tuple[float, float], tuple[float, float]]:
    """Limits holding ``xlim`` x ``ylim`` at equal scale that fill the axes' box: the span
    of one axis is widened about its centre until (x span)/(y span) = box width/height.
    The box is the axes' place in the fixed layout (no aspect applied yet): no draw needed."""
    box = ax.get_window_extent()
    ratio = box.width / max(box.height, 1.0)
    dx, dy = xlim[1] - xlim[0], ylim[1] - ylim[0]
    if dx / dy < ratio:
        dx = dy * ratio
    else:
        dy = dx / ratio
    xc, yc = 0.5 * (xlim[0] + xlim[1]), 0.5 * (ylim[0] + ylim[1])
    return (xc - dx / 2, xc + dx / 2), (yc - dy / 2, yc + dy / 2)


def _inside(x, y, xlim, ylim) -> bool:
    return xlim[0] <= x <= xlim[1] and ylim[0] <= y <= ylim[1]


#: The STATE columns the tracks use (:func:`pipeline.suspects.row_suspects` reads ``q_value_suspect``).
STATE_COLUMNS = ("t_s", "lat_deg", "lon_deg", "nav", "q_value_suspect")

#: How each track is drawn: label, colour, line style, width, end marker, z-order.
TRACK_STYLES = {
    "navigator (STATE)": {"color": "C0", "ls": "-", "lw": 1.8, "marker": "o", "zorder": 3},
    "DME reference": {"color": "C1", "ls": "--", "lw": 1.2, "marker": "s", "zorder": 4},
    "truth": {"color": "k", "ls": ":", "lw": 1.2, "marker": "x", "zorder": 5},
}


def _tracks(d: Path) -> tuple[dict, float, float]:
    """The tracks to draw, ``{label: (t_s, lat_deg, lon_deg)}``, and the projection centre."""
    path = flight_file(d, "state.parquet")
    # STATE's spike flag when it has one (else the navigation columns it is computed from)
    with open_parquet(path) as pf:
        cols = STATE_COLUMNS if "q_value_suspect" in pf.schema_arrow.names else None
    state = read_parquet(path, required=("t_s", "lat_deg", "lon_deg", "nav"), columns=cols)
    nav = state[state["nav"].to_numpy(bool)]
    nav = nav[~row_suspects(nav)]
    if nav.empty:
        raise TetradError(f"{d / 'state.parquet'}: no navigation blocks to plot")
    out = {}

    def add(label, df):
        df = _thin(df)
        out[label] = (df["t_s"].to_numpy(float), df["lat_deg"].to_numpy(float), df["lon_deg"].to_numpy(float))

    add("navigator (STATE)", nav)
    if (d / "dme.parquet").exists():
        dme = read_parquet(d / "dme.parquet", required=("t_s", "lat_deg", "lon_deg"))
        dme = dme[np.isfinite(dme["lat_deg"]) & np.isfinite(dme["lon_deg"])]
        if len(dme):
            add("DME reference", dme)
    if (d / "truth.parquet").exists():
        # the 40-Hz truth thinned as the other tracks are (every step-th row), read row
        # group by row group: memory stays flat in flight length
        tru = truth_every(d / "truth.parquet", d, ("lat_deg", "lon_deg"), TRACK_MAX_POINTS,
                          t_min_s=float(nav["t_s"].min()), required=("lat_deg", "lon_deg"))
        if len(tru):
            add("truth", tru)
    lat0 = float(0.5 * (nav["lat_deg"].min() + nav["lat_deg"].max()))
    lon0 = float(0.5 * (nav["lon_deg"].min() + nav["lon_deg"].max()))
    return out, lat0, lon0


def _marked_landmarks(d: Path) -> set[int]:
    """Landmark numbers of the observer marks in STATE's ``event`` column."""
    path = d / "state.parquet"
    try:
        ev = read_parquet(path, columns=["event"])["event"].to_numpy()
    except (TetradError, KeyError):
        return set()
    return {int(v) for v in np.unique(ev) if v > 0}


def plot_llplot(folder, drawn: dict | None = None):
    """The LLPLOT figure of a flight folder: the flown track (left) and the DME stations
    around it (right).

    Left, the main axes are zoomed to the tracks (navigator, DME reference and truth, in
    distinct colours, line styles and end markers), with the landmarks in that area
    (labelled, without collisions, when the observer marked them or a track passed within
    :data:`FLOWN_OVER_NMI`), the stations inside it and a scale bar. Right, an overview
    holds the tracks, the main axes' extent as a rectangle, and the stations of the run's
    channel plan within :data:`PLAN_STATION_MAX_NMI` (Los Banos, 50 n.mi. from Crows
    Landing, is drawn there, not on the main axes). Both axes are distances in n.mi. on
    the azimuthal equidistant projection about the navigator track's centre (:func:`project`)
    at equal scale (the projection's x already carries the cos(latitude) of a longitude
    difference).

    Parameters
    ----------
    folder : the flight folder (state.parquet; dme.parquet, truth.parquet, header.json if present).
    drawn : a dict to fill with what was drawn (see :class:`LlplotResult`), or None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    from matplotlib.text import Text

    d = Path(folder)
    drawn = {} if drawn is None else drawn
    tracks, lat0, lon0 = _tracks(d)
    fig = plt.figure(figsize=(14.0, 8.6))
    gs = fig.add_gridspec(1, 2, width_ratios=(1.55, 1.0))
    ax, ov = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1])
    drawn.update({"tracks": [], "labels": [], "center": (lat0, lon0), "ends": {}})
    xy = {}
    for label, (_, lat, lon) in tracks.items():
        x, y = project(lat, lon, lat0, lon0)
        xy[label] = (x, y)
        st = TRACK_STYLES[label]
        ax.plot(x, y, color=st["color"], ls=st["ls"], lw=st["lw"], zorder=st["zorder"], label=label)
        # the end of the track: shows where the errors ended, and a track that does not
        # move (a laboratory run's truth) would otherwise be an invisible zero-length line
        ax.plot(x[-1:], y[-1:], st["marker"], color=st["color"], mfc="none", ms=8, ls="none", zorder=st["zorder"])
        ov.plot(x, y, color=st["color"], ls=st["ls"], lw=0.8 * st["lw"], zorder=st["zorder"])
        drawn["ends"][label] = (float(x[-1]), float(y[-1]), st["marker"])
        drawn["tracks"].append(label)
        drawn[label] = (x, y)
    x_all = np.concatenate([v[0] for v in xy.values()])
    y_all = np.concatenate([v[1] for v in xy.values()])
    pad = TRACK_PAD_FRACTION * max(np.ptp(x_all), np.ptp(y_all), 1.0) + 0.5
    ax.set_xlim(x_all.min() - pad, x_all.max() + pad)
    ax.set_ylim(y_all.min() - pad, y_all.max() + pad)
    # provisional overview limits (a track at rest would give it a zero-height box)
    ov.set_xlim(*_square_limits(x_all, y_all, TRACK_PAD_FRACTION, 0.5)[0])
    ov.set_ylim(*_square_limits(x_all, y_all, TRACK_PAD_FRACTION, 0.5)[1])
    ov.set_aspect("equal", adjustable="box")
    for a in (ax, ov):
        a.set_xlabel("east, n.mi.")
        a.set_ylabel("north, n.mi.")
        a.grid(True, alpha=0.3)
    ax.set_title(f"flown track (azimuthal equidistant about {lat0:.3f}°, {lon0:.3f}°)", fontsize=9)
    ov.set_title(f"DME stations of the channel plan within {PLAN_STATION_MAX_NMI:g} n.mi.", fontsize=9)
    fig.suptitle(flight_title(d, "LLPLOT ground tracks"), fontsize=10, x=0.01, ha="left")
    fixed_layout(fig, left_in=0.85, right_in=0.2, top_in=0.75, bottom_in=0.6, wspace_in=0.9)
    xlim, ylim = _fill_box(ax, ax.get_xlim(), ax.get_ylim())
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")            # the box already has the limits' shape
    ax.set_autoscale_on(False)
    # landmarks in the main area: labelled when marked or flown over
    marked = _marked_landmarks(d)
    lm_items, marker_xy = [], []
    drawn["landmarks_drawn"], drawn["landmarks_labelled"] = [], []
    for lm in catalog.landmarks():
        x, y = (float(v[0]) for v in project(lm.lat_deg, lm.lon_deg, lat0, lon0))
        if not _inside(x, y, xlim, ylim):
            continue
        closest = float(np.min(np.hypot(x_all - x, y_all - y)))
        drawn["landmarks_drawn"].append(lm.number)
        marker_xy.append((x, y))
        if lm.number in marked or closest <= FLOWN_OVER_NMI:
            ax.plot(x, y, "^", color="C2", ms=7, zorder=6, label="landmark flown over or marked")
            lm_items.append((x, y, f"{lm.number} {lm.short}", {"fontsize": 7, "color": "darkgreen"}))
            drawn["landmarks_labelled"].append(lm.number)
            drawn["labels"].append(f"landmark {lm.number}")
        else:
            ax.plot(x, y, "^", color="0.6", ms=4, mfc="none", zorder=2, label="other landmark (not labelled)")
    # stations: on the main axes when inside its area; on the overview when inside it or
    # on the channel plan within PLAN_STATION_MAX_NMI
    plan = _channel_codes(d)
    st_main, st_over = [], []
    for st in catalog.stations():
        x, y = (float(v[0]) for v in project(st.lat_deg, st.lon_deg, lat0, lon0))
        style = {"fontsize": 7, "color": "C3"}
        inside = _inside(x, y, xlim, ylim)
        if inside:
            ax.plot(x, y, "D", color="C3", ms=6, mfc="none", zorder=6, label="DME station")
            st_main.append((x, y, f"{st.name} DME {st.freq_mhz:.1f}", style))
            marker_xy.append((x, y))
        if inside or (st.freq_code in plan and np.hypot(x, y) <= PLAN_STATION_MAX_NMI):
            ov.plot(x, y, "D", color="C3", ms=5, mfc="none", zorder=6)
            st_over.append((x, y, st.name, style))
            drawn["labels"].append(st.name)
    drawn["stations_main"] = [t for _, _, t, _ in st_main]
    drawn["stations_overview"] = [t for _, _, t, _ in st_over]
    ox = np.concatenate([x_all, list(xlim), [p[0] for p in st_over]])
    oy = np.concatenate([y_all, list(ylim), [p[1] for p in st_over]])
    oxlim, oylim = _square_limits(ox, oy, 0.08, 2.0)
    ov.set_xlim(*oxlim)
    ov.set_ylim(*oylim)
    ov.add_patch(Rectangle((xlim[0], ylim[0]), xlim[1] - xlim[0], ylim[1] - ylim[0], fill=False, ec="0.3",
                           lw=0.8, ls="-.", label="area of the left panel"))
    # scale bar: a round number of n.mi. about a fifth of the width
    width = xlim[1] - xlim[0]
    nice = [0.5, 1, 2, 5, 10, 20, 25, 50, 100]
    bar = max([v for v in nice if v <= width / 4] or [0.5])
    bx, by = xlim[0] + 0.05 * width, ylim[0] + 0.05 * (ylim[1] - ylim[0])
    ax.plot([bx, bx + bar], [by, by], color="k", lw=3)
    bar_text = ax.text(bx + bar / 2, by + 0.015 * (ylim[1] - ylim[0]), f"{bar:g} n.mi.", ha="center", fontsize=8)
    drawn["scale_bar_nmi"] = bar
    handles, labels = [], []
    for h, lab in zip(*ax.get_legend_handles_labels()):
        if lab not in labels:
            handles.append(h)
            labels.append(lab)
    legend = ax.legend(handles, labels, loc="best", fontsize=8, framealpha=0.9)
    ov.legend(loc="lower right", fontsize=7)
    # the layout is fixed: the boxes are measured with the renderer once the equal-aspect
    # axes have their final shape, without drawing the figure (savefig draws it once)
    for a in (ax, ov):
        a.apply_aspect()
    r = fig.canvas.get_renderer()
    track_xy = np.column_stack([x_all, y_all])
    avoid = [legend.get_window_extent(r), bar_text.get_window_extent(r)]
    notes = place_labels(ax, lm_items + st_main, avoid, np.vstack([track_xy, np.reshape(marker_xy, (-1, 2))]))
    notes_ov = place_labels(ov, st_over, [ov.get_legend().get_window_extent(r)],
                            np.vstack([track_xy, np.reshape([p[:2] for p in st_over], (-1, 2))]))
    for a in (ax, ov):
        a.apply_aspect()
    drawn["label_boxes"] = [(n.get_text(), Text.get_window_extent(n, r)) for n in notes]
    drawn["overview_label_boxes"] = [(n.get_text(), Text.get_window_extent(n, r)) for n in notes_ov]
    drawn["figure_px"] = (float(fig.bbox.width), float(fig.bbox.height))
    drawn["xlim"], drawn["ylim"] = ax.get_xlim(), ax.get_ylim()
    drawn["overview_xlim"], drawn["overview_ylim"] = ov.get_xlim(), ov.get_ylim()
    drawn["xlabel"], drawn["ylabel"] = ax.get_xlabel(), ax.get_ylabel()
    drawn["title"] = fig.texts[0].get_text() if fig.texts else ""
    lean_ticks(fig)
    return fig


def _draw(d: Path, image: Path) -> dict:
    """Draw the plot into ``image``; returns what was drawn (tracks, labels, extent)."""
    import matplotlib.pyplot as plt

    drawn: dict = {}
    with figure_style():
        fig = plot_llplot(d, drawn)
    savefig_atomic(fig, image, dpi=110)
    plt.close(fig)
    return drawn
