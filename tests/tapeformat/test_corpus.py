"""Fault corpus: one small clean simulated tape (two runs from tests/support/fltst_tapes.py),
damaged by every fault kind of tapeformat.faults and by each reader hazard (header
NSCHED, a lost record then a BLOCK bit error, unframed garbage, tape marks mid-tape,
an undecodable header mid-run, a corrupt length word, a cut image), at several
positions and sizes.  For every case:

- ``read_tape`` and ``tetrad quicklook`` raise nothing (quicklook: exit 0, 1, or 2
  with exactly one line on stderr);
- every record that the case did not damage is used and decodes to exactly the clean
  tape's values (slow block; fast words unless they were hit);
- the tape is reported complete (``not tape.lost_data``, quicklook exit 0) only when
  every clean record made it with its clean values.

Plus a hypothesis fuzz over tape bytes for ``read_tape`` and quicklook.
"""

from __future__ import annotations

import copy
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from pipeline.cli import main as tetrad
from tapeformat import FaultRates, Item, RunData, TapeFormatError, build_items, inject_faults, read_tape, serialize
from tapeformat.layout import HEADER, HEADER_WORDS
from tapeformat.protect import protect, repair
from tapeformat.simh import framed_size
from tests.support.fltst_tapes import RunSpec, make_run

SPECS = (RunSpec(n_align=8, n_nav=40, addresses=(0o101, 0o102, 0o111, 0o131), decimation=4,
                 marks={10.0: 4, 30.0: 1}, seed=3),
         RunSpec(n_align=6, n_nav=30, addresses=(0o112, 0o134), decimation=10, marks={20.0: 2}, run=2,
                 nav_start_utc_s=86400 - 20.0, seed=4))          # run 2 crosses midnight
RUNS = []
for _spec in SPECS:
    _h, _s, _f, _m, _ = make_run(_spec)
    RUNS.append(RunData(header=_h, slow=_s, fast=_f, marks=_m))
ITEMS = build_items(RUNS)
CLEAN_IMG = serialize(ITEMS)
CLEAN = read_tape(CLEAN_IMG)
N_REC = [len(r) for r in CLEAN.runs]
TAGS = [(r, k) for r in range(len(RUNS)) for k in range(N_REC[r])]


def _offsets(items) -> dict:
    """Byte offset of each tagged record in the serialized items."""
    out, off = {}, 0
    for it in items:
        if it.kind == "record" and it.tag is not None:
            out[it.tag] = off
        off += framed_size(it)
    return out


def _clean_row(tag):
    run = CLEAN.runs[tag[0]]
    return run, tag[1]


def _check(items, damaged=frozenset(), fast_damaged=frozenset(), img=None, past=False, must_all=True,
           tmp_path=None, label=""):
    """The corpus properties for one damaged tape (see the module docstring)."""
    img = serialize(items) if img is None else img
    offsets = _offsets(items)
    tape = read_tape(img, past_logical_end=past)
    at = {}
    for run in tape.runs:
        for i, off in enumerate(run.rows.offset.tolist()):
            at[off] = (run, i)
    intact = [t for t in TAGS if t not in damaged and t in offsets and offsets[t] + 8 < len(img)]
    made_it = 0
    for tag in intact:
        got = at.get(offsets[tag])
        if got is None:
            assert not must_all, f"{label}: undamaged record {tag} at byte {offsets[tag]} not used"
            continue
        run, i = got
        crun, ci = _clean_row(tag)
        for k, v in crun.slow.items():
            assert np.array_equal(run.slow[k][i], v[ci]), f"{label}: {tag} {k}"
        if tag not in fast_damaged:
            a, b = run.fast.row == i, crun.fast.row == ci
            for nm in crun.fast.names:
                if nm in run.fast.raw:
                    assert np.array_equal(run.fast.raw[nm][a], crun.fast.raw[nm][b]), f"{label}: {tag} {nm}"
        made_it += 1
    complete = not tape.lost_data
    if complete:   # complete only when every clean record made it (used, at its place)
        missing = [t for t in TAGS if t not in offsets or offsets[t] not in at]
        assert not missing, f"{label}: complete but records {missing[:5]} missing"
    if tmp_path is not None:
        _quicklook(img, tmp_path, complete, past)
    return tape


def _quicklook(img, tmp_path, complete, past=False):
    import contextlib
    import io

    path = tmp_path / "case.tap"
    path.write_bytes(img)
    err = io.StringIO()
    argv = ["quicklook", str(path), "--limit", "1"] + (["--past-logical-end"] if past else [])
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = tetrad(argv)
    lines = err.getvalue().strip().splitlines()
    assert rc in (0, 1, 2) and "Traceback" not in err.getvalue()
    if rc == 2:
        assert len(lines) == 1, lines
    if rc == 1:
        assert len([ln for ln in lines if "LOST DATA" in ln]) == 1, lines
    tape = read_tape(img, past_logical_end=past)
    if not any(r.header is not None or len(r) for r in tape.runs):
        # nothing Tetrad on it (only tape marks, a stray byte): refused with its one line
        # even when nothing was lost
        assert rc == 2, lines
        return
    assert (rc == 0) == complete, (rc, complete, lines)


def _data_positions(run):
    """Item indices of the data records of ``run`` in ITEMS."""
    return [i for i, it in enumerate(ITEMS) if it.kind == "record" and it.tag and it.tag[0] == run and it.tag[1] >= 0]


def test_clean_tape_is_complete(tmp_path):
    assert not CLEAN.lost_data and N_REC == [48, 36]
    _check(ITEMS, tmp_path=tmp_path, label="clean")


# --------------------------------------------------------------------- fault kinds
KINDS = {
    "flip": FaultRates(flip=0.02), "burst": FaultRates(burst=0.3), "random": FaultRates(random=3e-3),
    "lost": FaultRates(lost=0.1), "bad": FaultRates(bad=0.1), "bad_bytes": FaultRates(bad_bytes=0.15),
    "bad_short": FaultRates(bad_short=0.1), "noise": FaultRates(noise=0.1), "truncate": FaultRates(truncate=True),
    "typical": FaultRates.typical(),
    "mix": FaultRates(flip=5e-3, burst=3e-2, random=1e-3, lost=3e-2, bad=1e-2, bad_bytes=1e-2, bad_short=1e-2,
                      noise=2e-2),
}


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("kind", list(KINDS))
def test_fault_kind(kind, seed, tmp_path):
    items, log = inject_faults(ITEMS, KINDS[kind], np.random.default_rng(seed))
    img = serialize(items)
    if log.truncate_at is not None:
        img = img[:log.truncate_at]
    # a random bit error that repair cannot see may pass the checks: the record is
    # damaged (log.damaged) and allowed to differ; every other one must be exact
    _check(items, log.damaged(), log.fast_damaged(), img=img, tmp_path=tmp_path if seed == 1 else None,
           label=f"{kind}/{seed}", must_all=True)


# --------------------------------------------------------------------- reader hazards
def _with_header_nsched(value):
    items = list(ITEMS)
    hdr = items[0]
    w = ~np.frombuffer(bytes(hdr.data), dtype=">u2").astype(np.uint16)
    data, _, _ = repair(w[None, :])
    data = data.copy()
    data[0, HEADER.by_name["nsched"].word] = value
    raw = (~protect(data)[0]).astype(">u2").tobytes()
    items[0] = Item("record", data=raw, tag=hdr.tag)
    return items


@pytest.mark.parametrize("value", [5, 0x00FF, 0xFFFF])
def test_header_nsched(value, tmp_path):
    tape = _check(_with_header_nsched(value), tmp_path=tmp_path, label=f"nsched {value}")
    assert tape.runs[0].header["nsched"] == 4 and tape.runs[0].header_problems


def _slow_edit(run_i, rec, **values):
    """The record ``rec`` of run ``run_i`` rewritten with slow ``values`` changed."""
    runs = copy.deepcopy(RUNS)
    slow = dict(runs[run_i].slow)
    for k, v in values.items():
        a = np.array(np.broadcast_to(np.asarray(slow[k]), (N_REC[run_i],) + np.shape(np.asarray(slow[k]))[1:]))
        a[rec] = v
        slow[k] = a
    runs[run_i] = RunData(runs[run_i].header, slow, runs[run_i].fast, runs[run_i].marks)
    new = build_items(runs)
    pos = _data_positions(run_i)[rec]
    items = list(ITEMS)
    items[pos] = new[pos]
    return items


@pytest.mark.parametrize("run_i,first,nlost", [(0, 5, 1), (0, 20, 3), (1, 12, 1), (1, 30, 2)])
@pytest.mark.parametrize("bit", [0, 3, 11, 15])
def test_lost_records_then_block_bit_error(run_i, first, nlost, bit, tmp_path):
    bad = first + nlost
    blk = int(CLEAN.runs[run_i].slow["block"][bad]) ^ (1 << bit)
    items = _slow_edit(run_i, bad, block=blk)
    pos = _data_positions(run_i)
    for k in sorted(range(first, bad), reverse=True):
        del items[pos[k]]
    damaged = {(run_i, k) for k in range(first, bad + 1)}
    tape = _check(items, damaged, damaged, tmp_path=tmp_path if bit == 11 else None, label=f"lost+block {bit}")
    run = tape.runs[run_i]
    assert int(run.rows.block_gap.sum()) == nlost + 1      # no 65 536 wrap, the damaged row rejected
    assert int(run.rows.block_gap.max()) == nlost + 1


@pytest.mark.parametrize("nbytes", [1, 2, 3, 4, 7, 17])
@pytest.mark.parametrize("where", [(0, 1), (0, 17), (1, 0), (1, 35)])
def test_unframed_garbage(nbytes, where, tmp_path):
    rng = np.random.default_rng(nbytes * 100 + where[1])
    garbage = bytes(rng.integers(1, 255, nbytes, dtype=np.uint8))   # no 0x00/0xFF words: no mark, no EOM
    items = list(ITEMS)
    pos = _data_positions(where[0])[where[1]]
    items.insert(pos, Item("raw", data=garbage))
    _check(items, tmp_path=tmp_path if nbytes in (2, 7) else None, label=f"garbage {nbytes} {where}")


@pytest.mark.parametrize("count", [3, 10, 300])
@pytest.mark.parametrize("where", [(0, 20), (1, 5)])
def test_marks_mid_tape(count, where, tmp_path):
    items = list(ITEMS)
    pos = _data_positions(where[0])[where[1]]
    items[pos:pos] = [Item("mark")] * count
    tape = _check(items, must_all=False, tmp_path=tmp_path, label=f"marks {count}")
    assert tape.lost_data and tape.past_end_records > 0
    tape = _check(items, past=True, tmp_path=tmp_path, label=f"marks {count} read past")
    assert tape.continuations


def test_header_then_many_marks(tmp_path):
    items = ITEMS[:2] + [Item("mark")] * 20000
    tape = _check(items, must_all=False, tmp_path=tmp_path, label="header + marks")
    assert tape.past_end_marks == 20000 - 2 and len(tape.runs[0]) == 0 and tape.lost_data


@pytest.mark.parametrize("where", [(0, 10), (1, 20)])
def test_undecodable_header_mid_run(where, tmp_path):
    items = list(ITEMS)
    pos = _data_positions(where[0])[where[1]]
    items[pos:pos] = [Item("record", data=bytes(range(256)) * 2), Item("mark")]
    tape = _check(items, tmp_path=tmp_path, label="undecodable header")
    assert (where[0] + 1, where[0]) in tape.continuations and tape.lost_data


@pytest.mark.parametrize("k", [0, 9, 40])
@pytest.mark.parametrize("word", [0x00100000, 0x7FFFFFFF, 0x80000013, 0x00000300, 0])
def test_corrupt_length_word(k, word, tmp_path):
    """The leading length word of one record overwritten: that record is damaged, its
    neighbours are not."""
    offsets = _offsets(ITEMS)
    off = offsets[(0, k)]
    img = bytearray(CLEAN_IMG)
    img[off:off + 4] = struct.pack("<I", word)
    _check(ITEMS, {(0, k)}, {(0, k)}, img=bytes(img), tmp_path=tmp_path if k == 9 else None,
           label=f"length word {word:#x} at {k}")


@pytest.mark.parametrize("frac", [0.1, 0.37, 0.5, 0.93, 0.999])
def test_cut_image(frac, tmp_path):
    cut = int(len(CLEAN_IMG) * frac)
    ends, off = {}, 0
    for it in ITEMS:
        off += framed_size(it)
        if it.kind == "record" and it.tag is not None:
            ends[it.tag] = off
    damaged = {t for t, e in ends.items() if e > cut}
    tape = _check(ITEMS, damaged, damaged, img=CLEAN_IMG[:cut], tmp_path=tmp_path, label=f"cut {frac}")
    assert tape.lost_data


def test_misuse_is_tapeformaterror(tmp_path):
    with pytest.raises(TapeFormatError):
        read_tape(tmp_path)
    with pytest.raises(TapeFormatError):
        read_tape(tmp_path / "nope.tap")


# --------------------------------------------------------------------- fuzz
@st.composite
def _mutated(draw):
    img = bytearray(CLEAN_IMG)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["set", "insert", "delete", "cut", "word", "marks"]))
        pos = draw(st.integers(0, max(0, len(img) - 1)))
        if op == "set" and img:
            img[pos] = draw(st.integers(0, 255))
        elif op == "insert":
            img[pos:pos] = draw(st.binary(min_size=1, max_size=24))
        elif op == "delete":
            del img[pos:pos + draw(st.integers(1, 600))]
        elif op == "cut":
            del img[pos:]
        elif op == "word":
            img[pos:pos + 4] = struct.pack("<I", draw(st.sampled_from(
                [0, 0xFFFFFFFF, 0xFFFFFFFE, 0x80000000, 0x8000007F, 128, 512, 2 * HEADER_WORDS + 1,
                 draw(st.integers(0, 2**32 - 1))])))
        elif op == "marks":
            img[pos:pos] = b"\x00" * 4 * draw(st.integers(1, 50))
    return bytes(img)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_mutated(), st.binary(max_size=2000)), st.booleans())
def test_fuzz_read_tape(data, past):
    tape = read_tape(data, past_logical_end=past)
    r = tape.records
    assert r.kind[-1] == "end" and np.all(np.diff(r.offset) >= 0)
    for run in tape.runs:
        assert all(len(v) == len(run) for v in run.slow.values())
        assert np.all(run.rows.block_gap >= 0)
    if not tape.lost_data:                    # complete: nothing rejected, nothing past the end
        assert tape.counts()["rejected"] == 0 and tape.logical_end


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(_mutated())
@example(b"\x00" * 8)      # two tape marks and nothing else (found by CI's random draw)
@example(b"\x00")          # one stray byte
def test_fuzz_quicklook(tmp_path, data):
    _quicklook(data, tmp_path, not read_tape(data).lost_data)
