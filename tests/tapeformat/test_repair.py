"""Bit repair (docs/format.md section 3): with bits 5 and 12 flipped in 5% of all words, repair
words included, every header and slow-block data word decodes exactly."""

from __future__ import annotations

import numpy as np

from tapeformat import HEADER, SLOW, FaultRates, read_tape, tape_bytes
from tapeformat.protect import P, make_repair_words, protect, repair
from tests.support.tape_runs import medium_runs


def _flip_5_12(block, rate, rng):
    """Flip bit 5, bit 12 or both in a fraction ``rate`` of all words."""
    hit = rng.random(block.shape) < rate
    which = rng.integers(0, 3, block.shape)
    mask = np.where(which == 0, 1 << 5, np.where(which == 1, 1 << 12, (1 << 5) | (1 << 12)))
    return (block ^ np.where(hit, mask, 0)).astype(np.uint16), hit, mask


def test_repair_word_layout_is_the_icd_one():
    """Repair word r holds bit 5 of data word 7r+j at P[2j] and bit 12 at P[2j+1]."""
    for j in range(7):
        for bit, pos in ((5, P[2 * j]), (12, P[2 * j + 1])):
            d = np.zeros((1, 14), np.uint16)
            d[0, 7 + j] = 1 << bit           # second group: repair word 1
            r = make_repair_words(d)
            assert r[0, 0] == 0 and r[0, 1] == 1 << int(pos)
    assert set(P.tolist()) == set(range(16)) - {5, 12}


def test_random_blocks_repair_exactly_at_5_percent():
    rng = np.random.default_rng(7)
    for ndata in (56, 224):                      # slow block and header
        data = rng.integers(0, 65536, (2000, ndata), dtype=np.uint16)
        block = protect(data)
        assert not (block[:, ndata:] & ((1 << 5) | (1 << 12))).any()   # written 0
        bad, hit, mask = _flip_5_12(block, 0.05, rng)
        fixed, words, bits = repair(bad)
        np.testing.assert_array_equal(fixed, data)
        dh = hit[:, :ndata]
        np.testing.assert_array_equal(words, dh.sum(axis=1))
        nbits = np.where(dh, np.where(mask[:, :ndata] == 0x1020, 2, 1), 0).sum(axis=1)
        np.testing.assert_array_equal(bits, nbits)
        assert hit[:, ndata:].any()                  # repair words were hit too


def test_layout_values_survive_5_percent_flips():
    rng = np.random.default_rng(11)
    run = medium_runs()[0]
    slow = SLOW.encode(run.slow)
    hdr = HEADER.encode(run.header)
    for layout, block in ((SLOW, slow), (HEADER, hdr)):
        want, ok, _, _ = layout.decode(block)
        bad, hit, _ = _flip_5_12(block, 0.05, rng)
        got, ok2, wr, br = layout.decode(bad)
        assert ok2.all()
        for k in want:
            np.testing.assert_array_equal(got[k], want[k], err_msg=k)


def test_tape_with_5_percent_flips_decodes_exactly():
    runs = medium_runs()
    clean = read_tape(tape_bytes(runs)[0])
    img, log = tape_bytes(runs, FaultRates(flip=0.05), np.random.default_rng(3))
    assert log.counts()["flip"] > 0.04 * len(img) / 2
    tape = read_tape(img)
    c = tape.counts()
    assert c["rejected"] == 0 and c["repaired"] > 0.9 * (c["used"] + c["repaired"])
    for a, b in zip(tape.runs, clean.runs):
        assert a.header.keys() == b.header.keys()
        for k in a.header:
            np.testing.assert_array_equal(a.header[k], b.header[k], err_msg=k)
        for k in a.slow:
            np.testing.assert_array_equal(a.slow[k], b.slow[k], err_msg=k)
        # counted repairs per block agree with the log (slow and header words only)
        flips = {}
        for f in log.faults:
            if f.run == a.index and 0 <= f.record and f.word < 56:
                flips[f.record] = flips.get(f.record, 0) + 1
        rec = a.slow["block"] - a.slow["block"][0]
        np.testing.assert_array_equal(a.rows.bits_repaired, [flips.get(int(r), 0) for r in rec])
