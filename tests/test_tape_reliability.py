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
