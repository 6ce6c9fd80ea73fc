"""FAST of one run (docs/files.md: fast.parquet): one row per fast frame, raw sums
repaired and unwrapped to int64 counts (:mod:`pipeline.fastrepair`), and the repair report.

:class:`FastStream` takes a run in pieces (:func:`tapeformat.reader.read_tape_chunks`)
and gives its FAST rows in pieces, in bounded memory: each solve repairs and unwraps the
frames held, at most :data:`SOLVE_FRAMES` new ones (with :data:`CONTEXT_FRAMES` already
written before them, for the predictors, the local scales and the unwrap across a gap
at the boundary, and :data:`HOLD_FRAMES` after them, written by the next solve), and
its counts continue the written ones exactly (aligned on the last context frame both
solves repaired alike).  A run in one piece is one solve, the same as the whole run.
:func:`build_fast` is the whole-run form.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pyarrow as pa

from pipeline import fastrepair
from pipeline.decode.state import Columns
from pipeline.decode.times import TIME_TOLERANCE_S
from tapeformat.layout import FAST_BY_NAME, fastdesc_fields
from tapeformat.reader import FastData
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
    values = np.asarray(values, dtype=np.int64)
    if present.all():
        return values
    return pa.array(values, mask=~present)



#: frames already written that a solve sees before its first new frame (the predictor's
#: 6 taps, the local scale's 5 chunks of 50, the garble scale's 401, 2 s before a gap)
CONTEXT_FRAMES = 512
#: newest frames a solve that is not the last keeps back for the next one (the same reach after)
HOLD_FRAMES = 512
#: new frames of one solve at most: the repair's working memory (about 1 kB per frame
#: held) stays bounded however long the pieces; the default tape's 48,000 frames are one solve
SOLVE_FRAMES = 65536
#: frames of a raw sum kept to bridge a break longer than the context (``GAP_WINDOW_S`` at 40 Hz and more)
TAIL_FRAMES = 256
#: the per-frame arrays a solve holds, besides the variables' words
_FRAME_KEYS = ("row", "frame", "t", "block", "fast_d", "frames_per_row", "bad", "gap_before")


def frame_times(run, block_t_s: np.ndarray | None) -> np.ndarray:
    """Frame times: the reader's nominal ones, moved with their block when its resolved
    time differs from its MTIME by more than the tolerance."""
    f = run.fast
    t = np.asarray(f.mtime_s, float)
    if block_t_s is not None:
        row = np.asarray(f.row, np.int64)
        shift = np.asarray(block_t_s, float) - np.asarray(run.slow["mtime"], float)
        t = t + np.where(np.abs(shift[row]) > TIME_TOLERANCE_S, shift[row], 0.0)
    return t


def _segments(b: dict, idx: np.ndarray) -> np.ndarray:
    """Segment starts of the held frames ``idx`` (:func:`sum_segments`, per-frame form)."""
    n = idx.size
    start = np.ones(n, dtype=bool)
    if n > 1:
        i0, i1 = idx[:-1], idx[1:]
        same = (b["row"][i1] == b["row"][i0]) & (b["frame"][i1] == b["frame"][i0] + 1)
        nxt = ((b["block"][i1] - b["block"][i0]) == 1) & (b["frame"][i1] == 0) \
            & (b["frame"][i0] == b["frames_per_row"][i0] - 1) & (b["fast_d"][i1] == b["fast_d"][i0])
        start[1:] = ~(same | nxt)
    return start


@dataclass
class _Carry:
    """What a raw sum's written frames leave for the next solve: the context frames'
    counts, masks and garbled flags (to align on), and the last frames' times and counts
    (to bridge a break when the sum has no frame in the context)."""

    counts: np.ndarray
    mask: np.ndarray
    garbled: np.ndarray
    tail_t: np.ndarray
    tail_c: np.ndarray


class FastStream:
    """FAST of one run from its pieces, in bounded memory (module docstring).

    Parameters
    ----------
    header : the run's decoded header (None: nominal parity axes and count weights).
    names : every fast variable of the run, in order (the columns of every piece).
    repair : repair raw-sum spikes and garbled words (False: unwrap only).
    context_frames, hold_frames, solve_frames : default :data:`CONTEXT_FRAMES`,
        :data:`HOLD_FRAMES`, :data:`SOLVE_FRAMES`.

    Call :meth:`add` with each piece in order; it returns the FAST columns finished so
    far (a list of :class:`Columns`, possibly empty); :meth:`finish` returns the rest.
    :attr:`report` is the run's repair and unwrap report once finished.
    """

    def __init__(self, header: dict | None, names: list[str], repair: bool = True, *,
                 context_frames: int | None = None, hold_frames: int | None = None,
                 solve_frames: int | None = None):
        self.header = header
        self.names = list(names)
        self.repair = repair
        self.context = int(CONTEXT_FRAMES if context_frames is None else context_frames)
        self.hold = int(HOLD_FRAMES if hold_frames is None else hold_frames)
        self.solve_frames = int(SOLVE_FRAMES if solve_frames is None else solve_frames)
        self._held_frames = 0
        self.report = FastReport(frames=0)
        self._parts: list[dict] = []
        self._ctx = 0                                # leading held frames already written
        self._carry: dict[str, _Carry] = {}
        self._done: dict[str, int] = {}             # frames of each sum written so far
        self._sums: dict[str, SumReport] = {}
        self._weights: dict[str, np.ndarray] = {}
        self._seg_memo: list[tuple[np.ndarray, np.ndarray]] = []   # one solve's segments (_segments_of)
        self._geo_memo: list = []                                  # ... and their geometry (_geometry_of)

    # -------------------------------------------------------------- pieces in, columns out
    def add(self, piece, block_unw: np.ndarray, block_t_s: np.ndarray | None = None) -> list[Columns]:
        """Take the next piece of the run (``block_unw``, ``block_t_s``: its rows' unwrapped
        block counter and resolved times); returns the FAST columns this finished."""
        f = piece.fast
        if len(f) == 0:
            return []
        row = np.asarray(f.row, np.int64)
        frame = np.asarray(f.frame, np.int64)
        rows = piece.rows
        fd = np.maximum(fastdesc_fields(np.asarray(piece.slow["fastdesc"], np.int64))[1], 1)
        part = {"row": piece.first_row + row, "frame": frame, "t": frame_times(piece, block_t_s),
                "block": np.asarray(block_unw, np.int64)[row], "fast_d": fd[row],
                "frames_per_row": np.asarray(rows.fast_frames, np.int64)[row],
                "bad": np.asarray(rows.bad_record, bool)[row],
                "gap_before": np.where(frame == 0, np.asarray(rows.block_gap, np.int64)[row], 0)}
        unknown = [nm for nm in f.names if nm not in self.names]
        if unknown:
            raise ValueError(f"fast variable {unknown[0]!r} of run piece at row {piece.first_row} not among {self.names}")
        part["raw"] = {nm: (np.asarray(f.raw[nm]) if nm in f.raw else np.zeros(frame.size, np.uint16))
                       for nm in self.names}
        part["present"] = {nm: (np.asarray(f.present[nm], bool) if nm in f.present else np.zeros(frame.size, bool))
                           for nm in self.names}
        self._parts.append(part)
        self._held_frames += frame.size
        out = []
        while self._held_frames - self._ctx > self.solve_frames + self.hold:   # solve what has its right context
            out += self._solve(final=False)
        return out

    def finish(self) -> list[Columns]:
        """Solve and return what is held; completes :attr:`report`."""
        out = []
        while self._parts and self._held_frames > self._ctx:
            out += self._solve(final=True)
        self._parts = []
        for name in self.names:
            if name in self._sums:
                self.report.add(name, self._sums[name])
        return out

    # -------------------------------------------------------------- one solve
    def _held(self) -> dict:
        if len(self._parts) > 1:
            b = {k: np.concatenate([p[k] for p in self._parts]) for k in _FRAME_KEYS}
            for k in ("raw", "present"):
                b[k] = {nm: np.concatenate([p[k][nm] for p in self._parts]) for nm in self.names}
            self._parts = [b]
        return self._parts[0]

    @staticmethod
    def _cut(b: dict, lo: int, hi: int) -> dict:
        """Frames lo..hi-1 of the held ones."""
        out = {k: b[k][lo:hi] for k in _FRAME_KEYS}
        out["raw"] = {nm: v[lo:hi] for nm, v in b["raw"].items()}
        out["present"] = {nm: v[lo:hi] for nm, v in b["present"].items()}
        return out

    def _solve(self, final: bool) -> list[Columns]:
        """One solve: frames ctx..e-1 written (at most :attr:`solve_frames`), seen with
        the context before and up to :attr:`hold` frames after (all of them at the end)."""
        b = self._held()
        n = b["t"].size
        a = self._ctx
        e = min(n if final else n - self.hold, a + self.solve_frames)
        if e <= a:
            return []
        end = n if e == n else min(n, e + self.hold)
        cols = self._columns(self._cut(b, 0, end) if end < n else b, a, e)
        self.report.frames += e - a
        s0 = max(e - self.context, 0)
        self._parts = [self._cut(b, s0, n)]
        self._held_frames = n - s0
        self._ctx = e - s0
        return [cols]

    def _groups(self, b: dict) -> dict:
        """Raw sums repaired with the parity of their group (fastrepair.unwrap_group), by name.

        A group (GSUM1..4 or ASUM1..4) is used when its four sums are recorded at the same
        frames; otherwise its sums are left to the per-sum repair.
        """
        out = {}
        for kind in ("gsum", "asum"):
            names = [f"{kind}{j}" for j in range(1, 5)]
            if not all(nm in self.names for nm in names):
                continue
            present = b["present"][names[0]]
            if not present.any() or not all(np.array_equal(b["present"][nm], present) for nm in names[1:]):
                continue
            idx = np.flatnonzero(present)
            every = idx.size == present.size                  # recorded in every held frame: no gathers
            raw = np.stack([b["raw"][nm] if every else b["raw"][nm][idx] for nm in names], 1)
            seg = self._segments_of(b, idx)
            res = fastrepair.unwrap_group(raw, b["t"] if every else b["t"][idx], self._parity_weights(kind), seg,
                                          repair=self.repair,
                                          max_accel_counts_s2=max_accel_counts_s2(kind, self.header),
                                          base=self._geometry_of(seg) if self.repair else None)
            out.update(zip(names, res))
        return out

    def _parity_weights(self, kind: str) -> np.ndarray:
        """Parity weights of the group ``kind`` (the header's axes and scale factors, else nominal)."""
        if kind not in self._weights:
            h = self.header
            axes, sf = ("gaxes", "gsf") if kind == "gsum" else ("aaxes", "asf")
            self._weights[kind] = (fastrepair.parity_weights(h[axes], h[sf]) if h
                                   else fastrepair.parity_weights(NOMINAL_AXES))
        return self._weights[kind]

    def _segments_of(self, b: dict, idx: np.ndarray) -> np.ndarray:
        """:func:`_segments` of ``idx``, once per solve for the frames of several sums (the
        sums of a group, and most sums, are recorded at the same frames); read-only."""
        for known, seg in self._seg_memo:
            if known.size == idx.size and np.array_equal(known, idx):
                return seg
        seg = _segments(b, idx)
        self._seg_memo.append((idx, seg))
        return seg

    def _geometry_of(self, seg: np.ndarray):
        """:func:`pipeline.fastrepair.segment_geometry` of a solve's segments (one of
        :meth:`_segments_of`'s), once for the groups recorded at the same frames."""
        for known, geo in self._geo_memo:
            if known is seg:
                return geo
        geo = fastrepair.segment_geometry(seg)
        self._geo_memo.append((seg, geo))
        return geo

    def _columns(self, b: dict, a: int, e: int) -> Columns:
        """FAST columns of the held frames a..e-1, and their report entries (into ``_sums``)."""
        c = Columns()
        sl = slice(a, e)
        t = b["t"]
        c.put("t_s", t[sl], "s")
        c.put("block", b["block"][sl], "1")
        c.put("frame", b["frame"][sl], "1")
        q_rep = np.zeros(e - a, np.int64)
        q_amb = np.zeros(e - a, bool)
        self._seg_memo = []
        self._geo_memo = []
        grouped = self._groups(b)
        data = FastData(row=b["row"], frame=b["frame"], mtime_s=t, raw=b["raw"], present=b["present"])
        for name in self.names:
            present = b["present"][name]
            var = FAST_BY_NAME.get(name)
            if var is None:
                vals = np.where(present[sl], b["raw"][name][sl].astype(np.int64), 0)
                c.put(f"{name}_raw", masked_int(vals, present[sl]), "1")
                continue
            suffix, unit, factor = FAST_UNITS.get(var.unit, ("_" + var.unit.replace("/", "_"), var.unit, 1.0))
            col = f"{name}{suffix}"
            if var.type != "wrap16":
                c.put(col, data.value(name)[sl] * factor, unit)
                continue
            idx = np.flatnonzero(present)
            out = np.zeros(e - a, np.int64)
            if idx.size:
                self._sum(name, col, b, idx, grouped.get(name), a, e, out, q_rep, q_amb)
            c.put(col, masked_int(out, present[sl]), unit)
        c.put("q_sums_repaired", q_rep, "1")
        c.put("q_block_gap", b["gap_before"][sl], "1")
        c.put("q_wrap_ambiguous", q_amb, "bool")
        c.put("q_bad_record", b["bad"][sl], "bool")
        self._seg_memo = []
        self._geo_memo = []
        return c

    def _sum(self, name, col, b, idx, res, a, e, out, q_rep, q_amb) -> None:
        """Repair, unwrap and align one raw sum; its counts of frames a..e-1 into ``out``."""
        t = b["t"]
        seg = self._segments_of(b, idx)
        if res is None:
            res = fastrepair.unwrap_sum(b["raw"][name][idx], t[idx], seg, repair=self.repair,
                                        max_accel_counts_s2=max_accel_counts_s2(name, self.header))
        counts = np.asarray(res.counts, np.int64)         # the result's own array (not used after), changed in place
        every = idx.size == b["bad"].size                    # recorded in every held frame: idx is 0..n-1
        garbled = (fastrepair.repair_flagged_garbles(counts, seg, b["bad"] if every else b["bad"][idx])
                   if self.repair else np.zeros(idx.size, bool))
        n_ctx = int(np.searchsorted(idx, a))                 # frames of this sum already written
        mine = slice(n_ctx, int(np.searchsorted(idx, e)))
        gbase = self._done.get(name, 0) - n_ctx              # index of idx[0] in the run's series of the sum
        bridge = None
        carry = self._carry.get(name)
        if carry is not None and n_ctx:
            agree = np.flatnonzero((carry.mask == res.flip_mask[:n_ctx]) & ~carry.garbled & ~garbled[:n_ctx])
            k = int(agree[-1]) if agree.size else n_ctx - 1
            counts += carry.counts[k] - counts[k]
        elif carry is not None and carry.tail_t.size:
            bridge = self._bridge(name, carry, t[idx], counts, seg, b, idx, gbase)
            counts += bridge.info.chosen_counts + int(carry.tail_c[-1]) - counts[0]
        m0, m1 = mine.start, mine.stop
        if m1 > m0 and idx[m1 - 1] - idx[m0] == m1 - 1 - m0:    # consecutive frames: a slice
            out[idx[m0] - a:idx[m1 - 1] - a + 1] = counts[mine]
        else:
            out[idx[mine] - a] = counts[mine]
        rep = np.flatnonzero(res.flip_mask[mine]) + n_ctx
        gar = np.flatnonzero(garbled[mine]) + n_ctx
        q_rep[idx[rep] - a] += 1
        q_rep[idx[gar] - a] += 1
        amb_at = [g.index for g in res.gaps if g.ambiguous and n_ctx <= g.index < mine.stop]
        q_amb[idx[amb_at] - a] = True
        gaps = [SumGap(info=replace(g, index=gbase + g.index), t_s=float(t[idx[g.index]]),
                       block=int(b["block"][idx[g.index]]))
                for g in res.gaps if n_ctx <= g.index < mine.stop
                and g.dt_s > 1.5 * NAV_FRAME_S * b["fast_d"][idx[g.index]]]
        if bridge is not None:
            gaps.insert(0, bridge)
            q_amb[idx[0] - a] |= bridge.info.ambiguous
        part = SumReport(
            column=col, frames=int(mine.stop - n_ctx),
            spikes=[SpikeRepair(t_s=float(t[idx[i]]), block=int(b["block"][idx[i]]), frame=int(b["frame"][idx[i]]),
                                mask=int(res.flip_mask[i])) for i in rep],
            gaps=gaps, ambiguous_gaps=len(amb_at) + int(bridge is not None and bridge.info.ambiguous),
            garbled_replaced=[FrameRef(t_s=float(t[idx[i]]), block=int(b["block"][idx[i]]), frame=int(b["frame"][idx[i]]))
                              for i in gar])
        acc = self._sums.get(name)
        if acc is None:
            self._sums[name] = part
        else:
            acc.frames += part.frames
            acc.spikes += part.spikes
            acc.gaps += part.gaps
            acc.ambiguous_gaps += part.ambiguous_gaps
            acc.garbled_replaced += part.garbled_replaced
        self._done[name] = self._done.get(name, 0) + part.frames
        # what the next solve aligns on: the frames of this sum among the next context
        c0 = int(np.searchsorted(idx, max(e - self.context, 0)))
        # the last TAIL_FRAMES written frames (only those are gathered)
        k0 = max(n_ctx if carry is not None else 0, mine.stop - TAIL_FRAMES)
        tail_t = np.concatenate([carry.tail_t, t[idx[k0:mine.stop]]]) if carry is not None else t[idx[k0:mine.stop]]
        tail_c = np.concatenate([carry.tail_c, counts[k0:mine.stop]]) if carry is not None else counts[k0:mine.stop]
        self._carry[name] = _Carry(counts=counts[c0:mine.stop], mask=res.flip_mask[c0:mine.stop].copy(),
                                   garbled=garbled[c0:mine.stop].copy(), tail_t=tail_t[-TAIL_FRAMES:],
                                   tail_c=tail_c[-TAIL_FRAMES:])

    def _bridge(self, name, carry: _Carry, t_new, counts, seg, b, idx, gbase) -> SumGap:
        """The unwrap decision across a break of one sum longer than the context: as
        :func:`pipeline.fastrepair.unwrap_sum` decides it inside a solve, from the
        written frames' times and counts before it and this solve's first segment."""
        tb, cb = carry.tail_t, carry.tail_c
        lo = min(int(np.searchsorted(tb, tb[-1] - fastrepair.GAP_WINDOW_S)), max(0, tb.size - fastrepair.MIN_WINDOW_FRAMES))
        seg_end = int(np.flatnonzero(seg[1:])[0]) + 1 if seg[1:].any() else t_new.size
        hi = int(np.searchsorted(t_new, t_new[0] + fastrepair.GAP_WINDOW_S, side="right"))
        hi = min(max(hi, fastrepair.MIN_WINDOW_FRAMES), seg_end)
        pred, unc = fastrepair.predict_gap(tb[lo:], cb[lo:], t_new[:hi], counts[:hi])
        dt = float(t_new[0] - tb[-1])
        unc += 0.5 * max_accel_counts_s2(name, self.header) * dt**2
        diff = int(fastrepair._signed16((counts[0] - int(cb[-1])) & 0xFFFF))
        if not np.isfinite(pred):
            pred = 0.0
        k = int(np.round((pred - diff) / fastrepair.WRAP))
        chosen = diff + k * fastrepair.WRAP
        amb = bool(unc >= fastrepair.HALF_WRAP - abs(chosen - pred))
        info = fastrepair.GapInfo(gbase, dt, k, float(pred), int(chosen), float(unc), amb)
        return SumGap(info=info, t_s=float(t_new[0]), block=int(b["block"][idx[0]]))


def concat_columns(parts: list[Columns]) -> Columns:
    """Columns of consecutive pieces as one (the whole-run form of the streamed columns)."""
    if len(parts) == 1:
        return parts[0]
    c = Columns()
    for name, unit in parts[0].units.items():
        vals = [p.values[name] for p in parts]
        if any(isinstance(v, pa.Array) for v in vals):
            c.put(name, pa.concat_arrays([v if isinstance(v, pa.Array) else pa.array(v) for v in vals]), unit)
        else:
            c.put(name, np.concatenate(vals), unit)
    return c


def build_fast(run, block_unw: np.ndarray, repair: bool = True, block_t_s: np.ndarray | None = None) -> FastTable:
    """FAST columns, units, and the repair/unwrap report of one whole run (one solve of
    :class:`FastStream`).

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
    st = FastStream(run.header, run.fast.names, repair)
    parts = st.add(run, block_unw, block_t_s) + st.finish()
    return FastTable(concat_columns(parts) if parts else Columns(), st.report)
