"""QA: a drive-flagged record whose random byte errors slipped past the bit-repair words.

Found on enroute-crows (typical faults): a bad record (ICD section 7, item 3: "possibly
short or with random byte errors") was used as "drive error flag, content clean" with a
latitude of -16 deg (the flight was at 37.4 deg N), MTIME 145214 s and a DCM element of
1.04; FLTST wrote it into state.parquet.  On the triangle flight another one carried a
GPMIN of 1855 counts (MYGRAF drew it as a parity alarm).  The reader now checks a flagged record's
navigation values against its unflagged neighbours and rejects it when they disagree.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

from _fltst_tapes import RunSpec, write_run_tape
from tapeformat.reader import R_BAD_CONTENT, REJECTED, read_tape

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
    """Without the drive's flag a record is kept (ICD: keep every good record); the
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
