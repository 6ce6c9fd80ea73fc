"""The REPORT stage: one self-contained ``DIR/report.html`` per flight folder.

In the spirit of a flight-review page: everything the stages wrote about one flight,
readable in a browser with no server and no network.  It reads the files of the folder
(a stage never imports another stage) and writes one HTML file:

- the header (header.json: flight, date, aircraft, run, mode, initial position, DME
  channels, fast schedule);
- decode quality (decode.json's counts; fltst.txt's DECODE section);
- the navigation-performance line (performance.json, the report's Tables 3-9 columns);
- DMETOO (dmetoo.txt) and GTONYK (every ``tiltdrift*.json``: error growth, drifts,
  tilts with their sigmas; gtonyk.txt);
- every PNG of ``plots/``, embedded as base64;
- interactive time series of STATE (Bokeh, zoom, pan, hover, linked time axes in
  minutes of navigation; truth dashed when truth.parquet is present; DMETOO's position
  errors when residuals.parquet is): BokehJS is inlined
  (:data:`bokeh.resources.INLINE`), so the page works offline.  Each series is cut to
  at most ``max_points`` points by :func:`decimate_minmax` (the minimum and maximum of
  each bucket, so spikes survive).

A product that is missing is named in the page and in the command's stderr, and the
result is degraded (exit 1), since the page then leaves data out; a missing STATE is an
error (exit 2: there is no flight to report).
"""

from __future__ import annotations

import base64
import html
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.flightdir import flight_file, open_folder, read_json_object
from pipeline.results import StageResult
from pipeline.tables import LAB_AIRCRAFT
from tetradcore.errors import EXIT_DEGRADED, EXIT_OK, TetradError
from tetradcore.io import atomic_write_text, read_parquet
from tetradcore.units import FT_M, FTPS_MPS, NMI_M

STAGE = "report"
MAX_POINTS = 3000           #: points per series at most (min/max per bucket)
HTML_NAME = "report.html"

#: The products the page shows besides STATE: file -> what is missing without it.
PRODUCTS = {
    "header.json": "the header",
    "decode.json": "decode quality",
    "fltst.txt": "the decode listing",
    "performance.json": "the performance line",
    "dmetoo.txt": "DMETOO's results",
    "residuals.parquet": "DMETOO's position errors",
    "tiltdrift.json": "GTONYK's fit",
}
#: The products a laboratory run (header aircraft :data:`pipeline.tables.LAB_AIRCRAFT`) has
#: none of: no DME on the motion table, so the page says so and they are not missing.
DME_PRODUCTS = ("dmetoo.txt", "residuals.parquet")

#: The time-series panels: (title, unit, [(column, label, scale from SI)]) of STATE.
PANELS = (
    ("velocity", "ft/s", (("vn_mps", "north", 1.0 / FTPS_MPS), ("ve_mps", "east", 1.0 / FTPS_MPS))),
    ("altitude", "ft", (("alt_m", "navigator", 1.0 / FT_M), ("baro_alt_m", "barometric", 1.0 / FT_M))),
    ("attitude", "deg", (("roll_deg", "roll", 1.0), ("pitch_deg", "pitch", 1.0))),
    ("heading", "deg", (("heading_deg", "heading", 1.0),)),
)
#: DMETOO's position errors drawn in the last panel: (column of residuals.parquet, label), metres.
RESIDUAL_SERIES = (("dn_m", "north error"), ("de_m", "east error"))
#: The columns read of STATE (and truth, residuals): the time and the series drawn.
STATE_COLUMNS = ("t_s", *(col for _, _, series in PANELS for col, _, _ in series))
RESIDUAL_COLUMNS = ("t_s", *(col for col, _ in RESIDUAL_SERIES))
#: Colours of the series of one panel, in order (Bokeh's Category10).
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #ddd; padding: 2px 8px; }
th { background: #f4f4f4; text-align: left; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
pre { background: #f8f8f8; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
.missing { color: #a00; } figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
"""


@dataclass(kw_only=True)
class ReportResult(StageResult):
    """What ``tetrad report`` wrote.

    Attributes
    ----------
    html : the page written (``DIR/report.html``).
    images : the PNG files of ``plots/`` embedded, by name.
    series : the STATE columns drawn as interactive series (and ``residuals`` when drawn).
    plots : the number of Bokeh figures in the page.
    missing : the products not found (the page says what it leaves out).
    stdout, stderr : ``wrote DIR/report.html``; one line per missing product.
    paths : ``{"html": ...}``.
    exit_code : 0, or 1 when a product was missing.
    """

    html: Path
    images: list[str] = field(default_factory=list)
    series: list[str] = field(default_factory=list)
    plots: int = 0
    missing: list[str] = field(default_factory=list)


def decimate_minmax(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` samples of ``(t, y)``: the minimum and the maximum of each bucket.

    The samples are cut into ``max_points // 2`` buckets of equal count; each keeps the
    sample of its smallest and of its largest ``y`` (NaN ignored), in time order, so a
    one-sample spike survives and the envelope of a 40-Hz signal is drawn, not an alias.
    Series of at most ``max_points`` samples are returned unchanged.
    """
    t, y = np.asarray(t), np.asarray(y, dtype=float)
    n = y.size
    if n <= max_points:
        return t, y
    buckets = max(1, max_points // 2)
    size = math.ceil(n / buckets)
    pad = buckets * size - n
    finite = np.isfinite(y)
    lo = np.pad(np.where(finite, y, np.inf), (0, pad), constant_values=np.inf).reshape(buckets, size)
    hi = np.pad(np.where(finite, y, -np.inf), (0, pad), constant_values=-np.inf).reshape(buckets, size)
    base = np.arange(buckets) * size
    idx = np.unique(np.concatenate([base + lo.argmin(axis=1), base + hi.argmax(axis=1)]))
    idx = idx[(idx < n)]
    idx = idx[finite[idx]]
    return t[idx], y[idx]


#: A random (version 4) UUID in quotes, as Bokeh names the page's document, root element and
#: script (the quote first: the regex engine skips to the quotes of a 4-MB page quickly).
_UUID = re.compile(r"""["']([0-9a-f]{8}-[0-9a-f]{4}-4[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12})["']""")
#: A model of the page's document JSON (Bokeh's "simple ids": p and a per-process counter).
_MODEL_ID = re.compile(r'"id":"(p\d+)"')
_QUOTED_ID = re.compile(r'"(p\d+)"')


def stable_ids(page: str) -> str:
    """The page with the ids Bokeh draws per process replaced by ids that depend only on
    its content, so that the same folder gives the same bytes (a re-run in another
    process, after other pages in the same one, ``tetrad run`` serial or parallel).

    - The models' ids (``"p1306"``: a counter over every model the process made) are
      numbered from ``p1000`` in the order they first appear in the document JSON as
      ``"id":"p…"`` (a model's definition or a reference to it); each quoted occurrence of
      such an id is renamed (the document,
      ``roots``, ``data-root-id``; BokehJS's own code holds no such string).
    - The document's, root element's and script's :func:`uuid.uuid4` ids become, in order
      of first appearance, the version-4 UUID of the first 16 bytes of SHA-256(the page
      with every such id blanked, the id's index), its first digit made a letter (a valid
      CSS id, as Bokeh's element ids).  They need only be unique within the page.
    """
    import hashlib
    import uuid

    number = {old: f"p{1000 + i}" for i, old in enumerate(dict.fromkeys(_MODEL_ID.findall(page)))}
    page = _QUOTED_ID.sub(lambda m: f'"{number.get(m.group(1), m.group(1))}"', page)
    spans = [m.span(1) for m in _UUID.finditer(page)]
    if not spans:
        return page
    cuts = [0, *(x for span in spans for x in span), len(page)]
    kept = [page[a:b] for a, b in zip(cuts[::2], cuts[1::2])]          # the page between the ids
    digest = hashlib.sha256("".join(kept).encode("utf-8")).digest()
    new: dict[str, str] = {}
    for a, b in spans:
        old = page[a:b]
        if old not in new:
            u = str(uuid.UUID(bytes=hashlib.sha256(digest + len(new).to_bytes(4, "big")).digest()[:16], version=4))
            new[old] = "abcdef"[int(u[0], 16) % 6] + u[1:]            # a letter first (CSS-safe)
    ids = [new[page[a:b]] for a, b in spans]
    return "".join(x for pair in zip(kept, [*ids, ""]) for x in pair)


# --- the page's parts (each returns HTML text) -------------------------------------------

def _e(x) -> str:
    return html.escape(str(x))


def _table(rows, head=None) -> str:
    def cell(v, tag="td"):
        num = isinstance(v, (int, float)) and not isinstance(v, bool)
        text = f"{v:.6g}" if isinstance(v, float) else _e(v)
        return f'<{tag} class="num">{text}</{tag}>' if num else f"<{tag}>{text}</{tag}>"

    out = ["<table>"]
    if head:
        out.append("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>")
    out += ["<tr>" + "".join(cell(v) for v in row) + "</tr>" for row in rows]
    return "\n".join(out + ["</table>"])


def _section_of(text: str, title: str) -> str:
    """A section of a listing: the indented lines under the line (at column 0) that starts
    with ``title``, up to the next line at column 0."""
    out, inside = [], False
    for line in text.splitlines():
        if line and not line[0].isspace():
            if inside:
                break
            inside = line.startswith(title)
        elif inside:
            out.append(line)
    return "\n".join(out).strip("\n")


def _header_html(h: dict) -> str:
    rows = [("flight", h.get("flight", "")), ("date", h.get("date", "")), ("aircraft", h.get("aircraft", "")),
            ("run", str(h.get("run", ""))), ("mode at power-up", h.get("mode0_text", "")),
            ("navigation start (UTC)", h.get("nav_start_utc", ""))]
    if "lat0_deg" in h:
        rows.append(("initial position", f"{h['lat0_deg']:.5f} deg, {h['lon0_deg']:.5f} deg, "
                                         f"{h.get('alt0_m', 0.0) / FT_M:.0f} ft"))
    for ch in h.get("dme_channels", []):           # a channel of code 0 (no frequency): not tuned
        mhz = ch.get("freq_mhz")
        rows.append((f"DME channel {ch.get('channel')}",
                     f"{mhz:.2f} MHz {ch.get('station') or ''}".rstrip() if mhz is not None else "not tuned"))
    for s in h.get("schedule", []):
        what = " ".join(s.get("variables", [])) or "no fast data"
        rows.append((f"fast schedule {s.get('index')}", f"from {s.get('start_s')} s, N={s.get('n')} D={s.get('d')}: {what}"))
    return _table(rows)


def _decode_html(decode: dict | None, listing: str | None) -> str:
    parts = []
    if decode:
        run = decode.get("run", {})
        keys = ("records_in_run", "records_used", "records_repaired", "records_rejected", "words_repaired",
                "bits_repaired", "blocks_lost")
        rows = [(k.replace("_", " "), run[k]) for k in keys if k in run]
        rows += [(f"rejected: {k}", v) for k, v in (run.get("rejected_by_reason") or {}).items()]
        rows.append(("logical end of tape found", "yes" if decode.get("tape", {}).get("logical_end") else "NO"))
        parts.append(_table(rows))
    if listing:
        parts.append(f"<pre>{_e(_section_of(listing, 'DECODE'))}</pre>")
    return "\n".join(parts)


#: performance.json member -> column title (the report's Tables 3, 5, 7 and 9).
PERFORMANCE = (
    ("date", "Flight date"), ("mode", "Mode"), ("align_heading_deg", "Align hdg, deg"),
    ("align_duration_min", "Align dur, min"), ("nav_duration_s", "Nav dur, sec"),
    ("flight_duration_s", "Flight dur, sec"), ("fast_recorded_s", "Gyro data rec, sec"),
    ("v_err_knots", "Final vel err, knots"), ("vn_err_knots", "Final N vel err, knots"),
    ("ve_err_knots", "Final E vel err, knots"), ("dn_err_nmi", "Final N pos err, n.mi."),
    ("de_err_nmi", "Final E pos err, n.mi."), ("rss_err_nmi", "Final RSS pos err, n.mi."),
)


def _performance_html(perf: dict) -> str:
    cols = [(title, perf[k]) for k, title in PERFORMANCE if k in perf]
    return _table([[v for _, v in cols]], head=[t for t, _ in cols])


def _gtonyk_html(fits: dict[str, dict], listing: str | None) -> str:
    rows = []
    for name, fit in fits.items():
        n, e = fit.get("north", {}), fit.get("east", {})
        rows.append((name, fit.get("reference", ""), fit.get("mode", ""), fit.get("model", ""),
                     fit.get("error_growth_knots", float("nan")), fit.get("error_growth_sigma_knots", float("nan")),
                     n.get("drift_deg_per_hr", float("nan")), n.get("tilt_deg", float("nan")),
                     e.get("drift_deg_per_hr", float("nan")), e.get("tilt_deg", float("nan"))))
    head = ("file", "reference", "mode", "model", "error growth, kn", "1-sigma, kn", "north drift, deg/hr",
            "north tilt, deg", "east drift, deg/hr", "east tilt, deg")
    parts = [_table(rows, head)] if rows else []
    if listing:
        parts.append(f"<pre>{_e(listing)}</pre>")
    return "\n".join(parts)


def _images_html(folder: Path) -> tuple[str, list[str]]:
    pngs = sorted((folder / "plots").glob("*.png")) if (folder / "plots").is_dir() else []
    parts = []
    for p in pngs:
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        parts.append(f'<figure><img src="data:image/png;base64,{data}" alt="{_e(p.name)}">'
                     f"<figcaption>plots/{_e(p.name)}</figcaption></figure>")
    return "\n".join(parts), [p.name for p in pngs]


#: The tools of every time-series figure (no selection tool: a series is never selected).
TOOLS = "xpan,xwheel_zoom,box_zoom,reset,save"


def _figure(title: str, unit: str, x_range):
    """One time-series panel: navigation time in minutes, its x range shared with the first."""
    from bokeh.plotting import figure

    return figure(height=220, sizing_mode="stretch_width", title=title, x_axis_label="navigation time, min",
                  y_axis_label=unit, tools=TOOLS, active_scroll="xwheel_zoom",
                  **({"x_range": x_range} if x_range is not None else {}))


def _line(fig, items: list, x: np.ndarray, y: np.ndarray, label: str, colour: str, **style) -> None:
    """A line of ``(x, y)`` in ``fig`` and its legend entry (appended to ``items``).

    Drawn as :meth:`figure.line` draws it, less the two glyphs that figure.line always
    adds and this page never shows: the look of an unselected series (the panels have no
    selection tool) and of a muted one (a legend click hides a series, it does not mute
    it); BokehJS makes them itself if ever needed (``"auto"``).  A third of the page's
    models and of its Python time go with them.
    """
    from bokeh.models import ColumnDataSource, LegendItem, Line

    source = ColumnDataSource(data={"x": x, "y": y})
    renderer = fig.add_glyph(source, Line(x="x", y="y", line_color=colour, **style))
    items.append(LegendItem(label=label, renderers=[renderer]))


def _finish(fig, items: list, unit: str) -> None:
    """The hover read-out and the legend, to the right of the plot (not over the data);
    a click on an entry hides its series."""
    from bokeh.models import HoverTool, Legend

    fig.add_tools(HoverTool(tooltips=[("t, min", "@x{0.00}"), (unit, "@y{0.000}")], mode="vline"))
    fig.add_layout(Legend(items=items, click_policy="hide", location="top_left"), "right")


def _time_series(state, truth, residuals, max_points: int, title: str):
    """The Bokeh layout of STATE's panels (and DMETOO's errors); (layout, columns drawn, figures)."""
    from bokeh.layouts import column

    t_min = state["t_s"].to_numpy() / 60.0
    figs, drawn, x_range = [], [], None
    truth_t = truth["t_s"].to_numpy() / 60.0 if truth is not None else None
    for name, unit, series in PANELS:
        present = [(c, lab, k) for c, lab, k in series if c in state.columns]
        if not present:
            continue
        fig, items = _figure(f"{title}: {name}, {unit}", unit, x_range), []
        x_range = fig.x_range
        for i, (col, label, k) in enumerate(present):
            colour = COLOURS[i % len(COLOURS)]
            _line(fig, items, *decimate_minmax(t_min, state[col].to_numpy() * k, max_points), label, colour,
                  line_width=1.3)
            drawn.append(col)
            if truth is not None and col in truth.columns:
                _line(fig, items, *decimate_minmax(truth_t, truth[col].to_numpy() * k, max_points),
                      f"{label} (truth)", colour, line_dash="dashed", line_alpha=0.7)
        _finish(fig, items, unit)
        figs.append(fig)
    if residuals is not None and len(residuals):
        fig, items = _figure(f"{title}: navigator minus DME reference, n.mi.", "n.mi.", x_range), []
        tr = residuals["t_s"].to_numpy() / 60.0
        for i, (col, label) in enumerate(RESIDUAL_SERIES):
            if col in residuals.columns:
                _line(fig, items, *decimate_minmax(tr, residuals[col].to_numpy() / NMI_M, max_points), label,
                      COLOURS[i], line_width=1.3)
        _finish(fig, items, "n.mi.")
        figs.append(fig)
        drawn.append("residuals")
    return column(*figs, sizing_mode="stretch_width"), drawn, len(figs)


PAGE = """{% extends base %}
{% block postamble %}<style>{{ css }}</style>{% endblock %}
{% block contents %}
{{ before }}
{{ super() }}
{{ after }}
{% endblock %}
"""


#: The inputs of the page's interactive part (:func:`prepare`): what the series and the title are drawn from.
SERIES_INPUTS = ("state.parquet", "truth.parquet", "residuals.parquet", "header.json")
#: Where the products' text goes in the prepared page (HTML comments no product's text can
#: hold: each prepared page holds each exactly once, and the text put in its place is not
#: searched again).
_BEFORE, _AFTER = "<!--tetrad-report:before-->", "<!--tetrad-report:after-->"


@dataclass(frozen=True)
class SeriesPage:
    """The page drawn as far as :data:`SERIES_INPUTS` allow: the Bokeh time series (the costly
    part: BokehJS's models, serialised) and the title, with marks where the other products'
    text goes.

    ``tetrad run`` has it drawn in a child while the stages that the rest of the page shows
    still run (:mod:`pipeline.chain`), and hands it to :func:`run`; :func:`run` draws it
    itself otherwise.  Either way the page is the same bytes (:func:`stable_ids`).

    Attributes
    ----------
    folder : the flight folder it was drawn from.
    max_points : as :func:`run`.
    made_from : ``(name, size, mtime_ns)`` of each of :data:`SERIES_INPUTS` present: :func:`run`
        draws the page again if one differs (a file written since).
    html : the page, with :data:`_BEFORE` and :data:`_AFTER` where the products' text goes.
    drawn, figures, state_rows, header, title : what :func:`run` reports and writes about it
        (``title``: the flight and its date, as the page's title has them).
    """

    folder: str
    max_points: int
    made_from: tuple
    html: str
    drawn: tuple[str, ...]
    figures: int
    state_rows: int
    header: dict
    title: str


def _made_from(d: Path) -> tuple:
    out = []
    for name in SERIES_INPUTS:
        try:
            st = (d / name).stat()
        except FileNotFoundError:
            continue
        out.append((name, st.st_size, st.st_mtime_ns))
    return tuple(out)


def prepare(folder, *, max_points: int = MAX_POINTS) -> SeriesPage:
    """The interactive part of the page (see :class:`SeriesPage`), from :data:`SERIES_INPUTS` only.

    Raises
    ------
    TetradError : no such folder, ``max_points`` < 2, no state.parquet, or an unreadable input.
    """
    from bokeh.embed import file_html
    from bokeh.resources import INLINE
    from jinja2 import Template

    d = open_folder(folder)
    if max_points < 2:
        raise TetradError(f"--max-points {max_points}: must be at least 2")
    made_from = _made_from(d)
    state = read_parquet(flight_file(d, "state.parquet"), required=("t_s",), columns=STATE_COLUMNS)
    header = read_json_object(d / "header.json") if (d / "header.json").exists() else {}
    truth = (read_parquet(d / "truth.parquet", required=("t_s",), columns=STATE_COLUMNS)
             if (d / "truth.parquet").exists() else None)
    residuals = (read_parquet(d / "residuals.parquet", required=("t_s",), columns=RESIDUAL_COLUMNS)
                 if (d / "residuals.parquet").exists() else None)
    flight = str(header.get("flight", "")).strip() or d.name
    title = f"{flight} {header.get('date', '')}".strip()
    layout, drawn, n_figs = _time_series(state, truth, residuals, max_points, flight)
    page = file_html(layout, INLINE, title=f"tetrad report: {title}", template=Template(PAGE),
                     template_variables={"css": CSS, "before": _BEFORE, "after": _AFTER})
    return SeriesPage(folder=str(d), max_points=max_points, made_from=made_from, html=page, drawn=tuple(drawn),
                      figures=n_figs, state_rows=len(state), header=header, title=title)


def _fill(page: str, before: str, after: str) -> str:
    """The prepared page with the products' text in place of its two marks."""
    head, rest = page.split(_BEFORE)          # each mark once (file_html's template: a test)
    middle, tail = rest.split(_AFTER)
    return "".join((head, before, middle, after, tail))


def run(folder, *, max_points: int = MAX_POINTS, argv: list[str] | None = None,
        series: SeriesPage | None = None) -> ReportResult:
    """Write ``DIR/report.html`` from the products of a flight folder.

    Parameters
    ----------
    folder : the flight folder (state.parquet needed; the other products shown when present).
    max_points : points per interactive series at most (:func:`decimate_minmax`).
    argv : the command line, recorded in the page's footer.
    series : the page's interactive part drawn ahead (:func:`prepare`, by ``tetrad run``); drawn
        here when absent, drawn for another folder or ``max_points``, or when one of its inputs
        changed since.

    Returns
    -------
    ReportResult

    Raises
    ------
    TetradError : no such folder, no state.parquet, or an unreadable product (one line).
    """
    from tetradcore import __version__

    d = open_folder(folder)
    if (series is None or series.folder != str(d) or series.max_points != max_points
            or series.made_from != _made_from(d)):
        series = prepare(d, max_points=max_points)
    header = series.header
    lab = str(header.get("aircraft", "")).strip().upper() == LAB_AIRCRAFT
    missing = [name for name in PRODUCTS if not (d / name).exists() and not (lab and name in DME_PRODUCTS)
               and not (name == "tiltdrift.json" and list(d.glob("tiltdrift*.json")))]
    decode = read_json_object(d / "decode.json") if (d / "decode.json").exists() else None
    listing = (d / "fltst.txt").read_text(encoding="utf-8") if (d / "fltst.txt").exists() else None
    perf = read_json_object(d / "performance.json") if (d / "performance.json").exists() else None
    fits = {p.name: read_json_object(p) for p in sorted(d.glob("tiltdrift*.json"))}
    title = series.title
    images, names = _images_html(d)

    def text_of(name):
        return (d / name).read_text(encoding="utf-8") if (d / name).exists() else None

    def absent(what):
        return f'<p class="missing">not in this folder: {_e(what)}</p>'

    before = [f"<h1>Flight report: {_e(title)}</h1>",
              f"<p>folder {_e(d)}; {header.get('aircraft', '')} run {header.get('run', '')}; "
              f"{series.state_rows} STATE rows; written by tetrad {__version__}</p>"]
    if missing:
        before.append(absent(", ".join(f"{m} ({PRODUCTS[m]})" for m in missing)))
    before += ["<h2>Header</h2>", _header_html(header) if header else absent("header.json"),
               "<h2>Decode quality</h2>", _decode_html(decode, listing) if (decode or listing) else absent("decode.json"),
               "<h2>Navigation performance</h2>", _performance_html(perf) if perf else absent("performance.json"),
               "<h2>DMETOO: DME reference</h2>",
               f"<pre>{_e(text_of('dmetoo.txt'))}</pre>" if text_of("dmetoo.txt")
               else "<p>a laboratory run: no DME, no DMETOO</p>" if lab else absent("dmetoo.txt"),
               "<h2>GTONYK: tilt-drift fit</h2>",
               _gtonyk_html(fits, text_of("gtonyk.txt")) if fits else absent("tiltdrift.json"),
               "<h2>Time series of STATE</h2>",
               "<p>Drag to pan, wheel to zoom the time axis (linked), click a legend entry to hide it; "
               "dashed: truth. At most " + f"{max_points} points per series (minimum and maximum per bucket).</p>"]
    after = ["<h2>Plots</h2>", images or absent("plots/*.png"),
             f"<p><small>tetrad report {_e(' '.join(argv or []))}</small></p>"]
    page = _fill(series.html, "\n".join(before), "\n".join(after))
    out = d / HTML_NAME
    atomic_write_text(out, stable_ids(page))
    stderr = "".join(f"report: {d / m}: not found, the page leaves out {PRODUCTS[m]}\n" for m in missing)
    return ReportResult(html=out, images=names, series=list(series.drawn), plots=series.figures, missing=missing,
                        stdout=f"wrote {out}\n", stderr=stderr, paths={"html": out},
                        exit_code=EXIT_DEGRADED if missing else EXIT_OK)
