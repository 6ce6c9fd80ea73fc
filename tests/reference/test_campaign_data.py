"""The campaign file against the report: its printed statistics recomputed from the rows.

Tables 11 and 12 print, per year and mode, the mean and standard deviation of the final
position and velocity errors, and a four-year total; the summary line under Table 14
prints those of the 1979-80 laboratory runs; the text of each year's section prints
durations.  Each is recomputed from ``reference/data/campaign.csv`` (the rows with
``in_report_stats`` true; standard deviations are *sample* ones, ddof = 1: that is what
reproduces every group that reproduces at all, e.g. 1977 tetrad velocity 2.8 (sample
2.77, population 2.57) and the Table 14 line 0.34/0.47) and must equal the printed
figure to its printed precision (half a unit of its last digit).  Every figure that does
not reproduce is in :data:`EXCEPTIONS` with what the file gives and why; the test checks
that the exception is real (the file's value is the one listed and differs from the
report's), so an exception cannot hide a transcription slip either.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from reference.campaign import COLUMNS, columns_markdown, load_campaign, select
from tetradcore.errors import TetradError
from tetradcore.units import FT_M, KNOT_MPS

ROWS = load_campaign()
FT_PER_S_PER_KN = KNOT_MPS / FT_M

#: The report's figures: key -> printed text (its precision is that of the text).
#: Keys: (source, year or "total", mode or "all", quantity, statistic).
PRINTED = {
    ("T11", 1977, "triad", "pos", "mean"): "1.81", ("T11", 1977, "tetrad", "pos", "mean"): "1.38",
    ("T11", 1977, "triad", "pos", "sd"): "2.03", ("T11", 1977, "tetrad", "pos", "sd"): "1.12",
    ("T11", 1978, "triad", "pos", "mean"): "4.5", ("T11", 1978, "tetrad", "pos", "mean"): "5.04",
    ("T11", 1978, "triad", "pos", "sd"): "1.6", ("T11", 1978, "tetrad", "pos", "sd"): ".77",
    ("T11", 1979, "triad", "pos", "mean"): "2.2", ("T11", 1979, "tetrad", "pos", "mean"): "2.6",
    ("T11", 1979, "triad", "pos", "sd"): "1.1", ("T11", 1979, "tetrad", "pos", "sd"): ".72",
    ("T11", 1980, "triad", "pos", "mean"): "3.13", ("T11", 1980, "triad", "pos", "sd"): "1.1",
    ("T11", "total", "all", "pos", "mean"): "2.66", ("T11", "total", "all", "pos", "sd"): "1.48",
    ("T12", 1977, "triad", "vel", "mean"): "3.84", ("T12", 1977, "tetrad", "vel", "mean"): "3.6",
    ("T12", 1977, "triad", "vel", "sd"): "2.93", ("T12", 1977, "tetrad", "vel", "sd"): "2.8",
    ("T12", 1978, "triad", "vel", "mean"): "9.9", ("T12", 1978, "tetrad", "vel", "mean"): "6.68",
    ("T12", 1978, "triad", "vel", "sd"): "1.8", ("T12", 1978, "tetrad", "vel", "sd"): "1.63",
    ("T12", 1979, "triad", "vel", "mean"): "5.42", ("T12", 1979, "tetrad", "vel", "mean"): "5.7",
    ("T12", 1979, "triad", "vel", "sd"): "1.5", ("T12", 1979, "tetrad", "vel", "sd"): "1.8",
    ("T12", 1980, "triad", "vel", "mean"): "5.4", ("T12", 1980, "triad", "vel", "sd"): "2.6",
    ("T12", "total", "all", "vel", "mean"): "5.06", ("T12", "total", "all", "vel", "sd"): "3.84",
    ("T14", "1979-80", "triad", "pos", "mean"): "0.95", ("T14", "1979-80", "triad", "pos", "sd"): "0.34",
    ("T14", "1979-80", "triad", "vel", "mean"): "0.86", ("T14", "1979-80", "triad", "vel", "sd"): "0.47",
    ("conclusions", "total", "all", "growth", "mean"): "1.96",
    ("conclusions", "total", "all", "growth", "sd"): "1.09",
}

#: Figures the file does not reproduce: key -> (the file's value to 2 decimals; the reason).  Docs/campaign.md ("Transcription judgements") lists the same.
EXCEPTIONS = {
    ("T11", 1977, "triad", "pos", "mean"): (
        1.82, "the five printed RSS errors sum to 9.10: 1.820; the report prints 1.81 (the 6/10 RSS 0.69 is "
              "itself inconsistent with its components, digits lost)"),
    ("T12", 1977, "triad", "vel", "mean"): (
        3.80, "3.804 from the five triad flights; the 1977 text prints 3.8, Table 12 3.84"),
    ("T12", 1977, "triad", "vel", "sd"): (
        3.28, "sample sd 3.28; the report's 2.93 is the population sd (2.94) of the same five values: "
              "the only group where the report seems to have divided by n"),
    ("T11", 1978, "tetrad", "pos", "mean"): (
        4.75, "the two tetrad flights give 4.745; 5.04 +- 0.77 is reproduced exactly by the two tetrad "
              "flights plus the 12/8 triad flight (5.04, 0.77): the report counted 12/8 in both groups"),
    ("T11", 1978, "tetrad", "pos", "sd"): (0.81, "see the 1978 tetrad mean (with 12/8: 0.77)"),
    ("T12", 1978, "triad", "vel", "sd"): (
        1.61, "the two usable triad flights give 1.61; the 1978 text prints 1.6, Table 12 1.8 "
              "(Table 12's 1978 deviations look exchanged: tetrad 1.81 where it prints triad 1.8)"),
    ("T12", 1978, "tetrad", "vel", "mean"): (6.63, "the 1978 text prints 6.63, Table 12 6.68"),
    ("T12", 1978, "tetrad", "vel", "sd"): (1.81, "the 1978 text prints 1.8, Table 12 1.63"),
    ("T11", 1979, "triad", "pos", "mean"): (
        1.96, "the five triad flights give 1.96 +- 0.78 (text and Table 11: 2.2 +- 1.1); no subset "
              "or reassignment of the 1979 rows reproduces both; velocities of the same rows reproduce"),
    ("T11", 1979, "triad", "pos", "sd"): (0.78, "see the 1979 triad mean"),
    ("T11", 1979, "tetrad", "pos", "sd"): (0.90, "the six tetrad flights give 0.90 (mean 2.59 reproduces)"),
    ("T11", 1980, "triad", "pos", "mean"): (
        3.04, "the seven triad flights give 3.04 (sd 1.10 reproduces, so do their velocities 5.36 +- 2.62); "
              "adding the 5/21 tetrad diagnostic flight gives 3.14 +- 1.06"),
    ("T11", "total", "all", "pos", "mean"): (
        2.46, "the 34 counted flights give 2.46 +- 1.49; no subset within two rows of "
              "them reproduces 2.66"),
    ("T11", "total", "all", "pos", "sd"): (1.49, "1.492 against 1.48: see the total position mean"),
    ("T12", "total", "all", "vel", "mean"): (5.19, "the 34 counted flights give 5.19 +- 2.69"),
    ("T12", "total", "all", "vel", "sd"): (2.69, "see the total velocity mean"),
    ("conclusions", "total", "all", "growth", "mean"): (
        1.89, "the 32 counted flights with an error growth give 1.89 +- 1.13 (1977 6/9 ... 1980 6/02)"),
    ("conclusions", "total", "all", "growth", "sd"): (1.13, "see the error-growth mean"),
}

QUANTITY = {"pos": "report_final_position_error_nmi", "vel": "report_final_velocity_error_kn",
            "growth": "report_error_growth_kn"}


def _group(year, mode, source):
    if source == "T14":
        rows = [r for r in ROWS if r.table == 14]
    else:
        rows = [r for r in ROWS if r.kind == "flight"]
        if year != "total":
            rows = [r for r in rows if r.year == year]
        if mode != "all":
            rows = [r for r in rows if r.mode == mode]
    return [r for r in rows if r.in_report_stats]


def recompute(key) -> float:
    source, year, mode, qty, stat = key
    vals = np.array([getattr(r, QUANTITY[qty]) for r in _group(year, mode, source)])
    vals = vals[np.isfinite(vals)]
    return float(vals.mean() if stat == "mean" else vals.std(ddof=1))


def _half_unit(text: str) -> float:
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** -decimals + 1e-9


@pytest.mark.parametrize("key", sorted(PRINTED, key=str), ids=lambda k: "-".join(map(str, k)))
def test_printed_statistics_recomputed_from_the_file(key):
    printed = float(PRINTED[key])
    got = recompute(key)
    if key in EXCEPTIONS:
        listed, reason = EXCEPTIONS[key]
        assert reason
        assert abs(got - listed) <= 0.005 + 1e-9, f"the file gives {got:.3f}, listed {listed}"
        assert abs(got - printed) > _half_unit(PRINTED[key]), "listed as an exception but reproduces"
    else:
        assert abs(got - printed) <= _half_unit(PRINTED[key]), f"file {got:.4f} vs report {PRINTED[key]}"


def test_every_exception_is_a_printed_figure():
    assert set(EXCEPTIONS) <= set(PRINTED)


def test_counted_rows_are_the_report_program():
    """34 flights in Tables 11/12 (the text's program of 34 flights): all but the two
    1978 flights with an invalid reference and the three 1980 malfunction/diagnostic rows."""
    counted = [r.flight_id for r in ROWS if r.kind == "flight" and r.in_report_stats]
    assert len(counted) == 34
    left_out = {r.flight_id for r in ROWS if r.kind == "flight" and not r.in_report_stats}
    assert left_out == {"F78-1117", "F78-1207", "F80-0515", "F80-0521", "F80-0529"}
    assert all(r.malfunction for r in ROWS if r.flight_id in left_out)


def test_rows_per_table():
    count = {t: sum(r.table == t for r in ROWS) for t in (3, 5, 7, 9, 13, 14)}
    assert count == {3: 12, 5: 6, 7: 11, 9: 10, 13: 35, 14: 8}
    assert {r.aircraft for r in ROWS if r.table == 3} == {"UH-1B"}
    assert {r.aircraft for r in ROWS if r.table in (5, 7, 9)} == {"UH-1H"}
    assert {r.aircraft for r in ROWS if r.kind == "lab"} == {"LAB"}
    assert {r.mode for r in ROWS if r.table == 14} == {"triad"}


#: Durations the text of each year's section prints: (rows, quantity, printed, tolerance).
DURATIONS = [
    ("1977 mean flight (navigation) duration 1.06 h", "F77-*", "nav_duration_s", "mean", 1.06, 0.005),
    ("1978 usable navigation 5.8 h", "F78-1122,F78-1208,F78-1213,F78-1221", "nav_duration_s", "sum", 5.8, 0.05),
    ("1978 average flight duration about 1.3 h", "F78-*", "flight_duration_s", "mean", 1.3, 0.05),
    ("1979 total navigation 10 h", "F79-*", "nav_duration_s", "sum", 10.0, 0.05),
    ("1979 average flight duration 0.85 h", "F79-*", "flight_duration_s", "mean", 0.85, 0.005),
    ("1980 average flight duration 1.62 h", "F80-*", "nav_duration_s", "mean", 1.62, 0.005),
]


@pytest.mark.parametrize("what,sel,col,stat,printed,tol", DURATIONS, ids=[d[0] for d in DURATIONS])
def test_durations_of_the_text(what, sel, col, stat, printed, tol):
    vals = np.array([getattr(r, col) for r in select(ROWS, sel)]) / 3600.0
    got = vals.sum() if stat == "sum" else vals.mean()
    assert abs(got - printed) <= tol, f"{what}: file {got:.3f} h"


def test_1977_navigation_hours_exception():
    """The 1977 text's 17.86 navigation hours for the 12 tests does not reproduce: the 12
    navigation durations of Table 3 sum to 12.77 h (the figure may count ground tests)."""
    assert sum(r.nav_duration_s for r in select(ROWS, "F77-*")) / 3600 == pytest.approx(12.77, abs=0.005)


#: Rows whose printed RSS does not follow from their printed components, and why.
RSS_EXCEPTIONS = {
    ("F77-0610", "pos"): "components .4 .4 give 0.57, RSS printed 0.69 (digits lost in the OCR)",
    ("F78-1117", "vel"): "north -29.875 ft/s is -17.70 kn; Table 5's own knots value -17.77 and the RSS 17.79 "
                         "follow from -29.99 ft/s (kept as printed)",
    ("F80-0401a", "pos"): "components -2.04, 0.81 give 2.19, RSS printed 2.23 (kept as printed: the RSS is "
                          "the figure Table 11 averages)",
}


def _rss_cases():
    for r in ROWS:
        if math.isfinite(r.report_final_north_velocity_error_ft_per_s):
            vn, ve = r.report_final_north_velocity_error_ft_per_s, r.report_final_east_velocity_error_ft_per_s
            yield r, "vel", math.hypot(vn, ve) / FT_PER_S_PER_KN, r.report_final_velocity_error_kn, 0.011
        if math.isfinite(r.report_final_north_position_error_nmi):
            pn, pe = r.report_final_north_position_error_nmi, r.report_final_east_position_error_nmi
            # components printed to 0.01 (0.1 on some 1977 rows): their rounding moves the RSS
            tol = 0.051 if r.table == 3 else 0.011
            yield r, "pos", math.hypot(pn, pe), r.report_final_position_error_nmi, tol


@pytest.mark.parametrize("row,qty,rss,printed,tol", list(_rss_cases()),
                         ids=[f"{c[0].flight_id}-{c[1]}" for c in _rss_cases()])
def test_rss_follows_from_the_components(row, qty, rss, printed, tol):
    """A transcription check the report allows row by row: the RSS column against the
    north and east columns (velocity components in ft/s, the RSS in knots)."""
    if (row.flight_id, qty) in RSS_EXCEPTIONS:
        assert abs(rss - printed) > tol
    else:
        assert abs(rss - printed) <= tol * max(1.0, printed / 20), f"{row.flight_id}: {rss:.3f} vs {printed}"


def test_ids_dates_and_ordering():
    for r in ROWS:
        m = re.fullmatch(r"([FL])(\d\d)-(\d\d)(\d\d)([a-z]|-\d)?", r.flight_id)
        assert m, r.flight_id
        assert (m[1] == "F") == (r.kind == "flight")
        assert int(m[2]) == r.year % 100 and int(m[3]) == r.date.month and int(m[4]) == r.date.day


# ----------------------------------------------------------------------- the loader
def test_select():
    assert [r.flight_id for r in select(ROWS, "F80-0401a,F80-0401b")] == ["F80-0401a", "F80-0401b"]
    assert len(select(ROWS, "1978")) == 6
    assert len(select(ROWS, "lab")) == 43
    assert len(select(ROWS, "flight,L79-*")) == 39 + 2
    assert select(ROWS, None) == ROWS
    with pytest.raises(TetradError) as e:
        select(ROWS, "F77-0609,F99-0101")
    assert str(e.value) == ("--flights: 'F99-0101' matches no row of the campaign (ids such as F77-0609, "
                            "years, flight, lab, or patterns such as F79-*)")


def _write(tmp_path, rows_text: list[str], header=None) -> Path:
    header = header or ",".join(c.name for c in COLUMNS)
    p = tmp_path / "camp.csv"
    p.write_text("# a comment\n" + header + "\n" + "\n".join(rows_text) + "\n")
    return p


def _row(**over) -> str:
    vals = {c.name: "" for c in COLUMNS}
    vals.update(flight_id="F77-0609", kind="flight", table="3", year="1977", date="1977-06-09",
                aircraft="UH-1B", mode="triad", align_duration_min="10", nav_duration_s="4320",
                area="south-bay", in_report_stats="true")
    vals.update(over)
    return ",".join(vals[c.name] for c in COLUMNS)


def test_a_good_file_loads(tmp_path):
    rows = load_campaign(_write(tmp_path, [_row()]))
    assert rows[0].nav_duration_s == 4320.0 and math.isnan(rows[0].flight_duration_s)
    assert rows[0].line == 3 and rows[0].in_report_stats is True


@pytest.mark.parametrize("over,message", [
    ({"nav_duration_s": "4320s"}, "row 3: column nav_duration_s: not a number: '4320s'"),
    ({"kind": "sim"}, "row 3: column kind: unknown value 'sim' (allowed: flight, lab)"),
    ({"aircraft": "UH-60"}, "row 3: column aircraft: unknown value 'UH-60' (allowed: UH-1B, UH-1H, LAB)"),
    ({"mode": "dual"}, "row 3: column mode: unknown value 'dual' (allowed: tetrad, triad)"),
    ({"date": "1977-13-01"}, "row 3: column date: not a date (YYYY-MM-DD): '1977-13-01'"),
    ({"in_report_stats": "yes"}, "row 3: column in_report_stats: must be true or false, got 'yes'"),
    ({"year": "1978"}, "row 3: column year: year 1978 is not the year of the date 1977-06-09"),
    ({"table": "4"}, "row 3: column table: unknown value '4' (allowed: 3, 5, 7, 9, 13, 14)"),
])
def test_bad_cells(tmp_path, over, message):
    p = _write(tmp_path, [_row(**over)])
    with pytest.raises(TetradError) as e:
        load_campaign(p)
    assert str(e.value) == f"{p}: {message}"
    assert e.value.exit_code == 2 and "\n" not in str(e.value)


def test_duplicate_id(tmp_path):
    p = _write(tmp_path, [_row(), _row()])
    with pytest.raises(TetradError) as e:
        load_campaign(p)
    assert str(e.value) == f"{p}: row 4: column flight_id: duplicate id 'F77-0609' (first on row 3)"


def test_missing_column(tmp_path):
    header = ",".join(c.name for c in COLUMNS if c.name != "nav_duration_s")
    p = _write(tmp_path, [], header=header)
    with pytest.raises(TetradError) as e:
        load_campaign(p)
    assert str(e.value) == f"{p}: missing column nav_duration_s"


def test_short_row_and_missing_file(tmp_path):
    p = _write(tmp_path, ["F77-0609,flight,3"])
    with pytest.raises(TetradError) as e:
        load_campaign(p)
    assert str(e.value) == f"{p}: row 3: 3 fields, the header has {len(COLUMNS)}"
    with pytest.raises(TetradError) as e:
        load_campaign(tmp_path / "nope.csv")
    assert str(e.value) == f"{tmp_path / 'nope.csv'}: no such campaign file"


def test_docs_column_table_is_the_spec():
    doc = (Path(__file__).parents[2] / "docs" / "campaign.md").read_text()
    assert columns_markdown() in doc
