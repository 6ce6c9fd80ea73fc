"""Writer and reader are inverses: runs, observer marks, fast frames and schedules,
statuses of odd structures, and the writer's refusals."""

from __future__ import annotations

import numpy as np
import pytest

from tapeformat import (
    HEADER,
    Item,
    RunData,
    TapeFormatError,
    build_items,
    iter_items,
    pack_fast,
    read_tape,
    serialize,
    tape_bytes,
    write_tape,
)
from tapeformat.layout import FAST_BY_NAME, MODE_BITS, fastdesc_word, pack_bits
from tapeformat.words import words_to_bytes
from tests.support.tape_runs import small_run


def test_two_runs_round_trip(tmp_path):
    r1, f1 = small_run(1, 1, align=3, nav=6, names=("gsum1", "gsum2", "p", "ax", "headingf"), d=2,
                       marks=(3, 5))
    r2, f2 = small_run(2, 2, align=2, nav=4, names=("asum4", "vnf"), d=5, marks=(4,))
    path = tmp_path / "t.tap"
    assert write_tape(path, [r1, r2]) is None
    tape = read_tape(path)
    assert [run.header["run"] for run in tape.runs] == [1, 2] and tape.logical_end and tape.end_of_medium
    c = tape.counts()
    assert c["rejected"] == 0 and c["repaired"] == 0 and c["observer_marks"] == 3
    assert not tape.lost_data
    for run, rd, frames, d in ((tape.runs[0], r1, f1, 2), (tape.runs[1], r2, f2, 5)):
        n = len(rd.slow["block"])
        assert len(run) == n
        np.testing.assert_array_equal(run.slow["block"], rd.slow["block"])
        np.testing.assert_allclose(run.slow["lat"], rd.slow["lat"], atol=180 / 2**31)
        np.testing.assert_allclose(run.slow["vn"], rd.slow["vn"], atol=2**-4)
        np.testing.assert_array_equal(run.slow["dme0_tag_cs"], rd.slow["dme0_tag_cs"])
        # observer marks: byte offset and the row that follows
        assert [int(r) for r in run.marks[:, 1]] == list(rd.marks)
        assert list(np.flatnonzero(run.rows.mark_before)) == list(rd.marks)
        # fast frames: navigation records only, F = 40/D frames each, frame times
        nav = np.flatnonzero(run.slow["mode"] & 1)
        f = 40 // d
        assert len(run.fast) == nav.size * f
        np.testing.assert_array_equal(run.fast.row, np.repeat(nav, f))
        np.testing.assert_array_equal(run.fast.frame, np.tile(np.arange(f), nav.size))
        t_block = np.repeat(run.slow["mtime"][nav], f)
        np.testing.assert_allclose(run.fast.mtime_s, t_block - (f - 1 - run.fast.frame) * d * 0.025)
        for nm, v in frames.items():
            var = FAST_BY_NAME[nm]
            want = v[nav].ravel()
            if var.type == "wrap16":
                np.testing.assert_array_equal(run.fast.raw[nm], want % 65536)
            else:
                np.testing.assert_allclose(run.fast.value(nm), want, atol=var.scale / 2)
        assert run.rows.offset[0] == run.header_offset + 512 + 8 + 4


def test_alignment_records_have_no_fast_words():
    r, _ = small_run(1, 3, align=2, nav=1, d=1, names=("gsum1",), marks=())
    items = build_items([r])
    sizes = [len(i.data) for i in items if i.kind == "record"]
    assert sizes == [512, 128, 128, 128 + 2 * 40]


def test_schedule_change_inside_a_run():
    n = 4
    fd0, fd1 = fastdesc_word(1, 10), fastdesc_word(2, 20)
    slow = {"block": np.arange(n), "mode": 1, "mtime": np.arange(n) + 1.0,
            "fastdesc": [fd0, fd0, fd1, fd1], "schedix": [0, 0, 1, 1]}
    a = pack_fast([0o131], {"p": np.full((n, 4), 1.5)})
    b = pack_fast([0o101, 0o134], {"gsum1": np.full((n, 2), 7), "ax": np.full((n, 2), -0.5)})
    fast = np.zeros((n, 4), np.uint16)
    fast[:2] = a[:2]
    fast[2:] = b[2:]
    addr = np.zeros((4, 16), int)
    addr[0, 0] = 0o131
    addr[1, :2] = [0o101, 0o134]
    hdr = {"nsched": 2, "sched_fastdesc": [fd0, fd1, 0, 0], "sched_start_s": [0, 2, 0, 0], "sched_addr": addr}
    run = read_tape(tape_bytes([RunData(hdr, slow, fast)])[0]).runs[0]
    assert run.fast.names == ["p", "gsum1", "ax"]
    assert list(run.fast.row) == [0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 3, 3]
    np.testing.assert_array_equal(run.fast.present["p"], [True] * 8 + [False] * 4)
    np.testing.assert_array_equal(run.fast.value("ax")[8:], -0.5)
    assert np.isnan(run.fast.value("ax")[:8]).all()


def test_writer_refusals():
    r, _ = small_run(1, 1)
    with pytest.raises(TapeFormatError, match="more than the recorder's 640"):
        build_items([RunData({}, {"mode": 1, "fastdesc": fastdesc_word(16, 1)}, np.zeros((1, 640), np.uint16))])
    with pytest.raises(TapeFormatError, match="observer mark before record 0"):
        build_items([RunData(r.header, r.slow, r.fast, marks=[0])])
    with pytest.raises(TapeFormatError, match="needs fast words of shape"):
        build_items([RunData(r.header, r.slow, None)])
    with pytest.raises(TapeFormatError, match="unknown fast-variable address 177"):
        pack_fast([0o177], {})
    with pytest.raises(TapeFormatError, match="at least one run"):
        build_items([])


def test_budget_allows_exactly_640_words():
    fd = fastdesc_word(16, 1)  # 64 + 640 > 640: refused
    with pytest.raises(TapeFormatError, match="needs 704 words a second"):
        build_items([RunData({}, {"mode": 1, "fastdesc": fd}, np.zeros((1, 640), np.uint16))])
    ok = fastdesc_word(14, 1)  # 64 + 560 = 624 words: accepted
    build_items([RunData({}, {"mode": 1, "fastdesc": ok}, np.zeros((1, 560), np.uint16))])


@pytest.mark.parametrize("nav", [4, 30])   # 30: the records after the marks come in bulk
def test_double_mark_with_lost_record_between_continues(nav):
    r, _ = small_run(1, 1, align=2, nav=nav, marks=(2, 3))
    items = build_items([r])
    # drop the record between the two observer marks: TM TM inside the run
    recs = [i for i, it in enumerate(items) if it.kind == "record"]
    del items[recs[3]]
    tape = read_tape(serialize(items))
    assert tape.logical_end and len(tape.runs[0]) == nav + 1
    assert tape.counts()["observer_marks"] == 2
    assert tape.runs[0].rows.block_gap.sum() == 1
    assert tape.runs[0].marks[:, 1].tolist() == [2, 2]


def test_undecodable_header_and_data_before_any_header():
    r, _ = small_run(1, 1, align=1, nav=2, marks=())
    items = build_items([r])
    junk = np.zeros(256, np.uint16)                  # 512 bytes, not TETRAD
    items[0] = Item("record", data=words_to_bytes(junk))
    tape = read_tape(serialize(items))
    run = tape.runs[0]
    assert run.header is None and run.header_reason == "undecodable header"
    assert len(run) == 3 and run.fast.names == ["word0", "word1"]
    assert tape.records.reason[0] == "undecodable header" and tape.lost_data
    # data with no header at all
    tape = read_tape(serialize(items[2:]))
    assert tape.runs[0].header is None and len(tape.runs[0]) == 3


def test_records_after_logical_end_are_reported():
    r, _ = small_run(1, 1, align=1, nav=1, marks=())
    img = tape_bytes([r], end_of_medium=False)[0] + b"\x05\x00\x00\x00hello\x00\x05\x00\x00\x00"
    tape = read_tape(img)
    assert tape.records.reason[-2] == "after logical end"
    assert [i.kind for i in iter_items(img)][-2:] == ["record", "end"]


def test_header_decodes_every_key_and_bad_flag_is_kept():
    r, _ = small_run(1, 1, align=1, nav=1, marks=())
    items = build_items([r])
    items[2].bad = True                                # drive-flagged but intact
    tape = read_tape(serialize(items))
    assert set(tape.runs[0].header) == set(HEADER.keys())
    assert tape.runs[0].rows.bad_record.tolist() == [True, False]
    assert tape.records.reason[2] == "drive error flag, content clean"
    assert pack_bits(MODE_BITS, nav=1, tetrad=1) == 3


def test_writer_reproduces_the_golden_fixture():
    """tests/fixtures/tiny.tap (two runs, marks, fast data) guards the format against drift."""
    from pathlib import Path

    from tests.support.tape_runs import tiny_runs

    golden = (Path(__file__).parents[1] / "fixtures" / "tiny.tap").read_bytes()
    assert tape_bytes(tiny_runs())[0] == golden
    assert golden[:6] == b"\x00\x02\x00\x00\xab\xba"          # 512-byte header, ~"TE"
    assert golden[-12:] == b"\x00" * 8 + b"\xff" * 4           # TM TM EOM
    tape = read_tape(golden)
    assert [len(r) for r in tape.runs] == [3, 3] and tape.counts()["observer_marks"] == 2
    assert tape.runs[1].fast.names == ["ax"] and len(tape.runs[1].fast) == 2 * 4
