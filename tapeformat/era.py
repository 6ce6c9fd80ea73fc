"""The recording era of a tape, and what it changes in the recorded words.

The Tetrad flew in the UH-1B from June to November 1977 and in UH-1Hs from 1978 on; the
1977 recording unit wrote the accelerometer parity words ten times finer (thousandths of
a ft/s) than the later one (hundredths, one accelerometer count), the most plausible
reading of the report's Table 4, whose accelerometer parity extrema are ten times
Table 8's (docs/navsim.md, "Parity residual").  A reader needs the era to give those words
their unit; the simulator needs it to write them.
"""

from __future__ import annotations

#: Recorded accelerometer parity words per era: counts of the recording unit per count of
#: the accelerometer (0.01 ft/s).
ACCEL_PARITY_RECORD_SCALE = {"1977": 10.0, "1978-80": 1.0}


def era_of(aircraft: str, date) -> str:
    """The era of a run: ``1977`` for the UH-1B, or any run dated before 1978; else ``1978-80``.

    The laboratory runs (aircraft ``LAB``) take the era of their date; ``date`` is a
    ``datetime.date`` (or anything with a ``year``), or None (then the aircraft decides).
    """
    if aircraft == "UH-1B":
        return "1977"
    year = getattr(date, "year", None)
    return "1977" if year is not None and year < 1978 else "1978-80"
