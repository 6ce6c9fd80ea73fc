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
    assert sorted(q.name for q in tmp_path.iterdir()) == ["x.json"]          # no temporary left


def test_temporary_names_are_unique_per_process_and_call(tmp_path):
    from tetradcore.atomic import tmp_path_for

    target = tmp_path / "plot.png"
    names = {tmp_path_for(target, suffix=".png") for _ in range(50)}
    assert len(names) == 50
    assert all(n.parent == tmp_path and n.name.startswith(".plot.png.") and n.suffix == ".png" for n in names)


def test_two_processes_writing_one_file_never_collide(tmp_path):
    """Both writers finish, the file is one of the two whole versions, no temporary is left."""
    import subprocess
    import sys

    code = ("import sys; from tetradcore.io import atomic_write_bytes\n"
            "for _ in range(300): atomic_write_bytes(sys.argv[1], sys.argv[2].encode() * 20000)\n")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "f.bin"), tag]) for tag in "ab"]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    assert (tmp_path / "f.bin").read_bytes() in (b"a" * 20000, b"b" * 20000)
    assert [q.name for q in tmp_path.iterdir()] == ["f.bin"]


def test_parquet_body_damage_is_one_line_naming_the_file(tmp_path):
    """Page checksums written and verified: a flipped byte inside the data pages (footer
    intact) is a TetradError naming the file, never wrong numbers."""
    p = tmp_path / "state.parquet"
    rng = np.random.default_rng(4)
    io.write_parquet(p, {"t_s": np.arange(20000.0), "x_m": rng.normal(size=20000)}, {"t_s": "s", "x_m": "m"}, {})
    good = io.read_parquet(p)
    raw = bytearray(p.read_bytes())
    import pyarrow.parquet as pq

    meta = pq.ParquetFile(p).metadata
    col = meta.row_group(0).column(1)
    start = min(o for o in (col.dictionary_page_offset, col.data_page_offset) if o is not None)
    raw[start + col.total_compressed_size // 2] ^= 0x55             # inside x_m's pages
    p.write_bytes(bytes(raw))
    with pytest.raises(TetradError, match=r"state.parquet: corrupt parquet file") as exc:
        io.read_parquet(p)
    assert "\n" not in str(exc.value)
    assert len(good) == 20000


# --- the streaming writer ------------------------------------------------------------------------


def _cols(k0, n):
    return {"t_s": np.arange(k0, k0 + n, dtype=float), "n": np.arange(k0, k0 + n) * 3}


UNITS = {"t_s": "s", "n": "1"}


@pytest.mark.parametrize("groups", [1, 3])
def test_parquet_stream_writes_row_groups_with_units_checksums_and_final_provenance(tmp_path, groups):
    """Row groups appended one by one read back as the whole table, with units, the
    provenance given at close (not before) and page checksums; one row group is the very
    file write_parquet writes."""
    path = tmp_path / "s.parquet"
    prov = io.provenance("test", ["x"], None, {"a": 1}, {"rows": 10 * groups})
    with io.ParquetStream(path, UNITS) as ws:
        for g in range(groups):
            ws.write(_cols(10 * g, 10))
            assert not path.exists()                         # nothing under the final name before close
        ws.close(prov)
    assert [p.name for p in tmp_path.iterdir()] == ["s.parquet"]
    assert pq.ParquetFile(path).num_row_groups == groups
    df = io.read_parquet(path)
    assert df["t_s"].tolist() == list(np.arange(10.0 * groups)) and df["n"].tolist() == list(np.arange(10 * groups) * 3)
    assert io.read_units(path) == UNITS and io.read_provenance(path) == {**json.loads(json.dumps(prov)), "units": UNITS}
    assert io.read_parquet(path).attrs["units"] == UNITS
    io.write_parquet(tmp_path / "w.parquet", _cols(0, 10 * groups), UNITS, prov)
    ref = pq.read_table(tmp_path / "w.parquet")
    assert pq.read_table(path).equals(ref) and pq.read_schema(path).equals(ref.schema, check_metadata=True)
    if groups == 1:
        assert path.read_bytes() == (tmp_path / "w.parquet").read_bytes()
    # the page checksums are written: damage in a data page is caught on reading
    raw = bytearray(path.read_bytes())
    raw[8] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(TetradError, match="s.parquet: corrupt parquet file"):
        io.read_parquet(path)


def test_parquet_stream_refuses_a_row_group_of_other_columns(tmp_path):
    ws = io.ParquetStream(tmp_path / "s.parquet", UNITS)
    ws.write(_cols(0, 4))
    with pytest.raises(ValueError, match=r"row group 2, column 2: 'n' \(double\) where the first row group has 'n' \(int64\)"):
        ws.write({"t_s": np.zeros(2), "n": np.zeros(2)})
    ws.abort()
    assert list(tmp_path.iterdir()) == []


def test_parquet_stream_interrupted_leaves_no_file_and_keeps_the_old_one(tmp_path):
    path = tmp_path / "s.parquet"
    io.write_parquet(path, _cols(0, 3), UNITS, {"old": True})
    with pytest.raises(RuntimeError):
        with io.ParquetStream(path, UNITS) as ws:
            ws.write(_cols(0, 5))
            ws.write(_cols(5, 5))
            raise RuntimeError("killed")
    assert [p.name for p in tmp_path.iterdir()] == ["s.parquet"]
    assert io.read_provenance(path) == {"old": True, "units": UNITS} and len(io.read_parquet(path)) == 3


def test_parquet_stream_with_provenance_known_at_the_start(tmp_path):
    """``prov`` given up front: one pass, several row groups, the same content and
    metadata as the two-pass file; ``close`` refuses a second provenance."""
    import pyarrow.parquet as pq

    from tetradcore.io import ParquetStream, read_parquet, read_provenance

    prov = {"stage": "test", "quality": {"rows": 6}}
    parts = [{"t_s": np.arange(3.0) + 3 * k, "run": np.full(3, k, np.int64)} for k in range(2)]
    one, two = tmp_path / "one.parquet", tmp_path / "two.parquet"
    with ParquetStream(one, {"t_s": "s", "run": "1"}, prov=prov) as out:
        for p in parts:
            out.write(p)
        with pytest.raises(ValueError, match="provenance given twice"):
            out.close(prov)
        out.close()
    with ParquetStream(two, {"t_s": "s", "run": "1"}) as out:
        for p in parts:
            out.write(p)
        out.close(prov)
    assert pq.ParquetFile(one).num_row_groups == 2
    assert read_parquet(one).equals(read_parquet(two))
    assert read_provenance(one) == read_provenance(two)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_numpy_columns_become_the_arrays_pyarrow_makes_without_pandas():
    """Numbers, booleans and datetime64 (NaT as null, tz for a UTC column) built from their
    buffers equal ``pa.array``'s; writing them does not import pandas."""
    import subprocess
    import sys

    import pyarrow as pa

    rng = np.random.default_rng(0)
    utc = np.array(["1979-03-15T12:30:00.120", "NaT"], dtype="datetime64[ms]")
    for values in (rng.normal(size=7), np.array([np.nan, 1.0]), np.arange(9), np.arange(5, dtype=np.int32),
                   np.arange(4, dtype=np.uint8), rng.random(13) < 0.5, np.zeros(0), rng.normal(size=(10, 3))[:, 1],
                   utc):
        got, want = io._arrow_array(values, "1"), pa.array(values)
        assert got.type == want.type and got.null_count == want.null_count
        if values.dtype.kind == "f":    # arrow's equality has NaN != NaN
            assert np.array_equal(got.to_numpy(), want.to_numpy(), equal_nan=True)
        else:
            assert got.equals(want)
    tz = io._arrow_array(utc, io.UTC_UNIT)
    assert tz.equals(pa.array(utc, type=pa.timestamp("ms", tz="UTC")))
    code = ("import sys, numpy as np; from tetradcore import io; "
            "io.write_parquet(sys.argv[1], {'t_s': np.arange(3.0), 'n': np.arange(3), 'ok': np.ones(3, bool)}, "
            "{'t_s': 's', 'n': '1', 'ok': 'bool'}, io.provenance('test', [])); print('pandas' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code, "/dev/null"], capture_output=True, text=True, timeout=60)
    assert res.stdout.split() == ["False"], res.stderr


def test_savefig_atomic_png_is_lossless_at_its_level_and_pil_kwargs_win(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    fig, ax = plt.subplots(figsize=(3, 2), dpi=80)
    ax.plot(np.sin(np.linspace(0, 20, 400)), lw=0.7)
    io.savefig_atomic(fig, tmp_path / "a.png", dpi=80)
    io.savefig_atomic(fig, tmp_path / "b.png", dpi=80, pil_kwargs={"compress_level": 0})
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba())
    plt.close(fig)
    for name in ("a.png", "b.png"):
        with Image.open(tmp_path / name) as im:
            np.testing.assert_array_equal(np.asarray(im.convert("RGBA")), pixels)
    # level 0 stores the rows uncompressed: the caller's pil_kwargs override PNG_COMPRESS_LEVEL
    assert (tmp_path / "b.png").stat().st_size > 5 * (tmp_path / "a.png").stat().st_size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.png"]      # no temporary left
