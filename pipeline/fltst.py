"""The FLTST stage: decode a flight tape into STATE and FAST, tabulate performance.

The first ground program of the report's Figure 22.  For the selected run (``run=N``,
default 1; ``run="all"`` writes ``OUT/run<N>/`` per run) :func:`run` writes

- ``state.parquet``: one row per slow block (docs/files.md), SI units
  (:mod:`pipeline.decode.state`, times by :mod:`pipeline.decode.times`);
- ``fast.parquet``: one row per fast frame; raw sums repaired (bit-5/12 spikes, garbled
  words of drive-flagged records) and unwrapped to int64 counts, continuous across
  lost records (:mod:`pipeline.decode.fast`, :mod:`pipeline.fastrepair`);
- ``header.json``: the run's header, scaled;
- ``decode.json``: every item of the tape with byte offset, status and reason, words
  and bits repaired; the run's lost blocks and gaps, noise records, raw-sum repairs
  and unwrap decisions (:mod:`pipeline.decode.report`);
- ``fltst.txt``: header summary, the navigation-performance line in the columns of the
  report's Tables 3, 5, 7 and 9, observer marks, and attitude and range data every
  ``every_s`` seconds (:mod:`pipeline.tables`); ``performance.json``: that line's figures.

Exit status (:attr:`FltstResult.exit_code`): 0 clean; 1 the run decoded but lost data
(rejected records, missing blocks, no header, no logical end of tape, an ambiguous
raw-sum gap); bad input (not a tape, no such run, an unwritable folder) raises
:class:`TetradError` naming the file, byte offset or option and the problem.  The
command is :mod:`pipeline.commands.fltst`.
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline import tables
from pipeline.decode.fast import FastStream
from pipeline.decode.output import RunFiles, RunStreams, finish_run
from pipeline.decode.report import DecodeReport, RunDigest, RunQuality, RunReport, TapeInfo, run_report
from pipeline.decode.state import SuspectStream, scaled_header, state_columns
from pipeline.decode.times import RunTimes, resolve_times, unwrap_blocks
from pipeline.flightdir import flight_id
from pipeline.options import FLTST_EVERY_S
from tapeformat.errors import TapeFormatError
from tapeformat.reader import read_tape, read_tape_chunks
from tetradcore.errors import EXIT_DEGRADED, EXIT_OK, TetradError
from tetradcore.io import provenance, sha256_file

STAGE = "fltst"
DEFAULT_EVERY_S = FLTST_EVERY_S    #: interval of the attitude and range tabulation, s of navigation
#: decoded records per piece of the tape (docs/fltst.md, memory): the default one-hour
#: tape (about 4,000 records) is one piece, so one solve of the fast-data repair
CHUNK_RECORDS = 8192
CHUNK_BYTES = 1 << 20              #: read buffer of the tape, bytes
#: STATE columns kept for every row (performance line, observer marks); the history
#: table keeps only the rows it prints
PERF_COLUMNS = ("t_s", "mtime_s", "nav", "tetrad", "heading_deg", "alt_m", "vn_mps", "ve_mps", "event",
                "lat_deg", "lon_deg")
#: per-row words of the first pass: what the time resolution and the block unwrap need
SCAN_KEYS = ("block", "mode", "tc1", "tc2", "mtime")


@dataclass(frozen=True)
class RunResult:
    """One decoded run: its figures, what was lost, and the files written.

    Attributes
    ----------
    run : run number on the tape, from 1.
    folder : the folder of its files.
    blocks, fast_frames : STATE rows and FAST frames.
    slow_words_repaired, spikes_repaired : slow words repaired by the bit repair, raw-sum spikes repaired.
    lost : what was lost, one phrase each (empty: nothing).
    files : the files written.
    performance : the navigation-performance figures (:class:`pipeline.tables.Performance`).
    """

    run: int
    folder: Path
    blocks: int
    fast_frames: int
    slow_words_repaired: int
    spikes_repaired: int
    lost: tuple[str, ...]
    files: RunFiles
    performance: tables.Performance

    @property
    def degraded(self) -> bool:
        """The run decoded but lost data."""
        return bool(self.lost)

    @property
    def summary(self) -> str:
        """The run's one-line summary (with the lost data and where it is listed)."""
        text = (f"run {self.run}: {self.blocks} blocks, {self.fast_frames} fast frames, {self.slow_words_repaired} "
                f"slow words and {self.spikes_repaired} raw-sum spikes repaired")
        if self.lost:
            text += "; LOST DATA: " + ", ".join(self.lost) + f" (see {self.files.decode})"
        return text

    @property
    def line(self) -> str:
        """The line the command prints for the run (on stderr when degraded)."""
        return f"tetrad {STAGE}: {self.summary}"


@dataclass(frozen=True)
class FltstResult:
    """What :func:`run` did: the tape, the output folder and one :class:`RunResult` per run decoded."""

    tape: Path
    output: Path
    runs: tuple[RunResult, ...]

    @property
    def lines(self) -> list[str]:
        """The summary lines, one per run."""
        return [r.line for r in self.runs]

    @property
    def degraded(self) -> bool:
        """Some run lost data."""
        return any(r.degraded for r in self.runs)

    @property
    def exit_code(self) -> int:
        return EXIT_DEGRADED if self.degraded else EXIT_OK

    @property
    def paths(self) -> list[Path]:
        """Every file written."""
        return [p for r in self.runs for p in r.files.paths]


# ------------------------------------------------------------------------------ checks

def _run_rows(run) -> int:
    """Rows of a run: of a whole one (:func:`read_tape`), or of the data-free summary
    :func:`read_tape_chunks` leaves (``first_row`` then holds the count)."""
    return len(run) or run.first_row


def _is_not_tape(tape) -> str | None:
    """Why the image is not a Tetrad tape (None when it is one)."""
    if tape.size == 0 and len(tape.records) <= 1:
        return "byte 0: empty file, not a tape image"
    if any(r.header is not None or _run_rows(r) for r in tape.runs):
        return None
    r = tape.records
    for i in range(len(r)):
        if r.kind[i] in ("record", "error") and r.status[i] == "rejected":
            note = f" ({r.note[i]})" if r.note[i] else ""
            return f"byte {int(r.offset[i])}: not a Tetrad tape: {r.reason[i]}{note}"
    return "byte 0: not a Tetrad tape: no header or data record"


@dataclass
class _RunScan:
    """The first pass over one run: a few words per row (:data:`SCAN_KEYS`, the block
    gap), the fast variables in order of appearance, and the fast frames."""

    index: int
    parts: list = field(default_factory=list)
    fast_names: list = field(default_factory=list)
    fast_frames: int = 0
    pieces: int = 0

    def add(self, piece) -> None:
        self.pieces += 1
        self.parts.append({**{k: np.asarray(piece.slow[k]) for k in SCAN_KEYS},
                           "block_gap": np.asarray(piece.rows.block_gap, np.int64)})
        self.fast_names += [nm for nm in piece.fast.names if nm not in self.fast_names]
        self.fast_frames += len(piece.fast)

    def columns(self) -> dict:
        """The scanned words of every row of the run."""
        if not self.parts:
            return {k: np.zeros(0, np.int64) for k in (*SCAN_KEYS, "block_gap")}
        return {k: np.concatenate([p[k] for p in self.parts]) for k in self.parts[0]}


def _regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(path.stat().st_mode)
    except OSError:
        return False


def _pieces(path: Path, past_logical_end: bool):
    """The tape in pieces of :data:`CHUNK_RECORDS` records, and the tape (after iterating)."""
    try:
        return read_tape_chunks(str(path), records=CHUNK_RECORDS, chunk_bytes=CHUNK_BYTES,
                                past_logical_end=past_logical_end)
    except TapeFormatError as exc:
        raise TetradError(f"{path}: {exc}") from None


def _scan(path: Path, past_logical_end: bool = False):
    """First pass: the tape (record table, data-free runs), the scan of every run, and
    the second pass's pieces: None (read the tape again with a fresh reader) or a list.
    A tape of at most :data:`CHUNK_RECORDS` decoded rows (the default one-hour tape)
    keeps the first pass's pieces, so it is decoded once: memory stays the bound of one
    piece.  A FIFO or device, read once, gives its whole runs."""
    scans: dict[int, _RunScan] = {}
    try:
        if _regular(path):
            chunks = _pieces(path, past_logical_end)
            kept: list | None = []
            rows = 0
            for piece in chunks:
                scans.setdefault(piece.index, _RunScan(piece.index)).add(piece)
                rows += len(piece)
                if kept is not None:
                    kept = kept + [piece] if rows <= CHUNK_RECORDS else None
            tape = chunks.tape
            again = kept
        else:
            tape = read_tape(str(path), past_logical_end=past_logical_end)
            for r in tape.runs:
                scans.setdefault(r.index, _RunScan(r.index)).add(r)
            again = tape.runs
    except TapeFormatError as exc:
        raise TetradError(f"{path}: {exc}") from None
    problem = _is_not_tape(tape)
    if problem:
        raise TetradError(f"{path}: {problem}")
    return tape, scans, again


def _output_folder(out: Path) -> Path:
    """Create the output folder, or TetradError naming why it cannot be used."""
    if out.exists() and not out.is_dir():
        raise TetradError(f"{out}: exists and is not a folder (-o names the output folder)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TetradError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK):
        raise TetradError(f"{out}: output folder is not writable")
    return out


def _selected(selection: int | str, path: Path, nruns: int) -> list[int]:
    """0-based indices of the runs to decode (``"all"`` or a run number from 1)."""
    if selection == "all":
        return list(range(nruns))
    try:
        k = int(selection)
    except ValueError:
        raise TetradError(f"--run {selection!r}: expected a run number or 'all'") from None
    if not 1 <= k <= nruns:
        raise TetradError(f"{path}: no run {k} (the tape holds {nruns} run{'s' if nruns != 1 else ''})")
    return [k - 1]


# ------------------------------------------------------------------------------ one run

def _header_json(run, times: RunTimes) -> dict:
    """header.json: the scaled header, navigation start (UTC) and alignment start."""
    hjson = scaled_header(run.header, run.index + 1)
    hjson["nav_start_utc"] = None
    if hjson.get("date") and times.nav_known:
        ns = np.datetime64(hjson["date"], "ms") + np.timedelta64(int(round(times.nav_start_cs * 10)), "ms")
        hjson["nav_start_utc"] = str(ns) + "Z"
    hjson["align_start_t_s"] = times.align_start_t_s
    return hjson


def tape_losses(tape, selected: list[int]) -> tuple[str, ...]:
    """What the tape holds that the decoded runs ``selected`` (0-based) leave out, one
    phrase each: data records past the logical end that were not read, and runs that
    continue a decoded run (the same flight: a record that could not be decoded split
    it) but were not decoded themselves (docs/format.md section D)."""
    lost = []
    if tape.past_end_records and not tape.past_end_read:
        lost.append(f"{tape.past_end_records} data records past the logical end of tape from byte "
                    f"{tape.past_end_offset} not read (--past-logical-end reads them)")
    chosen = set(selected)
    for later, earlier in tape.continuations:
        if earlier in chosen and later not in chosen:
            lost.append(f"run {later + 1} ({_run_rows(tape.runs[later])} blocks) continues run {earlier + 1} "
                        f"and was not decoded (--run all)")
    return tuple(lost)


def _lost(rep: RunReport, has_header: bool, logical_end: bool, tape_lost: tuple[str, ...] = ()) -> tuple[str, ...]:
    """What a run lost, one phrase each (``tape_lost``: what the tape holds beyond it)."""
    lost = list(tape_lost)
    if rep.records_lost:
        lost.append(f"{rep.records_lost} records rejected")
    if rep.blocks_lost:
        lost.append(f"{rep.blocks_lost} blocks lost in {len(rep.gaps)} gaps")
    if not has_header:
        lost.append("no readable header")
    if not logical_end:
        lost.append("no logical end of tape (image cut short?)")
    if rep.fast.gaps_ambiguous:
        lost.append(f"{rep.fast.gaps_ambiguous} raw-sum gaps with an ambiguous wrap count")
    return tuple(lost)


PARITY_WORDS = ("gpmax", "gpmin", "apmax", "apmin")   #: the parity-sum extrema of every slow block


def parity_units(hjson: dict | None) -> tuple[str, str]:
    """Units of the recorded gyro and accelerometer parity words of a run, from its
    header: gyro counts of the header's gyro count weight; accelerometer counts of its
    count weight divided by the era's recording scale
    (:data:`tapeformat.era.ACCEL_PARITY_RECORD_SCALE`: a 1977 tape, UH-1B or dated
    before 1978, records them ten times finer, in thousandths of a ft/s)."""
    from tapeformat.era import ACCEL_PARITY_RECORD_SCALE, era_of

    if not hjson or hjson.get("header", True) is None:
        return "counts (no header: count weight unknown)", "recorded units (no header: era unknown)"
    cal = hjson.get("calibration", {})
    gw, aw = cal.get("gweight_arcsec"), cal.get("aweight_ftps")
    date = np.datetime64(hjson["date"]).astype(object) if hjson.get("date") else None
    era = era_of(str(hjson.get("aircraft", "")), date)
    scale = ACCEL_PARITY_RECORD_SCALE[era]
    gyro = f"counts of {gw:g} arcsec" if gw else "counts"
    if not aw:
        return gyro, f"recorded units ({era} era)"
    unit = f"{aw / scale:g} ft/s"
    if scale != 1.0:
        return gyro, f"units of {unit} ({era} era: recorded {scale:g} per accelerometer count of {aw:g} ft/s)"
    return gyro, f"counts of {unit} ({era} era)"


def parity_table(extrema: dict, hjson: dict | None) -> str:
    """fltst.txt's parity lines: the run's extreme GPMAX/GPMIN and APMAX/APMIN over its
    navigation rows, each labelled with its recorded unit (:func:`parity_units`)."""
    gyro, accel = parity_units(hjson)
    lines = ["PARITY-SUM EXTREMA (10-frame sums of the parity residual, navigation rows)"]
    for label, hi, lo, unit in (("gyro  GPMAX / GPMIN", "gpmax", "gpmin", gyro),
                                ("accel APMAX / APMIN", "apmax", "apmin", accel)):
        a, b = extrema.get(hi, np.nan), extrema.get(lo, np.nan)
        vals = f"{a:9.2f} / {b:9.2f}" if np.isfinite(a) and np.isfinite(b) else f"{'—':>9} / {'—':>9}"
        lines.append(f"  {label}  {vals}  {unit}")
    return "\n".join(lines)


def parity_extrema(cols: dict, nav: np.ndarray, into: dict) -> None:
    """Fold a piece's parity words (navigation rows, finite) into the run's extrema ``into``."""
    for w in PARITY_WORDS:
        v = np.asarray(cols[f"{w}_counts"], float)[nav]
        v = v[np.isfinite(v)]
        if v.size:
            ext = float(v.max() if w.endswith("max") else v.min())
            old = into.get(w)
            into[w] = ext if old is None else (max(old, ext) if w.endswith("max") else min(old, ext))


def _listing(title: str, hjson: dict | None, quality: dict, state: dict, hist: dict,
             perf: tables.Performance, every_s: float, parity: str) -> str:
    """fltst.txt: title, header summary, performance line, marks and history tables
    (``state``: the performance columns of every row; ``hist``: every column of the
    rows of :func:`pipeline.tables.history_rows`, both dicts of arrays; ``parity``:
    :func:`parity_table`)."""
    txt = [title, "", tables.header_summary(hjson, quality), "",
           tables.performance_table(perf), "", parity, "", tables.marks_table(state), "",
           tables.history_table(hist, every_s, selected=True), ""]
    return "\n".join(txt)


class RunReducer:
    """One run decoded piece by piece into its files (docs/fltst.md, memory).

    Built from the first pass (:class:`_RunScan`: the time resolution and the block
    unwrap need the whole run, from a few words per row); :meth:`add` takes the
    second pass's pieces in order (STATE and FAST row groups written as they finish,
    :class:`pipeline.decode.fast.FastStream`, :class:`pipeline.decode.state.SuspectStream`);
    :meth:`finish` writes the report, the listing and the provenance and returns the
    :class:`RunResult`.  Held for the whole run: the scanned words, the resolved
    times, the performance columns (:data:`PERF_COLUMNS`), the history table's rows,
    and what is wrong (the report's lists).
    """

    def __init__(self, tape, scan: _RunScan, *, tape_path: Path, tape_sha: str | None, out: Path, every_s: float,
                 repair: bool, argv: list[str], tape_lost: tuple[str, ...]):
        self.tape, self.stub = tape, tape.runs[scan.index]
        self.tape_path, self.tape_sha, self.out = tape_path, tape_sha, out
        self.every_s, self.repair, self.argv, self.tape_lost = every_s, repair, argv, tape_lost
        words = scan.columns()
        scan.parts.clear()                           # the words live on as the times and the block counter
        self.n = n = int(words["block"].size)
        self.block_gap = words["block_gap"]
        self.block_unw = unwrap_blocks(words["block"], self.block_gap)
        self.times = resolve_times(words, self.block_unw) if n else RunTimes.empty()
        self.hjson = _header_json(self.stub, self.times)
        self.date = self.hjson.get("date")
        self.hist = tables.history_rows(self.times.t_s, every_s)
        self.files = RunStreams(out, has_fast=scan.fast_frames > 0)
        self.suspects = SuspectStream()
        self.fast = FastStream(self.stub.header, scan.fast_names, repair)
        self.perf: list[dict] = []
        self.hist_rows: list[dict[str, np.ndarray]] = []
        self.words_repaired = self.bits_repaired = 0
        self.marks: list[np.ndarray] = []
        self.mark_events: list = []
        self.fast_s = 0.0
        self.parity: dict[str, float] = {}

    def add(self, piece) -> None:
        """Decode the next piece of the run and write what it finishes."""
        lo, hi = piece.first_row, piece.first_row + len(piece)
        times = self.times.rows(lo, hi)
        block_unw = self.block_unw[lo:hi]
        cols = state_columns(piece, times, block_unw, self.date)
        self.perf.append({k: np.asarray(cols.values[k]) for k in PERF_COLUMNS})
        parity_extrema(cols.values, np.asarray(cols.values["nav"], bool), self.parity)
        sel = self.hist[(self.hist >= lo) & (self.hist < hi)] - lo
        if sel.size:
            self.hist_rows.append({k: np.asarray(v)[sel] for k, v in cols.values.items()})
        for done in self.suspects.add(cols):
            self.files.state(done)
        for done in self.fast.add(piece, block_unw, times.t_s):
            self.files.fast(done)
        rows = piece.rows
        self.words_repaired += int(np.sum(rows.words_repaired))
        self.bits_repaired += int(np.sum(rows.bits_repaired))
        marks = np.asarray(piece.marks, np.int64).reshape(-1, 2)
        self.marks.append(marks)
        event = np.asarray(piece.slow["event"])
        self.mark_events += [int(event[w - lo]) if lo <= w < hi else None for w in marks[:, 1]]
        self.fast_s += float(np.count_nonzero(np.asarray(rows.fast_frames) > 0))

    def finish(self) -> RunResult:
        """Write the rest and the run's report, listing and provenance."""
        for done in self.suspects.finish():
            self.files.state(done)
        for done in self.fast.finish():
            self.files.fast(done)
        stub, times = self.stub, self.times
        digest = RunDigest(index=stub.index, header_offset=int(stub.header_offset), header_status=stub.header_status,
                           header_reason=stub.header_reason, notes=list(stub.notes), rows=self.n,
                           block_gap=self.block_gap, words_repaired=self.words_repaired,
                           bits_repaired=self.bits_repaired,
                           marks=np.concatenate(self.marks) if self.marks else np.zeros((0, 2), np.int64),
                           mark_events=self.mark_events)
        report = self.fast.report
        rep = run_report(self.tape, digest, self.block_unw, times, report, self.suspects.listing)
        frame = {k: np.concatenate([p[k] for p in self.perf]) for k in PERF_COLUMNS}
        quality = RunQuality.of_run(rep, np.asarray(frame["nav"], bool), self.tape.logical_end).as_dict()
        prov = provenance(STAGE, self.argv, None, {"run": stub.index + 1, "every_s": self.every_s,
                                                   "repair": self.repair}, quality)
        prov["inputs"] = {"tape": {"path": str(self.tape_path), "sha256": self.tape_sha}}
        hjson = self.hjson
        perf_header = {"date": hjson.get("date") or "", "mode0": hjson.get("mode0", 0)}
        perf_header.update({k: hjson.get(k) for k in ("aircraft", "lat0_deg", "lon0_deg", "alt0_m")})
        perf = tables.performance(frame, perf_header, self.fast_s, align_start_t_s=times.align_start_t_s)
        hist = ({k: np.concatenate([h[k] for h in self.hist_rows]) for k in self.hist_rows[0]} if self.hist_rows
                else {k: v[:0] for k, v in frame.items()})
        title = f"TETRAD FLTST  {self.tape_path.name}  run {stub.index + 1} of {len(self.tape.runs)}"
        listing = _listing(title, hjson if stub.header is not None else None, quality, frame, hist, perf,
                           self.every_s, parity_table(self.parity, hjson if stub.header is not None else None))
        decode = DecodeReport(tape=TapeInfo.of_tape(self.tape, self.tape_path, self.tape_sha), run=rep,
                              records=self.tape.records, flight_id=flight_id(hjson, self.out.resolve().name))
        files = finish_run(self.files, header=hjson, decode=decode, listing=listing,
                           performance=perf.as_dict(), provenance=prov)
        return RunResult(run=stub.index + 1, folder=self.out, blocks=self.n, fast_frames=report.frames,
                         slow_words_repaired=rep.words_repaired, spikes_repaired=report.spikes_repaired,
                         lost=_lost(rep, stub.header is not None, bool(self.tape.logical_end), self.tape_lost),
                         files=files, performance=perf)

    def abort(self) -> None:
        """Remove the temporary files of an unfinished run."""
        self.files.abort()


# ------------------------------------------------------------------------------ stage

def run(tape: str | os.PathLike, out: str | os.PathLike | None = None, *, run: int | str = 1,
        every_s: float = DEFAULT_EVERY_S, repair: bool = True, past_logical_end: bool = False,
        argv: list[str] | None = None) -> FltstResult:
    """Decode runs of a tape image into STATE, FAST, header.json, decode.json and fltst.txt.

    Parameters
    ----------
    tape : SIMH tape image (*.tap).
    out : output folder (default: the tape's folder).
    run : run on the tape, counted from 1, or ``"all"``: one sub-folder ``run<N>`` per run.
    every_s : interval of the attitude and range tabulation, s of navigation.
    repair : repair raw-sum spikes (False: unwrap only).
    past_logical_end : read on after the logical end of tape (two tape marks), as tape
        recovery does; without it, data records found there make the result degraded.
    argv : the command line, recorded in the provenance.

    Returns
    -------
    FltstResult

    Raises
    ------
    TetradError
        The input is not a tape, there is no such run, ``every_s`` is not positive, or
        the output folder cannot be used (one line naming file, byte offset or option).
    """
    selection = run
    path = Path(tape)
    if not path.exists():
        raise TetradError(f"{path}: no such file")
    if path.is_dir():
        raise TetradError(f"{path}: is a directory, not a tape image")
    if not (math.isfinite(every_s) and every_s > 0):
        raise TetradError(f"--every {every_s:g}: must be a positive number of seconds")
    image, scans, again = _scan(path, past_logical_end)
    folder = _output_folder(Path(out) if out else path.parent)
    selected = _selected(selection, path, len(image.runs))
    # a FIFO or device was read once, as a stream: reading it again to hash it would wait
    # for a writer that is gone (the tape's bytes are not kept), so it has no sha256
    sha = sha256_file(path) if _regular(path) else None
    tape_lost = tape_losses(image, selected)
    reducers = {i: RunReducer(image, scans.get(i, _RunScan(i)), tape_path=path, tape_sha=sha,
                              out=folder / f"run{i + 1}" if selection == "all" else folder, every_s=every_s,
                              repair=repair, argv=list(argv or []), tape_lost=tape_lost) for i in selected}
    results = []
    try:
        pieces = again if again is not None else _pieces(path, past_logical_end)
        left = sum(scans[i].pieces for i in selected if i in scans)
        for piece in pieces:
            if piece.index in reducers:
                reducers[piece.index].add(piece)
                left -= 1
            if left <= 0:           # the selected runs are read: the rest of the tape is not needed again
                break
        results = [reducers[i].finish() for i in selected]
    finally:
        if len(results) < len(selected):
            for r in reducers.values():
                r.abort()
    return FltstResult(tape=path, output=folder, runs=tuple(results))
