"""SIMH record layer and reader robustness: the hand-made image of docs/format.md section 1,
truncation at every byte offset, corrupt length words, fuzzing."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tapeformat import Item, TapeFormatError, iter_items, read_tape, serialize, tape_bytes
from tests.support.tape_runs import tiny_runs, two_small_runs

STATUSES = {"used", "repaired", "rejected", "mark", "skipped"}


def le(n):
    return struct.pack("<I", n)


def test_hand_made_image_reads_back_exactly():
    good = bytes(range(6))
    bad = b"\x01\x02\x03"                      # odd: one pad byte
    img = (le(6) + good + le(6)
           + le(0x80000000 | 3) + bad + b"\x00" + le(0x80000000 | 3)
           + le(0) + le(0) + le(0xFFFFFFFF))
    items = list(iter_items(img))
    assert [(i.kind, i.offset, i.length, i.bad, i.status) for i in items] == [
        ("record", 0, 6, False, "ok"),
        ("record", 14, 3, True, "ok"),
        ("mark", 26, 0, False, "ok"),
        ("mark", 30, 0, False, "ok"),
        ("eom", 34, 0, False, "ok"),
        ("end", 38, 0, False, "ok"),
    ]
    assert bytes(items[0].data) == good and bytes(items[1].data) == bad
    # and the writer produces the same bytes
    assert serialize([Item("record", data=good), Item("record", data=bad, bad=True),
                      Item("mark"), Item("mark"), Item("eom")]) == img


def test_erase_gap_unpadded_odd_record_and_reserved_word():
    img = le(0xFFFFFFFE) + le(3) + b"abc" + le(3) + le(0x12345678) + le(2) + b"xy" + le(2)
    items = list(iter_items(img))
    assert [(i.kind, i.offset, i.status) for i in items] == [
        ("gap", 0, "ok"), ("record", 4, "no pad"), ("error", 15, "reserved length word"),
        ("record", 19, "ok"), ("end", 29, "ok")]
    assert bytes(items[1].data) == b"abc" and bytes(items[3].data) == b"xy"
    assert items[2].length == 4                 # bytes skipped before the next good record


def test_length_word_beyond_the_image_is_not_trusted():
    img = le(0x0FFFFFF0) + bytes(1020)
    items = list(iter_items(img))
    assert items[0].kind == "record" and items[0].status == "truncated"
    assert len(items[0].data) == 1020 and items[-1].kind == "end"
    # a corrupt length word followed by good records: reading resumes there
    good = le(4) + b"abcd" + le(4)
    items = list(iter_items(le(0x00100000) + b"zz" + good + le(0)))
    assert [(i.kind, i.offset, i.status) for i in items][:3] == [
        ("error", 0, "corrupt length word"), ("record", 6, "ok"), ("mark", 18, "ok")]


def test_file_and_bytes_sources_agree(tmp_path):
    img, _ = tape_bytes(two_small_runs())
    p = tmp_path / "t.tap"
    p.write_bytes(img)
    a = [(i.kind, i.offset, i.length, i.status, bytes(i.data or b"")) for i in iter_items(img)]
    b = [(i.kind, i.offset, i.length, i.status, bytes(i.data or b"")) for i in iter_items(p, chunk_bytes=4096)]
    with open(p, "rb") as fh:
        c = [(i.kind, i.offset, i.length, i.status, bytes(i.data or b"")) for i in iter_items(fh)]
    assert a == b == c


def test_misuse_raises_tapeformaterror(tmp_path):
    with pytest.raises(TapeFormatError, match="is a directory"):
        read_tape(tmp_path)
    with pytest.raises(TapeFormatError, match="cannot open"):
        read_tape(tmp_path / "missing.tap")
    with pytest.raises(TapeFormatError, match="cannot read a tape from int"):
        read_tape(42)


def _record_view(tape):
    r = tape.records
    return {int(o): (s, int(row), int(run)) for o, k, s, row, run in
            zip(r.offset, r.kind, r.status, r.row, r.run) if k == "record"}


@pytest.mark.slow
def test_truncation_at_every_byte_offset():
    img, _ = tape_bytes(tiny_runs())
    full = read_tape(img)
    want = _record_view(full)
    ends = {int(i.offset): i.end for i in iter_items(img) if i.kind == "record"}
    assert len(img) < 2000 and len(full.runs) == 2 and len(full.runs[1]) == 3
    for cut in range(len(img) + 1):
        tape = read_tape(img[:cut])
        got = _record_view(tape)
        assert set(tape.records.status) <= STATUSES
        for off, (status, row, run) in want.items():
            if ends[off] <= cut:                       # complete before the cut
                assert got[off][0] == status, (cut, off)
                assert got[off][1:] == (row, run)
        for ra, rb in zip(tape.runs, full.runs):
            n = len(ra)
            for k in ("block", "lat", "dme0_tag_cs"):
                np.testing.assert_array_equal(ra.slow[k], rb.slow[k][:n])
        assert tape.logical_end == (cut >= len(img) - 4)


def _check_invariants(tape):
    r = tape.records
    assert set(r.status) <= STATUSES
    assert np.all(np.diff(r.offset) >= 0)
    assert r.kind[-1] == "end"
    for run in tape.runs:
        n = len(run)
        assert all(len(v) == n for v in run.slow.values())
        assert len(run.rows.offset) == n
        assert len(run.fast.row) == len(run.fast.mtime_s)
        if len(run.fast):
            assert run.fast.row.max() < n


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=3000))
def test_fuzz_random_images(data):
    _check_invariants(read_tape(data))
    items = list(iter_items(data))
    assert items[-1].kind == "end" and items[-1].offset == len(data)
    assert all(a.offset < b.offset for a, b in zip(items, items[1:]))


_BASE, _ = tape_bytes(two_small_runs())


@st.composite
def mutated(draw):
    img = bytearray(_BASE)
    for _ in range(draw(st.integers(1, 8))):
        op = draw(st.sampled_from(["set", "insert", "delete", "cut", "word"]))
        pos = draw(st.integers(0, max(0, len(img) - 1)))
        if op == "set" and img:
            img[pos] = draw(st.integers(0, 255))
        elif op == "insert":
            img[pos:pos] = draw(st.binary(min_size=1, max_size=20))
        elif op == "delete":
            del img[pos:pos + draw(st.integers(1, 40))]
        elif op == "cut":
            del img[pos:]
        elif op == "word":                      # a plausible-looking length word
            img[pos:pos + 4] = le(draw(st.sampled_from(
                [0, 0xFFFFFFFF, 0xFFFFFFFE, 0x80000000, 0x7FFFFFFF, 0x8000007F, 128, 168, 512,
                 draw(st.integers(0, 2**32 - 1))])))
    return bytes(img)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_fuzz_mutated_images(data):
    _check_invariants(read_tape(data))
