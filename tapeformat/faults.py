"""Fault injection: every fault kind of docs/format.md section 7, seeded, each at its own rate.

:func:`inject_faults` takes the items of :func:`tapeformat.writer.build_items` and a
:class:`FaultRates`, and returns the damaged items and a :class:`FaultLog` of exactly
what it did (which record, word and bit, and the byte offset in the damaged image), so
tests and ``tetrad simulate`` can report it.

Kinds (``Fault.kind``)
----------------------
``flip``       a single bit-5 or bit-12 flip in one word (rate per word, every record,
               headers included; repairable in header and slow words, not in fast words)
``burst``      a burst of consecutive words with bit 5 and/or 12 flipped (rate per
               record, headers included)
``random``     a random bit error in a bit other than 5 and 12 (rate per word, data
               records only; bit repair cannot fix it)
``lost``       a data record left out entirely (rate per data record)
``bad``        the drive-error flag set on a data record whose bytes are intact
``bad_bytes``  the flag set and 1-8 random bytes of the record replaced
``bad_short``  the flag set and the record cut short (to 1 .. n-1 bytes)
``noise``      a noise record of 1-17 random bytes inserted before a data record
``truncate``   the image cut inside its last data record (no logical end of tape)
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from tapeformat.errors import TapeFormatError
from tapeformat.layout import NOISE_MAX_BYTES, SLOW_WORDS
from tapeformat.simh import Item, framed_size

_OTHER_BITS = np.array([b for b in range(16) if b not in (5, 12)])


@dataclass
class FaultRates:
    """Rates of each fault kind (0 = never); see the module docstring."""

    flip: float = 0.0
    burst: float = 0.0
    burst_words: tuple = (2, 12)
    random: float = 0.0
    lost: float = 0.0
    bad: float = 0.0
    bad_bytes: float = 0.0
    bad_short: float = 0.0
    noise: float = 0.0
    truncate: bool = False

    def __post_init__(self):
        for name in ("flip", "burst", "random", "lost", "bad", "bad_bytes", "bad_short", "noise"):
            v = getattr(self, name)
            if not 0.0 <= float(v) <= 1.0:
                raise TapeFormatError(f"fault rate {name}={v} is not a probability in [0, 1]")
        lo, hi = self.burst_words
        if not 1 <= lo <= hi:
            raise TapeFormatError(f"burst_words {self.burst_words} must be 1 <= low <= high")

    @classmethod
    def typical(cls) -> "FaultRates":
        """A rough mix of everything, as on a real flight tape."""
        return cls(flip=2e-3, burst=5e-3, random=2e-6, lost=2e-3, bad=1e-3, bad_bytes=1e-3,
                   bad_short=1e-3, noise=2e-3, truncate=False)


@dataclass
class Fault:
    """One injected fault.

    ``run`` and ``record`` name the clean record (record -1 = the run's header; -1/-1
    for the image as a whole); ``word`` and ``bit`` where applicable (-1 otherwise);
    ``offset`` the byte offset, in the damaged image, of the damaged record (of the
    next item for ``lost``, of the cut for ``truncate``).
    """

    kind: str
    run: int
    record: int
    word: int = -1
    bit: int = -1
    offset: int = -1
    detail: str = ""


@dataclass
class FaultLog:
    """Everything :func:`inject_faults` did."""

    faults: list = field(default_factory=list)
    truncate_at: int | None = None

    def counts(self) -> dict:
        """Number of faults by kind."""
        return dict(Counter(f.kind for f in self.faults))

    def damaged(self) -> set:
        """(run, record) whose slow block (or header) may not decode as written:
        lost, bad_bytes inside the first 64 words, bad_short, random errors in
        protected words, the truncated record."""
        out = set()
        for f in self.faults:
            if f.kind in ("lost", "bad_short", "truncate"):
                out.add((f.run, f.record))
            elif f.kind == "random" and (f.word < SLOW_WORDS or f.record < 0):
                out.add((f.run, f.record))
            elif f.kind == "bad_bytes" and f.word < SLOW_WORDS:
                out.add((f.run, f.record))
        return out

    def fast_damaged(self) -> set:
        """(run, record) whose fast words may differ (any fault touching the record
        except drive-flag-only ``bad`` and repairable flips in protected words)."""
        out = self.damaged()
        for f in self.faults:
            if f.kind in ("flip", "burst", "random", "bad_bytes") and f.word >= SLOW_WORDS and f.record >= 0:
                out.add((f.run, f.record))
        return out

    def summary(self) -> str:
        """One line: counts by kind."""
        c = self.counts()
        if not c:
            return "no faults injected"
        return ", ".join(f"{k} {v}" for k, v in sorted(c.items()))


def inject_faults(items: list, rates: FaultRates, rng: np.random.Generator):
    """Damage a tape's items.

    Parameters
    ----------
    items : list of Item
        As built by :func:`tapeformat.writer.build_items` (records carry ``tag``).
    rates : FaultRates
    rng : numpy.random.Generator

    Returns
    -------
    items : list of Item
        A new list (the input is not modified).
    log : FaultLog
    """
    if not isinstance(rng, np.random.Generator):
        raise TapeFormatError("inject_faults needs a numpy.random.Generator")
    rec_pos = [i for i, it in enumerate(items) if it.kind == "record" and it.tag is not None]
    tags = [items[i].tag for i in rec_pos]
    is_data = np.array([t[1] >= 0 for t in tags], dtype=bool)
    nbytes = np.array([len(items[i].data) for i in rec_pos], dtype=np.int64)
    nwords = nbytes // 2
    starts = np.concatenate([[0], np.cumsum(nbytes)])
    buf = np.frombuffer(b"".join(bytes(items[i].data) for i in rec_pos), dtype=np.uint8).copy()
    wstarts = np.concatenate([[0], np.cumsum(nwords)])
    faults: list[Fault] = []
    flips_k, flips_w, flips_b = [], [], []   # record, word, bit

    def flip_words(kind, k, w, b):
        flips_k.append(k)
        flips_w.append(w)
        flips_b.append(b)
        faults.extend(Fault(kind, tags[kk][0], tags[kk][1], int(ww), int(bb))
                      for kk, ww, bb in zip(k, w, b))

    total = int(wstarts[-1])
    if rates.flip > 0 and total:
        g = np.flatnonzero(rng.random(total) < rates.flip)
        k = np.searchsorted(wstarts, g, side="right") - 1
        flip_words("flip", k, g - wstarts[k], rng.choice([5, 12], size=g.size))
    if rates.burst > 0:
        for k in np.flatnonzero(rng.random(len(rec_pos)) < rates.burst):
            lo, hi = rates.burst_words
            ln = int(min(rng.integers(lo, hi + 1), nwords[k]))
            w0 = int(rng.integers(0, nwords[k] - ln + 1))
            ws = np.arange(w0, w0 + ln)
            which = rng.integers(0, 3, size=ln)  # 0: bit 5, 1: bit 12, 2: both
            kk = np.concatenate([np.full(np.count_nonzero(which != 1), k), np.full(np.count_nonzero(which != 0), k)])
            ww = np.concatenate([ws[which != 1], ws[which != 0]])
            bb = np.concatenate([np.full(np.count_nonzero(which != 1), 5), np.full(np.count_nonzero(which != 0), 12)])
            flip_words("burst", kk, ww, bb)
    if rates.random > 0:
        dmask = np.repeat(is_data, nwords)
        g = np.flatnonzero((rng.random(total) < rates.random) & dmask)
        k = np.searchsorted(wstarts, g, side="right") - 1
        flip_words("random", k, g - wstarts[k], rng.choice(_OTHER_BITS, size=g.size))
    if flips_k:
        k = np.concatenate([np.asarray(x, dtype=np.int64) for x in flips_k])
        w = np.concatenate([np.asarray(x, dtype=np.int64) for x in flips_w])
        b = np.concatenate([np.asarray(x, dtype=np.int64) for x in flips_b])
        byte = starts[k] + 2 * w + np.where(b >= 8, 0, 1)   # big-endian: high byte first
        mask = (1 << np.where(b >= 8, b - 8, b)).astype(np.uint8)
        np.bitwise_xor.at(buf, byte, mask)
    datas = [buf[starts[k]:starts[k + 1]].tobytes() for k in range(len(rec_pos))]

    # record-level faults on data records
    n_rec = len(rec_pos)
    draw = {name: (rng.random(n_rec) < getattr(rates, name)) & is_data
            for name in ("lost", "bad", "bad_bytes", "bad_short", "noise")}
    bad_flag = np.zeros(n_rec, dtype=bool)
    for k in np.flatnonzero(draw["bad"] & ~draw["lost"]):
        bad_flag[k] = True
        faults.append(Fault("bad", *tags[k]))
    for k in np.flatnonzero(draw["bad_bytes"] & ~draw["lost"]):
        bad_flag[k] = True
        d = bytearray(datas[k])
        pos = rng.choice(len(d), size=int(min(rng.integers(1, 9), len(d))), replace=False)
        for p in np.sort(pos):
            d[p] = int(rng.integers(0, 256))
            faults.append(Fault("bad_bytes", *tags[k], word=int(p) // 2, detail=f"byte {int(p)}"))
        datas[k] = bytes(d)
    for k in np.flatnonzero(draw["bad_short"] & ~draw["lost"]):
        bad_flag[k] = True
        n = len(datas[k])
        cut = int(rng.integers(1, n)) if n > 1 else n
        datas[k] = datas[k][:cut]
        faults.append(Fault("bad_short", *tags[k], word=cut // 2, detail=f"{cut} of {n} bytes"))
    lost_set = set(np.flatnonzero(draw["lost"]).tolist())
    noise_set = set(np.flatnonzero(draw["noise"]).tolist())
    for k in sorted(lost_set):
        faults.append(Fault("lost", *tags[k]))

    # assemble the new item list and find every fault's byte offset
    where = {pos: k for k, pos in enumerate(rec_pos)}
    out: list[Item] = []
    offsets: dict[int, int] = {}
    lost_offsets: dict[int, int] = {}
    off = 0
    noise_faults = []
    for i, it in enumerate(items):
        k = where.get(i)
        if k is None:
            out.append(it)
            off += framed_size(it)
            continue
        if k in noise_set:
            nz = rng.integers(0, 256, size=int(rng.integers(1, NOISE_MAX_BYTES + 1)), dtype=np.uint8).tobytes()
            noise_item = Item("record", data=nz)
            noise_faults.append(Fault("noise", *tags[k], offset=off, detail=f"{len(nz)} bytes before it"))
            out.append(noise_item)
            off += framed_size(noise_item)
        if k in lost_set:
            lost_offsets[k] = off
            continue
        new = Item("record", data=datas[k], bad=bool(bad_flag[k]) or it.bad, tag=it.tag)
        offsets[k] = off
        out.append(new)
        off += framed_size(new)
    faults.extend(noise_faults)
    tag_to_k = {t: k for k, t in enumerate(tags)}
    for f in faults:
        k = tag_to_k.get((f.run, f.record))
        if f.kind == "noise" or k is None:
            continue
        f.offset = lost_offsets[k] if f.kind == "lost" else offsets.get(k, lost_offsets.get(k, -1))
    log = FaultLog(faults=faults)
    if rates.truncate:
        last = max((k for k in offsets if is_data[k]), default=None)
        if last is not None:
            size = 8 + len(datas[last]) + (len(datas[last]) & 1)
            cut = offsets[last] + int(rng.integers(1, size))
            log.truncate_at = cut
            faults.append(Fault("truncate", *tags[last], offset=cut,
                                detail=f"image cut at byte {cut}, inside the record at {offsets[last]}"))
    return out, log
