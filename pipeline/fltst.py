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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import tables
from pipeline.decode.fast import build_fast
from pipeline.decode.output import RunFiles, RunOutputs, write_run
from pipeline.decode.report import DecodeReport, RunQuality, RunReport, TapeInfo, run_report
from pipeline.decode.state import build_state, scaled_header
from pipeline.decode.times import RunTimes, resolve_times, unwrap_blocks
from tapeformat.errors import TapeFormatError
from tapeformat.reader import read_tape
from tetradcore.errors import EXIT_DEGRADED, EXIT_OK, TetradError
from tetradcore.io import provenance, sha256_file

STAGE = "fltst"
DEFAULT_EVERY_S = 60.0             #: interval of the attitude and range tabulation, s of navigation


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

def _is_not_tape(tape) -> str | None:
    """Why the image is not a Tetrad tape (None when it is one)."""
    if tape.size == 0 and len(tape.records) <= 1:
        return "byte 0: empty file, not a tape image"
    if any(r.header is not None or len(r) for r in tape.runs):
        return None
    r = tape.records
    for i in range(len(r)):
        if r.kind[i] in ("record", "error") and r.status[i] == "rejected":
            note = f" ({r.note[i]})" if r.note[i] else ""
            return f"byte {int(r.offset[i])}: not a Tetrad tape: {r.reason[i]}{note}"
    return "byte 0: not a Tetrad tape: no header or data record"


def _read(path: Path, past_logical_end: bool = False):
    """The tape image at ``path`` read, or TetradError naming what is wrong with it."""
    try:
        tape = read_tape(str(path), past_logical_end=past_logical_end)
    except TapeFormatError as exc:
        raise TetradError(f"{path}: {exc}") from None
    problem = _is_not_tape(tape)
    if problem:
        raise TetradError(f"{path}: {problem}")
    return tape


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
            lost.append(f"run {later + 1} ({len(tape.runs[later])} blocks) continues run {earlier + 1} "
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


def _listing(title: str, hjson: dict | None, quality: dict, state: pd.DataFrame, perf: tables.Performance,
             every_s: float) -> str:
    """fltst.txt: title, header summary, performance line, marks and history tables."""
    txt = [title, "", tables.header_summary(hjson, quality), "",
           tables.performance_table(perf), "", tables.marks_table(state), "",
           tables.history_table(state, every_s), ""]
    return "\n".join(txt)


def reduce_run(tape, tape_run, *, tape_path: Path, tape_sha: str, out: Path, every_s: float = DEFAULT_EVERY_S,
               repair: bool = True, argv: list[str] | None = None, tape_lost: tuple[str, ...] = ()) -> RunResult:
    """Decode one run of a read tape and write its files into ``out``.

    Parameters
    ----------
    tape : the tape (:func:`tapeformat.reader.read_tape`).
    tape_run : one of ``tape.runs``.
    tape_path, tape_sha : the image's path and SHA-256 (provenance, decode.json).
    out : the run's folder.
    every_s : interval of the attitude and range tabulation, s.
    repair : repair raw-sum spikes and garbled words (False: unwrap only).
    argv : the command line, for the provenance.

    Returns
    -------
    RunResult
    """
    n = len(tape_run)
    block_unw = unwrap_blocks(tape_run.slow["block"], tape_run.rows.block_gap)
    times = resolve_times(tape_run.slow, block_unw) if n else RunTimes.empty()
    hjson = _header_json(tape_run, times)
    state = build_state(tape_run, times, block_unw, hjson.get("date"))
    fast = build_fast(tape_run, block_unw, repair=repair, block_t_s=times.t_s)
    rep = run_report(tape, tape_run, block_unw, times, fast.report, state.suspects)
    nav = state.columns.values["nav"] if n else np.zeros(0, bool)
    quality = RunQuality.of_run(rep, nav, tape.logical_end).as_dict()
    prov = provenance(STAGE, argv, None, {"run": tape_run.index + 1, "every_s": every_s, "repair": repair}, quality)
    prov["inputs"] = {"tape": {"path": str(tape_path), "sha256": tape_sha}}
    frame = pd.DataFrame(dict(state.columns.values))
    perf_header = {"date": hjson.get("date") or "", "mode0": hjson.get("mode0", 0)}
    perf_header.update({k: hjson.get(k) for k in ("aircraft", "lat0_deg", "lon0_deg", "alt0_m")})
    fast_s = float(np.count_nonzero(np.asarray(tape_run.rows.fast_frames) > 0))
    perf = tables.performance(frame, perf_header, fast_s, align_start_t_s=times.align_start_t_s)
    title = f"TETRAD FLTST  {tape_path.name}  run {tape_run.index + 1} of {len(tape.runs)}"
    files = write_run(out, RunOutputs(
        state=state.columns, fast=fast.columns, header=hjson,
        decode=DecodeReport(tape=TapeInfo.of_tape(tape, tape_path, tape_sha), run=rep, records=tape.records),
        listing=_listing(title, hjson if tape_run.header is not None else None, quality, frame, perf, every_s),
        performance=perf.as_dict(), provenance=prov))
    return RunResult(run=tape_run.index + 1, folder=out, blocks=n, fast_frames=fast.report.frames,
                     slow_words_repaired=rep.words_repaired, spikes_repaired=fast.report.spikes_repaired,
                     lost=_lost(rep, tape_run.header is not None, bool(tape.logical_end), tape_lost), files=files, performance=perf)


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
    image = _read(path, past_logical_end)
    folder = _output_folder(Path(out) if out else path.parent)
    selected = _selected(selection, path, len(image.runs))
    sha = sha256_file(path)
    tape_lost = tape_losses(image, selected)
    results = tuple(
        reduce_run(image, image.runs[i], tape_path=path, tape_sha=sha,
                   out=folder / f"run{i + 1}" if selection == "all" else folder,
                   every_s=every_s, repair=repair, argv=list(argv or []), tape_lost=tape_lost)
        for i in selected)
    return FltstResult(tape=path, output=folder, runs=results)
