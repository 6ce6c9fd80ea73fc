"""fltst in bounded memory: the tape decoded in pieces gives the files of the whole-run
decode (STATE, FAST, decode.json, fltst.txt), STATE and FAST written as row groups."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline import fltst
from pipeline.decode import fast as fastmod
from pipeline.decode.report import TapeRecord, record_entries, record_entries_of
from tapeformat.faults import FaultRates
from tapeformat.reader import read_tape
from tests.support.fltst_tapes import RunSpec, write_run_tape

#: faults the reader decodes alike whole or in pieces (its drive-flag neighbour rule sees
#: one piece only, so flagged records are left out here): flips, bursts, random bits,
#: lost records and noise
FAULTS = FaultRates(flip=3e-3, burst=2e-2, random=1e-5, lost=2e-2, noise=1e-2)


@pytest.fixture(scope="module")
def tape(tmp_path_factory):
    d = tmp_path_factory.mktemp("stream")
    path = d / "t.tap"
    specs = (RunSpec(n_align=10, n_nav=200, marks={60.0: 4, 180.0: 1}),)
    write_run_tape(path, specs, faults=FAULTS, rng=np.random.default_rng(21))
    return path


def _same(x, y, rel: float) -> bool:
    """JSON values equal, floats to ``rel`` relative."""
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(_same(x[k], y[k], rel) for k in x)
    if isinstance(x, list):
        return isinstance(y, list) and len(x) == len(y) and all(_same(u, v, rel) for u, v in zip(x, y))
    if isinstance(x, float) and isinstance(y, float):
        return x == pytest.approx(y, rel=rel, abs=1e-9)
    return type(x) is type(y) and x == y


def _files(folder):
    return {p.name: p for p in sorted(folder.iterdir()) if p.is_file()}


def _decode(tape, out, monkeypatch, records=None, chunk_bytes=None, context=None, solve=None):
    with monkeypatch.context() as m:
        if solve:
            m.setattr(fastmod, "SOLVE_FRAMES", solve)
        if records:
            m.setattr(fltst, "CHUNK_RECORDS", records)
        if chunk_bytes:
            m.setattr(fltst, "CHUNK_BYTES", chunk_bytes)
        if context:
            m.setattr(fastmod, "CONTEXT_FRAMES", context)
            m.setattr(fastmod, "HOLD_FRAMES", context)
        return fltst.run(tape, out)


@pytest.mark.parametrize("records,context,solve,rel", [(16, None, 300, 1e-9), (8, 40, 120, 0.1)])
def test_pieces_give_the_files_of_the_whole_run(tape, tmp_path, monkeypatch, records, context, solve, rel):
    """Pieces of a few records, solves of a few hundred frames (and, second case, a fast-data context of one record's
    frames, so a lost record's gap is bridged from the carried tail) change no value:
    every column, the report and the listing are the whole-run decode's.  A bridged
    gap's prediction sees other frames after the gap (those of its solve), so its
    figures agree to ``rel``; every decision (wraps, increment, ambiguity) is the same."""
    whole = _decode(tape, tmp_path / "whole", monkeypatch)
    parts = _decode(tape, tmp_path / "parts", monkeypatch, records=records, chunk_bytes=2048, context=context,
                    solve=solve)
    assert whole.exit_code == parts.exit_code == 1                  # the faults lose records
    a, b = _files(tmp_path / "whole"), _files(tmp_path / "parts")
    assert sorted(a) == sorted(b) == ["decode.json", "fast.parquet", "fltst.txt", "header.json",
                                      "performance.json", "state.parquet"]
    for name in ("state.parquet", "fast.parquet"):
        ta, tb = pq.read_table(a[name]), pq.read_table(b[name])
        assert pq.ParquetFile(a[name]).num_row_groups == 1
        assert pq.ParquetFile(b[name]).num_row_groups > 3              # written as the pieces came
        assert ta.schema.equals(tb.schema, check_metadata=True)       # units and provenance alike
        assert ta.to_pandas().equals(tb.to_pandas()), name
    for name in ("header.json", "performance.json", "fltst.txt"):
        assert a[name].read_text() == b[name].read_text(), name
    ja, jb = json.loads(a["decode.json"].read_text()), json.loads(b["decode.json"].read_text())
    # the same report; a gap's prediction is a least-squares fit of counts whose offset
    # differs between solves, so its figures may differ in the last digits
    assert _same(ja, jb, rel)
    fast = ja["run"]["fast"]
    assert fast["spikes_repaired"] > 0 and fast["gaps"] > 0        # the pieces cut through repairs and gaps


def test_fast_stream_bridges_a_break_longer_than_its_context(tape, monkeypatch):
    """With a context of a few frames a lost record leaves the next solve no frame of the
    sum before it; the unwrap across is then decided from the carried tail, as inside a solve."""
    from pipeline.decode.fast import FastStream, build_fast
    from pipeline.decode.times import resolve_times, unwrap_blocks
    from tapeformat.reader import read_tape_chunks

    run = read_tape(tape).runs[0]
    bu = unwrap_blocks(run.slow["block"], run.rows.block_gap)
    times = resolve_times(run.slow, bu)
    whole = build_fast(run, bu, block_t_s=times.t_s)
    st = FastStream(run.header, run.fast.names, context_frames=2, hold_frames=2, solve_frames=40)
    parts = []
    for piece in read_tape_chunks(tape, records=4, chunk_bytes=1024):
        lo, hi = piece.first_row, piece.first_row + len(piece)
        parts += st.add(piece, bu[lo:hi], times.t_s[lo:hi])
    parts += st.finish()
    assert len(parts) > 10
    for name in ("gsum1_counts", "asum3_counts"):
        got = np.concatenate([np.asarray(p.values[name]) for p in parts])
        ref = np.asarray(whole.columns.values[name])
        # the same counts up to where a lost record's gap was bridged; the increments across
        # every gap as the whole run chose them (the context differs only in the repair's scales)
        assert got[0] == ref[0] and np.mean(got == ref) > 0.99
    assert st.report.frames == whole.report.frames
    assert st.report.gaps == whole.report.gaps and st.report.gaps_ambiguous == whole.report.gaps_ambiguous


def test_decode_json_records_by_numpy_as_by_items(tape):
    """The vectorised grouping of decode.json's records gives the item-by-item grouping's entries."""
    t = read_tape(tape)
    ref = record_entries(TapeRecord.of_tape(t))
    got = record_entries_of(t.records)
    assert got == ref and len(got) < len(t.records) / 2
    assert json.dumps(got) == json.dumps(ref)
