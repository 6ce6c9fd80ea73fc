"""Protected blocks and bit repair (docs/format.md section 3), vectorised over records.

A protected block of 8k words holds 7k data words followed by k repair words.
Repair word r holds the true bits 5 and 12 of data words 7r .. 7r+6: for data word
7r+j, bit 5 at repair bit ``P[2j]`` and bit 12 at repair bit ``P[2j+1]``, where P is
every bit position but 5 and 12.  Bits 5 and 12 of a repair word are written 0 and
ignored on reading.
"""

from __future__ import annotations

import numpy as np

from tapeformat.errors import TapeFormatError

#: every bit position of a word except the unreliable bits 5 and 12
P = np.array([0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11, 13, 14, 15], dtype=np.uint16)
UNRELIABLE_MASK = (1 << 5) | (1 << 12)
_P5 = P[0::2]   # repair-word bit holding bit 5 of data word 7r+j, j = 0..6
_P12 = P[1::2]  # ... holding bit 12


def _split(words: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    w = np.asarray(words, dtype=np.uint16)
    if w.ndim == 1:
        w = w[None, :]
    total = w.shape[1]
    if total % 8:
        raise TapeFormatError(f"a protected block has 8k words, got {total}")
    k = total // 8
    return w[:, : 7 * k], w[:, 7 * k :], k


def make_repair_words(data: np.ndarray) -> np.ndarray:
    """``(n, 7k)`` data words -> ``(n, k)`` repair words."""
    d = np.asarray(data, dtype=np.uint16)
    if d.ndim == 1:
        d = d[None, :]
    if d.shape[1] % 7:
        raise TapeFormatError(f"protected data is 7k words, got {d.shape[1]}")
    k = d.shape[1] // 7
    g = d.reshape(d.shape[0], k, 7)
    b5 = (g >> 5) & 1
    b12 = (g >> 12) & 1
    rep = (b5 << _P5) | (b12 << _P12)
    return np.bitwise_or.reduce(rep, axis=2).astype(np.uint16)


def protect(data: np.ndarray) -> np.ndarray:
    """``(n, 7k)`` data words -> ``(n, 8k)`` protected block (data then repair words)."""
    d = np.asarray(data, dtype=np.uint16)
    if d.ndim == 1:
        d = d[None, :]
    return np.concatenate([d, make_repair_words(d)], axis=1)


def repair(block: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Repair protected blocks.

    Parameters
    ----------
    block : (n, 8k) uint16
        True (already complemented) word values as read.

    Returns
    -------
    data : (n, 7k) uint16
        Data words with bits 5 and 12 replaced by the repair-word copies.
    words_repaired, bits_repaired : (n,) int64
        Per block: data words changed and bits changed by the repair.
    """
    d, r, k = _split(block)
    n = d.shape[0]
    g = d.reshape(n, k, 7)
    rr = r[:, :, None]
    b5 = (rr >> _P5) & 1
    b12 = (rr >> _P12) & 1
    fixed = (g & np.uint16(~UNRELIABLE_MASK & 0xFFFF)) | (b5 << 5) | (b12 << 12)
    fixed = fixed.astype(np.uint16)
    diff = (fixed ^ g).reshape(n, 7 * k)
    words = np.count_nonzero(diff, axis=1).astype(np.int64)
    bits = (((diff >> 5) & 1) + ((diff >> 12) & 1)).sum(axis=1).astype(np.int64)
    return fixed.reshape(n, 7 * k), words, bits
