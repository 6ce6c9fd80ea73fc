"""The time-code generator: UTC time of day in BCD, as the recorder writes it.

The airborne time-code generator gives UTC time of day to the hundredth of a second;
the recorder (CPU No. 2) puts it into every slow block as two BCD words (docs/format.md section 5):

- TC1 = HHMM (hours, minutes), four BCD digits, most significant in the high nibble;
- TC2 = SSCC (seconds, hundredths).

The generator counts whole hundredths: the code shown at an instant is the time of day
truncated to 0.01 s (a tiny tolerance keeps 12:00:00.07 from reading as .06 through
floating-point round-off).  The code wraps at midnight (the date in the header stays
that of the start of the run; a run never spans more than 24 hours, docs/format.md section 5).

Navigation time ``t_s`` (0 at the start of navigation) becomes UTC through the UTC
seconds of day at navigation start, ``utc_nav0_s``; see :func:`utc_nav0_s`.
"""

from __future__ import annotations

import datetime as _dt

import numpy as np

from tapeformat.words import bcd_decode, bcd_encode

#: Hundredths of a second in a day: the time code's modulus.
CS_PER_DAY = 8_640_000
SECONDS_PER_DAY = 86_400.0
#: Tolerance (in hundredths) against round-off when truncating to whole hundredths.
_CS_EPS = 1e-6


def parse_utc(text: str) -> float:
    """UTC seconds of day from ``"HH:MM"``, ``"HH:MM:SS"`` or ``"HH:MM:SS.ss"``.

    Raises
    ------
    ValueError
        Naming the text when it is not a time of day.
    """
    parts = str(text).strip().split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        hh, mm = int(parts[0]), int(parts[1])
        ss = float(parts[2]) if len(parts) == 3 else 0.0
    except ValueError:
        raise ValueError(f"not a UTC time of day (HH:MM[:SS]): {text!r}") from None
    if not (0 <= hh < 24 and 0 <= mm < 60 and 0.0 <= ss < 60.0):
        raise ValueError(f"UTC time of day out of range: {text!r}")
    return hh * 3600.0 + mm * 60.0 + ss


def utc_seconds_of_day(value) -> float:
    """UTC seconds of day from a ``datetime.time``/``datetime``, a string, or a number."""
    if isinstance(value, _dt.datetime):
        value = value.time()
    if isinstance(value, _dt.time):
        return value.hour * 3600.0 + value.minute * 60.0 + value.second + value.microsecond * 1e-6
    if isinstance(value, str):
        return parse_utc(value)
    return float(value) % SECONDS_PER_DAY


def utc_nav0_s(start_utc, t_start_s: float) -> float:
    """UTC seconds of day at navigation start (``t_s = 0``).

    Parameters
    ----------
    start_utc : UTC time of day at the start of the run (power-up, start of alignment),
        as accepted by :func:`utc_seconds_of_day`.
    t_start_s : navigation time of that instant (negative: minus the alignment time).
    """
    return (utc_seconds_of_day(start_utc) - float(t_start_s)) % SECONDS_PER_DAY


def time_of_day_cs(t_s, utc_nav0: float) -> np.ndarray:
    """Whole hundredths of the UTC day (0 .. 8 639 999) at navigation times ``t_s``."""
    t = np.asarray(t_s, dtype=float)
    cs = np.floor((t + float(utc_nav0)) * 100.0 + _CS_EPS).astype(np.int64)
    return np.mod(cs, CS_PER_DAY)


def time_code_digits(t_s, utc_nav0: float) -> tuple[np.ndarray, np.ndarray]:
    """The time code as decimal integers HHMM and SSCC (what the BCD words encode).

    ``tapeformat``'s ``bcd`` fields take these integers (e.g. ``1742`` for 17:42).
    """
    cs = time_of_day_cs(t_s, utc_nav0)
    s = cs // 100
    hhmm = (s // 3600) * 100 + (s // 60) % 60
    sscc = (s % 60) * 100 + cs % 100
    return hhmm, sscc


def time_code_words(t_s, utc_nav0: float) -> tuple[np.ndarray, np.ndarray]:
    """The TC1 (BCD HHMM) and TC2 (BCD SSCC) words at navigation times ``t_s``.

    Returns
    -------
    tc1, tc2 : uint16 arrays of the shape of ``t_s``.
    """
    hhmm, sscc = time_code_digits(t_s, utc_nav0)
    return (bcd_encode(hhmm, 4, "TC1").astype(np.uint16),
            bcd_encode(sscc, 4, "TC2").astype(np.uint16))


def decode_time_code(tc1, tc2) -> np.ndarray:
    """UTC seconds of day (float, 0.01-s resolution) from TC1/TC2 words.

    Inverse of :func:`time_code_words` for valid codes (a nibble above 9 is taken at
    its value); used by the tests.
    """
    hhmm, _ = bcd_decode(tc1, 4)
    sscc, _ = bcd_decode(tc2, 4)
    cs = ((hhmm // 100) * 3600 + (hhmm % 100) * 60 + sscc // 100) * 100 + sscc % 100
    return cs / 100.0


def receiver_tag_cs(t_s, utc_nav0: float) -> np.ndarray:
    """The DME receiver's u16 time tag at ``t_s``: UTC seconds of day × 100 mod 65536."""
    return np.mod(time_of_day_cs(t_s, utc_nav0), 65536).astype(np.uint16)
