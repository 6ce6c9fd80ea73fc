"""The quality report of one run: decode.json (docs/files.md) and the provenance counts.

decode.json is built from the records below and written with :func:`json.dumps`; its
parts are ``tape`` (:class:`TapeInfo`), ``run`` (:class:`RunReport`) and ``records``
(the items of the image, in order, as :func:`record_entries` groups them: a run of
consecutive plain items of one kind, status and reason is one range, so decode.json grows
with what is wrong with a tape, not with its length).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from pipeline.decode.fast import FastReport, SumReport
from pipeline.decode.times import RunTimes


def _fields_dict(obj) -> dict:
    """A flat dataclass's fields, in order."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


@dataclass(slots=True)
class TapeRecord:
    """One item of the tape image as decode.json lists it (``run`` 1-based, 0 none; ``row`` -1 none)."""

    offset: int
    kind: str
    length: int
    bad: bool
    status: str
    reason: str
    run: int
    row: int
    words_repaired: int
    bits_repaired: int
    note: str

    @staticmethod
    def of_tape(tape) -> list["TapeRecord"]:
        """Every item of a read tape, in order."""
        r = tape.records
        cols = (r.offset.tolist(), r.kind.tolist(), r.length.tolist(), r.bad.tolist(), r.status.tolist(),
                r.reason.tolist(), (r.run + 1).tolist(), r.row.tolist(), r.words_repaired.tolist(),
                r.bits_repaired.tolist(), r.note.tolist())
        return [TapeRecord(*vals) for vals in zip(*cols)]

    def as_dict(self) -> dict:
        """The record's fields, in order."""
        return {k: getattr(self, k) for k in _TAPE_RECORD_KEYS}


_TAPE_RECORD_KEYS = tuple(f.name for f in fields(TapeRecord))
#: what the items of one range share
_RANGE_KEYS = ("kind", "bad", "status", "reason", "run")


def _plain(rec: TapeRecord) -> bool:
    """An item with nothing of its own to report: no repair, no note."""
    return rec.words_repaired == 0 and rec.bits_repaired == 0 and not rec.note


def _joins(prev: TapeRecord, rec: TapeRecord) -> bool:
    """``rec`` continues the range that ends with ``prev``."""
    return (_plain(prev) and _plain(rec) and all(getattr(prev, k) == getattr(rec, k) for k in _RANGE_KEYS)
            and (rec.row == prev.row == -1 or (prev.row >= 0 and rec.row == prev.row + 1)))


def _range_dict(group: list[TapeRecord]) -> dict:
    """decode.json entry of two or more consecutive plain items of one kind, status and reason."""
    first, last = group[0], group[-1]
    out = {"offset": first.offset, "last_offset": last.offset, "count": len(group),
           "bytes": sum(r.length for r in group)}
    out.update({k: getattr(first, k) for k in _RANGE_KEYS})
    out.update(row=first.row, last_row=last.row)
    return out


def record_entries(records: list[TapeRecord]) -> list[dict]:
    """decode.json ``records``: the items in order; an item that is not plain (a repair or a
    note), or that no neighbour of its kind, status, reason and run joins, is one entry of
    its own (:class:`TapeRecord`'s fields); consecutive plain items sharing those, with STATE
    rows consecutive (or none), are one range: ``offset`` and ``last_offset`` (first and last
    item), ``count``, ``bytes`` (their lengths summed), the shared fields, ``row`` and
    ``last_row``."""
    out: list[dict] = []
    group: list[TapeRecord] = []
    for rec in records:
        if group and not _joins(group[-1], rec):
            out.append(group[0].as_dict() if len(group) == 1 else _range_dict(group))
            group = []
        group.append(rec)
    if group:
        out.append(group[0].as_dict() if len(group) == 1 else _range_dict(group))
    return out


def noise_entries(noise: list["NoiseRecord"]) -> list[dict]:
    """decode.json ``run.noise_records``: one ``{offset, length}`` per noise record, except that
    noise records directly following each other on the tape are one ``{offset, last_offset,
    count, bytes}``."""
    out: list[dict] = []
    start = 0
    for i in range(1, len(noise) + 1):
        if i < len(noise) and noise[i].follows:
            continue
        g = noise[start:i]
        out.append({"offset": g[0].offset, "length": g[0].length} if len(g) == 1 else
                   {"offset": g[0].offset, "last_offset": g[-1].offset, "count": len(g),
                    "bytes": sum(x.length for x in g)})
        start = i
    return out


@dataclass(frozen=True)
class TapeInfo:
    """The tape image: path, SHA-256, size, end marks, runs, and records by status and reason."""

    path: str
    sha256: str
    size: int
    logical_end: bool
    end_of_medium: bool
    runs: int
    counts: dict

    @classmethod
    def of_tape(cls, tape, path: Path, sha256: str) -> "TapeInfo":
        return cls(path=str(path), sha256=sha256, size=int(tape.size), logical_end=bool(tape.logical_end),
                   end_of_medium=bool(tape.end_of_medium), runs=len(tape.runs), counts=tape.counts())


@dataclass(frozen=True)
class HeaderStatus:
    """Where the run's header record is and how it decoded."""

    offset: int
    status: str
    reason: str


@dataclass(frozen=True)
class BlockGap:
    """Slow blocks lost before STATE row ``before_row``."""

    before_row: int
    block_before: int
    block_after: int
    blocks_lost: int
    t_s_before: float
    t_s_after: float


@dataclass(frozen=True)
class NoiseRecord:
    """A noise record (1-17 bytes of garbage) of the run."""

    offset: int
    length: int
    #: the noise record directly follows the previous one on the tape (decode.json groups them)
    follows: bool = False


@dataclass(frozen=True)
class ObserverMark:
    """An observer mark: its byte offset, the STATE row after it (-1 none) and that row's EVENT."""

    offset: int
    row: int
    event: int | None


@dataclass(frozen=True)
class TimeReport:
    """The run's time resolution (:class:`pipeline.decode.times.RunTimes`) in brief."""

    nav_start_utc_s_of_day: float
    nav_start_known: bool
    align_start_t_s: float | None
    blocks_time_suspect: int


@dataclass
class RunReport:
    """The ``run`` part of decode.json."""

    run: int
    header: HeaderStatus
    rows: int
    records_in_run: int
    records_used: int
    records_repaired: int
    records_rejected: int
    rejected_by_reason: dict[str, int]
    words_repaired: int
    bits_repaired: int
    blocks_lost: int
    gaps: list[BlockGap]
    noise_records: list[NoiseRecord]
    observer_marks: list[ObserverMark]
    time: TimeReport
    fast: FastReport
    notes: list[str]
    value_suspect: list

    @property
    def records_lost(self) -> int:
        """Rejected records other than noise records (inserted garbage, not lost data)."""
        return self.records_rejected - len(self.noise_records)


def run_report(tape, run, block_unw: np.ndarray, times: RunTimes, fast: FastReport, suspects: list) -> RunReport:
    """The ``run`` part of decode.json (docs/files.md) of one run.

    Parameters
    ----------
    tape, run : the read tape and one of its runs.
    block_unw : the run's unwrapped block counter.
    times : the run's resolved times.
    fast : the raw-sum repair report (:func:`pipeline.decode.fast.build_fast`).
    suspects : value-suspect rows (:class:`pipeline.decode.state.StateTable`).
    """
    r = tape.records
    mine = r.run == run.index
    isrec = (r.kind == "record") | (r.kind == "error")
    gap = np.asarray(run.rows.block_gap, np.int64)
    gaps = [BlockGap(before_row=int(i), block_before=int(block_unw[i - 1]), block_after=int(block_unw[i]),
                     blocks_lost=int(gap[i]), t_s_before=float(times.t_s[i - 1]), t_s_after=float(times.t_s[i]))
            for i in np.flatnonzero(gap > 0)]
    rej = mine & isrec & (r.status == "rejected")
    reasons: dict[str, int] = {}
    for reason in r.reason[rej]:
        reasons[str(reason)] = reasons.get(str(reason), 0) + 1
    noise = np.flatnonzero(mine & (r.reason == "noise record"))
    return RunReport(
        run=run.index + 1,
        header=HeaderStatus(offset=int(run.header_offset), status=run.header_status, reason=run.header_reason),
        rows=len(run),
        records_in_run=int(np.count_nonzero(mine & isrec)),
        records_used=int(np.count_nonzero(mine & isrec & (r.status == "used"))),
        records_repaired=int(np.count_nonzero(mine & isrec & (r.status == "repaired"))),
        records_rejected=int(np.count_nonzero(rej)),
        rejected_by_reason=reasons,
        words_repaired=int(np.sum(run.rows.words_repaired)),
        bits_repaired=int(np.sum(run.rows.bits_repaired)),
        blocks_lost=int(gap.sum()), gaps=gaps,
        noise_records=[NoiseRecord(offset=int(r.offset[i]), length=int(r.length[i]), follows=bool(j and noise[j - 1] == i - 1))
                       for j, i in enumerate(noise.tolist())],
        observer_marks=[ObserverMark(offset=int(o), row=int(w), event=int(run.slow["event"][w]) if w >= 0 else None)
                        for o, w in np.asarray(run.marks).reshape(-1, 2)],
        time=TimeReport(nav_start_utc_s_of_day=times.nav_start_utc_s_of_day, nav_start_known=bool(times.nav_known),
                        align_start_t_s=times.align_start_t_s,
                        blocks_time_suspect=int(np.count_nonzero(times.time_suspect))),
        fast=fast,
        notes=list(run.notes),
        value_suspect=suspects,
    )


@dataclass(frozen=True)
class RunQuality:
    """The quality counts of a run's provenance and of fltst.txt's DECODE lines."""

    records_used: int
    records_repaired: int
    records_rejected: int
    rejected_by_reason: dict[str, int]
    blocks: int
    blocks_nav: int
    blocks_align: int
    blocks_lost: int
    gaps: int
    words_repaired: int
    bits_repaired: int
    fast_frames: int
    sum_spikes_repaired: int
    sum_garbled_replaced: int
    sum_gaps: int
    sum_gaps_ambiguous: int
    observer_marks: int
    noise_records: int
    logical_end: bool
    time_suspect: int
    value_suspect: int

    @classmethod
    def of_run(cls, rep: RunReport, nav: np.ndarray, logical_end: bool) -> "RunQuality":
        """Counts of a run's report; ``nav`` is STATE's navigation flag per row."""
        n = rep.rows
        n_nav = int(np.count_nonzero(nav))
        f = rep.fast
        return cls(records_used=rep.records_used, records_repaired=rep.records_repaired,
                   records_rejected=rep.records_rejected, rejected_by_reason=rep.rejected_by_reason,
                   blocks=n, blocks_nav=n_nav, blocks_align=int(n - n_nav), blocks_lost=rep.blocks_lost,
                   gaps=len(rep.gaps), words_repaired=rep.words_repaired, bits_repaired=rep.bits_repaired,
                   fast_frames=f.frames, sum_spikes_repaired=f.spikes_repaired,
                   sum_garbled_replaced=f.garbled_replaced or 0, sum_gaps=f.gaps, sum_gaps_ambiguous=f.gaps_ambiguous,
                   observer_marks=len(rep.observer_marks), noise_records=len(rep.noise_records),
                   logical_end=bool(logical_end), time_suspect=rep.time.blocks_time_suspect,
                   value_suspect=len(rep.value_suspect))

    def as_dict(self) -> dict:
        return _fields_dict(self)


def _sum_report_dict(s: SumReport) -> dict:
    return {"column": s.column, "frames": s.frames, "spikes_repaired": s.spikes_repaired,
            "spikes": [_fields_dict(x) for x in s.spikes], "gaps": [g.as_dict() for g in s.gaps],
            "ambiguous_gaps": s.ambiguous_gaps, "garbled_replaced": [_fields_dict(x) for x in s.garbled_replaced]}


def fast_report_dict(f: FastReport) -> dict:
    """decode.json ``run.fast`` (``garbled_replaced`` only when the run records a raw sum)."""
    out = {"frames": f.frames, "variables": {k: _sum_report_dict(v) for k, v in f.variables.items()},
           "spikes_repaired": f.spikes_repaired, "gaps": f.gaps, "gaps_ambiguous": f.gaps_ambiguous}
    if f.garbled_replaced is not None:
        out["garbled_replaced"] = f.garbled_replaced
    return out


def run_report_dict(rep: RunReport) -> dict:
    """decode.json ``run``."""
    out = {f.name: getattr(rep, f.name) for f in fields(rep)}
    out["header"] = _fields_dict(rep.header)
    out["gaps"] = [_fields_dict(g) for g in rep.gaps]
    out["noise_records"] = noise_entries(rep.noise_records)
    out["observer_marks"] = [_fields_dict(x) for x in rep.observer_marks]
    out["time"] = _fields_dict(rep.time)
    out["fast"] = fast_report_dict(rep.fast)
    out["value_suspect"] = {"rows": len(rep.value_suspect), "list": rep.value_suspect}
    return out


@dataclass
class DecodeReport:
    """decode.json of one run: the tape, the run's report, and every item of the image
    (written grouped, :func:`record_entries`)."""

    tape: TapeInfo
    run: RunReport
    records: list[TapeRecord]

    def as_dict(self) -> dict:
        return {"tape": _fields_dict(self.tape), "run": run_report_dict(self.run),
                "records": record_entries(self.records)}

    def to_json(self) -> str:
        """decode.json text (one line of JSON and a newline)."""
        return json.dumps(self.as_dict()) + "\n"
