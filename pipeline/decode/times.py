"""Navigation time of the blocks of one run (docs/format.md section 5).

The UTC seconds of day of a block is its time code, unwrapped at midnight; navigation
start is the median over navigation blocks of time code minus MTIME; ``t_s`` is time
code minus navigation start (so 0.01-s resolution, and equal to MTIME in navigation
when the time code and MTIME agree).  A block whose time code disagrees with its MTIME
by more than :data:`TIME_TOLERANCE_S` gets the time that agrees with its neighbours
(and is counted).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tapeformat.layout import mode_nav
from tetradcore.units import SLOW_BLOCK_ALIGN_S

CS_PER_DAY = 8_640_000             #: hundredths of a second per day (time-code modulus)
TAG_MODULUS = 65536                #: DME receiver time tag modulus, hundredths
TIME_TOLERANCE_S = 0.05            #: time code vs MTIME agreement, s
DME_MAX_AGE_S = 60.0               #: a DME reading is at most this old at its block (midnight rule)


@dataclass(frozen=True)
class RunTimes:
    """Resolved time of every block of one run.

    Attributes
    ----------
    t_s : navigation time of each block, s.
    cs_unw : UTC time of day of each block in hundredths, continuous across midnight.
    nav_start_cs : navigation start on the scale of ``cs_unw``, hundredths.
    align_start_t_s : alignment start in navigation time, s (None without alignment blocks).
    time_suspect : bool per block, time code and MTIME disagree.
    nav_known : whether a navigation block fixed the navigation start.
    cs_valid : bool per block, the time code is a valid time of day.
    """

    t_s: np.ndarray
    cs_unw: np.ndarray
    nav_start_cs: float
    align_start_t_s: float | None
    time_suspect: np.ndarray
    nav_known: bool
    cs_valid: np.ndarray

    @classmethod
    def empty(cls) -> "RunTimes":
        """The times of a run without blocks."""
        return cls(t_s=np.zeros(0), cs_unw=np.zeros(0), nav_start_cs=0.0, align_start_t_s=None,
                   time_suspect=np.zeros(0, bool), nav_known=False, cs_valid=np.zeros(0, bool))

    def rows(self, lo: int, hi: int) -> "RunTimes":
        """The times of rows lo..hi-1 (a piece of the run), the run's scalars kept."""
        return RunTimes(t_s=self.t_s[lo:hi], cs_unw=self.cs_unw[lo:hi], nav_start_cs=self.nav_start_cs,
                        align_start_t_s=self.align_start_t_s, time_suspect=self.time_suspect[lo:hi],
                        nav_known=self.nav_known, cs_valid=self.cs_valid[lo:hi])

    @property
    def nav_start_utc_s_of_day(self) -> float:
        """Navigation start, UTC seconds of day."""
        return (self.nav_start_cs % CS_PER_DAY) / 100.0


def unwrap_day(cs: np.ndarray) -> np.ndarray:
    """Time of day (hundredths) made continuous across midnight."""
    if cs.size < 2:
        return cs.astype(np.int64)
    d = np.diff(cs)
    wraps = np.concatenate([[0], np.cumsum((d < -CS_PER_DAY // 2).astype(np.int64) - (d > CS_PER_DAY // 2))])
    return cs.astype(np.int64) + wraps * CS_PER_DAY


def unwrap_blocks(block: np.ndarray, block_gap: np.ndarray) -> np.ndarray:
    """The block counter of a run made continuous: first BLOCK plus rows and lost blocks before each row."""
    blk = np.asarray(block, np.int64)
    if not blk.size:
        return blk
    return blk[0] + np.concatenate([[0], np.cumsum(1 + np.asarray(block_gap, np.int64)[1:])])


def _start_cs(cs_unw: np.ndarray, mtime_s: np.ndarray, mask: np.ndarray) -> float | None:
    """Median of time of day minus MTIME over ``mask`` (None when empty), hundredths."""
    return float(np.median(cs_unw[mask] - 100.0 * mtime_s[mask])) if mask.any() else None


def resolve_times(slow: dict, block_unw: np.ndarray) -> RunTimes:
    """Navigation time of every block from its time code and MTIME (docs/format.md section 5).

    Parameters
    ----------
    slow : the run's slow-block values (``tc1``, ``tc2``, ``mtime``, ``mode``).
    block_unw : unwrapped block counter (:func:`unwrap_blocks`).

    Returns
    -------
    RunTimes
    """
    tc1 = np.asarray(slow["tc1"], dtype=np.int64)
    tc2 = np.asarray(slow["tc2"], dtype=np.int64)
    mt = np.asarray(slow["mtime"], dtype=float)
    nav = mode_nav(slow["mode"])
    cs = ((tc1 // 100) * 3600 + (tc1 % 100) * 60) * 100 + tc2
    valid = (tc1 // 100 < 24) & (tc1 % 100 < 60) & (tc2 < 6000)
    cs_unw = unwrap_day(np.where(valid, cs, 0)).astype(float)
    nav_start = _start_cs(cs_unw, mt, nav & valid)
    nav_known = nav_start is not None
    align = ~nav
    align_start_cs = _start_cs(cs_unw, mt, align & valid)
    if nav_start is None:
        # no navigation block: navigation would have begun one block after the last alignment block
        last = cs_unw[align & valid].max() if (align & valid).any() else 0.0
        nav_start = last + 100.0 * SLOW_BLOCK_ALIGN_S
    t_tc = (cs_unw - nav_start) / 100.0
    t_mt = np.where(nav, mt, mt + ((align_start_cs - nav_start) / 100.0 if align_start_cs is not None else np.nan))
    agree = valid & (np.abs(t_tc - t_mt) <= TIME_TOLERANCE_S)
    t_s = t_tc.copy()
    suspect = ~agree
    if suspect.any():
        t_s[suspect] = _outvoted_times(t_tc, t_mt, valid, agree, suspect, block_unw)
    align_start_t_s = (align_start_cs - nav_start) / 100.0 if align_start_cs is not None else None
    return RunTimes(t_s=t_s, cs_unw=cs_unw, nav_start_cs=nav_start, align_start_t_s=align_start_t_s,
                    time_suspect=suspect, nav_known=nav_known, cs_valid=valid)


def _outvoted_times(t_tc, t_mt, valid, agree, suspect, block_unw) -> np.ndarray:
    """Times of the suspect blocks: of time code and MTIME, the one nearest the interpolation
    of the agreeing blocks by block number (MTIME when fewer than two blocks agree)."""
    good = np.flatnonzero(agree)
    n = int(suspect.sum())
    cand = np.stack([np.where(valid[suspect], t_tc[suspect], np.nan), t_mt[suspect]], axis=1)
    if good.size >= 2:
        pred = np.interp(block_unw[suspect], block_unw[good], t_tc[good])
        pick = np.nanargmin(np.abs(np.nan_to_num(cand, nan=np.inf) - pred[:, None]), axis=1)
    else:
        pred = np.full(n, np.nan)
        pick = np.ones(n, int)
    chosen = cand[np.arange(cand.shape[0]), pick]
    return np.where(np.isfinite(chosen), chosen, pred)


def _near(d: np.ndarray) -> np.ndarray:
    """A tag offset (hundredths) within the DME age window of its block."""
    return (d <= 100) & (d >= -100 * DME_MAX_AGE_S)


def resolve_dme_tags(tag_cs: np.ndarray, block_cs_unw: np.ndarray, block_t_s: np.ndarray) -> np.ndarray:
    """Navigation time of DME receiver tags (UTC s of day × 100 mod 65536) seen in blocks.

    The tag is resolved to the candidate nearest the block's own time of day; in the
    first 655 s after midnight, a candidate on the previous day is taken when it is
    the one within :data:`DME_MAX_AGE_S` before the block.
    """
    tag = np.asarray(tag_cs, dtype=np.int64)
    day = np.mod(block_cs_unw, CS_PER_DAY).astype(np.int64)
    d1 = np.mod(tag - day + TAG_MODULUS // 2, TAG_MODULUS) - TAG_MODULUS // 2
    d2 = np.mod(tag - (day + CS_PER_DAY) + TAG_MODULUS // 2, TAG_MODULUS) - TAG_MODULUS // 2
    use2 = (day < TAG_MODULUS) & ~_near(d1) & _near(d2)
    d = np.where(use2, d2, d1)
    return block_t_s + d / 100.0
