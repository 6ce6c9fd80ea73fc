"""Tape writer (the inverse of :mod:`tapeformat.reader`), used by the simulator and tests.

A tape is built from :class:`RunData` (one per run) into SIMH items
(:func:`build_items`), optionally damaged by :func:`tapeformat.faults.inject_faults`,
then serialised and written atomically (:func:`write_tape`).  Encoding is vectorised:
fields are encoded for all records at once, only the framing loops over records.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from tapeformat.errors import TapeFormatError
from tapeformat.faults import inject_faults
from tapeformat.layout import (
    DECIMATIONS,
    FAST_BY_ADDRESS,
    HEADER,
    MAX_FAST_N,
    MODE_BITS,
    SLOW,
    SLOW_WORDS,
    encode_fast,
    fastdesc_fields,
    fastdesc_word,
    mode_nav,
    pack_bits,
)
from tapeformat.simh import Item, serialize
from tapeformat.words import words_to_bytes, words_to_tape_u8
from tetradcore import units
from tetradcore.atomic import atomic_write_bytes


@dataclass
class RunData:
    """One run to write.

    Attributes
    ----------
    header : mapping
        Header values by key (``tapeformat.HEADER.keys()``), tape specification units.  MAGIC and
        VERSION are filled in.
    slow : mapping
        Slow-block values, arrays of one element per data record (scalars
        broadcast).  SYNC is filled in.
    fast : (n, L) array of uint16, optional
        Fast words of each record, padded on the right; record k uses its first
        ``F*N`` words, where N and D come from its FASTDESC and F = 40/D in
        navigation (MODE bit 0 set), 0 words in alignment.  Build it with
        :func:`pack_fast`.
    marks : sequence of int
        Observer marks: a tape mark is written before data record ``i`` for each
        ``i`` (1 <= i < n; a mark directly after the header mark or after the last
        record would read as the logical end of tape).
    n : int, optional
        Number of data records (inferred from ``slow`` when omitted).
    """

    header: Mapping
    slow: Mapping
    fast: np.ndarray | None = None
    marks: Sequence[int] = field(default_factory=tuple)
    n: int | None = None


def fast_words_per_record(mode, fastdesc) -> np.ndarray:
    """F*N fast words of each record from its MODE and FASTDESC words (validated)."""
    n_var, dec = fastdesc_fields(fastdesc)
    nav = mode_nav(mode) & (n_var > 0)
    if np.any(nav & ~np.isin(dec, DECIMATIONS)):
        bad = int(dec[nav & ~np.isin(dec, DECIMATIONS)][0])
        raise TapeFormatError(f"FASTDESC decimation {bad} is not one of {DECIMATIONS}")
    if np.any(n_var > MAX_FAST_N):
        raise TapeFormatError(f"FASTDESC N={int(n_var.max())} exceeds {MAX_FAST_N}")
    frames = np.where(nav, units.FRAMES_PER_BLOCK // np.where(dec > 0, dec, 1), 0)
    words = frames * n_var
    over = SLOW_WORDS + words > units.WORDS_PER_SECOND
    if np.any(over):
        i = int(np.argmax(over))
        raise TapeFormatError(
            f"fast schedule N={int(n_var[i])}, D={int(dec[i])} needs {SLOW_WORDS + int(words[i])} "
            f"words a second, more than the recorder's {units.WORDS_PER_SECOND} "
            f"(64 + 40*N/D must not exceed {units.WORDS_PER_SECOND})")
    return words


def check_schedule(n_var: int, dec: int) -> None:
    """Refuse a fast schedule whose records would exceed the word budget."""
    fast_words_per_record(pack_bits(MODE_BITS, nav=1), fastdesc_word(int(n_var), int(dec)))


def pack_fast(addresses: Sequence[int], frames: Mapping[str, np.ndarray]) -> np.ndarray:
    """Fast-variable values -> ``(n, F*N)`` fast words, frame-major.

    Parameters
    ----------
    addresses : sequence of int
        The N fast-variable addresses of the schedule, in frame order (octal tape specification
        addresses, e.g. ``0o101``).
    frames : mapping name -> (n, F) array
        Values in the variable's unit (raw sums as integer counts; they wrap).
    """
    addrs = [int(a) for a in addresses]
    if not addrs:
        raise TapeFormatError("pack_fast: no addresses")
    cols = []
    for a in addrs:
        var = FAST_BY_ADDRESS.get(a)
        if var is None:
            raise TapeFormatError(f"unknown fast-variable address {a:o} (octal)")
        if var.name not in frames:
            raise TapeFormatError(f"pack_fast: no values for {var.name} (address {a:o})")
        v = np.asarray(frames[var.name])
        if v.ndim != 2:
            raise TapeFormatError(f"pack_fast: {var.name} must be (records, frames), got {v.shape}")
        cols.append(encode_fast(a, v))
    shapes = {c.shape for c in cols}
    if len(shapes) != 1:
        raise TapeFormatError(f"pack_fast: variables have different shapes {sorted(shapes)}")
    arr = np.stack(cols, axis=-1)  # (n, F, N)
    return arr.reshape(arr.shape[0], -1)


def _run_items(run: RunData, run_index: int) -> list[Item]:
    hdr = HEADER.encode(run.header, 1)
    items = [Item("record", data=words_to_bytes(hdr[0]), tag=(run_index, -1)), Item("mark")]
    slow = SLOW.encode(run.slow, run.n)
    n = slow.shape[0]
    fwords = fast_words_per_record(slow[:, 2], slow[:, 45])
    fast = None if run.fast is None else np.asarray(run.fast)
    need = int(fwords.max()) if n else 0
    if need:
        if fast is None or fast.ndim != 2 or fast.shape[0] != n or fast.shape[1] < need:
            got = None if fast is None else fast.shape
            raise TapeFormatError(f"run {run.header.get('run', '?')}: FASTDESC needs fast words of "
                                  f"shape ({n}, >= {need}), got {got}")
        if fast.dtype != np.uint16:
            if fast.size and (fast.min() < 0 or fast.max() > 0xFFFF):
                raise TapeFormatError("fast words must be 16-bit (use pack_fast)")
            fast = fast.astype(np.uint16)
    marks = sorted({int(m) for m in run.marks})
    if len(marks) != len(list(run.marks)):
        raise TapeFormatError("two observer marks before the same record would read as the end of tape")
    for m in marks:
        if not 1 <= m < n:
            raise TapeFormatError(f"observer mark before record {m}: must be in 1..{n - 1}")
    payload: list[bytes | None] = [None] * n
    for nf in np.unique(fwords):  # one group per record length
        idx = np.flatnonzero(fwords == nf)
        words = slow[idx] if nf == 0 else np.concatenate([slow[idx], fast[idx, :nf]], axis=1)
        u8 = words_to_tape_u8(words)
        for k, i in enumerate(idx):  # framing loop: one step per record
            payload[i] = u8[k].tobytes()
    mark_set = set(marks)
    for i in range(n):
        if i in mark_set:
            items.append(Item("mark"))
        items.append(Item("record", data=payload[i], tag=(run_index, i)))
    return items


def build_items(runs: Sequence[RunData], end_of_medium: bool = True) -> list[Item]:
    """Runs -> SIMH items: per run HEADER, TM, data records (observer marks between);
    then TM TM (the logical end of tape) and, if asked, end of medium."""
    if not runs:
        raise TapeFormatError("a tape needs at least one run")
    items: list[Item] = []
    for k, run in enumerate(runs):
        items += _run_items(run, k)
    items += [Item("mark"), Item("mark")]
    if end_of_medium:
        items.append(Item("eom"))
    return items


def write_tape(path, runs: Sequence[RunData], faults=None, rng: np.random.Generator | None = None,
               end_of_medium: bool = True):
    """Write runs as a SIMH tape image, atomically (a unique temporary name, then a rename).

    Parameters
    ----------
    path : path-like
    runs : sequence of RunData
    faults : tapeformat.faults.FaultRates, optional
        Faults to inject (needs ``rng``).
    rng : numpy.random.Generator, optional

    Returns
    -------
    tapeformat.faults.FaultLog or None
        What was injected (None without faults).
    """
    data, log = tape_bytes(runs, faults, rng, end_of_medium)
    atomic_write_bytes(path, data)
    return log


def tape_bytes(runs: Sequence[RunData], faults=None, rng=None, end_of_medium: bool = True):
    """Like :func:`write_tape` but returns ``(image bytes, FaultLog or None)``."""
    items = build_items(runs, end_of_medium)
    log = None
    if faults is not None:
        if rng is None:
            raise TapeFormatError("fault injection needs a numpy Generator (rng=...)")
        items, log = inject_faults(items, faults, rng)
    data = serialize(items)
    if log is not None and log.truncate_at is not None:
        data = data[: log.truncate_at]
    return data, log
