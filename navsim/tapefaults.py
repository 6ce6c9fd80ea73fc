"""Named tape-fault presets of ``tetrad simulate --faults``: none, typical, harsh.

Each preset maps onto ``tapeformat.faults.FaultRates`` (the injection itself lives in
``tapeformat``).  The presets are stated as what a flight-test engineer sees on the
tape, not as the injector's per-record probabilities:

========== ==================================================================================
preset     what the tape shows
========== ==================================================================================
none       a clean tape
typical    bit-5/12 flips in about 1e-3 of all words, a quarter of them single, the rest in
           short bursts of 2-6 words; about 0.2 % of data records lost, 0.1 % bad records
           (drive error flag: flag only, random bytes, or cut short, in equal shares),
           noise records before about 0.1 % of records, rare other-bit errors (1e-6 of words)
harsh      ten times every typical rate, and the image truncated inside its last record
========== ==================================================================================

Bursts are drawn per record, so the burst rate depends on the record length: the
presets take the tape's mean record length (words) and set the burst probability so
that the flipped-word fraction is the stated one.
"""

from __future__ import annotations

from tapeformat.faults import FaultRates

PRESETS = ("none", "typical", "harsh")

#: Typical-tape targets (fractions).
TYPICAL = {
    "flip_words": 1e-3,      #: fraction of words with a bit-5/12 flip
    "single_share": 0.25,    #: share of those flips that are single (the rest in bursts)
    "burst_words": (2, 6),   #: burst length range, words
    "lost": 2e-3,            #: fraction of data records lost
    "bad": 1e-3,             #: fraction of data records marked bad (three kinds, equal shares)
    "noise": 1e-3,           #: noise records per data record
    "random": 1e-6,          #: other-bit errors per word
}
HARSH_FACTOR = 10.0


def fault_rates(preset: str, mean_record_words: float = 384.0) -> FaultRates | None:
    """The ``FaultRates`` of a preset (None for ``none``).

    Parameters
    ----------
    preset : ``none``, ``typical`` or ``harsh``.
    mean_record_words : mean length of the tape's records in words (sets the burst
        probability per record); the default is a record with the eight raw sums at
        40 Hz.

    Raises
    ------
    ValueError
        For an unknown preset name (the message lists the known ones).
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown tape-fault preset {preset!r} (known: {', '.join(PRESETS)})")
    if preset == "none":
        return None
    k = 1.0 if preset == "typical" else HARSH_FACTOR
    t = TYPICAL
    lo, hi = t["burst_words"]
    mean_burst = (lo + hi) / 2.0
    flips = k * t["flip_words"]
    burst = min(1.0, flips * (1.0 - t["single_share"]) * float(mean_record_words) / mean_burst)
    bad = k * t["bad"] / 3.0
    return FaultRates(
        flip=flips * t["single_share"],
        burst=burst,
        burst_words=(lo, hi),
        random=k * t["random"],
        lost=k * t["lost"],
        bad=bad,
        bad_bytes=bad,
        bad_short=bad,
        noise=k * t["noise"],
        truncate=preset == "harsh",
    )


def describe(log) -> dict:
    """What a ``tapeformat.faults.FaultLog`` did, counted as an engineer would:
    single flipped words, bursts (and the words in them), other-bit errors, lost,
    bad (flag only / byte errors / short) and noise records, truncation."""
    if log is None:
        return {}
    faults = log.faults
    kinds = lambda k: [f for f in faults if f.kind == k]  # noqa: E731
    out = {
        "flipped_words": len({(f.run, f.record, f.word) for f in kinds("flip")}),
        "bursts": len({(f.run, f.record) for f in kinds("burst")}),
        "burst_words": len({(f.run, f.record, f.word) for f in kinds("burst")}),
        "other_bit_errors": len(kinds("random")),
        "lost_records": len(kinds("lost")),
        "bad_records_flag_only": len(kinds("bad")),
        "bad_records_byte_errors": len({(f.run, f.record) for f in kinds("bad_bytes")}),
        "bad_records_short": len(kinds("bad_short")),
        "noise_records": len(kinds("noise")),
        "truncated_at_byte": log.truncate_at,
    }
    return {k: v for k, v in out.items() if v}
