"""Shared parquet I/O: units, provenance, atomic writes, clear errors."""

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from tetradcore import io
from tetradcore.errors import TetradError


def test_parquet_round_trip_with_units_and_provenance(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    prov = io.provenance("fltst", ["x", "--run", "1"], {"tape": src}, {"run": 1}, {"words_repaired": np.int64(3)})
    cols = {"t_s": np.arange(5.0), "alt_m": np.linspace(0, 100, 5), "block": np.arange(5, dtype=np.int64)}
    out = tmp_path / "state.parquet"
    io.write_parquet(out, cols, {"t_s": "s", "alt_m": "m", "block": "1"}, prov)
    table = pq.read_table(out)
    assert table.schema.names == ["t_s", "alt_m", "block"]
    assert io.read_units(out) == {"t_s": "s", "alt_m": "m", "block": "1"}
    meta = io.read_provenance(out)
    assert meta["stage"] == "fltst"
    # SHA-256 of b"abc"
    assert meta["inputs"]["tape"]["sha256"] == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    assert meta["quality"]["words_repaired"] == 3
    df = pd.read_parquet(out)
    np.testing.assert_array_equal(df["alt_m"].to_numpy(), cols["alt_m"])


def test_every_column_needs_a_unit(tmp_path):
    with pytest.raises(ValueError, match="'x' has no unit"):
        io.write_parquet(tmp_path / "a.parquet", {"x": np.zeros(2)}, {}, {})


def test_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    out = tmp_path / "state.parquet"

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(io.pq, "write_table", boom)
    with pytest.raises(RuntimeError):
        io.write_parquet(out, {"t_s": np.zeros(3)}, {"t_s": "s"}, {})
    assert list(tmp_path.iterdir()) == []


def test_read_parquet_errors_name_file_and_problem(tmp_path):
    with pytest.raises(TetradError, match=r"state.parquet: no such file"):
        io.read_parquet(tmp_path / "state.parquet")
    bad = tmp_path / "bad.parquet"
    bad.write_text("not parquet")
    with pytest.raises(TetradError, match=r"bad.parquet: not a parquet file"):
        io.read_parquet(bad)
    good = tmp_path / "good.parquet"
    io.write_parquet(good, {"t_s": np.zeros(3)}, {"t_s": "s"}, {})
    with pytest.raises(TetradError, match=r"good.parquet: missing column 'dn_m'"):
        io.read_parquet(good, required=["t_s", "dn_m"])


def test_atomic_json(tmp_path):
    p = tmp_path / "x.json"
    io.atomic_write_json(p, {"a": np.float64(1.5), "b": np.arange(2)})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [0, 1]}
    assert not (tmp_path / "x.json.tmp").exists()
