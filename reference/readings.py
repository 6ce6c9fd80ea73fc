"""DME readings: the error model of a reading, and their extraction from STATE.

The receiver's error model (:class:`RangeErrorModel`) is shared by the airborne receiver
simulation (``navsim.dme``) and the ground reference (``reference.multilat``,
``reference.smoother``), so both sides use one set of numbers.

Extraction (:func:`extract_readings`): STATE holds, per slow block, the three newest
readings DME0, DME1, DME2 (docs/format.md section 5); a reading appears in up to three consecutive
blocks.  Each is kept once, keyed by its resolved time and channel; its u16 time tag
(UTC seconds of day x 100 mod 65536) is resolved to navigation time against the time
code of the block that carries it (the reading is at most a few seconds older than the
block); the station is identified by frequency code; readings with an unknown
frequency, an unresolvable tag, or an impossible range (not positive, shorter than the
height difference, or beyond the 4/3-Earth radio horizon plus margin) are rejected
and counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from reference import catalog, geodesy
from tetradcore.units import DME_RESOLUTION_NMI, NMI_M

if TYPE_CHECKING:      # pandas (0.5-2 s of imports) only where STATE is extracted, as a DataFrame
    import pandas as pd

#: u16 time tag modulus, hundredths of a second.
TAG_MODULUS_CS = 65536
#: hundredths of a second in a day (the time of day the tag is taken from wraps here)
CS_PER_DAY = 8_640_000
#: Oldest a reading can be relative to the block that carries it (s): three blocks of
#: alignment (2 s each) plus one lock-up time, with margin.
MAX_READING_AGE_S = 10.0
#: Margin on the radio horizon before a range is called impossible (fraction, plus m).
HORIZON_MARGIN = 1.10
HORIZON_MARGIN_M = 2.0 * NMI_M


@dataclass(frozen=True)
class RangeErrorModel:
    """Error budget of one DME range (1 sigma), airborne + ground equipment of the 1970s.

    About 0.1 n.mi. 1 sigma overall (report: DME ranges of the period), split into a
    per-station bias, constant over a flight (ground transponder reply delay, airborne
    calibration at that frequency), and a random part per reading (pulse timing jitter,
    multipath), plus the 0.01 n.mi. quantisation.  ``false_lock_*``: a false lock (the
    receiver locks onto a wrong reply train) gives a gross error, uniform in magnitude
    between these bounds, either sign.
    """

    noise_sigma_m: float = 0.08 * NMI_M
    bias_sigma_m: float = 0.06 * NMI_M
    resolution_m: float = DME_RESOLUTION_NMI * NMI_M
    false_lock_min_m: float = 1.0 * NMI_M
    false_lock_max_m: float = 20.0 * NMI_M
    baro_sigma_m: float = 30.0   #: barometric-altitude error used to weight slant ranges

    @property
    def total_sigma_m(self) -> float:
        """Overall 1-sigma error of one reading (bias, noise and quantisation)."""
        return float(np.sqrt(self.noise_sigma_m**2 + self.bias_sigma_m**2 + self.resolution_m**2 / 12.0))

    @property
    def random_sigma_m(self) -> float:
        """1-sigma error of one reading once the station bias is known."""
        return float(np.sqrt(self.noise_sigma_m**2 + self.resolution_m**2 / 12.0))


DEFAULT_ERRORS = RangeErrorModel()


@dataclass
class Readings:
    """Unique DME readings of a flight, sorted by time (arrays of one length)."""

    t_s: np.ndarray            #: navigation time of the measurement (resolved time tag)
    range_m: np.ndarray        #: slant range as recorded
    station: np.ndarray        #: index into ``catalog.stations()``
    freq_code: np.ndarray
    channel: np.ndarray
    tag_cs: np.ndarray
    counts: dict = field(default_factory=dict)   #: recorded slots, unique, rejected by reason

    def __len__(self) -> int:
        return int(self.t_s.size)

    def subset(self, mask) -> "Readings":
        m = np.asarray(mask)
        return Readings(self.t_s[m], self.range_m[m], self.station[m], self.freq_code[m], self.channel[m],
                        self.tag_cs[m], dict(self.counts))


def _code_table() -> np.ndarray:
    table = np.full(256, -1, dtype=np.int64)
    for i, st in enumerate(catalog.stations()):
        table[st.freq_code] = i
    return table


def _seconds_of_day(utc: pd.Series) -> np.ndarray:
    import pandas as pd

    ts = pd.to_datetime(utc, utc=True)
    midnight = ts.dt.normalize()
    return ((ts - midnight).dt.total_seconds()).to_numpy(dtype=float)


def resolve_tags(tag_cs, block_t_s, block_utc_s_of_day):
    """Navigation time of readings from their u16 tags and the block that carries them.

    Returns ``(t_s, age_s)``; ``age_s`` is how much older the reading is than its block
    (0 .. 655.35 s by construction: the caller rejects ages beyond a few seconds).
    """
    block_cs = np.round(np.asarray(block_utc_s_of_day, float) * 100.0).astype(np.int64)
    tag = np.asarray(tag_cs, np.int64)
    age_cs = np.mod(block_cs - tag, TAG_MODULUS_CS)
    # a reading of the previous day seen just after midnight: the day's hundredths wrapped
    # at 8 640 000, which is not a multiple of 65536
    prev_day = np.mod(block_cs + CS_PER_DAY - tag, TAG_MODULUS_CS)
    limit = MAX_READING_AGE_S * 100.0
    age_cs = np.where((block_cs < limit) & (prev_day <= limit) & (age_cs > limit), prev_day, age_cs)
    age_s = age_cs / 100.0
    return np.asarray(block_t_s, float) - age_s, age_s


def extract_readings(state: pd.DataFrame, errors: RangeErrorModel = DEFAULT_ERRORS) -> Readings:
    """Unique, identified, plausible readings from STATE (see the module docstring).

    ``counts`` holds: ``slots`` (recorded DME fields that were valid), ``unique``,
    ``copies_disagree`` (a reading whose copies in consecutive blocks differ in range:
    the median copy is kept), ``unknown_freq``, ``bad_tag``, ``impossible_range``, ``kept``.
    """
    import pandas as pd  # STATE is a DataFrame; its copies are grouped with pandas

    t_b = state["t_s"].to_numpy(float)
    if "utc" in state and state["utc"].notna().all():
        sod = _seconds_of_day(state["utc"])
    else:
        sod = None
    baro = state["baro_alt_m"].to_numpy(float) if "baro_alt_m" in state else np.zeros(t_b.size)
    parts = []
    for k in range(3):
        p = f"dme{k}_"
        if p + "valid" not in state:
            continue
        valid = state[p + "valid"].to_numpy(bool)
        idx = np.flatnonzero(valid)
        tag = state[p + "tag_cs"].to_numpy()[idx].astype(np.int64)
        if sod is not None:
            t_r, age = resolve_tags(tag, t_b[idx], sod[idx])
        else:  # no time code column: trust fltst's resolution
            t_r = state[p + "t_s"].to_numpy(float)[idx]
            age = t_b[idx] - t_r
        parts.append(pd.DataFrame({
            "t_s": t_r, "age_s": age, "range_m": state[p + "range_m"].to_numpy(float)[idx],
            "freq_code": state[p + "freq_code"].to_numpy()[idx].astype(np.int64),
            "channel": state[p + "channel"].to_numpy()[idx].astype(np.int64), "tag_cs": tag, "row": idx,
        }))
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(
        {c: np.zeros(0) for c in ("t_s", "age_s", "range_m", "freq_code", "channel", "tag_cs", "row")})
    counts = {"slots": int(len(df))}
    bad_tag = ~((df["age_s"] >= 0.0) & (df["age_s"] <= MAX_READING_AGE_S)).to_numpy()
    counts["bad_tag"] = int(bad_tag.sum())
    df = df[~bad_tag]
    df = df.assign(key_cs=np.round(df["t_s"].to_numpy(float) * 100.0).astype(np.int64))
    g = df.groupby(["key_cs", "channel"], sort=True)
    uniq = g.agg(t_s=("t_s", "first"), range_m=("range_m", "median"), rmin=("range_m", "min"),
                 rmax=("range_m", "max"), freq_code=("freq_code", "first"), tag_cs=("tag_cs", "first"),
                 row=("row", "min")).reset_index()
    counts["unique"] = int(len(uniq))
    counts["copies_disagree"] = int((uniq["rmax"] - uniq["rmin"] > 0.5 * errors.resolution_m).sum())
    code = uniq["freq_code"].to_numpy(np.int64)
    st_idx = np.where((code >= 0) & (code < 256), _code_table()[np.clip(code, 0, 255)], -1)
    unknown = st_idx < 0
    counts["unknown_freq"] = int(unknown.sum())
    rng = uniq["range_m"].to_numpy(float)
    stations = catalog.stations()
    st_alt = np.array([s.alt_m for s in stations])[np.maximum(st_idx, 0)]
    h = np.interp(uniq["t_s"].to_numpy(float), t_b, baro) if t_b.size else np.zeros(rng.size)
    horizon = geodesy.radio_horizon_m(h, st_alt) * HORIZON_MARGIN + HORIZON_MARGIN_M
    impossible = ~unknown & (~np.isfinite(rng) | (rng <= 0.0) | (rng > horizon)
                             | (rng < np.abs(h - st_alt) - 3.0 * errors.total_sigma_m))
    counts["impossible_range"] = int(impossible.sum())
    keep = ~unknown & ~impossible
    counts["kept"] = int(keep.sum())
    uniq["station"] = st_idx
    u = uniq[keep].sort_values("t_s", kind="stable")
    return Readings(
        t_s=u["t_s"].to_numpy(float), range_m=u["range_m"].to_numpy(float),
        station=u["station"].to_numpy(np.int64),
        freq_code=u["freq_code"].to_numpy(np.int64), channel=u["channel"].to_numpy(np.int64),
        tag_cs=u["tag_cs"].to_numpy(np.int64), counts=counts,
    )
