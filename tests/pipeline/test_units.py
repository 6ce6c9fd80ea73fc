"""Units everywhere a user reads them: the provenance's unit map, DataFrame.attrs (plain
pandas and tetrad's reader and flight loader), pyarrow's field metadata, and
``tetrad units FILE`` (alias ``describe``) for parquet and JSON products."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from pipeline import cli
from pipeline.commands.units import unit_of_name
from pipeline.flightdir import load_flight
from tetradcore.io import atomic_write_json, provenance, read_parquet, read_provenance, write_parquet

UNITS = {"t_s": "s", "alt_m": "m", "vn_mps": "m/s", "nav": "bool"}


def _write(path):
    cols = {"t_s": np.arange(4.0), "alt_m": np.array([1.0, 2, 3, 4]), "vn_mps": np.zeros(4), "nav": np.ones(4, bool)}
    prov = provenance("fltst", ["tape.tap", "-o", "x"], parameters={"every_s": 60.0}, quality={"gaps": 0})
    write_parquet(path, cols, UNITS, prov, descriptions={"alt_m": "altitude above the ellipsoid"})
    return prov


def test_every_reader_sees_the_units(tmp_path):
    path = tmp_path / "state.parquet"
    prov = _write(path)
    want_prov = {**prov, "units": UNITS}
    # plain pandas, no tetrad code in the read
    plain = pd.read_parquet(path)
    assert plain.attrs["units"] == UNITS and plain.attrs["tetrad"] == want_prov
    # pyarrow: field metadata, and the unit map in the provenance
    schema = pq.read_schema(path)
    assert {f.name: f.metadata[b"unit"].decode() for f in schema} == UNITS
    assert json.loads(schema.metadata[b"tetrad"])["units"] == UNITS
    assert read_provenance(path) == want_prov
    # tetrad's reader and the flight loader
    df = read_parquet(path)
    assert df.attrs["units"] == UNITS and df.attrs["tetrad"]["stage"] == "fltst"
    flight = load_flight(tmp_path, need=("state",), want=())
    assert flight.state.attrs["units"] == UNITS and flight.state.attrs["tetrad"]["parameters"] == {"every_s": 60.0}


def test_a_file_without_the_unit_map_still_gives_units(tmp_path):
    """Files written before the unit map joined the provenance: units from the field metadata."""
    import pyarrow as pa

    path = tmp_path / "old.parquet"
    field = pa.field("t_s", pa.float64(), metadata={b"unit": b"s"})
    pq.write_table(pa.Table.from_arrays([pa.array([0.0, 1.0])], schema=pa.schema([field], metadata={b"tetrad": b"{}"})), path)
    df = read_parquet(path)
    assert df.attrs == {"tetrad": {}, "units": {"t_s": "s"}}


def test_units_command_on_parquet(tmp_path, capsys):
    path = tmp_path / "state.parquet"
    _write(path)
    assert cli.main(["units", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{path}: parquet, 4 rows, 4 columns"
    assert lines[1].split() == ["column", "dtype", "unit", "description"]
    assert lines[2].split() == ["t_s", "double", "s"]
    assert lines[3].split() == ["alt_m", "double", "m", "altitude", "above", "the", "ellipsoid"]
    assert lines[5].split() == ["nav", "bool", "bool"]
    assert lines[6] == "provenance:"
    assert lines[7].split() == ["stage", "fltst"]
    assert lines[9].split() == ["argv", "tape.tap", "-o", "x"]
    assert lines[-2].split() == ["parameters", '{"every_s":', "60.0}"]


def test_describe_is_units_and_reads_json_products(tmp_path, capsys):
    path = tmp_path / "tiltdrift.json"
    atomic_write_json(path, {"north": {"drift_deg_per_hr": 0.01, "tilt_deg": 0.001}, "error_growth_knots": 1.1,
                             "n_samples": 64, "provenance": provenance("gtonyk", ["DIR"])})
    assert cli.main(["describe", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{path}: JSON, 4 members (units from the member names)"
    assert [ln.split() for ln in lines[2:6]] == [["north.drift_deg_per_hr", "float", "deg/hr"],
                                                 ["north.tilt_deg", "float", "deg"],
                                                 ["error_growth_knots", "float", "kn"], ["n_samples", "int", "-"]]
    assert lines[7].split() == ["stage", "gtonyk"]


def test_units_of_names():
    assert [unit_of_name(n) for n in ("t_s", "drift_deg_per_hr", "abias_ftps2", "dn_err_nmi", "gpmax_counts",
                                      "mode", "_s", "freq_mhz")] == ["s", "deg/hr", "ft/s^2", "n.mi.", "count",
                                                                     "", "", "MHz"]


def test_units_of_a_bad_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "x.json"
    bad.write_text("[1, 2]")
    assert cli.main(["units", str(bad)]) == 2
    assert capsys.readouterr().err == f"tetrad units: {bad}: expected a JSON object at the top level\n"
    assert cli.main(["units", str(tmp_path / "none.parquet")]) == 2
    assert capsys.readouterr().err == f"tetrad units: {tmp_path / 'none.parquet'}: no such file\n"
