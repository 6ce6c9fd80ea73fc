"""Fault injection: each fault kind yields its status and costs no good record: the
same tape with and without faults decodes to identical values for every record that
was not itself damaged."""

from __future__ import annotations

import numpy as np
import pytest

from tapeformat import FaultRates, TapeFormatError, read_tape, tape_bytes
from tests.support.tape_runs import medium_runs

RUNS = medium_runs(seed=9)
CLEAN = read_tape(tape_bytes(RUNS)[0])

KINDS = {
    "flip": FaultRates(flip=0.02),
    "burst": FaultRates(burst=0.3),
    "random": FaultRates(random=2e-4),
    "lost": FaultRates(lost=0.1),
    "bad": FaultRates(bad=0.1),
    "bad_bytes": FaultRates(bad_bytes=0.15),
    "bad_short": FaultRates(bad_short=0.1),
    "noise": FaultRates(noise=0.1),
    "truncate": FaultRates(truncate=True),
}


def _index(run):
    """Row of each clean record index (block - first block of the run)."""
    return {int(b) - 1000 * (run.index + 1): i for i, b in enumerate(run.slow["block"])}


@pytest.mark.parametrize("kind", list(KINDS))
def test_fault_kind_isolated(kind):
    img, log = tape_bytes(RUNS, KINDS[kind], np.random.default_rng(42))
    counts = log.counts()
    assert counts.get(kind, 0) > 0 and set(counts) == {kind}
    tape = read_tape(img)
    damaged = log.damaged()
    fast_damaged = log.fast_damaged()
    rec = tape.records
    for run, crun in zip(tape.runs, CLEAN.runs):
        got, want = _index(run), _index(crun)
        good = {r for r in want if (run.index, r) not in damaged}
        assert good <= set(got), f"good records lost: {sorted(good - set(got))}"
        gi = np.array([got[r] for r in sorted(good)])
        wi = np.array([want[r] for r in sorted(good)])
        for k in crun.slow:
            np.testing.assert_array_equal(run.slow[k][gi], crun.slow[k][wi], err_msg=k)
        for k, v in crun.header.items():
            np.testing.assert_array_equal(run.header[k], v, err_msg=k)
        # fast frames of records whose fast words were not touched
        fgood = sorted(r for r in good if (run.index, r) not in fast_damaged)
        for r in fgood:
            a = run.fast.row == got[r]
            b = crun.fast.row == want[r]
            for nm in crun.fast.names:
                np.testing.assert_array_equal(run.fast.raw[nm][a], crun.fast.raw[nm][b], err_msg=nm)
        # the status each kind yields
        n_kind = sum(1 for f in log.faults if f.kind == kind and f.run == run.index)
        used = rec.run == run.index
        if kind in ("flip", "burst"):
            assert run.rows.bits_repaired.sum() > 0 or run.header_status == "repaired"
        if kind == "lost":
            first_lost = min((f.record for f in log.faults if f.run == run.index), default=None)
            lead = int(run.slow["block"][0] - crun.slow["block"][0])
            assert run.rows.block_gap.sum() + lead == n_kind, first_lost
        if kind == "bad":
            assert run.rows.bad_record.sum() == n_kind
        if kind == "bad_short":
            assert np.sum(used & (rec.status == "rejected")) == n_kind
            assert set(rec.reason[used & (rec.status == "rejected")]) <= {"bad record", "noise record"}
        if kind == "bad_bytes":
            hit = {f.record for f in log.faults if f.kind == kind and f.run == run.index}
            for r in hit:
                flagged_use = r in got and run.rows.bad_record[got[r]]
                assert flagged_use or r not in got
        if kind == "noise":
            assert np.sum(used & (rec.reason == "noise record")) == n_kind
    if kind == "truncate":
        assert not tape.logical_end and "truncated" in set(rec.reason)
    else:
        assert tape.logical_end


def test_fault_offsets_point_at_the_damaged_record():
    img, log = tape_bytes(RUNS, FaultRates(flip=0.01, bad=0.05, noise=0.05), np.random.default_rng(1))
    tape = read_tape(img)
    by_off = {int(o): k for k, o in enumerate(tape.records.offset)}
    for f in log.faults:
        k = by_off[f.offset]
        if f.kind == "noise":
            assert tape.records.reason[k] == "noise record"
        elif f.kind == "bad":
            assert tape.records.bad[k]
        else:
            assert tape.records.kind[k] == "record"


def test_same_seed_same_faults_and_rates_checked():
    a = tape_bytes(RUNS, FaultRates.typical(), np.random.default_rng(5))
    b = tape_bytes(RUNS, FaultRates.typical(), np.random.default_rng(5))
    assert a[0] == b[0] and a[1].faults == b[1].faults
    with pytest.raises(TapeFormatError, match="not a probability"):
        FaultRates(flip=1.5)
    with pytest.raises(TapeFormatError, match="needs a numpy Generator"):
        tape_bytes(RUNS, FaultRates(flip=0.1))
