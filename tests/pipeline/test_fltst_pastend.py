"""FLTST never says done while part of the tape is not in its output: data past the
logical end (marks inserted mid-tape) and a run split off by an undecodable record are
reported (exit 1, named in the LOST DATA line) and read with --past-logical-end / --run all."""

from __future__ import annotations

import struct

import pandas as pd
import pytest

from pipeline.commands import fltst
from tapeformat.simh import iter_items
from tests.support.fltst_tapes import RunSpec, write_run_tape


@pytest.fixture(scope="module")
def tapes(tmp_path_factory):
    d = tmp_path_factory.mktemp("pastend")
    write_run_tape(d / "clean.tap", (RunSpec(),))
    img = (d / "clean.tap").read_bytes()
    records = [it for it in iter_items(img) if it.kind == "record"]
    mid = records[len(records) // 2].offset
    (d / "marks.tap").write_bytes(img[:mid] + b"\0\0\0\0" * 300 + img[mid:])
    junk = struct.pack("<I", 512) + bytes(range(256)) * 2 + struct.pack("<I", 512)
    (d / "junk.tap").write_bytes(img[:mid] + junk + img[mid:])
    return d


def _blocks(folder) -> int:
    return len(pd.read_parquet(folder / "state.parquet"))


def test_marks_mid_tape_leave_data_past_the_logical_end(tapes, capsys):
    assert fltst.main([str(tapes / "clean.tap"), "-o", str(tapes / "c")]) == 0
    total = _blocks(tapes / "c")
    capsys.readouterr()
    assert fltst.main([str(tapes / "marks.tap"), "-o", str(tapes / "m")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "LOST DATA" in err and "past the logical end of tape from byte" in err
    kept = _blocks(tapes / "m")
    assert 0 < kept < total
    # reading on: the rest is a run of its own, which continues run 1
    assert fltst.main([str(tapes / "marks.tap"), "-o", str(tapes / "m2"), "--past-logical-end"]) == 1
    err = capsys.readouterr().err
    assert "run 2 (" in err and "continues run 1 and was not decoded (--run all)" in err
    assert fltst.main([str(tapes / "marks.tap"), "-o", str(tapes / "m3"), "--past-logical-end", "--run", "all"]) in (0, 1)
    assert _blocks(tapes / "m3" / "run1") + _blocks(tapes / "m3" / "run2") == total


def test_an_undecodable_record_splits_the_run_and_the_rest_is_reported(tapes, capsys):
    assert fltst.main([str(tapes / "clean.tap"), "-o", str(tapes / "c")]) == 0
    total = _blocks(tapes / "c")
    capsys.readouterr()
    assert fltst.main([str(tapes / "junk.tap"), "-o", str(tapes / "j")]) == 1
    err = capsys.readouterr().err
    assert "LOST DATA" in err and "continues run 1 and was not decoded (--run all)" in err
    assert fltst.main([str(tapes / "junk.tap"), "-o", str(tapes / "ja"), "--run", "all"]) == 1   # the junk record
    assert _blocks(tapes / "ja" / "run1") + _blocks(tapes / "ja" / "run2") == total
