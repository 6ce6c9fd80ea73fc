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
