"""``tetrad quicklook TAPE``: the quick look at a flight tape (after the H316 program).

Lists the runs with their header fields, counts records by status, and tabulates the
slow data one line per block (block, mode, UTC, lat, lon, alt, vn, ve, heading, DME0);
``--hex`` dumps records as byte offset + 16-bit words instead (as on tape, or
``--decoded``: complemented back and bit-repaired).

Exit status: 0 the tape read cleanly; 1 it decoded but lost data (rejected records,
missing blocks, no logical end of tape, an unreadable header); 2 it is not a tape
(one line naming the file, the byte offset and the problem).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.results import StageResult
from tapeformat import TapeFormatError, read_tape
from tapeformat.layout import (
    FAIL_TYPES,
    FAILSEL_BITS,
    FAST_BY_ADDRESS,
    FASTDESC_BITS,
    HEADER_WORDS,
    MODE_BITS,
    SLOW_WORDS,
    failmag_lsb,
    mode_nav,
    unpack_bits,
)
from tapeformat.protect import repair
from tapeformat.simh import iter_items
from tetradcore import units
from tetradcore.errors import EXIT_DEGRADED, TetradError

_WORDS_PER_LINE = 8


def _utc(tc1, tc2) -> str:
    return f"{tc1 // 100:02d}:{tc1 % 100:02d}:{tc2 // 100:02d}.{tc2 % 100:02d}"


def _date(d) -> str:
    d = int(d)
    return f"{d // 10000:04d}-{d // 100 % 100:02d}-{d % 100:02d}"


def _mode_text(mode) -> str:
    b = {k: int(v) for k, v in unpack_bits(MODE_BITS, int(mode)).items()}
    parts = ["nav" if b["nav"] else "align", "tetrad" if b["tetrad"] else "triad"]
    if b["excluded_gyro"]:
        parts.append(f"excl-g{b['excluded_gyro']}")
    if b["excluded_accel"]:
        parts.append(f"excl-a{b['excluded_accel']}")
    if b["gyro_fail_detected"]:
        parts.append("gfail")
    if b["accel_fail_detected"]:
        parts.append("afail")
    return ",".join(parts)


def _freq(code) -> str:
    return f"{units.DME_FREQ_BASE_MHZ + int(code) * units.DME_FREQ_STEP_MHZ:.2f}"


def _vec(v, fmt="{:.6g}") -> str:
    return " ".join(fmt.format(float(x)) for x in np.ravel(v))


def _header_lines(h: dict) -> list[str]:
    lines = [
        f"  flight {h['flight']!r}  date {_date(h['date'])}  aircraft {h['aircraft']!r}  run {h['run']}"
        f"  format version {h['version']}",
        f"  mode0 {_mode_text(h['mode0'])}  lat0 {h['lat0']:.6f} deg  lon0 {h['lon0']:.6f} deg  alt0 {h['alt0']} ft",
        "  DME channels (MHz): " + (" ".join(_freq(c) for c in h["dmechan"] if c) or "none"),
    ]
    for e in range(int(h["nsched"])):
        fd = unpack_bits(FASTDESC_BITS, int(h["sched_fastdesc"][e]))
        n = int(fd["n"])
        names = []
        for a in h["sched_addr"][e][:n]:
            v = FAST_BY_ADDRESS.get(int(a))
            names.append(v.name if v else f"{int(a):o}?")
        what = " ".join(names) if n else "no fast data"
        lines.append(f"  schedule {e}: from {h['sched_start_s'][e]} s, N={n} D={int(fd['d'])}: {what}")
    if int(h["nsched"]) == 0:
        lines.append("  schedule: none (no fast data)")
    lines += [
        f"  gbias {_vec(h['gbias'])} deg/hr   abias {_vec(h['abias'])} ft/s^2",
        f"  gsf {_vec(h['gsf'])}   asf {_vec(h['asf'])}",
        f"  gweight {h['gweight']:.6f} arcsec   aweight {h['aweight']:.6f} ft/s",
    ]
    fs = {k: int(v) for k, v in unpack_bits(FAILSEL_BITS, int(h["failsel"])).items()}
    kind = FAIL_TYPES.get(fs["type"], f"type {fs['type']}")
    if kind == "none":
        lines.append("  simulated failure: none")
    else:
        who = f"gyro {fs['gyro']}" if fs["gyro"] else f"accelerometer {fs['accel']}"
        lsb, unit = failmag_lsb(int(h["failsel"]))
        lines.append(f"  simulated failure: {kind} on {who}, magnitude {h['failmag'] * lsb:.6g} {unit}, "
                     f"onset {h['failt']:.3f} s")
    return lines


def _table(run, every: int, limit: int | None, out) -> None:
    s = run.slow
    n = len(run)
    rows = np.arange(0, n, every)
    if limit is not None:
        rows = rows[:limit]
    print(f"  {'block':>6} {'mode':<13} {'utc':<11} {'lat deg':>10} {'lon deg':>11} {'alt ft':>6} "
          f"{'vn ft/s':>8} {'ve ft/s':>8} {'hdg deg':>8}  {'dme0':<16} flags", file=out)
    for i in rows:  # one line per printed block (output, not decoding)
        dme = (f"{s['dme0_range_nmi'][i]:7.2f}nm ch{s['dme0_channel'][i]}" if s["dme0_valid"][i] else "-")
        flags = []
        if run.rows.block_gap[i]:
            flags.append(f"gap{run.rows.block_gap[i]}")
        if run.rows.bits_repaired[i]:
            flags.append(f"rep{run.rows.bits_repaired[i]}")
        if run.rows.bad_record[i]:
            flags.append("bad")
        if s["event"][i]:
            flags.append(f"event{s['event'][i]}")
        if run.rows.mark_before[i]:
            flags.append("mark")
        print(f"  {s['block'][i]:>6} {_mode_text(s['mode'][i]):<13} {_utc(s['tc1'][i], s['tc2'][i]):<11} "
              f"{s['lat'][i]:10.6f} {s['lon'][i]:11.6f} {s['alt'][i]:6d} {s['vn'][i]:8.2f} "
              f"{s['ve'][i]:8.2f} {s['heading'][i]:8.2f}  {dme:<16} {' '.join(flags)}", file=out)


def _hex_dump(path, tape, run_sel, limit, decoded, out) -> None:
    recs = tape.records
    by_offset = {int(o): k for k, o in enumerate(recs.offset)}
    counts: dict[int, int] = {}
    for item in iter_items(path):
        if item.kind != "record" or item.data is None:
            continue
        k = by_offset.get(item.offset)
        run = int(recs.run[k]) if k is not None else -1
        if run_sel is not None and run != run_sel:
            continue
        counts[run] = counts.get(run, 0) + 1
        if limit is not None and counts[run] > limit:
            continue
        status = recs.status[k] if k is not None else "?"
        reason = recs.reason[k] if k is not None else ""
        data = bytes(item.data)
        w = np.frombuffer(data[: len(data) // 2 * 2], dtype=">u2").astype(np.uint16)
        if decoded:
            w = np.bitwise_not(w)
            nprot = HEADER_WORDS if w.size == HEADER_WORDS else SLOW_WORDS if w.size >= SLOW_WORDS else 0
            if nprot:
                d, _, _ = repair(w[None, :nprot])
                w = w.copy()
                w[: d.shape[1]] = d[0]
        flag = " bad" if item.bad else ""
        print(f"record at byte {item.offset}: {item.length} bytes{flag}, run {run + 1 if run >= 0 else '-'}, "
              f"{status}{(' (' + reason + ')') if reason else ''}", file=out)
        for j in range(0, w.size, _WORDS_PER_LINE):
            words = " ".join(f"{x:04x}" for x in w[j:j + _WORDS_PER_LINE])
            print(f"  {item.offset + 4 + 2 * j:>10}  {words}", file=out)
        if len(data) % 2:
            print(f"  {item.offset + 4 + len(data) - 1:>10}  {data[-1]:02x} (odd byte)", file=out)


def _first_problem(tape) -> tuple[int, str]:
    r = tape.records
    for k in range(len(r)):
        if r.status[k] == "rejected":
            note = f" ({r.note[k]})" if r.note[k] else ""
            return int(r.offset[k]), f"{r.reason[k]}{note}"
    note = f"{tape.source_note}; " if tape.source_note else ""
    if tape.size == 0:
        return 0, f"{note}no data" if note else "empty file, not a tape image"
    return 0, f"{note}no header and no data record: not a Tetrad tape"


@dataclass
class QuicklookResult(StageResult):
    """What ``tetrad quicklook`` found and printed.

    Attributes
    ----------
    tape : the tape image read.
    size_bytes : its size.
    runs : the number of runs on it.
    counts : the record counts of :meth:`tapeformat.Tape.counts` (used, repaired, rejected, ...).
    lost : what was lost (rejected records, missing blocks, no logical end), one phrase each;
        empty when the tape read cleanly.
    stdout, stderr : the text the command prints on each stream.
    paths : files written (none: the quick look only reads).
    exit_code : 0 the tape read cleanly, 1 (``EXIT_DEGRADED``) it lost data.
    """

    tape: Path
    size_bytes: int
    runs: int
    counts: dict
    lost: list[str]


def run(
    tape_path: str | Path,
    *,
    every: int = 1,
    run_number: int | None = None,
    limit: int | None = None,
    hex_dump: bool = False,
    decoded: bool = False,
    past_logical_end: bool = False,
    argv: list[str] | None = None,
) -> QuicklookResult:
    """The quick look at a tape (the module docstring says what it lists).

    Parameters
    ----------
    tape_path : the SIMH tape image.
    every : tabulate every N-th block (``--every``).
    run_number : only this run, from 1 (``--run``); None for all.
    limit : at most this many table lines or dumped records per run (``--limit``).
    hex_dump : dump records as byte offset + 16-bit words instead of the table (``--hex``).
    decoded : with ``hex_dump``, the words after complement and bit repair (``--decoded``).
    past_logical_end : read on after the logical end of tape (``--past-logical-end``), as
        tape recovery does; without it, data found there is reported as lost.
    argv : the command line, for the record (the quick look writes no file).

    Returns
    -------
    QuicklookResult
        The listing (``stdout``), the lost-data line (``stderr``) and the exit code.

    Raises
    ------
    TetradError : bad options, or the file is not a tape (one line naming the byte offset).
    """
    del argv                                  # nothing is written, so there is no provenance
    if every < 1:
        raise TetradError(f"--every must be at least 1, got {every}")
    if limit is not None and limit < 0:
        raise TetradError(f"--limit must not be negative, got {limit}")
    if decoded and not hex_dump:
        raise TetradError("--decoded needs --hex")
    try:
        tape = read_tape(tape_path, past_logical_end=past_logical_end)
    except TapeFormatError as exc:
        msg = str(exc)
        prefix = f"{tape_path}: "
        raise TetradError(f"{tape_path}: byte 0: {msg[len(prefix):] if msg.startswith(prefix) else msg}") from None
    usable = [r for r in tape.runs if r.header is not None or len(r)]
    if not usable:
        off, problem = _first_problem(tape)
        raise TetradError(f"{tape_path}: byte {off}: {problem}")
    if run_number is not None and not 1 <= run_number <= len(tape.runs):
        raise TetradError(f"{tape_path}: --run {run_number}: the tape has {len(tape.runs)} run(s)")
    out = io.StringIO()
    c = tape.counts()
    reasons = "; ".join(f"{k}: {v}" for k, v in sorted(c["rejected_by_reason"].items()))   # reasons hold commas
    print(f"tape {tape_path}: {tape.size} bytes, {len(tape.runs)} run(s), logical end of tape "
          f"{'found' if tape.logical_end else 'MISSING'}, end of medium {'yes' if tape.end_of_medium else 'no'}",
          file=out)
    print(f"records: used {c['used']}, repaired {c['repaired']} (drive-flagged but clean {c['bad_used']}), "
          f"rejected {c['rejected']}{' (' + reasons + ')' if reasons else ''}; observer marks "
          f"{c['observer_marks']}", file=out)
    if tape.source_note:
        print(f"source: {tape.source_note}", file=out)
    if tape.past_end_records or tape.past_end_marks:
        print(f"past the logical end (byte {tape.logical_end_offset}): {tape.past_end_records} data records"
              + (f" from byte {tape.past_end_offset}" if tape.past_end_records else "")
              + f", {tape.past_end_marks} tape marks"
              + ("" if tape.past_end_read or not tape.past_end_records else " (not read: --past-logical-end reads them)"),
              file=out)
    for tape_run in tape.runs:
        if run_number is not None and tape_run.index != run_number - 1:
            continue
        _run_listing(tape_run, every, limit, hex_dump, out)
    if hex_dump:
        print("", file=out)
        _hex_dump(tape_path, tape, None if run_number is None else run_number - 1, limit, decoded, out)
    result = QuicklookResult(tape=Path(tape_path), size_bytes=int(tape.size), runs=len(tape.runs), counts=c,
                             lost=[], stdout=out.getvalue())
    if not tape.lost_data:
        return result
    noise = c["rejected_by_reason"].get("noise record", 0)   # inserted garbage, not lost data (as fltst)
    after = c["rejected_by_reason"].get("after logical end", 0)   # named on their own below
    lost = [f"{c['rejected'] - noise - after} records rejected"] if c["rejected"] - noise - after else []
    if tape.past_end_records and not tape.past_end_read:
        lost.append(f"{tape.past_end_records} data records past the logical end of tape from byte "
                    f"{tape.past_end_offset} not read (--past-logical-end reads them)")
    missing = sum(int(np.sum(r.rows.block_gap)) for r in tape.runs)
    if missing:
        lost.append(f"{missing} blocks missing")
    if not tape.logical_end:
        lost.append("no logical end of tape (image cut short?)")
    empty = [str(r.index + 1) for r in tape.runs if len(r) == 0]
    if empty:
        lost.append(f"no data records in run {', '.join(empty)}")
    result.lost = lost
    result.stderr = f"tetrad quicklook: {tape_path}: LOST DATA: {', '.join(lost) or 'see the listing'}\n"
    result.exit_code = EXIT_DEGRADED
    return result


def _run_listing(run, every: int, limit: int | None, hex_dump: bool, out) -> None:
    """One run's part of the listing: header, notes, block counts, marks and (no ``hex_dump``) the table."""
    print("", file=out)
    where = f"header at byte {run.header_offset}" if run.header_offset >= 0 else "no header"
    print(f"run {run.index + 1} ({where}, {run.header_status}"
          f"{': ' + run.header_reason if run.header_reason else ''})", file=out)
    if run.header is not None:
        for line in _header_lines(run.header):
            print(line, file=out)
    for note in run.notes:
        print(f"  note: {note}", file=out)
    if run.continues >= 0:
        print(f"  continues run {run.continues + 1} (same flight: BLOCK and time go on)", file=out)
    nav = int(np.count_nonzero(mode_nav(run.slow["mode"]))) if len(run) else 0
    gaps = int(np.sum(run.rows.block_gap))
    print(f"  blocks {len(run)} (alignment {len(run) - nav}, navigation {nav}), blocks missing {gaps}, "
          f"bits repaired {int(np.sum(run.rows.bits_repaired))} in {int(np.count_nonzero(run.rows.bits_repaired))} "
          f"blocks, fast frames {len(run.fast)}" + (f" ({' '.join(run.fast.names)})" if run.fast.names else ""),
          file=out)
    for off, row in run.marks:
        what = (f"before block {run.slow['block'][row]} (event {run.slow['event'][row]})" if row >= 0
                else "before a record that was not used")
        print(f"  observer mark at byte {off} {what}", file=out)
    if not hex_dump and len(run):
        _table(run, every, limit, out)
