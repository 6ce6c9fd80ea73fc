"""fltst on damaged tapes (tapeformat fault injection) against the same tape without faults."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pandas as pd
import pytest

from pipeline.commands import fltst
from tapeformat.faults import FaultRates
from tests.support.fltst_tapes import RunSpec, write_run_tape

SPEC = RunSpec(n_align=15, n_nav=400, marks={150.0: 4, 390.0: 2})
VALUE_COLS = ["t_s", "lat_deg", "lon_deg", "alt_m", "baro_alt_m", "vn_mps", "ve_mps", "vu_mps", "roll_deg",
              "pitch_deg", "heading_deg", "wander_deg", "c11", "c12", "c13", "c21", "c22", "c23", "mode",
              "dme0_range_m", "dme1_tag_cs", "dme2_channel", "gpmax_counts", "apmin_counts", "event",
              "gstat0", "gstat7", "fastdesc", "mtime_s"]
SUMS = [f"gsum{i}_counts" for i in range(1, 5)] + [f"asum{i}_counts" for i in range(1, 5)]
HARSH = FaultRates(flip=5e-3, burst=3e-2, random=2e-5, lost=3e-2, bad=1e-2, bad_bytes=1e-2, bad_short=1e-2, noise=2e-2)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    d = tmp_path_factory.mktemp("clean")
    write_run_tape(d / "t.tap", (SPEC,))
    assert fltst.main([str(d / "t.tap"), "-o", str(d)]) == 0
    return pd.read_parquet(d / "state.parquet"), pd.read_parquet(d / "fast.parquet")


def _reduce(tmp_path, rates, seed):
    log, _ = write_run_tape(tmp_path / "t.tap", (SPEC,), faults=rates, rng=np.random.default_rng(seed))
    rc = fltst.main([str(tmp_path / "t.tap"), "-o", str(tmp_path)])
    st = pd.read_parquet(tmp_path / "state.parquet")
    fa = pd.read_parquet(tmp_path / "fast.parquet")
    rep = json.loads((tmp_path / "decode.json").read_text())
    return log, rc, st, fa, rep


@pytest.mark.parametrize("rates,seed", [(FaultRates.typical(), 11), (HARSH, 12), (HARSH, 13)], ids=["typical", "harsh-a", "harsh-b"])
def test_damaged_tape_against_clean(tmp_path, clean, rates, seed, capsys):
    cst, cfa = clean
    log, rc, st, fa, rep = _reduce(tmp_path, rates, seed)
    counts = log.counts()
    first_block = int(cst.block.iloc[0])
    rec_of_row = st.block.to_numpy() - first_block                     # clean record index of each row
    damaged = {rec for run, rec in log.damaged() if run == 0}
    # 1. every block that was not itself damaged decodes to the same values as on the clean tape
    ok = ~np.isin(rec_of_row, list(damaged))
    c = cst.set_index("block").loc[st.block[ok]]
    for col in VALUE_COLS:
        a, b = st.loc[ok, col].to_numpy(), c[col].to_numpy()
        assert np.array_equal(a, b, equal_nan=True), col
    # a damaged block that was still used (random bit error) is the only kind allowed to differ
    assert set(rec_of_row[~ok]) <= damaged
    # 2. slow-block bit flips were all repaired (they are not "damaged"); the repair is counted
    #    (data words 0-55; bits 5/12 of the repair words 56-63 are ignored; a bit flipped twice is intact)
    flips = Counter((f.record, f.word, f.bit) for f in log.faults if f.kind in ("flip", "burst") and f.record >= 0
                    and f.word < 56 and f.record in set(rec_of_row[ok]))
    assert st.q_bits_repaired[ok].sum() == sum(v % 2 for v in flips.values())
    # 3. decode.json accounts for every record: rows + lost blocks (+ blocks lost at the end) = clean blocks
    run = rep["run"]
    trailing = len(cst) - 1 - int(rec_of_row[-1])
    assert len(st) + run["blocks_lost"] + trailing + int(rec_of_row[0]) == len(cst)
    noise_faults = counts.get("noise", 0)
    assert sum(r.get("count", 1) for r in run["noise_records"]) == noise_faults
    recs = rep["records"]
    data_items = [r for r in recs if r["kind"] in ("record", "error")]
    assert sum(r.get("count", 1) for r in data_items) == 1 + len(cst) - counts.get("lost", 0) + noise_faults
    assert all(r["reason"] for r in data_items if r["status"] == "rejected")
    assert sum(r.get("count", 1) for r in data_items if r["status"] in ("used", "repaired")) == 1 + len(st)
    # 4. fast sums: the same as the clean tape (up to one constant multiple of 2^16), at every
    #    frame of a record whose fast words carry no unrepairable damage; spikes were repaired
    fast_bad = {rec for run, rec in log.fast_damaged() if run == 0} - {
        f.record for f in log.faults if f.kind in ("flip", "burst")} | damaged
    fast_bad |= {f.record for f in log.faults if f.kind in ("random", "bad_bytes") and f.record >= 0}
    merged = fa.merge(cfa, on=["block", "frame"], suffixes=("", "_clean"))
    good = ~np.isin(merged.block - first_block, list(fast_bad))
    for col in SUMS:
        diff = merged[col].to_numpy() - merged[col + "_clean"].to_numpy()
        base = diff[good][0]
        assert base % 65536 == 0, col
        match = diff[good] == base
        assert match.mean() >= (1.0 if rates is not HARSH else 0.998), (col, np.flatnonzero(~match)[:5])
        # the final unwrapped sum, hence the integral, equals the clean one
        assert diff[-1] == base, col
    # every net bit-5/12 flip in a raw-sum word of a decoded record was repaired, and nothing else
    nvar = len(SPEC.addresses)
    net = Counter()
    for f in log.faults:
        if f.kind in ("flip", "burst") and f.word >= 64 and (f.word - 64) % nvar < 8 and f.record in set(rec_of_row):
            net[(f.record, f.word)] ^= 1 << f.bit
    expected = sum(1 for v in net.values() if v)
    got = rep["run"]["fast"]["spikes_repaired"]
    if rates is HARSH:
        assert abs(got - expected) <= 0.03 * expected      # near unrepairable (random, garbled) words
    else:
        assert got == expected
    # 5. exit 1 with a summary when data were lost
    lost = counts.get("lost", 0) + counts.get("bad_short", 0)
    if lost:
        assert rc == 1
        assert "LOST DATA" in capsys.readouterr().err
    else:
        assert rc == 0


def test_gap_rows_flagged_and_sums_continue(tmp_path, clean):
    cst, cfa = clean
    log, rc, st, fa, rep = _reduce(tmp_path, FaultRates(lost=0.05), 5)
    assert rc == 1
    gaps = st.q_block_gap.to_numpy()
    assert gaps.sum() == rep["run"]["blocks_lost"] == sum(1 for f in log.faults if f.kind == "lost" and
                                                          0 < f.record < st.block.iloc[-1] - cst.block.iloc[0])
    first = fa.frame == 0
    assert (fa.q_block_gap[first] > 0).sum() >= 1
    merged = fa.merge(cfa, on=["block", "frame"], suffixes=("", "_clean"))
    for col in SUMS:
        d = merged[col] - merged[col + "_clean"]
        assert (d == d.iloc[0]).all()
    assert rep["run"]["fast"]["gaps"] >= 8 * (gaps > 0).sum() - 8          # every sum bridges every gap
