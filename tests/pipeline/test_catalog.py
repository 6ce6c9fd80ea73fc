"""``tetrad catalog``: the reference catalogue as tables, row for row from reference.catalog."""

from __future__ import annotations

from pipeline import cli
from reference import catalog
from tetradcore.units import FT_M


def _lines(capsys, *args):
    assert cli.main(["catalog", *args]) == 0
    return capsys.readouterr().out.splitlines()


def test_landmarks_table_row_for_row(capsys):
    lines = _lines(capsys, "landmarks")
    marks = catalog.landmarks()
    assert lines[0] == f"LANDMARKS (plan keys to/at/start): {len(marks)}"
    assert lines[1].split()[:2] == ["no.", "short"]
    assert len(lines) == 2 + len(marks)
    for line, m in zip(lines[2:], marks):
        cells = line.split()
        assert cells[0] == str(m.number) and cells[1] == m.short and m.name in line
        assert float(cells[-4]) == round(m.lat_deg, 5) and float(cells[-3]) == round(m.lon_deg, 5)
        assert int(cells[-2]) == round(m.alt_m / FT_M) and cells[-1] == m.kind
        assert catalog.landmark(cells[1]) == m          # what the table shows is a name a plan can use


def test_stations_table_has_frequency_and_tape_code(capsys):
    lines = _lines(capsys, "stations")
    stations = catalog.stations()
    assert lines[0] == f"DME/TACAN STATIONS (plan key station): {len(stations)}" and len(lines) == 2 + len(stations)
    for line, s in zip(lines[2:], stations):
        assert line.startswith(s.name)
        cells = line[len(s.name):].split()
        assert float(cells[0]) == s.freq_mhz and int(cells[1]) == s.freq_code == catalog.freq_to_code(s.freq_mhz)
        assert catalog.station(s.name) == s


def test_all_tables_by_default(capsys):
    lines = _lines(capsys)
    titles = [lines[0]] + [lines[i + 1] for i, ln in enumerate(lines) if ln == ""]   # a blank line between tables
    assert [t.rsplit(":", 1)[0] for t in titles] == ["LANDMARKS (plan keys to/at/start)",
                                                 "DME/TACAN STATIONS (plan key station)", "OTHER SITES"]
    assert lines.count("") == 2
    assert any(ln.startswith("Crows Landing TACAN") for ln in lines)


def test_unknown_table_is_a_usage_error(capsys):
    assert cli.main(["catalog", "airports"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tetrad catalog: argument table: invalid choice: 'airports'") and err.count("\n") == 1
