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


def record_entries_of(r) -> list[dict]:
    """decode.json ``records`` straight from a tape's record table
    (:class:`tapeformat.reader.RecordTable`): the entries of :func:`record_entries`, with
    the grouping found by numpy over the columns, so the Python work and the memory grow
    with the number of entries (what is wrong with the tape), not with its items."""
    n = len(r)
    if n == 0:
        return []
    plain = (r.words_repaired == 0) & (r.bits_repaired == 0) & (r.note == "")
    join = np.zeros(n, bool)
    same = plain[1:] & plain[:-1]
    for col in (r.kind, r.bad, r.status, r.reason, r.run):
        same &= col[1:] == col[:-1]
    row = r.row
    join[1:] = same & (((row[1:] == -1) & (row[:-1] == -1)) | ((row[:-1] >= 0) & (row[1:] == row[:-1] + 1)))
    first = np.flatnonzero(~join)
    last = np.append(first[1:], n) - 1
    count = (last - first + 1).tolist()
    nbytes = np.add.reduceat(r.length, first).tolist()
    pick = {k: getattr(r, k)[first].tolist() for k in _TAPE_RECORD_KEYS if k != "run"}
    pick["run"] = (r.run[first] + 1).tolist()
    last_offset, last_row = r.offset[last].tolist(), r.row[last].tolist()
    out: list[dict] = []
    for j, k in enumerate(count):
        if k == 1:
            out.append({key: pick[key][j] for key in _TAPE_RECORD_KEYS})
        else:
            e = {"offset": pick["offset"][j], "last_offset": last_offset[j], "count": k, "bytes": nbytes[j]}
            e.update({key: pick[key][j] for key in _RANGE_KEYS})
            e.update(row=pick["row"][j], last_row=last_row[j])
            out.append(e)
    return out


def noise_entries(noise) -> list[dict]:
    """decode.json ``run.noise_records``: one ``{offset, length}`` per noise record, except that
    noise records directly following each other on the tape are one ``{offset, last_offset,
    count, bytes}``.  ``noise`` is a :class:`NoiseRecords` (or a list of :class:`NoiseRecord`)."""
    if not isinstance(noise, NoiseRecords):
        noise = NoiseRecords(offset=np.array([x.offset for x in noise], np.int64),
                             length=np.array([x.length for x in noise], np.int64),
                             follows=np.array([x.follows for x in noise], bool))
    n = len(noise)
    if n == 0:
        return []
    first = np.flatnonzero(~noise.follows | (np.arange(n) == 0))
    last = np.append(first[1:], n) - 1
    off, last_off = noise.offset[first].tolist(), noise.offset[last].tolist()
    length, nbytes = noise.length[first].tolist(), np.add.reduceat(noise.length, first).tolist()
    count = (last - first + 1).tolist()
    return [{"offset": off[j], "length": length[j]} if count[j] == 1 else
            {"offset": off[j], "last_offset": last_off[j], "count": count[j], "bytes": nbytes[j]}
            for j in range(first.size)]


@dataclass(frozen=True)
class TapeInfo:
    """The tape image: path, SHA-256, size, end marks, runs, and records by status and reason."""

    path: str
    sha256: str | None           #: None for a FIFO or device (read once, as a stream)
    size: int
    logical_end: bool
    end_of_medium: bool
    runs: int
    counts: dict

    @classmethod
    def of_tape(cls, tape, path: Path, sha256: str | None) -> "TapeInfo":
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
class NoiseRecords:
    """The noise records of a run as arrays (a tape of framed noise holds millions):
    byte offset, length, and whether each directly follows the previous one on the tape."""

    offset: np.ndarray
    length: np.ndarray
    follows: np.ndarray

    def __len__(self) -> int:
        return int(self.offset.size)

    def __getitem__(self, i: int) -> NoiseRecord:
        return NoiseRecord(offset=int(self.offset[i]), length=int(self.length[i]), follows=bool(self.follows[i]))


@dataclass(frozen=True)
class RunDigest:
    """What the run report needs of a run, whole or streamed in pieces: its header's
    place and status, notes, rows, the block gap of each row, the slow words and bits
    repaired, and the observer marks (byte offset, next row or -1, that row's EVENT)."""

    index: int
    header_offset: int
    header_status: str
    header_reason: str
    notes: list
    rows: int
    block_gap: np.ndarray
    words_repaired: int
    bits_repaired: int
    marks: np.ndarray
    mark_events: list

    @classmethod
    def of_run(cls, run) -> "RunDigest":
        """The digest of a whole run of :func:`tapeformat.reader.read_tape`."""
        marks = np.asarray(run.marks, np.int64).reshape(-1, 2)
        return cls(index=run.index, header_offset=int(run.header_offset), header_status=run.header_status,
                   header_reason=run.header_reason, notes=list(run.notes), rows=len(run),
                   block_gap=np.asarray(run.rows.block_gap, np.int64),
                   words_repaired=int(np.sum(run.rows.words_repaired)), bits_repaired=int(np.sum(run.rows.bits_repaired)),
                   marks=marks, mark_events=[int(run.slow["event"][w]) if w >= 0 else None for w in marks[:, 1]])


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
    noise_records: NoiseRecords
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
    tape : the read tape (its record table and runs).
    run : the run's :class:`RunDigest` (or a whole :class:`tapeformat.reader.Run`).
    block_unw : the run's unwrapped block counter.
    times : the run's resolved times.
    fast : the raw-sum repair report (:func:`pipeline.decode.fast.build_fast`).
    suspects : value-suspect rows (:class:`pipeline.decode.state.StateTable`).
    """
    d = run if isinstance(run, RunDigest) else RunDigest.of_run(run)
    r = tape.records
    mine = r.run == d.index
    isrec = (r.kind == "record") | (r.kind == "error")
    gap = d.block_gap
    gaps = [BlockGap(before_row=int(i), block_before=int(block_unw[i - 1]), block_after=int(block_unw[i]),
                     blocks_lost=int(gap[i]), t_s_before=float(times.t_s[i - 1]), t_s_after=float(times.t_s[i]))
            for i in np.flatnonzero(gap > 0)]
    rej = mine & isrec & (r.status == "rejected")
    reasons: dict[str, int] = {}                       # by first appearance on the tape
    if rej.any():
        u, first, k = np.unique(r.reason[rej].astype(str), return_index=True, return_counts=True)
        reasons = {str(u[i]): int(k[i]) for i in np.argsort(first)}
    noise = np.flatnonzero(mine & (r.reason == "noise record"))
    follows = np.zeros(noise.size, bool)
    follows[1:] = noise[1:] == noise[:-1] + 1
    return RunReport(
        run=d.index + 1,
        header=HeaderStatus(offset=int(d.header_offset), status=d.header_status, reason=d.header_reason),
        rows=d.rows,
        records_in_run=int(np.count_nonzero(mine & isrec)),
        records_used=int(np.count_nonzero(mine & isrec & (r.status == "used"))),
        records_repaired=int(np.count_nonzero(mine & isrec & (r.status == "repaired"))),
        records_rejected=int(np.count_nonzero(rej)),
        rejected_by_reason=reasons,
        words_repaired=d.words_repaired,
        bits_repaired=d.bits_repaired,
        blocks_lost=int(gap.sum()), gaps=gaps,
        noise_records=NoiseRecords(offset=r.offset[noise].astype(np.int64), length=r.length[noise].astype(np.int64),
                                   follows=follows),
        observer_marks=[ObserverMark(offset=int(o), row=int(w), event=ev)
                        for (o, w), ev in zip(d.marks.tolist(), d.mark_events)],
        time=TimeReport(nav_start_utc_s_of_day=times.nav_start_utc_s_of_day, nav_start_known=bool(times.nav_known),
                        align_start_t_s=times.align_start_t_s,
                        blocks_time_suspect=int(np.count_nonzero(times.time_suspect))),
        fast=fast,
        notes=list(d.notes),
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
    records: object                 #: the tape's RecordTable (or a list of TapeRecord)
    flight_id: str = ""             #: the flight and run (:func:`pipeline.flightdir.flight_id`)

    def as_dict(self) -> dict:
        recs = record_entries(self.records) if isinstance(self.records, list) else record_entries_of(self.records)
        return {"flight_id": self.flight_id, "tape": _fields_dict(self.tape), "run": run_report_dict(self.run),
                "records": recs}

    def to_json(self) -> str:
        """decode.json text (one line of JSON and a newline)."""
        return json.dumps(self.as_dict()) + "\n"
