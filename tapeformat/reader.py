"""Tape reader: SIMH items -> runs of decoded header, slow blocks and fast frames.

:func:`read_tape` walks the items of :mod:`tapeformat.simh` once (one Python step per
record) and decodes the data records in batches, vectorised over records with the
layout tables (:mod:`tapeformat.layout`).  Every item gets a status and, when it is
not used, a reason; corrupt data never raises.  docs/format.md lists the statuses and
the rules.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tapeformat.layout import (
    DECIMATIONS,
    FAST_BY_ADDRESS,
    HEADER,
    HEADER_WORDS,
    MAX_FAST_N,
    NOISE_MAX_BYTES,
    SLOW,
    SLOW_WORDS,
    SYNC,
    decode_fast,
    fastdesc_fields,
    mode_nav,
    sanitize_header,
)
from tapeformat.protect import UNRELIABLE_MASK, repair
from tapeformat.simh import Block, Item, MarkRun, iter_blocks
from tetradcore import units

# record statuses
USED, REPAIRED, REJECTED, MARK, SKIPPED = "used", "repaired", "rejected", "mark", "skipped"

# rejection reasons
R_BAD = "bad record"
R_NOISE = "noise record"
R_SHORT = "short record"
R_SYNC = "sync failure"
R_HEADER = "undecodable header"
R_LENGTH = "length mismatch"
R_DESC = "bad descriptor"
R_IMPLAUSIBLE = "implausible content"
R_BLOCK = "block counter inconsistent"
R_BAD_CONTENT = "drive error flag, content inconsistent with neighbours"
R_TRUNC = "truncated"
R_CORRUPT = "corrupt length word"
R_RESERVED = "reserved length word"
R_TRUNC_WORD = "truncated length word"
R_AFTER_END = "after logical end"
R_OVERSIZE = "oversize record"

_SYNC_MASKED = SYNC & ~UNRELIABLE_MASK & 0xFFFF
_MAGIC_WORDS = None  # set lazily: true words of "TETRAD"


@dataclass
class Rows:
    """Per used slow block of a run (aligned with ``Run.slow`` arrays)."""

    offset: np.ndarray        #: byte offset of the record's first length word
    record: np.ndarray        #: index into ``Tape.records``
    words_repaired: np.ndarray
    bits_repaired: np.ndarray
    bad_record: np.ndarray    #: drive error flag set (content decoded cleanly)
    mark_before: np.ndarray   #: an observer mark immediately precedes the record
    fast_frames: np.ndarray   #: fast frames kept from this record
    block_gap: np.ndarray     #: blocks missing before this one (0 normally; 0 for the first)
    #: UTC time of day from the time code, s, continuous across midnight (86400 added per
    #: midnight since the run began; NaN where the time code is not a time).  The day of
    #: each row is chosen against the run's block count, not its neighbours' time codes.
    tod_s: np.ndarray | None = None

    def __len__(self):
        return len(self.offset)


@dataclass
class FastData:
    """Fast frames of a run, one element per frame, in tape order.

    ``raw[name]`` holds the recorded 16-bit words (0 where the variable was not
    recorded in that frame, see ``present[name]``); :meth:`value` scales them.
    Variables are named from the header schedule (``FAST_VARS``); an address not in
    the catalog is named ``addr<octal>``, and without a header ``word<j>``.
    """

    row: np.ndarray       #: index into the run's slow arrays
    frame: np.ndarray     #: frame number i within its record (0..F-1)
    mtime_s: np.ndarray   #: nominal navigation time: MTIME - (F-1-i)*D*0.025 s
    raw: dict = field(default_factory=dict)
    present: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return list(self.raw)

    def __len__(self):
        return len(self.row)

    def value(self, name: str) -> np.ndarray:
        """Scaled values (tape specification unit) of one variable; NaN where not recorded
        (raw sums as float counts mod 2^16: use ``raw`` for unwrapping)."""
        var = next((v for v in FAST_BY_ADDRESS.values() if v.name == name), None)
        raw = self.raw[name]
        vals = decode_fast(var.address, raw).astype(float) if var else raw.astype(float)
        return np.where(self.present[name], vals, np.nan)


@dataclass
class Run:
    """One run: header, used slow blocks, fast frames, observer marks."""

    index: int                    #: 0-based position on the tape
    header: dict | None           #: decoded header, scalars (arrays for array fields)
    header_offset: int            #: -1 when the run has no readable header
    header_status: str            #: used / repaired / rejected / missing
    header_reason: str
    slow: dict                    #: key -> array, one element per used block
    rows: Rows
    fast: FastData
    marks: np.ndarray             #: (k, 2) int64: byte offset of each observer mark, next used row (-1)
    notes: list = field(default_factory=list)
    #: header fields taken back into their range (docs/format.md section 4) (``layout.sanitize_header``), one line each
    header_problems: list = field(default_factory=list)
    #: index of the run this one continues (same flight, BLOCK and time go on), else -1
    continues: int = -1
    #: row of the run at which this piece starts (``read_tape_chunks``; 0 for a whole run)
    first_row: int = 0
    #: the run lies after the logical end of tape (read with ``past_logical_end=True``)
    past_logical_end: bool = False

    def __len__(self):
        return len(self.rows)


@dataclass
class RecordTable:
    """Every SIMH item of the tape, in order."""

    offset: np.ndarray
    kind: np.ndarray          #: record / mark / eom / gap / error / end
    length: np.ndarray        #: record length in bytes (bytes skipped for errors)
    bad: np.ndarray           #: drive error flag
    status: np.ndarray        #: used / repaired / rejected / mark / skipped
    reason: np.ndarray        #: why rejected (or what a mark is); "" otherwise
    run: np.ndarray           #: run index (-1 none)
    row: np.ndarray           #: row in the run's slow arrays (-1 none)
    words_repaired: np.ndarray
    bits_repaired: np.ndarray
    note: np.ndarray

    def __len__(self):
        return len(self.offset)


@dataclass
class Tape:
    """A decoded tape image."""

    name: str
    size: int
    runs: list
    records: RecordTable
    logical_end: bool     #: two consecutive tape marks found
    end_of_medium: bool
    #: byte offset of the first mark of the (first) logical end, -1 when there is none
    logical_end_offset: int = -1
    #: data (and header) records, 128 bytes or more, found after the logical end
    past_end_records: int = 0
    #: byte offset of the first of them (-1 when there are none)
    past_end_offset: int = -1
    #: tape marks after the logical end's two
    past_end_marks: int = 0
    #: the records past the logical end were read (``read_tape(past_logical_end=True)``)
    past_end_read: bool = False
    #: what the source was when it was not a regular file (a FIFO, a device)
    source_note: str = ""

    def counts(self) -> dict:
        """Records (data items only) by status, and rejected ones by reason."""
        r = self.records
        isrec = (r.kind == "record") | (r.kind == "error")
        out = {s: int(np.count_nonzero(isrec & (r.status == s))) for s in (USED, REPAIRED, REJECTED)}
        out["bad_used"] = int(np.count_nonzero(isrec & r.bad & ((r.status == USED) | (r.status == REPAIRED))))
        reasons = {}
        for reason in np.unique(r.reason[isrec & (r.status == REJECTED)]):
            reasons[str(reason)] = int(np.count_nonzero(isrec & (r.status == REJECTED) & (r.reason == reason)))
        out["rejected_by_reason"] = reasons
        out["marks"] = int(np.count_nonzero(r.kind == "mark"))
        out["observer_marks"] = int(np.count_nonzero((r.kind == "mark") & (r.reason == "observer mark")))
        return out

    @property
    def lost_data(self) -> bool:
        """True when anything was rejected, a block is missing, the end is missing, a run
        has no header (and does not continue the run before) or no data record, or data
        past the logical end were not read."""
        c = self.counts()
        gaps = any(int(np.sum(run.rows.block_gap)) for run in self.runs)
        return bool(c[REJECTED] or gaps or not self.logical_end
                    or any(run.header is None and run.continues < 0 for run in self.runs)
                    or any(len(run) == 0 and run.first_row == 0 for run in self.runs)
                    or (self.past_end_records and not self.past_end_read))

    @property
    def continuations(self) -> list[tuple[int, int]]:
        """(run, previous run) for each run that looks like a continuation of the run
        before it: the same flight (header identical or absent), BLOCK and time going on."""
        return [(r.index, r.continues) for r in self.runs if r.continues >= 0]


# ----------------------------------------------------------------------- the walker
class _RunBuilder:
    def __init__(self, index, header, offset, status, reason):
        self.index = index
        self.header = header
        self.header_offset = offset
        self.header_status = status
        self.header_reason = reason
        # pending data records, in chunks: (first table index, count, (count, nbytes) uint8
        # payloads, drive-error flag, observer mark before the first record)
        self.p_chunks: list[tuple] = []
        self.p_count = 0
        self.parts: list[dict] = []
        self.marks: list[list[int]] = []
        self.notes: list[str] = []
        self.header_problems: list[str] = []
        self.rows_done = 0            # rows already handed out (read_tape_chunks)
        self.tail: dict | None = None  # last rows' time words, context for the next piece
        self.tod_anchor: tuple | None = None  # (expected time of day, period) of the last row
        self.prev: tuple | None = None  # (index, header, tail) of the run before
        self.continues = -1
        self.past_end = False


def _header_addresses(header) -> np.ndarray | None:
    if header is None:
        return None
    return np.asarray(header["sched_addr"], dtype=np.int64).reshape(4, -1)


def _decode_header(data: bytes):
    w = np.bitwise_not(np.frombuffer(data, dtype=">u2", count=HEADER_WORDS).astype(np.uint16))
    values, ok, wr, br = HEADER.decode(w[None, :])
    hdr = {k: (v[0] if v.ndim == 1 else v[0].copy()) for k, v in values.items()}
    hdr = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in hdr.items()}
    problems = sanitize_header(hdr) if ok[0] else []
    return hdr, bool(ok[0]), int(wr[0]), int(br[0]), problems


def _decode_batch(b: _RunBuilder, tab: dict):
    """Decode the pending data records of one run (vectorised by record length)."""
    chunks = b.p_chunks
    if not chunks:
        return
    b.p_chunks, b.p_count = [], 0
    counts = np.array([c[1] for c in chunks], dtype=np.int64)
    m = int(counts.sum())
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    c_words = np.array([c[2].shape[1] // 2 for c in chunks], dtype=np.int64)
    nwords = np.repeat(c_words, counts)
    rec_idx = np.concatenate([np.arange(c[0], c[0] + c[1]) for c in chunks])
    bad = np.repeat(np.array([c[3] for c in chunks], dtype=bool), counts)
    markb = np.zeros(m, dtype=bool)
    markb[starts[np.array([c[4] for c in chunks], dtype=bool)]] = True
    slow_words = np.empty((m, SLOW_WORDS), dtype=np.uint16)
    groups = []
    for L in np.unique(c_words):  # one step per distinct record length, not per record
        sel = np.flatnonzero(c_words == L)
        gi = np.concatenate([np.arange(starts[j], starts[j] + counts[j]) for j in sel])
        parts = [chunks[j][2][:, : 2 * L] for j in sel]
        u8 = np.concatenate(parts) if len(parts) > 1 else np.ascontiguousarray(parts[0])
        w = np.bitwise_not(u8.view(">u2").astype(np.uint16)).reshape(gi.size, L)
        slow_words[gi] = w[:, :SLOW_WORDS]
        groups.append((gi, w))
    data, wr, br = repair(slow_words)
    values, ok = SLOW.decode_data(data)
    mode = values["mode"]
    fd = values["fastdesc"]
    n_var, dec = fastdesc_fields(fd)
    nav = mode_nav(mode)
    has_fast = nav & (n_var > 0)
    desc_ok = ~has_fast | (np.isin(dec, DECIMATIONS) & (n_var <= MAX_FAST_N))
    frames = np.where(has_fast & desc_ok, units.FRAMES_PER_BLOCK // np.where(dec > 0, dec, 1), 0)
    expected = SLOW_WORDS + frames * n_var
    sync_ok = values["sync"] == SYNC
    plaus = ok & ((mode >> 14) == 0) & (values["schedix"] <= 3)
    for j in range(3):  # a DME reading is all zero when empty, else names channel 1-6
        ch = values[f"dme{j}_channel"]
        valid = values[f"dme{j}_valid"]
        w0 = SLOW.by_name[f"dme{j}"].word
        words = data[:, w0:w0 + 3]
        plaus &= np.where(valid, (ch >= 1) & (ch <= 6), ~np.any(words, axis=1))
    length_ok = nwords == expected
    reason = np.full(m, "", dtype=object)
    reason[~length_ok] = R_LENGTH
    reason[~plaus] = R_IMPLAUSIBLE
    reason[~desc_ok] = R_DESC
    reason[~sync_ok] = R_SYNC
    reason[bad & (reason != "")] = R_BAD
    used = reason == ""
    rows_base = sum(len(p["rec"]) for p in b.parts)
    sel = np.flatnonzero(used)
    row_of = np.full(m, -1, dtype=np.int64)
    row_of[sel] = rows_base + np.arange(sel.size)
    every = sel.size == m          # the common case: no indexing copies
    part = {
        "rec": rec_idx[sel], "values": values if every else {k: v[sel] for k, v in values.items()},
        "wr": wr[sel], "br": br[sel], "bad": bad[sel], "mark": markb[sel],
        "frames": frames[sel], "rejected": (rec_idx[~used], reason[~used], wr[~used], br[~used]),
    }
    # fast frames of used navigation records, grouped by (length, N, D, schedule)
    addrs = _header_addresses(b.header)
    fparts = []
    for gi, w in groups:
        gu = gi[used[gi] & has_fast[gi]]
        if gu.size == 0:
            continue
        all_rows = gu.size == gi.size
        wl = w if all_rows else w[np.searchsorted(gi, gu)]
        keys = (n_var[gu] << 24) | (dec[gu] << 8) | values["schedix"][gu]
        ukeys = keys[:1] if np.all(keys == keys[0]) else np.unique(keys)
        for key in ukeys:  # per schedule in use, not per record
            one = ukeys.size == 1
            kk = slice(None) if one else keys == key
            nv, d, six = int(key >> 24), int((key >> 8) & 0xFF), int(key & 0xFF)
            f = units.FRAMES_PER_BLOCK // d
            fw = np.ascontiguousarray(wl[kk][:, SLOW_WORDS:SLOW_WORDS + f * nv]).reshape(-1, nv)
            rows = row_of[gu[kk]]
            mt = values["mtime"][gu[kk]]
            i = np.arange(f)
            t = mt[:, None] - (f - 1 - i)[None, :] * d * units.NAV_FRAME_S
            if addrs is not None:
                names = []
                for j in range(nv):
                    a = int(addrs[six, j])
                    var = FAST_BY_ADDRESS.get(a)
                    names.append(var.name if var else f"addr{a:o}")
            else:
                names = [f"word{j}" for j in range(nv)]
            fparts.append({
                "row": np.repeat(rows, f), "frame": np.tile(i, rows.size), "t": t.ravel(),
                "words": {nm: fw[:, j] for j, nm in enumerate(names)},  # column views, no copies
            })
    part["fast"] = fparts
    b.parts.append(part)


#: A drive-flagged record is used only if these slow values agree with the values
#: interpolated (over the block counter) from the nearest unflagged records: slow value ->
#: (tolerance, tolerance added per block between those neighbours, angle period or 0);
#: the difference between the two neighbours is allowed on top.  Generous for any flight
#: (150 kt, 6 deg/s turns), far below what a random byte does.
FLAGGED_TOLERANCES = {
    "mtime": (1.5, 0.0, 0.0),            # s (1-s navigation, 2-s alignment blocks)
    "lat": (0.002, 0.001, 0.0),          # deg
    "lon": (0.002, 0.0015, 360.0),       # deg
    "alt": (100.0, 50.0, 0.0),           # ft
    "vn": (10.0, 10.0, 0.0),             # ft/s
    "ve": (10.0, 10.0, 0.0),             # ft/s
    "vup": (10.0, 10.0, 0.0),            # ft/s
    "roll": (10.0, 5.0, 360.0),          # deg
    "pitch": (10.0, 5.0, 360.0),         # deg
    "heading": (10.0, 10.0, 360.0),      # deg
    "baro": (100.0, 50.0, 0.0),          # ft
    "gpmax": (64.0, 0.0, 0.0),           # counts (parity-sum extrema: a few counts, or a
    "gpmin": (64.0, 0.0, 0.0),           # failed sensor's large value in the neighbours
    "apmax": (64.0, 0.0, 0.0),           # too, which the neighbours' difference allows)
    "apmin": (64.0, 0.0, 0.0),
}


#: neighbours on each side that judge a row's BLOCK word
BLOCK_NEIGHBOURS = 4
#: |time step / block period - block step| below this counts as agreement, blocks
BLOCK_TIME_TOLERANCE = 0.3
_WRAP = 65536
_DAY_S = 86400.0


def _time_words(slow: dict, with_tod: bool = True):
    """Per row: block period (s), MTIME (s), time of day (s, NaN when the BCD time code
    is not a time; None unless ``with_tod``), navigation flag."""
    nav = (np.asarray(slow["mode"], dtype=np.int64) & 1).astype(bool)
    if nav.size >= 5 and np.count_nonzero(nav[1:] != nav[:-1]) > 1:
        # a damaged MODE bit 0 does not change the block period: majority of 5
        pad = np.concatenate([nav[:1], nav[:1], nav, nav[-1:], nav[-1:]]).astype(np.int64)
        votes = pad[:-4] + pad[1:-3] + pad[2:-2] + pad[3:-1] + pad[4:]
        nav = votes >= 3
    period = np.where(nav, units.SLOW_BLOCK_NAV_S, units.SLOW_BLOCK_ALIGN_S)
    mt = np.asarray(slow["mtime"], dtype=float)
    if not with_tod:
        return period, mt, None, nav
    tc1 = np.asarray(slow["tc1"], dtype=np.int64)
    tc2 = np.asarray(slow["tc2"], dtype=np.int64)
    hh = tc1 // 100
    mm = tc1 - 100 * hh
    tod = (hh * 3600 + mm * 60) + tc2 * 0.01
    valid = (hh < 24) & (mm < 60) & (tc2 < 6000)
    if not valid.all():
        tod[~valid] = np.nan
    return period, mt, tod, nav


def _wrap_day(x):
    """Seconds wrapped into [-half a day, half a day] (``round``, not a float modulo)."""
    return x - _DAY_S * np.round(x / _DAY_S)


def _congruent(q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``q`` (a time step in blocks, float) equals the block step ``s`` modulo 2^16."""
    d = q - s
    return np.abs(d - _WRAP * np.round(d / _WRAP)) < BLOCK_TIME_TOLERANCE


def _block_support(slow: dict):
    """For each row: how many of its :data:`BLOCK_NEIGHBOURS` neighbours on each side
    (same mode) agree with its BLOCK word, judged by MTIME or the time code (block step
    = time step / block period, modulo 2^16), and how many neighbours were comparable."""
    blk = np.asarray(slow["block"], dtype=np.int64)
    n = blk.size
    period, mt, tod, nav = _time_words(slow)
    support = np.zeros(n, dtype=np.int64)
    pairs = []
    for o in range(1, min(BLOCK_NEIGHBOURS, n - 1) + 1):
        i = np.arange(n - o)
        j = i + o
        same = nav[i] == nav[j]
        s_ = (blk[j] - blk[i]) % _WRAP
        p = period[i]
        dtod = _wrap_day(tod[j] - tod[i])    # across midnight
        with np.errstate(invalid="ignore"):
            agree = same & (_congruent((mt[j] - mt[i]) / p, s_) | _congruent(dtod / p, s_))
        support[:n - o] += agree
        support[o:] += agree
        pairs.append((o, same))
    return support, pairs


def _all_adjacent_agree(slow: dict) -> bool:
    """Every row's BLOCK is one more than the row before and MTIME (same mode) or the
    time code advanced by one block period: a clean stretch, all pairs agree."""
    blk = np.asarray(slow["block"], dtype=np.int64)
    if not np.all((blk[1:] - blk[:-1]) % _WRAP == 1):
        return False
    period, mt, _, nav = _time_words(slow, with_tod=False)
    same = nav[1:] == nav[:-1]
    with np.errstate(invalid="ignore"):
        ok = (np.abs((mt[1:] - mt[:-1]) / period[:-1] - 1) < BLOCK_TIME_TOLERANCE) & same
    return bool(np.all(ok | ~same))


def _block_inconsistent(slow: dict, bad: np.ndarray) -> np.ndarray:
    """Rows whose BLOCK word disagrees with their neighbours.

    A row is judged against up to :data:`BLOCK_NEIGHBOURS` rows on each side: a pair
    agrees when the block step equals the time step (MTIME, or the time code, across
    midnight) over the block period, modulo 2^16, so lost records between them do not
    matter.  A row is inconsistent when fewer than half of its comparable neighbours
    that are themselves supported by others agree with it (at least two such
    neighbours; a majority, so two damaged rows that agree with each other do not
    save each other, and a good row between damaged ones stays; a row whose MTIME and
    time code are both damaged is rejected too: two words against one).  Rows with no
    comparable neighbour fall back to the
    simple rule: the two neighbours exactly 2 apart and this block not between them.
    """
    blk = np.asarray(slow["block"], dtype=np.int64)
    n = blk.size
    out = np.zeros(n, dtype=bool)
    if n < 3:
        return out
    if _all_adjacent_agree(slow):       # the common case: nothing to judge
        return out
    support, pairs = _block_support(slow)
    ok = support > 0
    comp_good = np.zeros(n, dtype=np.int64)
    for o, same in pairs:
        comp_good[:n - o] += same & ok[o:]
        comp_good[o:] += same & ok[:n - o]
    out = (2 * support < comp_good) & (comp_good >= 2)
    # no time evidence at all: the neighbours-exactly-2-apart rule
    lone = np.zeros(n, dtype=bool)
    prev_next = (blk[2:] - blk[:-2]) % _WRAP == 2
    lone[1:-1] = prev_next & ((blk[1:-1] - blk[:-2]) % _WRAP != 1)
    out |= lone & (comp_good == 0) & (support == 0)
    return out


def _block_steps(slow: dict) -> np.ndarray:
    """Block step from each row to the next (``n - 1`` values, >= 0).

    The BLOCK words give the step modulo 2^16; a whole 2^16 is added or taken away
    only when the time code says so (and MTIME, when comparable, does not contradict
    it): two equal BLOCK words, or a step backwards, are never read as 65 535 lost
    blocks.  Where MTIME and the time code agree with each other on the step but the
    BLOCK words do not, the times count it.  A step that stays below 1 (a repeated
    or out-of-order record) is 0.
    """
    blk = np.asarray(slow["block"], dtype=np.int64)
    if blk.size < 2:
        return np.zeros(0, dtype=np.int64)
    s_ = (blk[1:] - blk[:-1]) % _WRAP
    if np.all(s_ == 1):
        return s_
    period, mt, tod, nav = _time_words(slow)
    same = nav[1:] == nav[:-1]
    p = period[:-1]
    dtod = _wrap_day(tod[1:] - tod[:-1])
    with np.errstate(invalid="ignore"):
        k_tc = np.round((dtod / p - s_) / _WRAP)
        k_mt = np.round(((mt[1:] - mt[:-1]) / p - s_) / _WRAP)
    tc_ok = same & np.isfinite(k_tc)
    mt_ok = same & np.isfinite(k_mt)
    k = np.where(tc_ok & (~mt_ok | (k_mt == k_tc)), np.nan_to_num(k_tc), 0).astype(np.int64)
    step = s_ + _WRAP * k
    step[~tc_ok & (s_ >= _WRAP // 2)] = 0      # backwards, and no time code to say otherwise
    # MTIME and the time code agree with each other and not with the BLOCK words (a
    # damaged BLOCK that the neighbour rule could not judge): the times count the blocks
    with np.errstate(invalid="ignore"):
        q_mt = (mt[1:] - mt[:-1]) / p
        q_tc = dtod / p
        times = same & (np.abs(q_mt - q_tc) < BLOCK_TIME_TOLERANCE) & (np.abs(q_mt - step) >= BLOCK_TIME_TOLERANCE)
    step = np.where(times, np.round(np.nan_to_num(q_mt)), step).astype(np.int64)
    return np.maximum(step, 0)


def _time_of_day(slow: dict, gap: np.ndarray, anchor: tuple | None = None):
    """Time of day (s) continuous across midnight, robust to damaged neighbours.

    Each row's expected time is a reference plus the block periods counted from the
    first row (``gap`` + 1 blocks per step); its time code is put on the day nearest
    to that.  The reference is the median, over rows with a readable time code, of
    (time code - counted time) taken modulo a day around one of them (the rows whose
    time code is right all give the same value), or ``anchor`` = (expected time,
    block period) of the row before (the previous piece).  Returns (tod_s, anchor for
    the next piece).
    """
    period, _, tod, _ = _time_words(slow)
    n = tod.size
    if n == 0:
        return np.zeros(0), anchor
    steps = np.asarray(gap, dtype=np.int64) + 1.0
    if anchor is None:
        steps[0] = 0.0
    prev_period = np.empty(n)
    prev_period[0] = anchor[1] if anchor else period[0]
    prev_period[1:] = period[:-1]
    counted = np.cumsum(steps * prev_period)
    valid = np.isfinite(tod)
    if anchor is not None:
        c = float(anchor[0])
    elif valid.any():
        r = tod[valid] - counted[valid]
        d = _wrap_day(r - r[0])
        lo, hi = d.min(), d.max()
        c = float((r[0] + (0.5 * (lo + hi) if hi - lo < 1.0 else np.median(d))) % _DAY_S)
    else:
        return np.full(n, np.nan), None
    ref = c + counted
    with np.errstate(invalid="ignore"):
        out = tod + _DAY_S * np.round((ref - tod) / _DAY_S)   # NaN stays NaN
    return out, (float(ref[-1]), float(period[-1]))


def _block_gaps(slow: dict) -> np.ndarray:
    """Blocks missing before each row (0 for the first), from :func:`_block_steps`."""
    gap = np.zeros(np.asarray(slow["block"]).size, dtype=np.int64)
    if gap.size > 1:
        gap[1:] = np.maximum(_block_steps(slow) - 1, 0)
    return gap


def _flagged_inconsistent(slow: dict, bad: np.ndarray) -> np.ndarray:
    """Drive-flagged rows whose navigation values disagree with their unflagged
    neighbours (:data:`FLAGGED_TOLERANCES`); none when there are no two unflagged rows."""
    n = bad.size
    out = np.zeros(n, dtype=bool)
    good = np.flatnonzero(~bad)
    flagged = np.flatnonzero(bad)
    if flagged.size == 0 or good.size < 2:
        return out
    pos = np.concatenate([[0], np.cumsum(np.maximum(_block_steps(slow), 1))]).astype(float)
    pg = pos[good]
    k = np.clip(np.searchsorted(pg, pos[flagged]), 1, pg.size - 1)
    span = np.abs(pg[k] - pg[k - 1])
    for name, (tol, per_block, period) in FLAGGED_TOLERANCES.items():
        if name not in slow:
            continue
        y = np.asarray(slow[name], dtype=float)
        yg = y[good]
        if period:
            yg = np.unwrap(yg, period=period)
        want = np.interp(pos[flagged], pg, yg)
        d = y[flagged] - want
        if period:
            d = (d + period / 2) % period - period / 2
        out[flagged] |= ~(np.abs(d) <= tol + per_block * span + np.abs(yg[k] - yg[k - 1]))
    return out


_TAIL_KEYS = ("block", "mode", "tc1", "tc2", "mtime")


def _same_header(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(np.asarray(a[k]), np.asarray(b[k])) for k in a)


def _continues(prev: tuple | None, header, slow: dict) -> int:
    """Index of the previous run when this run continues it (same flight: header
    identical or absent; BLOCK goes on by 1..4096 and the time code, or MTIME in the
    same mode, by as many block periods), else -1."""
    if prev is None:
        return -1
    pidx, phdr, ptail = prev
    if ptail is None or ptail["block"].size == 0 or slow["block"].size == 0:
        return -1
    if header is not None and (phdr is None or not _same_header(header, phdr)):
        return -1
    two = {k: np.concatenate([np.asarray(ptail[k])[-1:], np.asarray(slow[k])[:1]]) for k in _TAIL_KEYS}
    step = int((two["block"][1] - two["block"][0]) % _WRAP)
    if not 1 <= step <= 4096:
        return -1
    period, mt, tod, nav = _time_words(two)
    dtod = (tod[1] - tod[0] + _DAY_S / 2) % _DAY_S - _DAY_S / 2
    if np.isfinite(dtod):
        lo, hi = step * units.SLOW_BLOCK_NAV_S - 2.0, step * units.SLOW_BLOCK_ALIGN_S + 2.0
        return pidx if lo <= dtod <= hi else -1
    if nav[0] == nav[1] and abs((mt[1] - mt[0]) / period[0] - step) < BLOCK_TIME_TOLERANCE:
        return pidx
    return -1


def _finish_run(b: _RunBuilder, tab: "_Table", final: bool = True) -> Run:
    """The decoded rows of a run so far (all of it when ``final``) as a :class:`Run`;
    the builder keeps the last rows' time words as context for the next piece."""
    _decode_batch(b, tab)
    parts = b.parts
    b.parts = []
    keys = SLOW.keys()
    if parts:
        if len(parts) == 1:
            slow = {k: parts[0]["values"][k] for k in keys}
            cat = lambda name: parts[0][name]  # noqa: E731
        else:
            slow = {k: np.concatenate([p["values"][k] for p in parts]) for k in keys}
            cat = lambda name: np.concatenate([p[name] for p in parts])  # noqa: E731
        rec, wr, br, bad, mark, frames = (cat(x) for x in ("rec", "wr", "br", "bad", "mark", "frames"))
    else:
        empty = SLOW.decode_data(np.zeros((0, SLOW.data_words), dtype=np.uint16))[0]
        slow = empty
        rec = np.zeros(0, dtype=np.int64)
        wr = br = frames = rec
        bad = mark = np.zeros(0, dtype=bool)
    # block counter: reject a block that disagrees with two neighbours that agree;
    # then a drive-flagged record whose navigation values disagree with its neighbours
    # (random byte errors that the bit-repair words cannot see)
    tail = b.tail if b.tail is not None and b.tail["block"].size else None
    for check, why in ((_block_inconsistent, R_BLOCK), (_flagged_inconsistent, R_BAD_CONTENT)):
        if check is _block_inconsistent and tail is not None:   # the previous piece's rows as context
            m = tail["block"].size
            drop = check({k: np.concatenate([tail[k], slow[k]]) for k in _TAIL_KEYS}, None)[m:]
        else:
            drop = check(slow, bad)
        if drop.any():
            keep = ~drop
            tab.set("reason", rec[drop], why)
            tab.set("status", rec[drop], REJECTED)
            newrow = np.cumsum(keep) - 1
            slow = {k: v[keep] for k, v in slow.items()}
            rec, wr, br, bad, mark, frames = (x[keep] for x in (rec, wr, br, bad, mark, frames))
            for p in parts:
                for fp in p["fast"]:
                    fk = keep[fp["row"]]
                    fp["row"] = newrow[fp["row"][fk]]
                    fp["frame"] = fp["frame"][fk]
                    fp["t"] = fp["t"][fk]
                    fp["words"] = {nm: w[fk] for nm, w in fp["words"].items()}
    if tail is not None and slow["block"].size:
        gap = _block_gaps({k: np.concatenate([tail[k][-1:], slow[k]]) for k in _TAIL_KEYS})[1:]
    else:
        gap = _block_gaps(slow)
    row_base = b.rows_done
    if row_base == 0 and slow["block"].size:
        b.continues = _continues(b.prev, b.header, slow)
    ctx = {k: (np.concatenate([tail[k], slow[k]]) if tail is not None else slow[k])[-BLOCK_NEIGHBOURS:]
           for k in _TAIL_KEYS}
    b.tail = {k: np.array(v) for k, v in ctx.items()}
    tod_s, b.tod_anchor = _time_of_day(slow, gap, b.tod_anchor if tail is not None else None)
    b.rows_done += slow["block"].size
    rows = Rows(offset=tab.offsets(rec), record=rec, words_repaired=wr, bits_repaired=br,
                bad_record=bad, mark_before=mark, fast_frames=frames, block_gap=gap, tod_s=tod_s)
    # fast data, in tape order
    fps = [fp for p in parts for fp in p["fast"]]
    if fps:
        row = np.concatenate([fp["row"] for fp in fps])
        frame = np.concatenate([fp["frame"] for fp in fps])
        t = np.concatenate([fp["t"] for fp in fps])
        key = row * (units.FRAMES_PER_BLOCK + 1) + frame
        order = np.argsort(key, kind="stable") if np.any(np.diff(key) < 0) else None
        names = []
        for fp in fps:
            names += [nm for nm in fp["words"] if nm not in names]
        raw, present = {}, {}
        sizes = [fp["row"].size for fp in fps]
        starts = np.concatenate([[0], np.cumsum(sizes)])
        for nm in names:
            if len(fps) == 1:
                r, pmask = fps[0]["words"][nm], np.ones(row.size, dtype=bool)
            else:
                r = np.zeros(row.size, dtype=np.uint16)
                pmask = np.zeros(row.size, dtype=bool)
                for fp, s0, s1 in zip(fps, starts[:-1], starts[1:]):
                    if nm in fp["words"]:
                        r[s0:s1] = fp["words"][nm]
                        pmask[s0:s1] = True
            raw[nm] = r if order is None else r[order]
            present[nm] = pmask if order is None else pmask[order]
        if order is not None:
            row, frame, t = row[order], frame[order], t[order]
        fast = FastData(row=row, frame=frame, mtime_s=t, raw=raw, present=present)
    else:
        fast = FastData(row=np.zeros(0, np.int64), frame=np.zeros(0, np.int64), mtime_s=np.zeros(0))
    # observer marks: (offset, row of the next used record, or -1); marks whose next
    # record is not yet read stay with the builder (read_tape_chunks)
    last_rec = max([int(p["rec"][-1]) for p in parts if p["rec"].size]
                   + [int(p["rejected"][0][-1]) for p in parts if p["rejected"][0].size], default=-1)
    done = [m for m in b.marks if final or (m[1] is not None and m[1] <= last_rec)]
    b.marks = [] if final else [m for m in b.marks if not (m[1] is not None and m[1] <= last_rec)]
    marks = np.array([(moff, -1 if mrec is None else mrec) for moff, mrec in done],
                     dtype=np.int64).reshape(-1, 2)
    if len(marks):
        pos = np.clip(np.searchsorted(rec, marks[:, 1]), 0, max(rec.size - 1, 0))
        hit = (rec.size > 0) & (marks[:, 1] >= 0)
        hit = hit & (rec[pos] == marks[:, 1]) if rec.size else hit
        marks[:, 1] = np.where(hit, row_base + pos, -1)
    # statuses of this run's data records
    for p in parts:
        ri, rs, rw, rb = p["rejected"]
        tab.set("status", ri, REJECTED)
        tab.set("reason", ri, rs)
        tab.set("words_repaired", ri, rw)
        tab.set("bits_repaired", ri, rb)
    tab.set("status", rec, np.where(br > 0, REPAIRED, USED).astype(object))
    tab.set("words_repaired", rec, wr)
    tab.set("bits_repaired", rec, br)
    tab.set("row", rec, row_base + np.arange(rec.size))
    tab.set("reason", rec[bad], "drive error flag, content clean")
    return Run(index=b.index, header=b.header, header_offset=b.header_offset,
               header_status=b.header_status, header_reason=b.header_reason, slow=slow,
               rows=rows, fast=fast, marks=marks, notes=list(b.notes), header_problems=b.header_problems,
               continues=b.continues, first_row=row_base, past_logical_end=b.past_end)


class _Table:
    """The record table under construction: one tuple per item, vectorised updates."""

    FIELDS = ("offset", "kind", "length", "bad", "status", "reason", "run", "note")

    def __init__(self):
        self.rows: list[tuple] = []         # single items since the last block
        self.chunks: list = []              # finished lists of rows, and blocks
        self.n = 0
        self.updates: list[tuple[str, np.ndarray, object]] = []
        self._offsets: np.ndarray | None = None

    def add(self, item: Item, status: str, reason: str = "", run: int = -1, note: str = "") -> int:
        self.rows.append((item.offset, item.kind, item.length, bool(item.bad), status, reason, run,
                          note or item.note))
        self.n += 1
        self._offsets = None
        return self.n - 1

    def add_block(self, blk: Block, run: int) -> int:
        """All records of a block, status 'rejected' until decoded; returns the first index."""
        if self.rows:
            self.chunks.append(self.rows)
            self.rows = []
        self.chunks.append((blk.offset, blk.count, blk.length, blk.stride, run))
        self.n += blk.count
        self._offsets = None
        return self.n - blk.count

    def add_marks(self, mr: MarkRun, reason: str, run: int) -> int:
        """A run of tape marks (status 'mark'); returns the first index."""
        if self.rows:
            self.chunks.append(self.rows)
            self.rows = []
        self.chunks.append((mr.offset, mr.count, 0, 4, run, "mark", MARK, reason))
        self.n += mr.count
        self._offsets = None
        return self.n - mr.count

    def relabel(self, idx: int, reason: str):
        self.updates.append(("reason", np.array([idx]), reason))

    def set(self, name: str, idx, values):
        idx = np.asarray(idx, dtype=np.int64)
        if idx.size:
            self.updates.append((name, idx, values))

    def _columns(self) -> dict:
        parts = self.chunks + ([self.rows] if self.rows else [])
        cols = {k: [] for k in self.FIELDS}
        for ch in parts:
            if isinstance(ch, list):
                for k, v in zip(self.FIELDS, zip(*ch)):
                    cols[k].append(np.asarray(v, dtype=object if k in ("kind", "status", "reason", "note")
                                              else None))
            else:
                off, count, length, stride, run = ch[:5]
                kind, status, reason = ch[5:] if len(ch) > 5 else ("record", REJECTED, "")
                cols["offset"].append(off + stride * np.arange(count, dtype=np.int64))
                cols["kind"].append(np.full(count, kind, dtype=object))
                cols["length"].append(np.full(count, length, dtype=np.int64))
                cols["bad"].append(np.zeros(count, dtype=bool))
                cols["status"].append(np.full(count, status, dtype=object))
                cols["reason"].append(np.full(count, reason, dtype=object))
                cols["run"].append(np.full(count, run, dtype=np.int64))
                cols["note"].append(np.full(count, "", dtype=object))
        dtypes = {"offset": np.int64, "length": np.int64, "bad": bool, "run": np.int64}
        return {k: (np.concatenate(v).astype(dtypes.get(k, object)) if v
                    else np.zeros(0, dtype=dtypes.get(k, object))) for k, v in cols.items()}

    def offsets(self, idx) -> np.ndarray:
        if self._offsets is None:
            parts = self.chunks + ([self.rows] if self.rows else [])
            offs = [np.array([r[0] for r in ch], dtype=np.int64) if isinstance(ch, list)
                    else ch[0] + ch[3] * np.arange(ch[1], dtype=np.int64) for ch in parts]
            self._offsets = np.concatenate(offs) if offs else np.zeros(0, dtype=np.int64)
        return self._offsets[np.asarray(idx, dtype=np.int64)]

    def finish(self) -> RecordTable:
        c = self._columns()
        n = self.n
        out = dict(c, row=np.full(n, -1, dtype=np.int64), words_repaired=np.zeros(n, dtype=np.int64),
                   bits_repaired=np.zeros(n, dtype=np.int64))
        for name, idx, values in self.updates:
            out[name][idx] = values
        return RecordTable(**out)


def _looks_like_header(data) -> bool:
    if data is None or len(data) != 2 * HEADER_WORDS:
        return False
    w = np.bitwise_not(np.frombuffer(bytes(data[:6]), dtype=">u2").astype(np.uint16))
    keep = np.uint16(~UNRELIABLE_MASK & 0xFFFF)
    global _MAGIC_WORDS
    if _MAGIC_WORDS is None:
        _MAGIC_WORDS = np.frombuffer(b"TETRAD", dtype=">u2").astype(np.uint16) & keep
    return bool(np.all((w & keep) == _MAGIC_WORDS))


def _looks_like_data(data) -> bool:
    if data is None or len(data) < 2 * SLOW_WORDS:
        return False
    w = (~int.from_bytes(bytes(data[:2]), "big")) & 0xFFFF
    return (w & ~UNRELIABLE_MASK) == _SYNC_MASKED


R_PAST_MARK = "tape mark past the logical end"
R_PAST_RUN = "no header: data past the logical end of tape"


class _Walk:
    """One pass over the items of a tape: statuses into ``tab``, runs (or pieces of
    runs, every ``chunk_rows`` decoded records) out of :meth:`pieces`."""

    def __init__(self, source, chunk_bytes, batch_records, past_logical_end, chunk_rows):
        self.items = iter_blocks(source, chunk_bytes=chunk_bytes)
        self.name = source if isinstance(source, str) else getattr(source, "name", "<bytes>")
        self.batch = int(batch_records)
        self.past = bool(past_logical_end)
        self.chunk_rows = chunk_rows
        self.tab = _Table()
        self.logical_end = False
        self.logical_end_offset = -1
        self.eom = False
        self.size = 0
        self.past_records = 0
        self.past_offset = -1
        self.past_marks = 0
        self.source_note = ""
        self.n_runs = 0
        self.run_info: list[dict] = []   # per run: what a Tape needs without the data

    def _summary(self, b: _RunBuilder):
        self.run_info.append(dict(index=b.index, header=b.header, header_offset=b.header_offset,
                                  header_status=b.header_status, header_reason=b.header_reason,
                                  notes=b.notes, header_problems=b.header_problems, continues=b.continues,
                                  rows=b.rows_done, past_logical_end=b.past_end))

    def pieces(self):
        tab = self.tab
        add = tab.add
        cur: _RunBuilder | None = None
        after_end = False           # past the logical end, not reading on
        in_past = False             # past the logical end, reading on
        mark_run = False            # inside the marks that make up the logical end
        last_mark = -1              # table index of the previous item if it was a tape mark
        expect_header_mark = False
        pending_marks: list = []    # observer marks waiting for their next data record
        lookahead: list = []
        it = iter(self.items)
        batch = self.batch
        chunk_rows = self.chunk_rows
        last_tail = None            # (index, header, tail) of the last finished run

        def nxt():
            if lookahead:
                return lookahead.pop(0)
            return next(it, None)

        def new_run(header, offset, status, reason):
            nonlocal cur, last_tail
            done = None
            if cur is not None:
                done = _finish_run(cur, tab)
                self._summary(cur)
                last_tail = (cur.index, cur.header, cur.tail)
            cur = _RunBuilder(self.n_runs, header, offset, status, reason)
            cur.prev = last_tail
            cur.past_end = in_past
            self.n_runs += 1
            return done

        def count_past(item):
            if item.kind == "record" and item.length >= slow_bytes:
                self.past_records += 1
                if self.past_offset < 0:
                    self.past_offset = item.offset

        slow_bytes, header_bytes = 2 * SLOW_WORDS, 2 * HEADER_WORDS
        last_mark_offset = -1
        while True:
            item = lookahead.pop(0) if lookahead else next(it, None)
            if item is None:
                break
            if isinstance(item, MarkRun):   # a long run of tape marks
                if after_end or mark_run:
                    self.past_marks += item.count
                    tab.add_marks(item, R_AFTER_END if after_end else R_PAST_MARK,
                                  cur.index if cur is not None and not after_end else -1)
                else:     # the first three one by one (header mark, end pair), the rest in bulk
                    head = [Item("mark", item.offset + 4 * j) for j in range(min(3, item.count))]
                    rest = [MarkRun(item.offset + 12, item.count - 3)] if item.count > 3 else []
                    lookahead[:0] = head + rest
                continue
            if isinstance(item, Block):   # equal plain records in bulk: the common case
                if cur is not None and not after_end and item.length >= slow_bytes and item.length != header_bytes \
                        and not (in_past and mark_run):
                    if in_past:
                        self.past_records += item.count
                        if self.past_offset < 0:
                            self.past_offset = item.offset
                    idx = tab.add_block(item, cur.index)
                    cur.p_chunks.append((idx, item.count, item.data, False, bool(pending_marks)))
                    cur.p_count += item.count
                    for pm in pending_marks:
                        pm[1] = idx
                    pending_marks = []
                    last_mark = -1
                    expect_header_mark = False
                    if cur.p_count >= batch:
                        _decode_batch(cur, tab)
                        if chunk_rows and sum(len(p["rec"]) for p in cur.parts) >= chunk_rows:
                            yield _finish_run(cur, tab, final=False)
                else:
                    lookahead[:0] = list(item.items())
                continue
            k = item.kind
            if k == "end":
                self.size = item.offset
                self.source_note = item.note
                add(item, SKIPPED, note=item.note)
                break
            if k == "gap":
                add(item, SKIPPED, "erase gap")
                continue
            if k == "eom":
                self.eom = True
                add(item, SKIPPED, "end of medium")
                continue
            run_i = cur.index if cur is not None else -1
            if after_end:
                if k == "mark":
                    self.past_marks += 1
                else:
                    count_past(item)
                add(item, MARK if k == "mark" else REJECTED, R_AFTER_END)
                continue
            if k == "mark":
                if mark_run:                     # more marks after the logical end's two
                    self.past_marks += 1
                    add(item, MARK, R_PAST_MARK, run_i)
                    continue
                if expect_header_mark:
                    expect_header_mark = False
                    add(item, MARK, "header mark", run_i)
                    continue
                if last_mark >= 0:
                    # two consecutive tape marks: the logical end, unless the tape goes on
                    # with a header or a data block (a record lost between two marks)
                    peek = nxt()
                    skipped = []
                    while peek is not None and peek.kind == "gap":
                        skipped.append(peek)
                        peek = nxt()
                    lookahead[:0] = skipped + ([peek] if peek is not None else [])
                    pdata = (peek.data[0] if isinstance(peek, Block)
                             else peek.data if peek is not None and peek.kind == "record" else None)
                    if pdata is not None and (_looks_like_header(pdata) or _looks_like_data(pdata)):
                        last_mark = add(item, MARK, "observer mark", run_i,
                                        note="second of two consecutive marks; the tape continues")
                        last_mark_offset = item.offset
                        if cur is not None:
                            cur.marks.append([item.offset, None])
                            pending_marks.append(cur.marks[-1])
                        continue
                    tab.relabel(last_mark, "end of tape")   # the first mark of the end pair
                    if cur is not None and cur.marks and cur.marks[-1][0] == last_mark_offset:
                        cur.marks.pop()
                    pending_marks = []
                    add(item, MARK, "end of tape", run_i)
                    if not self.logical_end:
                        self.logical_end_offset = last_mark_offset
                    self.logical_end = True
                    last_mark = -1
                    if self.past:
                        in_past = True
                        mark_run = True
                    else:
                        after_end = True
                    continue
                last_mark = add(item, MARK, "observer mark", run_i)
                last_mark_offset = item.offset
                if cur is not None:
                    cur.marks.append([item.offset, None])
                    pending_marks.append(cur.marks[-1])
                continue
            last_mark = -1
            if in_past:
                count_past(item)
            if k == "error":
                add(item, REJECTED, item.status, run_i)
                continue
            # a record
            data = item.data
            if item.status == "truncated":
                add(item, REJECTED, R_TRUNC, run_i)
                continue
            if item.status == "oversize":
                add(item, REJECTED, R_OVERSIZE, run_i)
                continue
            nb = len(data)
            if nb <= NOISE_MAX_BYTES:
                add(item, REJECTED, R_NOISE, run_i)
                continue
            if nb == 2 * HEADER_WORDS:
                mark_run = False
                hdr, ok, wr, br, problems = _decode_header(data)
                if ok:
                    status = REPAIRED if br else USED
                    done = new_run(hdr, item.offset, status, "")
                    b = cur
                    idx = add(item, status, "drive error flag, content clean" if item.bad else "", b.index,
                              note="; ".join(problems))
                    b.header_problems = problems
                    b.notes += problems
                else:
                    done = new_run(None, item.offset, REJECTED, R_HEADER)
                    b = cur
                    idx = add(item, REJECTED, R_HEADER, b.index)
                    b.notes.append(f"header at byte {item.offset} is undecodable; fast variables unnamed")
                tab.set("words_repaired", [idx], wr)
                tab.set("bits_repaired", [idx], br)
                expect_header_mark = True
                pending_marks = []
                if done is not None:
                    yield done
                continue
            expect_header_mark = False
            if nb < 2 * SLOW_WORDS:
                add(item, REJECTED, R_BAD if item.bad else R_SHORT, run_i)
                continue
            if cur is None or mark_run:
                done = None
                if cur is None:
                    cur = _RunBuilder(0, None, -1, "missing", "no header before the first data record")
                    cur.notes.append("data records before any header")
                    self.n_runs = 1
                else:   # data after the logical end, read on: a run of their own
                    done = new_run(None, -1, "missing", R_PAST_RUN)
                    cur.notes.append(f"data past the logical end of tape (from byte {item.offset})")
                mark_run = False
                if done is not None:
                    yield done
            idx = add(item, REJECTED, "", cur.index,
                      note=item.note or ("trailer mismatch" if item.status == "trailer mismatch" else ""))
            cur.p_chunks.append((idx, 1, np.frombuffer(data, dtype=np.uint8).reshape(1, -1),
                                 bool(item.bad) or item.status == "trailer mismatch", bool(pending_marks)))
            cur.p_count += 1
            for pm in pending_marks:
                pm[1] = idx
            pending_marks = []
            if cur.p_count >= batch:
                _decode_batch(cur, tab)
                if chunk_rows and sum(len(p["rec"]) for p in cur.parts) >= chunk_rows:
                    yield _finish_run(cur, tab, final=False)
        if cur is not None:
            yield _finish_run(cur, tab)
            self._summary(cur)

    def tape(self, runs: list) -> Tape:
        return Tape(name=str(self.name), size=self.size, runs=runs, records=self.tab.finish(),
                    logical_end=self.logical_end, end_of_medium=self.eom,
                    logical_end_offset=self.logical_end_offset, past_end_records=self.past_records,
                    past_end_offset=self.past_offset, past_end_marks=self.past_marks,
                    past_end_read=self.past, source_note=self.source_note)


def read_tape(source, *, chunk_bytes: int = 1 << 20, batch_records: int = 4096,
              past_logical_end: bool = False) -> Tape:
    """Read and decode a tape image.

    Parameters
    ----------
    source : path, bytes-like or seekable binary file object
        A path that is not a regular file (a FIFO, ``/dev/zero``) is read as a stream,
        at most ``simh.STREAM_LIMIT_BYTES`` (``Tape.source_note`` says so).
    chunk_bytes : int
        Read-buffer size (memory stays bounded by this plus ``batch_records`` records,
        plus the decoded tape; :func:`read_tape_chunks` bounds that too).
    batch_records : int
        Data records decoded together.
    past_logical_end : bool
        Read on after the logical end (two tape marks), as tape recovery does: the
        marks after the end pair are labelled ``tape mark past the logical end``, data
        records there form runs of their own (``header_status`` ``missing`` unless a
        header comes first, ``Run.past_logical_end``), and ``Run.continues`` says which
        of them go on with the run before.  Default False: those records are
        ``rejected`` (``after logical end``) and counted in ``Tape.past_end_records``.

    Returns
    -------
    Tape

    Raises
    ------
    TapeFormatError
        Only when ``source`` cannot be opened (directory, missing file, wrong type).
    """
    w = _Walk(source, chunk_bytes, batch_records, past_logical_end, None)
    runs = list(w.pieces())
    return w.tape(runs)


class TapeChunks:
    """Iterator over a tape in pieces of decoded records (:func:`read_tape_chunks`).

    Each piece is a :class:`Run` holding up to about ``records`` rows of one run
    (``piece.index`` the run, ``piece.first_row`` its first row in that run,
    ``piece.rows.block_gap`` continuous across pieces, observer marks resolved to run
    rows); drop each piece after use and memory stays bounded.  After the iteration,
    :attr:`tape` is the :class:`Tape` with the full record table and one data-free
    :class:`Run` per run (header, statuses, continuation; ``len(run)`` is 0 and
    ``run.first_row`` holds the run's row count).
    """

    def __init__(self, walk: _Walk):
        self._walk = walk
        self.tape: Tape | None = None

    def __iter__(self):
        yield from self._walk.pieces()
        w = self._walk
        runs = []
        for info in w.run_info:
            stub = _RunBuilder(info["index"], info["header"], info["header_offset"], info["header_status"],
                               info["header_reason"])
            run = _finish_run(stub, _Table())
            run.notes, run.header_problems = info["notes"], info["header_problems"]
            run.continues, run.first_row, run.past_logical_end = info["continues"], info["rows"], info["past_logical_end"]
            runs.append(run)
        self.tape = w.tape(runs)


def read_tape_chunks(source, *, records: int = 16384, chunk_bytes: int = 1 << 20,
                     past_logical_end: bool = False) -> TapeChunks:
    """Read a tape in pieces of about ``records`` decoded records each (bounded memory).

    The same decoding and statuses as :func:`read_tape`: the block-counter rule of a
    piece sees the last rows of the piece before it, and the gap before a piece's first
    row is counted from the previous piece's last row.  The drive-flag neighbour rule
    sees the rows of the piece only.  Returns a :class:`TapeChunks`: iterate it for
    the pieces, then read its ``tape`` for the record table and run summaries.
    """
    records = max(int(records), 1)
    batch = min(4096, records)
    return TapeChunks(_Walk(source, chunk_bytes, batch, past_logical_end, records))
