"""The 1977-80 test program as data: ``reference/data/campaign.csv`` and its loader.

One row per flight (report Tables 3, 5, 7 and 9 with their reductions in Tables 4, 6, 8
and 10) or laboratory run (Tables 13 and 14).  The columns are specified once, as data,
in :data:`COLUMNS` (name, type, unit, description): the spec drives the parsing, the
validation and the column table of docs/campaign.md (a test keeps the two equal).

Bad input raises :class:`tetradcore.errors.TetradError` (exit code 2) with one line
``FILE: row N: column C: problem`` (``FILE: missing column C`` for a missing column);
``N`` is the row's line number in the file (comment lines counted), so an editor's line
number finds it.

Examples
--------
>>> rows = load_campaign()
>>> rows[0].flight_id, rows[0].aircraft
('F77-0609', 'UH-1B')
>>> [r.flight_id for r in select(rows, "F78-12*")][:2]
['F78-1207', 'F78-1208']
"""

from __future__ import annotations

import csv
import datetime as _dt
import fnmatch
import math
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

from tetradcore.errors import TetradError

CAMPAIGN_FILE = "campaign.csv"          #: the packaged file, in reference/data/
KINDS = ("flight", "lab")
AIRCRAFT = ("UH-1B", "UH-1H", "LAB")
MODES = ("tetrad", "triad")
TABLES = (3, 5, 7, 9, 13, 14)


@dataclass(frozen=True)
class Column:
    """One column of the campaign file."""

    name: str
    type: str          #: str, int, float, date, bool, or "one of a, b, c"
    unit: str          #: unit of a quantity, "" otherwise
    description: str


def _one_of(values) -> str:
    return "one of " + ", ".join(str(v) for v in values)


#: The columns of ``campaign.csv``, in file order (the interface of docs/campaign.md).
COLUMNS: tuple[Column, ...] = (
    Column("flight_id", "str", "", "unique id: F (flight) or L (lab), year, month-day, suffix (F77-0728a, L77-1207-1)"),
    Column("kind", _one_of(KINDS), "", "flight or laboratory run"),
    Column("table", _one_of(TABLES), "", "report table the row is transcribed from"),
    Column("year", "int", "", "year of the test"),
    Column("date", "date", "", "date of the test (ISO)"),
    Column("aircraft", _one_of(AIRCRAFT), "", "UH-1B (1977), UH-1H (1978-80) or LAB (motion table)"),
    Column("mode", _one_of(MODES), "", "navigation with four sensors (tetrad) or the orthogonal three (triad)"),
    Column("align_heading_deg", "float", "deg", "alignment heading (lab: N 0, E 90, S 180, W 270)"),
    Column("align_duration_min", "float", "min", "alignment duration"),
    Column("nav_duration_s", "float", "s", "navigation duration"),
    Column("flight_duration_s", "float", "s", "flight (airborne) duration; blank for lab runs"),
    Column("gyro_data_s", "float", "s", "seconds of gyro data recorded (0 for 'None')"),
    Column("area", "str", "", "route key of pipeline.campaign.flights (south-bay, to-crows, lab-static, ...)"),
    Column("references", "str", "",
           "position references, joined by +: radar, dme, way-points, landmarks, none (-invalid: invalid)"),
    Column("report_error_growth_kn", "float", "kn", "apparent navigation error growth (tilt-drift fit)"),
    Column("report_north_drift_deg_per_hr", "float", "deg/hr", "north drift rate of the tilt-drift fit"),
    Column("report_north_tilt_deg", "float", "deg", "north tilt of the tilt-drift fit"),
    Column("report_east_drift_deg_per_hr", "float", "deg/hr", "east drift rate of the tilt-drift fit"),
    Column("report_east_tilt_deg", "float", "deg", "east tilt of the tilt-drift fit"),
    Column("report_gpmax_counts", "float", "counts", "gyro parity error, maximum"),
    Column("report_gpmin_counts", "float", "counts", "gyro parity error, minimum"),
    Column("report_apmax_counts", "float", "counts", "accelerometer parity error, maximum"),
    Column("report_apmin_counts", "float", "counts", "accelerometer parity error, minimum"),
    Column("report_final_north_velocity_error_ft_per_s", "float", "ft/s", "final north velocity error"),
    Column("report_final_east_velocity_error_ft_per_s", "float", "ft/s", "final east velocity error"),
    Column("report_final_velocity_error_kn", "float", "kn", "final velocity error (RSS)"),
    Column("report_final_north_position_error_nmi", "float", "n.mi.", "final north position error"),
    Column("report_final_east_position_error_nmi", "float", "n.mi.", "final east position error"),
    Column("report_final_position_error_nmi", "float", "n.mi.", "final position error (RSS)"),
    Column("in_report_stats", "bool", "", "whether the report's Tables 11/12 (or the Table 14 summary) count the row"),
    Column("malfunction", "str", "", "blank, or a malfunction key that pipeline.campaign.flights reproduces"),
    Column("note", "str", "", "the report's footnote or the transcriber's judgement"),
)
COLUMN_NAMES = tuple(c.name for c in COLUMNS)
_ENUMS = {"kind": KINDS, "aircraft": AIRCRAFT, "mode": MODES}


@dataclass(frozen=True)
class CampaignRow:
    """One flight or laboratory run of the program (fields = :data:`COLUMNS`).

    Floats are ``nan`` where the report has no value; ``source`` and ``line`` say where
    the row came from (for error messages of later stages).
    """

    flight_id: str
    kind: str
    table: int
    year: int
    date: _dt.date
    aircraft: str
    mode: str
    align_heading_deg: float
    align_duration_min: float
    nav_duration_s: float
    flight_duration_s: float
    gyro_data_s: float
    area: str
    references: str
    report_error_growth_kn: float
    report_north_drift_deg_per_hr: float
    report_north_tilt_deg: float
    report_east_drift_deg_per_hr: float
    report_east_tilt_deg: float
    report_gpmax_counts: float
    report_gpmin_counts: float
    report_apmax_counts: float
    report_apmin_counts: float
    report_final_north_velocity_error_ft_per_s: float
    report_final_east_velocity_error_ft_per_s: float
    report_final_velocity_error_kn: float
    report_final_north_position_error_nmi: float
    report_final_east_position_error_nmi: float
    report_final_position_error_nmi: float
    in_report_stats: bool
    malfunction: str
    note: str
    source: str = ""
    line: int = 0


assert tuple(f.name for f in fields(CampaignRow))[: len(COLUMNS)] == COLUMN_NAMES


def _parse_value(col: Column, text: str, err):
    """The value of one cell; ``err(problem)`` builds the error of this cell."""
    text = text.strip()
    t = col.type
    if t == "str":
        return text
    if t == "float":
        if text == "":
            return math.nan
        try:
            v = float(text)
        except ValueError:
            raise err(f"not a number: {text!r}") from None
        if not math.isfinite(v):
            raise err(f"not a finite number: {text!r}")
        return v
    if text == "":
        raise err("missing value")
    if t == "int":
        try:
            return int(text)
        except ValueError:
            raise err(f"not an integer: {text!r}") from None
    if t == "date":
        try:
            return _dt.date.fromisoformat(text)
        except ValueError:
            raise err(f"not a date (YYYY-MM-DD): {text!r}") from None
    if t == "bool":
        if text.lower() not in ("true", "false"):
            raise err(f"must be true or false, got {text!r}")
        return text.lower() == "true"
    # "one of a, b, c"
    allowed = t[len("one of "):].split(", ")
    if text not in allowed:
        raise err(f"unknown value {text!r} (allowed: {', '.join(allowed)})")
    return int(text) if col.name == "table" else text


def load_campaign(path: str | Path | None = None) -> list[CampaignRow]:
    """Read and validate a campaign file (``None``: the packaged ``reference/data/campaign.csv``).

    Raises
    ------
    TetradError
        One line naming the file, the row (its line number in the file) and the column:
        a missing column, a cell that is not a number/date/known value, a duplicate id,
        a year that is not the date's.
    """
    if path is None:
        source = f"reference/data/{CAMPAIGN_FILE}"
        text = resources.files("reference").joinpath("data", CAMPAIGN_FILE).read_text()
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise TetradError(f"{source}: no such campaign file") from None
        except UnicodeDecodeError as exc:
            raise TetradError(f"{source}: byte {exc.start}: not UTF-8 text") from None
        except OSError as exc:
            raise TetradError(f"{source}: cannot read ({exc.strerror or exc})") from None
    return parse_campaign(text, source)


def parse_campaign(text: str, source: str = "<campaign>") -> list[CampaignRow]:
    """The rows of a campaign file's text (as :func:`load_campaign`, ``source`` naming it in
    the error messages)."""
    numbered = [(i, ln) for i, ln in enumerate(text.splitlines(), start=1)
                if ln.strip() and not ln.lstrip().startswith("#")]
    if not numbered:
        raise TetradError(f"{source}: empty campaign file (no header)")
    try:
        records = list(csv.reader(ln for _, ln in numbered))
    except csv.Error as exc:
        raise TetradError(f"{source}: not CSV ({exc})") from None
    header = [h.strip() for h in records[0]]
    for name in COLUMN_NAMES:
        if name not in header:
            raise TetradError(f"{source}: missing column {name}")
    extra = [h for h in header if h not in COLUMN_NAMES]
    if extra:
        raise TetradError(f"{source}: unknown column {extra[0]}")
    index = {h: k for k, h in enumerate(header)}
    rows, seen = [], {}
    for (line, _), rec in zip(numbered[1:], records[1:]):
        def err(problem, col=None, line=line):
            where = f"{source}: row {line}" + (f": column {col}" if col else "")
            return TetradError(f"{where}: {problem}")

        if len(rec) != len(header):
            raise err(f"{len(rec)} fields, the header has {len(header)}")
        values = {}
        for col in COLUMNS:
            values[col.name] = _parse_value(col, rec[index[col.name]],
                                            lambda p, c=col.name: err(p, c))
        fid = values["flight_id"]
        if not fid:
            raise err("missing value", "flight_id")
        if fid in seen:
            raise err(f"duplicate id {fid!r} (first on row {seen[fid]})", "flight_id")
        seen[fid] = line
        if values["date"].year != values["year"]:
            raise err(f"year {values['year']} is not the year of the date {values['date']}", "year")
        if not values["area"]:
            raise err("missing value", "area")
        rows.append(CampaignRow(**values, source=source, line=line))
    return rows


def select(rows, selection: str | None) -> list[CampaignRow]:
    """The rows a ``--flights`` selection names, in file order.

    ``selection``: comma-separated flight ids, years (``1977``), kinds (``flight``,
    ``lab``) or glob patterns (``F79-*``); ``None`` or blank: all rows.

    Raises
    ------
    TetradError
        An item that matches no row (exit code 2).
    """
    rows = list(rows)
    if selection is None or not selection.strip():
        return rows
    chosen: set[str] = set()
    for item in (s.strip() for s in selection.split(",")):
        if not item:
            continue
        if item in KINDS:
            hit = [r for r in rows if r.kind == item]
        elif item.isdigit():
            hit = [r for r in rows if r.year == int(item)]
        elif any(ch in item for ch in "*?["):
            hit = [r for r in rows if fnmatch.fnmatchcase(r.flight_id, item)]
        else:
            hit = [r for r in rows if r.flight_id == item]
        if not hit:
            raise TetradError(f"--flights: {item!r} matches no row of the campaign "
                              "(ids such as F77-0609, years, flight, lab, or patterns such as F79-*)",
                              )
        chosen.update(r.flight_id for r in hit)
    return [r for r in rows if r.flight_id in chosen]


def columns_markdown() -> str:
    """The column table of docs/campaign.md, generated from :data:`COLUMNS`."""
    lines = ["| column | type | unit | meaning |", "|---|---|---|---|"]
    for c in COLUMNS:
        lines.append(f"| `{c.name}` | {c.type} | {c.unit} | {c.description} |")
    return "\n".join(lines)
