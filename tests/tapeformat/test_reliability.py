"""Reader reliability: resynchronisation after unframed garbage, header NSCHED, block
numbers after lost and damaged records, reading past the logical end, streams."""

from __future__ import annotations

import numpy as np
import pytest

from tapeformat import read_tape, tape_bytes
from tapeformat.simh import iter_items
from tests.support.tape_runs import medium_runs

IMG, _ = tape_bytes(medium_runs())
CLEAN = read_tape(IMG)
RECORDS = [it for it in iter_items(IMG) if it.kind == "record"]


def _rows(tape):
    """(run, block) -> slow values of every used row."""
    out = {}
    for run in tape.runs:
        for i in range(len(run)):
            out[(run.index, int(run.slow["block"][i]))] = tuple(
                np.asarray(run.slow[k][i]).tobytes() for k in ("lat", "lon", "mtime", "tc2", "gstat"))
    return out


CLEAN_ROWS = _rows(CLEAN)


@pytest.mark.parametrize("nbytes", [1, 2, 3, 4, 5, 7])
@pytest.mark.parametrize("fill", [0x5A, 0x00, 0xFF, 0x80])
def test_unframed_garbage_before_a_record_loses_nothing(nbytes, fill):
    """1-3 stray bytes before a record merge with its length word; the resync starts at
    the byte after the last good item, so the record is found again.  (Four 0x00 bytes
    are a tape mark and four 0xFF bytes end of medium: real items, not garbage.)"""
    if fill == 0xFF and nbytes >= 4:
        pytest.skip("0xFFFFFFFF is end of medium")
    for r in RECORDS[1:40:3]:
        img = IMG[:r.offset] + bytes([fill] * nbytes) + IMG[r.offset:]
        tape = read_tape(img)
        assert _rows(tape) == CLEAN_ROWS, (r.offset, nbytes)
        assert tape.lost_data or (fill == 0 and nbytes == 4)   # the garbage is reported


# ------------------------------------------------------------------ header NSCHED
def _nsched_tape(value: int) -> bytes:
    """The medium tape with run 1's header NSCHED word set to ``value`` (protected
    block rebuilt, so only that word differs: what an unrepairable bit error does)."""
    from tapeformat.layout import HEADER, HEADER_WORDS
    from tapeformat.protect import protect, repair

    hdr = RECORDS[0]
    w = ~np.frombuffer(bytes(hdr.data), dtype=">u2").astype(np.uint16)
    data, _, _ = repair(w[None, :])
    data = data.copy()
    data[0, HEADER.by_name["nsched"].word] = value
    block = protect(data)[0]
    raw = (~block).astype(">u2").tobytes()
    assert len(raw) == 2 * HEADER_WORDS
    return IMG[:hdr.offset + 4] + raw + IMG[hdr.offset + 4 + len(raw):]


@pytest.mark.parametrize("value", [5, 9, 0x4001, 0xFFFF])
def test_header_nsched_above_4_is_clamped_and_flagged(tmp_path, value, capsys):
    from pipeline.commands import quicklook
    from pipeline.decode.state import scaled_header as _scaled_header

    img = _nsched_tape(value)
    tape = read_tape(img)
    run = tape.runs[0]
    assert run.header["nsched"] == 4 and run.header_status == "used"
    assert len(run.header_problems) == 1 and f"NSCHED reads {value}" in run.header_problems[0]
    assert run.header_problems[0] in run.notes and f"NSCHED reads {value}" in tape.records.note[0]
    # everything else decodes as on the clean tape
    assert _rows(tape) == CLEAN_ROWS
    for k, v in CLEAN.runs[0].header.items():
        if k != "nsched":
            np.testing.assert_array_equal(run.header[k], v, err_msg=k)
    # quicklook reports it (no IndexError), fltst's header summary takes the same 4
    path = tmp_path / "t.tap"
    path.write_bytes(img)
    assert quicklook.main([str(path), "--limit", "1", "--run", "1"]) == 0
    out = capsys.readouterr().out
    assert f"note: header NSCHED reads {value}, above 4" in out
    assert out.count("  schedule ") == 4
    assert _scaled_header(run.header, 1)["nsched"] == 4


# ------------------------------------------------------------------ block numbers
def _edited(edits: dict, lost=(), tc_edits=None, run_i=0, nav_start_utc=None):
    """The medium tape with run ``run_i``'s BLOCK words ``edits`` {record: value} and
    TC1 words ``tc_edits`` written wrong (what an unrepairable bit error leaves) and the
    records ``lost`` left out.  Returns (tape, clean record index of each used row)."""
    import copy

    from tapeformat import build_items, serialize
    from tapeformat.synth import _bcd_time

    runs = copy.deepcopy(medium_runs())
    slow = runs[run_i].slow
    true_block = np.array(slow["block"], dtype=np.int64).copy()
    if nav_start_utc is not None:     # move the run so that it crosses midnight
        n = true_block.size
        t = np.where(np.asarray(slow["mode"]) & 1, np.asarray(slow["mtime"]),
                     np.asarray(slow["mtime"]) - 2.0 * np.count_nonzero(~(np.asarray(slow["mode"]) & 1).astype(bool)))
        slow["tc1"], slow["tc2"] = _bcd_time(nav_start_utc + t[:n])
    blk = true_block.copy()
    for k, v in edits.items():
        blk[k] = v
    slow["block"] = blk
    if tc_edits:
        tc1 = np.broadcast_to(np.asarray(slow["tc1"]), blk.shape).copy()
        for k, v in tc_edits.items():
            tc1[k] = v
        slow["tc1"] = tc1
    items = build_items(runs)
    recs = [i for i, it in enumerate(items) if it.kind == "record" and it.tag and it.tag[0] == run_i and it.tag[1] >= 0]
    for k in sorted(lost, reverse=True):
        del items[recs[k]]
    tape = read_tape(serialize(items))
    return tape, true_block


@pytest.mark.parametrize("bit", [0, 1, 4, 9, 14, 15])
@pytest.mark.parametrize("nlost", [1, 2, 5])
def test_corrupt_block_right_after_a_gap_is_caught(bit, nlost):
    """Records 20.. lost, then a bit error in the next record's BLOCK word: the damaged
    row is rejected (not read as 65 536 lost blocks), every other row keeps its number."""
    n0 = len(CLEAN.runs[0])
    first = 20
    bad = first + nlost
    tb = np.array(CLEAN.runs[0].slow["block"], dtype=np.int64)
    tape, _ = _edited({bad: int(tb[bad]) ^ (1 << bit)}, lost=range(first, bad))
    run = tape.runs[0]
    assert len(run) == n0 - nlost - 1
    assert int(run.rows.block_gap.sum()) == nlost + 1
    keep = np.r_[0:first, bad + 1:n0]
    np.testing.assert_array_equal(run.slow["block"], tb[keep])
    np.testing.assert_array_equal(run.slow["lat"], CLEAN.runs[0].slow["lat"][keep])
    rej = tape.records.status == "rejected"
    assert list(tape.records.reason[rej]) == ["block counter inconsistent"]


def test_equal_block_words_are_not_a_full_wrap():
    """The BLOCK word of the record after a lost one reads as the one before the gap:
    one damaged row, not 65 535 lost blocks."""
    tb = np.array(CLEAN.runs[0].slow["block"], dtype=np.int64)
    tape, _ = _edited({31: int(tb[29])}, lost=[30])
    run = tape.runs[0]
    assert int(run.rows.block_gap.sum()) == 2 and int(run.rows.block_gap.max()) == 2
    assert "block counter inconsistent" in set(tape.records.reason)


def test_undamaged_record_between_damaged_neighbours_is_kept():
    """Both neighbours' BLOCK words damaged so that they read exactly 2 apart: the old
    rule rejected the good record in the middle; its time words vouch for it."""
    tb = np.array(CLEAN.runs[0].slow["block"], dtype=np.int64)
    tape, _ = _edited({24: int(tb[24]) + 500, 26: int(tb[24]) + 502})
    run = tape.runs[0]
    assert int(tb[25]) in set(run.slow["block"].tolist())
    assert set(run.slow["block"].tolist()) == set(tb.tolist()) - {int(tb[24]), int(tb[26])}
    assert int(run.rows.block_gap.sum()) == 2


def test_block_wrap_through_65535_and_midnight_with_damaged_time_codes():
    """A run whose BLOCK wraps through 65535 and whose time code crosses midnight, with
    garbled TC1 words next to the wrap: no row lost, no gap invented."""
    n0 = len(CLEAN.runs[0])
    blocks = {k: (65530 + k) % 65536 for k in range(n0)}
    tape, _ = _edited(blocks, tc_edits={13: 1234, 14: 359, 16: 2000}, nav_start_utc=86400 - 25.0)
    run = tape.runs[0]
    assert len(run) == n0 and int(run.rows.block_gap.sum()) == 0
    assert tape.counts()["rejected"] == 0


# ------------------------------------------------------------------ past the logical end
def _insert_marks(img: bytes, at_record: int, count: int) -> tuple[bytes, int]:
    """``count`` tape marks before data record ``at_record`` (index into RECORDS)."""
    off = RECORDS[at_record].offset
    return img[:off] + b"\x00\x00\x00\x00" * count + img[off:], off


@pytest.mark.parametrize("count", [3, 4, 300])
def test_marks_mid_tape_are_reported_and_read_past(count):
    k = 30                                  # inside run 1
    img, off = _insert_marks(IMG, k, count)
    tape = read_tape(img)
    n_after = sum(1 for r in RECORDS if r.offset >= off)
    assert tape.logical_end and tape.logical_end_offset == off
    assert tape.past_end_records == n_after and tape.past_end_offset == off + 4 * count
    marks_after = sum(1 for it in iter_items(IMG) if it.kind == "mark" and it.offset >= off)
    assert tape.past_end_marks == count - 2 + marks_after
    assert tape.lost_data and not tape.past_end_read
    # read on: everything decodes as on the clean tape, the piece after the marks is
    # flagged as the continuation of run 1, and run 2 keeps its header
    past = read_tape(img, past_logical_end=True)
    assert _rows_by_block(past) == _rows_by_block(CLEAN)
    assert [len(r) for r in past.runs] == [k - 1, len(CLEAN.runs[0]) - (k - 1), len(CLEAN.runs[1])]
    assert past.continuations == [(1, 0)]
    assert past.runs[1].header is None and past.runs[1].past_logical_end
    assert past.runs[2].header is not None and past.runs[2].continues == -1
    assert past.past_end_records == n_after and past.past_end_read


def _rows_by_block(tape):
    """{(flight, block): values}: the same rows whatever run they landed in."""
    out = {}
    for (run, blk), v in _rows(tape).items():
        out[blk] = v
    return out


def test_header_then_many_marks_is_fast_and_reported():
    import time

    hdr = RECORDS[0]
    img = IMG[:hdr.end] + b"\x00\x00\x00\x00" * 100_000
    t0 = time.perf_counter()
    tape = read_tape(img)
    assert time.perf_counter() - t0 < 2.0
    assert tape.logical_end and tape.past_end_marks == 100_000 - 3   # header mark, end pair
    assert tape.past_end_records == 0 and len(tape.runs) == 1 and len(tape.runs[0]) == 0
    t0 = time.perf_counter()
    tape = read_tape(img, past_logical_end=True)
    assert time.perf_counter() - t0 < 2.0
    assert tape.past_end_marks == 100_000 - 3   # header mark, end pair and tape.counts()["observer_marks"] == 0


def test_undecodable_header_between_records_of_one_flight_is_a_continuation():
    """A run that ends in an undecodable 512-byte record and resumes with data records of
    the same flight: the run after it is flagged as a continuation."""
    from tapeformat.layout import HEADER_WORDS

    k = 30
    junk = bytes(range(256)) * 2
    framed = (2 * HEADER_WORDS).to_bytes(4, "little") + junk + (2 * HEADER_WORDS).to_bytes(4, "little")
    off = RECORDS[k].offset
    tape = read_tape(IMG[:off] + framed + IMG[off:])
    assert [r.header is None for r in tape.runs] == [False, True, False]
    assert tape.continuations == [(1, 0)]
    assert _rows_by_block(tape) == _rows_by_block(CLEAN)
    # a genuine second run (its own header) is not a continuation
    assert CLEAN.continuations == []


# ------------------------------------------------------------------ chunked reading
@pytest.mark.parametrize("records", [1, 7, 50, 100000])
@pytest.mark.parametrize("faulty", [False, True])
def test_chunks_give_the_same_decode_as_read_tape(records, faulty):
    from tapeformat import FaultRates
    from tapeformat.reader import read_tape_chunks

    img = IMG if not faulty else tape_bytes(medium_runs(), FaultRates(flip=0.01, lost=0.05, noise=0.05, random=1e-4),
                                            np.random.default_rng(4))[0]
    whole = read_tape(img)
    chunks = read_tape_chunks(img, records=records)
    pieces = list(chunks)
    assert all(len(p) <= max(records, 1) + 4096 for p in pieces)
    for run in whole.runs:
        mine = [p for p in pieces if p.index == run.index]
        assert [p.first_row for p in mine] == list(np.cumsum([0] + [len(p) for p in mine])[:-1])
        for k in ("block", "lat", "mtime", "gstat"):
            np.testing.assert_array_equal(np.concatenate([p.slow[k] for p in mine]), run.slow[k], err_msg=k)
        np.testing.assert_array_equal(np.concatenate([p.rows.block_gap for p in mine]), run.rows.block_gap)
        np.testing.assert_allclose(np.concatenate([p.rows.tod_s for p in mine]), run.rows.tod_s, atol=1e-6)
        np.testing.assert_array_equal(np.concatenate([p.rows.offset for p in mine]), run.rows.offset)
        np.testing.assert_array_equal(np.concatenate([p.marks for p in mine]), run.marks)
        for nm in run.fast.names:
            np.testing.assert_array_equal(np.concatenate([p.fast.raw[nm] for p in mine if len(p.fast)]),
                                          run.fast.raw[nm])
        np.testing.assert_array_equal(np.concatenate([p.fast.row + p.first_row for p in mine]), run.fast.row)
    t = chunks.tape
    for k in ("offset", "status", "reason", "run", "row"):
        np.testing.assert_array_equal(getattr(t.records, k), getattr(whole.records, k), err_msg=k)
    assert [r.first_row for r in t.runs] == [len(r) for r in whole.runs]
    assert t.counts() == whole.counts() and t.logical_end == whole.logical_end


# ------------------------------------------------------------------ quicklook, streams
def test_quicklook_names_data_past_the_logical_end(tmp_path, capsys):
    from pipeline.commands import quicklook

    img, off = _insert_marks(IMG, 30, 300)
    path = tmp_path / "marks.tap"
    path.write_bytes(img)
    n_after = sum(1 for r in RECORDS if r.offset >= off)
    assert quicklook.main([str(path), "--limit", "1"]) == 1
    cap = capsys.readouterr()
    lost = [ln for ln in cap.err.splitlines() if "LOST DATA" in ln]
    assert len(lost) == 1 and len(cap.err.splitlines()) == 1
    assert f"{n_after} data records past the logical end of tape from byte {off + 1200} not read" in lost[0]
    assert "records rejected" not in lost[0]
    assert f"past the logical end (byte {off}): {n_after} data records" in cap.out
    # read on: every record made it, the piece after the marks continues run 1
    assert quicklook.main([str(path), "--limit", "1", "--past-logical-end"]) == 0
    cap = capsys.readouterr()
    assert "continues run 1 (same flight" in cap.out and cap.err == ""
    assert "3 run(s)" in cap.out


def test_dev_zero_and_fifo_are_named_for_what_they_are(tmp_path, capsys):
    import os
    import threading

    from pipeline.cli import main as tetrad

    assert tetrad(["quicklook", "/dev/zero"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "empty file" not in err[0]
    assert "not a regular file (a character device)" in err[0] and "read bounded" in err[0]
    fifo = tmp_path / "pipe.tap"
    os.mkfifo(fifo)
    assert tetrad(["quicklook", str(fifo)]) == 2            # no writer: no data, no hang
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].count(str(fifo)) == 1 and "a FIFO" in err[0]

    def writer():
        with open(fifo, "wb") as fh:          # blocks until the reader opens the FIFO
            fh.write(IMG)

    t = threading.Thread(target=writer, daemon=True)
    t.start()
    tape = read_tape(str(fifo))
    t.join(timeout=10)
    if t.is_alive():                           # never leave the writer blocked
        os.close(os.open(fifo, os.O_RDONLY | os.O_NONBLOCK))
    assert _rows(tape) == CLEAN_ROWS and "a FIFO" in tape.source_note


@pytest.mark.parametrize("edits", [{13: 1234, 14: 359, 16: 2000}, {0: 1200, 1: 1201, 2: 1202},
                                   {20: 0, 21: 2359, 22: 1159, 23: 1}])
def test_time_of_day_across_midnight_ignores_damaged_neighbours(edits):
    """rows.tod_s: a row's day comes from the run's block count, so garbled TC1 words
    next to it (even a run of them at the start, which a consecutive-difference unwrap
    follows: the rows after midnight then read a day off) cannot move an undamaged row."""
    n0 = len(CLEAN.runs[0])
    blocks = {k: (65530 + k) % 65536 for k in range(n0)}
    ref, _ = _edited(blocks, nav_start_utc=86400 - 25.0)
    tape, _ = _edited(blocks, tc_edits=edits, nav_start_utc=86400 - 25.0)
    want = ref.runs[0].rows.tod_s
    assert np.all(np.diff(want) > 0) and want[0] < 86400 < want[-1]
    got = tape.runs[0].rows.tod_s
    good = np.setdiff1d(np.arange(n0), list(edits))
    np.testing.assert_allclose(got[good], want[good], atol=1e-6)
    from tapeformat.reader import read_tape_chunks
    pieces = list(read_tape_chunks(_edited_image(blocks, edits), records=7))
    in_pieces = np.concatenate([p.rows.tod_s for p in pieces if p.index == 0])
    np.testing.assert_allclose(in_pieces[good], want[good], atol=1e-6)


def _edited_image(blocks, edits):
    import copy

    from tapeformat import build_items, serialize
    from tapeformat.synth import _bcd_time

    runs = copy.deepcopy(medium_runs())
    slow = runs[0].slow
    n = np.asarray(slow["block"]).size
    mode = np.asarray(slow["mode"])
    t = np.where(mode & 1, np.asarray(slow["mtime"]),
                 np.asarray(slow["mtime"]) - 2.0 * np.count_nonzero(~(mode & 1).astype(bool)))
    slow["tc1"], slow["tc2"] = _bcd_time(86400 - 25.0 + t[:n])
    slow["block"] = np.array([blocks[k] for k in range(n)])
    tc1 = np.array(slow["tc1"]).copy()
    for k, v in edits.items():
        tc1[k] = v
    slow["tc1"] = tc1
    return serialize(build_items(runs))


def test_header_right_after_two_marks_starts_a_run():
    """Two tape marks then a header: the second run goes on (the marks are not the
    logical end); the header check must not overflow on 16-bit words."""
    hdr2 = next(r for r in RECORDS[1:] if r.length == 512)
    img = IMG[:hdr2.offset] + b"\x00" * 8 + IMG[hdr2.offset:]
    tape = read_tape(img)
    assert [len(r) for r in tape.runs] == [len(r) for r in CLEAN.runs]
    assert tape.past_end_records == 0 and tape.logical_end_offset == len(img) - 12
