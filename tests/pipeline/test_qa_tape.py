"""QA: a drive-flagged record whose random byte errors slipped past the bit-repair words.

Found on enroute-crows (typical faults): a bad record (docs/format.md section 7, item 3: "possibly
short or with random byte errors") was used as "drive error flag, content clean" with a
latitude of -16 deg (the flight was at 37.4 deg N), MTIME 145214 s and a DCM element of
1.04; FLTST wrote it into state.parquet.  On the triangle flight another one carried a
GPMIN of 1855 counts (MYGRAF drew it as a parity alarm).  The reader now checks a flagged record's
navigation values against its unflagged neighbours and rejects it when they disagree.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from pipeline.commands import fltst
from tapeformat.reader import R_BAD_CONTENT, REJECTED, read_tape
from tests.support.fltst_tapes import RunSpec, write_run_tape

LAT_WORD, HEADING_WORD, GPMIN_WORD = 7, 17, 42


def _data_records(tape):
    r = tape.records
    return [i for i in range(len(r)) if r.kind[i] == "record" and r.row[i] >= 0]


def _flag_and_damage(path, offset, word=None, xor=0):
    """Set the drive error flag of the record at ``offset``; XOR one data word."""
    buf = bytearray(path.read_bytes())
    (n,) = struct.unpack_from("<I", buf, offset)
    n &= 0x0FFFFFFF
    tail = offset + 4 + n + (n & 1)
    for at in (offset, tail):
        struct.pack_into("<I", buf, at, n | 0x80000000)
    if word is not None:
        at = offset + 4 + 2 * word
        (w,) = struct.unpack_from(">H", buf, at)
        struct.pack_into(">H", buf, at, w ^ xor)
    path.write_bytes(bytes(buf))


@pytest.fixture
def tape_path(tmp_path):
    path = tmp_path / "t.tap"
    write_run_tape(path, (RunSpec(n_align=6, n_nav=40, marks={10.0: 1}),))
    return path


# bit 14 of a word: not bit 5 or 12, so the repair words do not see it
@pytest.mark.parametrize("word", [LAT_WORD, HEADING_WORD, GPMIN_WORD])
def test_flagged_record_with_a_damaged_navigation_word_is_rejected(tape_path, word):
    clean = read_tape(str(tape_path))
    recs = _data_records(clean)
    k = recs[20]                                  # a navigation block in the middle
    _flag_and_damage(tape_path, int(clean.records.offset[k]), word, 0x4000)
    tape = read_tape(str(tape_path))
    assert tape.records.status[k] == REJECTED
    assert tape.records.reason[k] == R_BAD_CONTENT == "drive error flag, content inconsistent with neighbours"
    run, crun = tape.runs[0], clean.runs[0]
    assert run.rows.record.size == crun.rows.record.size - 1
    # the block is missing (a gap of one), the others are those of the clean tape
    blk = run.slow["block"]
    assert int(np.sum(run.rows.block_gap)) == 1
    keep = np.flatnonzero(crun.slow["block"] != crun.slow["block"][20])
    np.testing.assert_array_equal(run.slow["lat"], crun.slow["lat"][keep])
    assert blk.size == keep.size


def test_flagged_record_with_clean_content_is_still_used(tape_path):
    clean = read_tape(str(tape_path))
    recs = _data_records(clean)
    k = recs[20]
    _flag_and_damage(tape_path, int(clean.records.offset[k]))
    tape = read_tape(str(tape_path))
    assert tape.records.status[k] in ("used", "repaired")
    assert tape.records.reason[k] == "drive error flag, content clean"
    np.testing.assert_array_equal(tape.runs[0].slow["lat"], clean.runs[0].slow["lat"])
    assert tape.runs[0].rows.bad_record.sum() == 1


def test_unflagged_records_are_not_judged_by_their_neighbours(tape_path):
    """Without the drive's flag a record is kept (tape specification: keep every good record); the
    stages downstream (DMETOO's spike filter) deal with rare other-bit errors."""
    clean = read_tape(str(tape_path))
    k = _data_records(clean)[20]
    buf = bytearray(tape_path.read_bytes())
    at = int(clean.records.offset[k]) + 4 + 2 * LAT_WORD
    (w,) = struct.unpack_from(">H", buf, at)
    struct.pack_into(">H", buf, at, w ^ 0x4000)
    tape_path.write_bytes(bytes(buf))
    tape = read_tape(str(tape_path))
    assert tape.records.status[k] in ("used", "repaired")
    assert tape.runs[0].slow["lat"].size == clean.runs[0].slow["lat"].size


SLOW_WORDS_ON_TAPE = 64


def _fltst(path, out):
    import pandas as pd


    fltst.main([str(path), "-o", str(out)])
    return pd.read_parquet(out / "fast.parquet"), json.loads((out / "decode.json").read_text())


def test_garbled_fast_word_of_a_flagged_record_is_replaced(tmp_path):
    """lab-static: a flagged record's random bytes put a 21760-count one-frame spike into
    GSUM4 (and 23040 into ASUM1); MYGRAF and FOOREA saw a sensor event."""
    clean_path = tmp_path / "clean.tap"
    spec = RunSpec(n_align=6, n_nav=40, marks={10.0: 1})
    write_run_tape(clean_path, (spec,))
    bad_path = tmp_path / "bad.tap"
    bad_path.write_bytes(clean_path.read_bytes())
    tape = read_tape(str(clean_path))
    k = _data_records(tape)[20]
    n_var = len(spec.addresses)
    frame, var = 17, 1                                   # GSUM2 of frame 17
    _flag_and_damage(bad_path, int(tape.records.offset[k]), SLOW_WORDS_ON_TAPE + frame * n_var + var, 0x4500)
    cfa, _ = _fltst(clean_path, tmp_path / "c")
    bfa, rep = _fltst(bad_path, tmp_path / "b")
    block = int(tape.runs[0].slow["block"][20])
    hit = (bfa.block == block) & (bfa.frame == frame)
    assert hit.sum() == 1
    diff = (bfa["gsum2_counts"] - cfa["gsum2_counts"]).to_numpy()
    base = diff[0]
    assert abs(int(diff[hit.to_numpy()][0] - base)) <= 8           # replaced by the cubic: within a few counts
    assert np.all(diff[~hit.to_numpy()] == base)                   # nothing else touched
    for col in ("gsum1_counts", "gsum3_counts", "asum1_counts"):
        assert np.all((bfa[col] - cfa[col]).to_numpy() == (bfa[col] - cfa[col]).iloc[0])
    fast = rep["run"]["fast"]
    assert fast["garbled_replaced"] == 1
    assert fast["variables"]["gsum2"]["garbled_replaced"] == [{"t_s": float(bfa.t_s[hit].iloc[0]),
                                                                "block": block, "frame": frame}]
    assert int(bfa.q_sums_repaired[hit].iloc[0]) == 1


def test_the_same_damage_in_an_unflagged_record_is_left_alone(tmp_path):
    """Without the drive's flag the reader keeps the record as recorded (tape specification: keep every
    good record); only the flagged record's words are suspected."""
    clean_path = tmp_path / "clean.tap"
    spec = RunSpec(n_align=6, n_nav=40, marks={10.0: 1})
    write_run_tape(clean_path, (spec,))
    tape = read_tape(str(clean_path))
    k = _data_records(tape)[20]
    buf = bytearray(clean_path.read_bytes())
    at = int(tape.records.offset[k]) + 4 + 2 * (SLOW_WORDS_ON_TAPE + 17 * len(spec.addresses) + 1)
    (w,) = struct.unpack_from(">H", buf, at)
    struct.pack_into(">H", buf, at, w ^ 0x4500)
    (tmp_path / "bad.tap").write_bytes(bytes(buf))
    _, rep = _fltst(tmp_path / "bad.tap", tmp_path / "b")
    assert rep["run"]["fast"].get("garbled_replaced", 0) == 0
