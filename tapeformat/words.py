"""Word layer (docs/format.md section 1 and conventions): complemented big-endian 16-bit words.

Every function is vectorised: it takes numpy arrays of any shape (records along the
first axis) and never loops over words in Python.

- :func:`bytes_to_words` / :func:`words_to_bytes`: on-tape bytes <-> true word values
  (the complement is applied here, so callers only ever see true values).
- :func:`join32` / :func:`split32`: two words, most significant first, <-> s32 / u32.
- :func:`bcd_decode` / :func:`bcd_encode`: 4-bit BCD digits, most significant nibble
  first.
- :func:`ascii_decode` / :func:`ascii_encode`: two characters a word, first in the
  high byte.
"""

from __future__ import annotations

import numpy as np

from tapeformat.errors import TapeFormatError

WORD_MASK = 0xFFFF


def complement(words: np.ndarray) -> np.ndarray:
    """Bitwise NOT of 16-bit words (the on-tape representation and its inverse)."""
    return np.bitwise_not(np.asarray(words, dtype=np.uint16))


def bytes_to_words(data: bytes | bytearray | memoryview | np.ndarray) -> np.ndarray:
    """Tape bytes (big-endian, complemented) -> true word values as ``uint16``.

    An odd trailing byte is ignored (the caller decides what an odd length means).
    """
    if isinstance(data, np.ndarray):
        buf = data.astype(np.uint8, copy=False)
        n = buf.size // 2 * 2
        w = buf[:n].view(">u2")
    else:
        n = len(data) // 2 * 2
        w = np.frombuffer(data, dtype=">u2", count=n // 2)
    return np.bitwise_not(w.astype(np.uint16))


def words_to_bytes(words: np.ndarray) -> bytes:
    """True word values -> tape bytes (complemented, big-endian)."""
    return np.bitwise_not(np.asarray(words, dtype=np.uint16)).astype(">u2").tobytes()


def words_to_tape_u8(words: np.ndarray) -> np.ndarray:
    """True words of shape ``(..., n)`` -> on-tape bytes of shape ``(..., 2n)`` (uint8)."""
    w = np.bitwise_not(np.asarray(words, dtype=np.uint16)).astype(">u2")
    return w.view(np.uint8).reshape(w.shape[:-1] + (w.shape[-1] * 2,))


def join32(hi: np.ndarray, lo: np.ndarray, signed: bool) -> np.ndarray:
    """Two 16-bit words (most significant first) -> int64 (s32 or u32)."""
    v = (np.asarray(hi, dtype=np.int64) << 16) | np.asarray(lo, dtype=np.int64)
    if signed:
        v = np.where(v >= 1 << 31, v - (1 << 32), v)
    return v


def split32(value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """int64 in [-2^31, 2^32) -> (high word, low word) as uint16 (two's complement)."""
    v = np.asarray(value, dtype=np.int64) & 0xFFFFFFFF
    return (v >> 16).astype(np.uint16), (v & WORD_MASK).astype(np.uint16)


def to_signed16(w: np.ndarray) -> np.ndarray:
    """uint16 -> int64 two's-complement value."""
    v = np.asarray(w, dtype=np.int64)
    return np.where(v >= 1 << 15, v - (1 << 16), v)


def bcd_decode(w: np.ndarray, ndigits: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """BCD word(s) -> (integer value, valid).

    ``w`` holds the packed digits as an integer (up to 16 digits in int64); ``valid``
    is False where any nibble exceeds 9 (the value then still uses the nibble values).
    """
    v = np.asarray(w, dtype=np.int64)
    out = np.zeros(v.shape, dtype=np.int64)
    valid = np.ones(v.shape, dtype=bool)
    for k in range(ndigits - 1, -1, -1):  # loop over digits, not words
        nib = (v >> (4 * k)) & 0xF
        valid &= nib <= 9
        out = out * 10 + nib
    return out, valid


def bcd_encode(value: np.ndarray, ndigits: int = 4, name: str = "bcd") -> np.ndarray:
    """Non-negative integers of at most ``ndigits`` digits -> packed BCD (int64)."""
    v = np.asarray(value)
    if v.size and not np.all(np.equal(np.mod(v, 1), 0)):
        raise TapeFormatError(f"{name}: BCD value must be an integer, got {v.ravel()[0]!r}")
    v = v.astype(np.int64)
    if v.size and (v.min() < 0 or v.max() >= 10**ndigits):
        bad = v[(v < 0) | (v >= 10**ndigits)].ravel()[0]
        raise TapeFormatError(f"{name}: {bad} does not fit {ndigits} BCD digits")
    out = np.zeros(v.shape, dtype=np.int64)
    for k in range(ndigits):
        out |= ((v // 10**k) % 10) << (4 * k)
    return out


def ascii_decode(words: np.ndarray) -> np.ndarray:
    """``(n, k)`` words -> array of ``n`` str of up to 2k characters, trailing spaces
    and NULs stripped; bytes outside printable ASCII become ``?``."""
    w = np.asarray(words, dtype=np.uint16)
    if w.ndim == 1:
        w = w[None, :]
    b = np.ascontiguousarray(w.astype(">u2")).view(np.uint8).reshape(w.shape[0], -1).copy()
    b[(b < 0x20) & (b != 0) | (b > 0x7E)] = ord("?")
    s = b.view(f"S{b.shape[1]}").ravel()
    return np.char.rstrip(np.char.decode(s, "ascii"), " \x00")


def ascii_encode(text, nwords: int, name: str = "ascii") -> np.ndarray:
    """str or sequence of str -> ``(n, nwords)`` uint16, space padded."""
    items = [text] if isinstance(text, (str, bytes)) else list(np.asarray(text, dtype=object).ravel())
    n = 2 * nwords
    out = np.empty((len(items), n), dtype=np.uint8)
    for i, t in enumerate(items):  # one loop per record (header strings), not per word
        raw = t if isinstance(t, bytes) else str(t).encode("latin-1", errors="replace")
        if any(c < 0x20 or c > 0x7E for c in raw):
            raise TapeFormatError(f"{name}: {t!r} is not printable ASCII")
        if len(raw) > n:
            raise TapeFormatError(f"{name}: {t!r} is longer than {n} characters")
        out[i] = np.frombuffer(raw.ljust(n, b" "), dtype=np.uint8)
    return out.view(">u2").astype(np.uint16).reshape(len(items), nwords)
