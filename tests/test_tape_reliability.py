"""Reader reliability: resynchronisation after unframed garbage, header NSCHED, block
numbers after lost and damaged records, reading past the logical end, streams."""

from __future__ import annotations

import numpy as np
import pytest

from tapeformat import read_tape, tape_bytes
from tapeformat.simh import iter_items
from test_tape_common import medium_runs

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
    from pipeline import quicklook
    from pipeline.fltst import _scaled_header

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


def _rec_of_rows(run, true_block):
    return np.searchsorted(true_block, run.slow["block"]) if np.all(np.diff(true_block) > 0) else None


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
    tape, tb = _edited(blocks, tc_edits={13: 0x1234, 14: 0x0359, 16: 0x2000}, nav_start_utc=86400 - 25.0)
    run = tape.runs[0]
    assert len(run) == n0 and int(run.rows.block_gap.sum()) == 0
    assert tape.counts()["rejected"] == 0
