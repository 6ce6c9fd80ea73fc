"""FAST of one run (docs/files.md: fast.parquet): one row per fast frame, raw sums
repaired and unwrapped to int64 counts (:mod:`pipeline.fastrepair`), and the repair report."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from pipeline import fastrepair
from pipeline.decode.state import Columns
from pipeline.decode.times import TIME_TOLERANCE_S
from tapeformat.layout import FAST_BY_NAME, fastdesc_fields
from tetradcore.assembly.calibration import NOMINAL_AXES
from tetradcore.units import ACCEL_COUNT_FTPS, FTPS_MPS, GYRO_COUNT_ARCSEC, NAV_FRAME_S

MAX_ANG_ACCEL_DEG_S2 = 10.0        #: unseen angular acceleration allowed inside a raw-sum gap
MAX_JERK_FTPS3 = 32.174            #: unseen change of specific force inside a gap (1 g per second)
SUM_NAMES = tuple(f"gsum{i}" for i in range(1, 5)) + tuple(f"asum{i}" for i in range(1, 5))

#: fast variable unit (tapeformat.layout.FAST_VARS) -> (column suffix, SI unit, factor)
FAST_UNITS = {
    "counts": ("_counts", "count", 1.0),
    "deg/s": ("_deg_s", "deg/s", 1.0),
    "g": ("_g", "g", 1.0),
    "deg": ("_deg", "deg", 1.0),
    "ft/s": ("_mps", "m/s", FTPS_MPS),
}


@dataclass(frozen=True, slots=True)
class FrameRef:
    """One fast frame of a raw sum named in the report: its time, block and frame in the block."""

    t_s: float
    block: int
    frame: int


@dataclass(frozen=True, slots=True)
class SpikeRepair:
    """A raw-sum frame repaired as a bit-5/12 flip, with its XOR mask."""

    t_s: float
    block: int
    frame: int
    mask: int


@dataclass(frozen=True)
class SumGap:
    """A break of a raw sum longer than one and a half frame intervals: the unwrap
    decision (:class:`pipeline.fastrepair.GapInfo`) at the frame ``t_s`` of block ``block``."""

    info: fastrepair.GapInfo
    t_s: float
    block: int

    def as_dict(self) -> dict:
        """The decision's fields, then ``t_s`` and ``block``."""
        return dict(self.info.as_dict(), t_s=self.t_s, block=self.block)


@dataclass
class SumReport:
    """Repair and unwrap of one raw sum (decode.json ``run.fast.variables.<name>``)."""

    column: str
    frames: int
    spikes: list[SpikeRepair]
    gaps: list[SumGap]
    ambiguous_gaps: int
    garbled_replaced: list[FrameRef]

    @property
    def spikes_repaired(self) -> int:
        return len(self.spikes)


@dataclass
class FastReport:
    """The repair and unwrap report of a run's raw sums (decode.json ``run.fast``).

    ``garbled_replaced`` is None when the run records no raw sum (the key is then absent).
    """

    frames: int
    variables: dict[str, SumReport] = field(default_factory=dict)
    spikes_repaired: int = 0
    gaps: int = 0
    gaps_ambiguous: int = 0
    garbled_replaced: int | None = None

    def add(self, name: str, rep: SumReport) -> None:
        """Add one raw sum's report to the totals."""
        self.variables[name] = rep
        self.spikes_repaired += rep.spikes_repaired
        self.garbled_replaced = (self.garbled_replaced or 0) + len(rep.garbled_replaced)
        self.gaps += len(rep.gaps)
        self.gaps_ambiguous += rep.ambiguous_gaps


@dataclass
class FastTable:
    """FAST of one run: columns (empty without fast frames) and the report."""

    columns: Columns
    report: FastReport


@dataclass(frozen=True)
class _Frames:
    """Where the frames of a run sit: row (block) and frame index of each, the run's
    unwrapped block counter, decimation and frames per row."""

    row: np.ndarray
    frame: np.ndarray
    block_unw: np.ndarray
    fast_d: np.ndarray
    frames_per_row: np.ndarray

    def segments(self, idx: np.ndarray) -> np.ndarray:
        """Segment starts of the frames ``idx`` (:func:`sum_segments`)."""
        return sum_segments(self.row[idx], self.frame[idx], self.block_unw, self.fast_d, self.frames_per_row)

    def ref(self, t: np.ndarray, i: int) -> FrameRef:
        return FrameRef(t_s=float(t[i]), block=int(self.block_unw[self.row[i]]), frame=int(self.frame[i]))


def sum_segments(row: np.ndarray, frame: np.ndarray, block_unw: np.ndarray, fast_d: np.ndarray,
                 frames_per_row: np.ndarray) -> np.ndarray:
    """Segment starts of a series of frames (one variable, where present).

    Consecutive frames belong to one uniformly spaced segment when they are adjacent
    frames of one record, or the last frame of a record and the first of the next
    block with the same decimation.
    """
    n = row.size
    start = np.ones(n, dtype=bool)
    if n > 1:
        r0, r1 = row[:-1], row[1:]
        same = (r1 == r0) & (frame[1:] == frame[:-1] + 1)
        nxt = ((block_unw[r1] - block_unw[r0]) == 1) & (frame[1:] == 0) & (frame[:-1] == frames_per_row[r0] - 1) \
            & (fast_d[r1] == fast_d[r0])
        start[1:] = ~(same | nxt)
    return start


def max_accel_counts_s2(name: str, header: dict | None) -> float:
    """Largest plausible change of a raw sum's count rate inside a gap, counts/s^2."""
    if name.startswith("gsum"):
        w = float(header["gweight"]) if header and header.get("gweight") else GYRO_COUNT_ARCSEC
        return MAX_ANG_ACCEL_DEG_S2 * 3600.0 / w
    w = float(header["aweight"]) if header and header.get("aweight") else ACCEL_COUNT_FTPS
    return MAX_JERK_FTPS3 / w


def masked_int(values: np.ndarray, present: np.ndarray):
    """int64 values with nulls where the variable was not recorded."""
    if present.all():
        return values.astype(np.int64)
    return pa.array(values.astype(np.int64), mask=~present)


def _repair_groups(f, fr: _Frames, t: np.ndarray, header: dict | None, repair: bool) -> dict:
    """Raw sums repaired with the parity of their group (fastrepair.unwrap_group), by name.

    A group (GSUM1..4 or ASUM1..4) is used when its four sums are recorded at the same
    frames; otherwise its sums are left to the per-sum repair.
    """
    out = {}
    for kind, axes, sf in (("gsum", "gaxes", "gsf"), ("asum", "aaxes", "asf")):
        names = [f"{kind}{j}" for j in range(1, 5)]
        if not all(n in f.present for n in names):
            continue
        present = np.asarray(f.present[names[0]], bool)
        if not all(np.array_equal(np.asarray(f.present[n], bool), present) for n in names[1:]):
            continue
        idx = np.flatnonzero(present)
        w = fastrepair.parity_weights(header[axes], header[sf]) if header else fastrepair.parity_weights(NOMINAL_AXES)
        raw = np.stack([np.asarray(f.raw[n])[idx] for n in names], 1)
        res = fastrepair.unwrap_group(raw, t[idx], w, fr.segments(idx), repair=repair,
                                      max_accel_counts_s2=max_accel_counts_s2(kind, header))
        out.update(zip(names, res))
    return out


def _frame_times(run, block_t_s: np.ndarray | None) -> np.ndarray:
    """Frame times: the reader's nominal ones, moved with their block when its resolved
    time differs from its MTIME by more than the tolerance."""
    f = run.fast
    t = np.asarray(f.mtime_s, float)
    if block_t_s is not None:
        row = np.asarray(f.row, np.int64)
        shift = np.asarray(block_t_s, float) - np.asarray(run.slow["mtime"], float)
        t = t + np.where(np.abs(shift[row]) > TIME_TOLERANCE_S, shift[row], 0.0)
    return t


def build_fast(run, block_unw: np.ndarray, repair: bool = True, block_t_s: np.ndarray | None = None) -> FastTable:
    """FAST columns, units, and the repair/unwrap report of one run.

    Frame times are the reader's nominal ones (MTIME - (F-1-i)·D·0.025 s), moved with
    their block when the block's resolved time ``block_t_s`` differs from its MTIME (a
    corrupted MTIME outvoted by the time code).

    Parameters
    ----------
    run : a run of :func:`tapeformat.reader.read_tape`.
    block_unw : unwrapped block counter.
    repair : repair raw-sum spikes and garbled words (False: unwrap only).
    block_t_s : resolved navigation time of each block, s.

    Returns
    -------
    FastTable
    """
    f = run.fast
    nfr = len(f)
    c = Columns()
    report = FastReport(frames=int(nfr))
    if nfr == 0:
        return FastTable(c, report)
    row = np.asarray(f.row, np.int64)
    frame = np.asarray(f.frame, np.int64)
    t = _frame_times(run, block_t_s)
    c.put("t_s", t, "s")
    c.put("block", block_unw[row], "1")
    c.put("frame", frame, "1")
    fr = _Frames(row=row, frame=frame, block_unw=block_unw,
                 fast_d=np.maximum(fastdesc_fields(np.asarray(run.slow["fastdesc"], np.int64))[1], 1),
                 frames_per_row=np.asarray(run.rows.fast_frames, np.int64))
    q_rep = np.zeros(nfr, np.int64)
    q_amb = np.zeros(nfr, bool)
    gap_before = np.zeros(nfr, np.int64)
    first_of_row = frame == 0
    gap_before[first_of_row] = np.asarray(run.rows.block_gap, np.int64)[row[first_of_row]]
    bad_record = np.asarray(run.rows.bad_record, bool)
    grouped = _repair_groups(f, fr, t, run.header, repair)
    for name in f.names:
        present = np.asarray(f.present[name], bool)
        var = FAST_BY_NAME.get(name)
        if var is None:
            col = f"{name}_raw"
            vals = np.where(present, f.raw[name].astype(np.int64), 0)
            c.put(col, masked_int(vals, present), "1")
            continue
        suffix, unit, factor = FAST_UNITS.get(var.unit, ("_" + var.unit.replace("/", "_"), var.unit, 1.0))
        col = f"{name}{suffix}"
        if var.type != "wrap16":
            c.put(col, f.value(name) * factor, unit)
            continue
        idx = np.flatnonzero(present)
        seg = fr.segments(idx)
        res = grouped.get(name) or fastrepair.unwrap_sum(f.raw[name][idx], t[idx], seg, repair=repair,
                                                         max_accel_counts_s2=max_accel_counts_s2(name, run.header))
        out = np.zeros(nfr, np.int64)
        counts = np.asarray(res.counts, np.int64).copy()
        garbled = (fastrepair.repair_flagged_garbles(counts, seg, bad_record[row[idx]])
                   if repair else np.zeros(idx.size, bool))
        out[idx] = counts
        c.put(col, masked_int(out, present), unit)
        rep = np.flatnonzero(res.flip_mask)
        q_rep[idx[rep]] += 1
        q_rep[idx[garbled]] += 1
        q_amb[idx[res.gap_ambiguous]] = True
        report.add(name, SumReport(
            column=col, frames=int(idx.size),
            spikes=[SpikeRepair(t_s=float(t[idx[i]]), block=int(block_unw[row[idx[i]]]), frame=int(frame[idx[i]]),
                                mask=int(res.flip_mask[i])) for i in rep],
            gaps=[SumGap(info=g, t_s=float(t[idx[g.index]]), block=int(block_unw[row[idx[g.index]]]))
                  for g in res.gaps if g.dt_s > 1.5 * NAV_FRAME_S * fr.fast_d[row[idx[g.index]]]],
            ambiguous_gaps=int(res.n_ambiguous),
            garbled_replaced=[fr.ref(t, idx[i]) for i in np.flatnonzero(garbled)]))
    c.put("q_sums_repaired", q_rep, "1")
    c.put("q_block_gap", gap_before, "1")
    c.put("q_wrap_ambiguous", q_amb, "bool")
    c.put("q_bad_record", bad_record[row], "bool")
    return FastTable(c, report)
