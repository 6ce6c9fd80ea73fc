"""The recording computer (CPU No. 2, report Appendix C): what goes onto the tape.

CPU No. 2 is driven by the interrupts of CPU No. 1 (20 Hz in alignment, 40 Hz in
navigation).  At every interrupt it takes CPU1's output words, keeps running sums of
the raw gyro and accelerometer counts, keeps the parity-residual window-sum extrema,
and every 40 interrupts it stores one *slow block* (docs/format.md section 5) followed by the
fast frames of the variables that the fast schedule selects.

This module turns a whole run (numpy over blocks, no loop per block; :class:`RecorderStream`
fed CPU1's frames a stretch at a time, as ``tetrad simulate`` does) into a
:class:`RunRecording`: the header values, one row of slow-block values per record, the
fast words per record and the records that an observer mark precedes; the tape itself
is written by ``tapeformat``'s writer (:func:`RunRecording.run_data`).  Every value is
in the tape specification's units as ``tapeformat.layout`` states them (deg, ft, ft/s, s, counts).

Choices where the tape specification leaves room (docs/recorder.md has the full list):

- Blocks are counted separately in each mode: an alignment block after every 40
  alignment frames, a navigation block after every 40 navigation frames; alignment
  frames left over at the switch to navigation (alignment not a multiple of 2 s) are
  in no block of their own, but their parity sums count towards the first navigation
  block's extrema ("since the previous block").  BLOCK starts at ``RunInfo.block0``.
- A block's time is the time of the last sensor sample of its last frame; MTIME is
  that time minus the start of the current mode (first sample of the mode's first
  frame); the time code is UTC at the block's time (navsim.timecode).
- DME: a reading belongs to the first block whose time is at or after its measurement
  time; DME0..DME2 are the newest three readings by then.  When one reading arrives
  per block it moves DME0 -> DME1 -> DME2 in consecutive blocks; when two arrive in one
  block the older is first seen as DME1 (the report: past and past-past values are
  recorded because two or three stations may be sampled in one second).
- EVENT: an observer mark at time t precedes the first block at or after t; a second
  mark falling into a block that already has one moves to the next block.
- Fast schedule: the entry in force for a navigation block is the last one whose start
  time is at or before the start of the block (its time minus 1 s); frame i of a block
  with decimation D is navigation frame ``40 b + (i + 1) D - 1`` of block b.  In
  alignment no fast data are recorded: FASTDESC = N 0, D 40 and SCHEDIX 0.
- Values that do not fit a 16-bit word (a parity sum after a hard-over failure)
  saturate at the word's limits, as the recorder's fixed-point store would.
- MODE is CPU1's MODE word with bit 13 (DME receiver on) set when a channel plan is
  loaded.
"""

from __future__ import annotations

from dataclasses import dataclass, field, make_dataclass
from typing import Sequence

import numpy as np

from navsim.timecode import time_code_digits
from tapeformat import layout as L
from tapeformat.writer import RunData
from tetradcore.assembly.calibration import Calibration
from tetradcore.units import (
    ACCEL_COUNT_FTPS,
    ALIGN_HZ,
    DEG_PER_HR_RAD_PER_S,
    FRAMES_PER_BLOCK,
    FT_M,
    G0_MPS2,
    NAV_HZ,
    SAMPLE_HZ,
    SUBSAMPLES,
    WORDS_PER_SECOND,
)

# ------------------------------------------------------------------ fast schedule
#: Octal addresses of the eight raw sums (GSUM1..4, ASUM1..4).
RAW_SUM_ADDRESSES: tuple[int, ...] = L.fast_addresses("gsum") + L.fast_addresses("asum")
#: Default end of the raw-sum recording: the first 20 minutes of navigation.
DEFAULT_FAST_END_S = 1200.0
#: Decimation written with N = 0 (no fast data): one empty frame per block.
NO_FAST_D = 40

_S16_MIN, _S16_MAX = -(2**15), 2**15 - 1
#: The MODE word's DME-receiver-on bit.
_DME_ON = int(L.pack_bits(L.MODE_BITS, dme_on=1))
#: Sensor samples per alignment frame (8).
ALIGN_SUBSAMPLES = int(SAMPLE_HZ / ALIGN_HZ)


class RecorderError(ValueError):
    """A run the recorder cannot write (the message says which entry and why)."""


@dataclass(frozen=True)
class ScheduleEntry:
    """One entry of the fast-recording schedule (header SCHED, docs/format.md section 4).

    Attributes
    ----------
    start_s : seconds of navigation from which the entry is in force.
    addresses : octal addresses of the fast variables (``tapeformat.FAST_VARS``).
    decimation : D, frames recorded every D navigation interrupts (40 / D per second).
    """

    start_s: float
    addresses: tuple[int, ...] = ()
    decimation: int = 1

    @property
    def n(self) -> int:
        return len(self.addresses)

    @property
    def words_per_second(self) -> float:
        """Words the recorder sends per second of navigation: 64 + 40 N / D."""
        return L.SLOW_WORDS + FRAMES_PER_BLOCK * self.n / self.decimation

    @property
    def fastdesc(self) -> int:
        return L.fastdesc_word(self.n, self.decimation)


DEFAULT_SCHEDULE: tuple[ScheduleEntry, ...] = (
    ScheduleEntry(0.0, RAW_SUM_ADDRESSES, 1),
    ScheduleEntry(DEFAULT_FAST_END_S, (), NO_FAST_D),
)


def check_schedule(entries: Sequence[ScheduleEntry]) -> tuple[ScheduleEntry, ...]:
    """Validate a fast schedule, including the 16-words-per-interrupt budget.

    Raises
    ------
    RecorderError
        One line naming the entry and the problem, e.g. a schedule whose records need
        more than 640 words a second (``64 + 40 N / D > 640``).
    """
    entries = tuple(entries)
    if len(entries) > L.N_SCHED:
        raise RecorderError(f"fast schedule has {len(entries)} entries; the header holds at most {L.N_SCHED}")
    prev = None
    for i, e in enumerate(entries):
        where = f"fast schedule entry {i} (from {e.start_s:g} s)"
        if e.decimation not in L.DECIMATIONS:
            raise RecorderError(f"{where}: decimation {e.decimation} is not one of {', '.join(map(str, L.DECIMATIONS))}")
        if e.n > L.MAX_FAST_N:
            raise RecorderError(f"{where}: {e.n} fast variables; at most {L.MAX_FAST_N} per frame")
        for a in e.addresses:
            if int(a) not in L.FAST_BY_ADDRESS:
                raise RecorderError(f"{where}: unknown fast-variable address {int(a):o} (octal)")
        if len(set(e.addresses)) != e.n:
            raise RecorderError(f"{where}: a fast variable is listed twice")
        if not (0.0 <= e.start_s <= 65535.0) or e.start_s != int(e.start_s):
            raise RecorderError(f"{where}: start must be whole seconds of navigation, 0-65535")
        if i == 0 and e.start_s != 0.0:
            raise RecorderError(f"{where}: the first entry must start at 0 s of navigation")
        if prev is not None and e.start_s <= prev:
            raise RecorderError(f"{where}: start times must increase")
        prev = e.start_s
        need = e.words_per_second
        if need > WORDS_PER_SECOND:
            raise RecorderError(
                f"{where}: {e.n} fast variables at decimation {e.decimation} need "
                f"64 + 40*{e.n}/{e.decimation} = {need:g} words per record, over the recorder's budget of "
                f"{WORDS_PER_SECOND} (16 words per 25-ms interrupt)")
    return entries


# ------------------------------------------------------------------- run description
@dataclass
class RunInfo:
    """What the header of one run says (besides what CPU1 produced).

    Attributes
    ----------
    flight : flight identifier (16 characters at most).
    date : YYYYMMDD as an integer.
    aircraft : ``UH-1H``, ``LAB``, ...
    run : run number on the tape, from 1.
    lat0_rad, lon0_rad, alt0_m : initial position entered for alignment.
    dme_codes : frequency codes of the six preselected channels (0 unused).
    schedule : fast schedule entries.
    calibration : the calibration the navigator uses (header GBIAS ... AWEIGHT).
    failure : ``(failsel, failmag_raw, failt_s)`` of the simulated failure or None;
        see :func:`failure_words`.
    block0 : BLOCK of the run's first slow block.
    accel_parity_scale : recording unit of the accelerometer parity words, per count.
    """

    flight: str
    date: int
    aircraft: str
    run: int
    lat0_rad: float
    lon0_rad: float
    alt0_m: float
    dme_codes: Sequence[int] = (0, 0, 0, 0, 0, 0)
    schedule: Sequence[ScheduleEntry] = DEFAULT_SCHEDULE
    calibration: Calibration = field(default_factory=Calibration)
    failure: tuple | None = None
    block0: int = 1
    #: recorded accelerometer parity words (APAR, APMAX, APMIN) in counts of a unit this
    #: many times finer than the accelerometer count: 10 on 1977 tapes (navsim.readout)
    accel_parity_scale: float = 1.0


_FAIL_TYPE_CODE = {name: code for code, name in L.FAIL_TYPES.items()}


def failure_words(kind: str, sensor: str, index: int, magnitude_icd: float, onset_s: float) -> tuple[int, int, float]:
    """FAILSEL, raw FAILMAG and FAILT of a simulated failure (docs/format.md section 4).

    Parameters
    ----------
    kind : ``bias``, ``scale``, ``open`` or ``hardover``.
    sensor : ``gyro`` or ``accel``.
    index : sensor 1-4.
    magnitude_icd : the magnitude in the tape specification's unit for the kind: deg/hr (gyro bias),
        ft/s^2 (accelerometer bias), dimensionless (scale), counts per frame
        (hard-over), ignored for open.
    onset_s : onset, seconds of navigation.
    """
    if kind not in _FAIL_TYPE_CODE or kind == "none":
        raise RecorderError(f"simulated failure: unknown kind {kind!r}")
    if sensor not in ("gyro", "accel") or not 1 <= int(index) <= 4:
        raise RecorderError(f"simulated failure: sensor must be gyro or accel 1-4, got {sensor} {index}")
    sel = L.pack_bits(L.FAILSEL_BITS, type=_FAIL_TYPE_CODE[kind], **{sensor: int(index)})
    lsb, _ = L.FAILMAG_LSB[(kind, sensor)]
    mag = 0 if kind == "open" else int(np.rint(magnitude_icd / lsb))
    if not -(2**31) <= mag < 2**31:
        raise RecorderError(f"simulated failure: magnitude {magnitude_icd:g} does not fit FAILMAG")
    return int(sel), mag, float(onset_s)


def failure_from_sim(failure) -> tuple[int, int, float] | None:
    """Header failure words of a ``tetradcore.assembly.redundancy.SimFailure`` (SI magnitude), or None.

    The magnitude is converted to the tape specification's unit: gyro bias rad/s -> deg/hr,
    accelerometer bias m/s^2 -> ft/s^2; scale and hard-over as they are.  An onset
    before navigation (negative) is written as 0.
    """
    if failure is None:
        return None
    mag = float(getattr(failure, "magnitude", 0.0))
    if failure.kind == "bias":
        mag = mag / DEG_PER_HR_RAD_PER_S if failure.sensor == "gyro" else mag / FT_M
    # FAILT is unsigned: a failure present from alignment is written with onset 0
    return failure_words(failure.kind, failure.sensor, int(failure.index), mag, max(float(failure.onset_s), 0.0))


# ------------------------------------------------------------------- gyro status
#: The eight status words of a gyro (GSTAT, slow words 48-55), as this simulation
#: defines them (the report found the real ones never meaningful):
GSTAT_WORDS: tuple[tuple[str, str], ...] = (
    ("flags", "bit 0 laser discharge on, bit 1 path-length control locked, bit 2 dither on, "
              "bit 3 intensity in range, bit 4 temperature stabilised (> 35 C); bits 8-11 PLC mode number"),
    ("plc_cv", "path-length-control piezo drive voltage, LSB 0.01 V"),
    ("int_a_mv", "laser intensity monitor A, LSB 1 mV"),
    ("int_b_mv", "laser intensity monitor B, LSB 1 mV"),
    ("dither_arcsec", "body-dither amplitude, LSB 1 arcsec peak"),
    ("current_ua", "discharge current (sum of both legs), LSB 1 uA"),
    ("temp_cc", "gyro block temperature, LSB 0.01 C"),
    ("hops", "path-length-control mode hops (resets) since power-up"),
)


def gyro_status(t_since_power_s: np.ndarray, gyro: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Eight status words (see :data:`GSTAT_WORDS`) of gyro ``gyro`` (1-4) at each time.

    A warm-up of the block temperature (25 C towards 55 C, time constant 15 min)
    drives the path-length-control voltage (+0.4 V/C, reset by 10 V, one mode hop,
    when it leaves 20-100 V); intensity, dither and current are nominal per gyro plus
    small noise.  All draws come from ``rng`` in a fixed order.
    """
    t = np.asarray(t_since_power_s, float)
    g = np.asarray(gyro, np.int64) - 1
    n = t.size
    # per-gyro constants, then per-reading noise
    plc0 = rng.uniform(40.0, 60.0, 4)
    temp0 = rng.normal(0.0, 0.5, 4)
    int0 = rng.normal(2000.0, 60.0, (4, 2))
    dith0 = rng.normal(420.0, 8.0, 4)
    cur0 = rng.normal(1300.0, 20.0, 4)
    noise = rng.normal(0.0, 1.0, (n, 5))
    temp_c = 25.0 + 30.0 * (1.0 - np.exp(-np.maximum(t, 0.0) / 900.0)) + temp0[g] + 0.02 * noise[:, 0]
    plc_v = plc0[g] + 0.4 * (temp_c - 25.0)
    hops = np.floor(np.maximum(plc_v - 100.0, 0.0) / 10.0 + 0.999999).astype(np.int64)
    plc_v = plc_v - 10.0 * hops + 0.02 * noise[:, 1]
    flags = (1 | 2 | 4 | 8) | np.where(temp_c > 35.0, 16, 0) | (((hops + 1) % 16) << 8)
    out = np.empty((n, 8), np.int64)
    out[:, 0] = flags
    out[:, 1] = np.rint(plc_v * 100.0)
    out[:, 2] = np.rint(int0[g, 0] + 3.0 * noise[:, 2])
    out[:, 3] = np.rint(int0[g, 1] + 3.0 * noise[:, 3])
    out[:, 4] = np.rint(dith0[g] + 1.0 * noise[:, 4])
    out[:, 5] = np.rint(cur0[g])
    out[:, 6] = np.rint(temp_c * 100.0)
    out[:, 7] = hops
    return np.clip(out, 0, 2**16 - 1)


# ------------------------------------------------------------------- recording
@dataclass
class RunRecording:
    """One run as the recorder formats it.

    Attributes
    ----------
    header : header values (``tapeformat.HEADER`` keys, tape specification units).
    slow : slow-block values, one row per record (``tapeformat.SLOW`` keys).
    fast : (n, L) uint16 fast words of each record, frame-major, padded on the right
        (record k uses its first F*N words; ``tapeformat.writer.RunData.fast``).
    marks : indices of the records an observer mark precedes.
    t_block_s : navigation time of each block.
    frame : CPU1 frame index of each block's last frame.
    schedix : schedule entry of each record (-1 in alignment).
    """

    header: dict
    slow: dict
    fast: list
    marks: list
    t_block_s: np.ndarray
    frame: np.ndarray
    schedix: np.ndarray

    @property
    def n_records(self) -> int:
        return int(self.t_block_s.size)

    def words_total(self) -> int:
        """Data words in the run's records (slow blocks and fast frames)."""
        n_var, dec = L.fastdesc_fields(self.slow["fastdesc"])
        nav = L.mode_nav(self.slow["mode"])
        return int(L.SLOW_WORDS * self.n_records + np.sum(np.where(nav, FRAMES_PER_BLOCK // dec * n_var, 0)))

    def run_data(self):
        """The run as ``tapeformat.writer.RunData``."""
        return RunData(header=self.header, slow=self.slow, fast=self.fast, marks=list(self.marks))


def _saturate(x, scale: float) -> np.ndarray:
    """Values of a signed 16-bit word with LSB ``scale``, clipped to the word's range
    (NaN as 0): the recorder's fixed-point store saturates instead of wrapping."""
    return np.clip(np.nan_to_num(np.asarray(x, float)), _S16_MIN * scale, _S16_MAX * scale)


def _sat16(x: np.ndarray) -> np.ndarray:
    """A parity sum or residual (LSB 2^-4 count), saturated."""
    return _saturate(x, 2.0**-4)


def _saturate_slow(slow: dict) -> dict:
    """Saturate every scaled s16 slow field (ALT, BARO, velocities, parity extrema)."""
    for f in L.SLOW_FIELDS:
        if f.type == "s16" and f.name in slow:
            slow[f.name] = _saturate(slow[f.name], f.scale)
    return slow


def _block_frames(nav: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frame indices of the blocks' last frames and whether each is a navigation block."""
    if nav.size and np.any(np.diff(nav.astype(np.int8)) < 0):
        raise RecorderError("CPU1 output: alignment frames after navigation began")
    idx = np.arange(nav.size)
    out, is_nav = [], []
    for flag in (False, True):
        k = idx[nav == flag][FRAMES_PER_BLOCK - 1:: FRAMES_PER_BLOCK]
        out.append(k)
        is_nav.append(np.full(k.size, flag))
    return np.concatenate(out).astype(np.int64), np.concatenate(is_nav)


def _window_extrema(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Max and min of ``x`` over frames (previous block frame, this block frame]."""
    starts = np.concatenate([[0], frames[:-1] + 1])
    xs = np.nan_to_num(np.asarray(x, float)[: frames[-1] + 1])
    return np.maximum.reduceat(xs, starts), np.minimum.reduceat(xs, starts)


def _fast_values(out, frame_counts: np.ndarray, frames: np.ndarray, address: int,
                 apar_scale: float = 1.0) -> np.ndarray:
    """Values (tape specification units) of fast variable ``address`` at CPU1 frames ``frames``
    (rows of ``out``; ``frame_counts`` (rows, 8): the cumulative counts at each frame's last sample).

    The variable's group (``tapeformat.layout.FAST_VARS``) names its source; its place
    in the group (:func:`tapeformat.layout.fast_addresses`) the sensor or axis.  ``apar_scale``
    is the accelerometer parity's recording unit (``navsim.readout``).
    """
    a = int(address)
    var = L.FAST_BY_ADDRESS.get(a)
    if var is None:
        raise RecorderError(f"unknown fast-variable address {a:o} (octal)")
    k = L.fast_addresses(var.group).index(a)
    g = var.group
    if g == "gsum":
        return frame_counts[frames, k]
    if g == "asum":
        return frame_counts[frames, 4 + k]
    if g == "gpar":
        return _sat16(np.asarray(out.gpar_counts)[frames])
    if g == "apar":
        return _sat16(np.asarray(out.apar_counts)[frames] * apar_scale)
    if g == "rate":
        return np.degrees(np.asarray(out.rate_b_rad_s)[frames, k])
    if g == "force":
        return np.asarray(out.f_b_mps2)[frames, k] / G0_MPS2
    if g == "attitude":
        src = (out.roll_rad, out.pitch_rad, out.heading_rad)[k]
        return np.degrees(np.nan_to_num(np.asarray(src)[frames]))
    if g == "velocity":
        src = (out.vn_mps, out.ve_mps, out.vu_mps)[k]
        return np.asarray(src)[frames] / FT_M
    raise RecorderError(f"fast variable {var.name} ({a:o} octal): no source in the recorder")


def _dme_slots(dme, t_block: np.ndarray) -> dict:
    """DME0..DME2 values (tapeformat DME part keys) for each block."""
    nb = t_block.size
    vals: dict = {}
    if dme is None or len(dme) == 0:
        for k in range(3):
            vals[f"dme{k}_valid"] = np.zeros(nb, bool)
        return vals
    order = np.argsort(np.asarray(dme.t_s), kind="stable")
    t_r = np.asarray(dme.t_s)[order]
    n_by = np.searchsorted(t_r, t_block, side="right")  # readings received by each block
    for k in range(3):
        j = n_by - 1 - k
        ok = j >= 0
        jj = order[np.maximum(j, 0)]
        vals[f"dme{k}_valid"] = ok
        vals[f"dme{k}_range_nmi"] = np.where(ok, np.asarray(dme.range_nmi)[jj], 0.0)
        vals[f"dme{k}_freq_code"] = np.where(ok, np.asarray(dme.freq_code)[jj], 0).astype(np.int64)
        vals[f"dme{k}_channel"] = np.where(ok, np.asarray(dme.channel)[jj], 0).astype(np.int64)
        vals[f"dme{k}_tag_cs"] = np.where(ok, np.asarray(dme.tag_cs)[jj], 0).astype(np.int64)
    return vals


def _mark_records(marks, t_block: np.ndarray) -> tuple[list[int], np.ndarray]:
    event = np.zeros(t_block.size, np.int64)
    taken: list[int] = []
    # the same mark listed twice (a leg's end and the next leg's start) is one press
    for t_m, number in sorted({(float(t), int(n)) for t, n in (marks or ())}):
        # never before the first record: a mark right after the header's reads as end of tape
        k = max(int(np.searchsorted(t_block, t_m - 1e-9, side="left")), 1)
        while k < t_block.size and event[k]:
            k += 1
        if k >= t_block.size:
            continue
        event[k] = number
        taken.append(k)
    return sorted(taken), event


def record_run(out, counts: np.ndarray, t_counts_s: np.ndarray, info: RunInfo, utc_nav0_s: float,
               rng: np.random.Generator, dme=None, marks=()) -> RunRecording:
    """Format one run: header, slow blocks, fast frames, observer marks.

    Parameters
    ----------
    out : ``navsim.cpu1.Cpu1Output`` (or any object with its arrays).
    counts : (n+1, 8) cumulative sensor counts fed to CPU1 (gyro 1-4, accel 1-4).
    t_counts_s : (n+1,) navigation time of each count sample.
    info : :class:`RunInfo`.
    utc_nav0_s : UTC seconds of day at navigation time 0.
    rng : seeded generator (gyro status words).
    dme : ``navsim.dme.DmeReadings`` or None.
    marks : ``(t_s, landmark_number)`` observer marks.

    Raises
    ------
    RecorderError
        A schedule over the word budget or otherwise invalid, or inconsistent input.

    Notes
    -----
    The whole run in one :meth:`RecorderStream.feed`.
    """
    check_schedule(info.schedule)
    mode_w = np.asarray(out.mode).astype(np.int64)
    nav = L.mode_nav(mode_w)
    frames, is_nav = _block_frames(nav)
    if frames.size == 0:
        raise RecorderError("run shorter than one slow block (40 interrupts)")
    t_counts = np.asarray(t_counts_s, float)
    sidx = np.asarray(out.sample_index, np.int64)
    # start of each mode: first sample of the mode's first frame
    mode_start = np.full(2, np.nan)
    for flag, spf in ((0, ALIGN_SUBSAMPLES), (1, SUBSAMPLES)):
        f0 = np.flatnonzero(nav == bool(flag))
        if f0.size:
            mode_start[flag] = t_counts[max(sidx[f0[0]] - spf, 0)]
    stream = RecorderStream(info, utc_nav0_s, rng, frames, is_nav, t_counts[sidx[frames]], mode_start,
                            float(t_counts[0]), dme=dme, marks=marks)
    stream.feed(out, np.asarray(counts)[sidx])
    return stream.finish()


class RecorderStream:
    """The recorder fed CPU1's frames a stretch at a time (:meth:`feed`), then :meth:`finish`.

    What depends only on the run's frame structure (which frames end a block, the
    blocks' times, the fast schedule in force, the time code, DME slots, observer
    marks, the gyro status words' draws) is laid out for the whole run at the start:
    one row per block (about one a second).  Each :meth:`feed` formats the blocks whose
    last frame has arrived; the frames after the last block formatted are held back
    (the next block's parity-sum window and fast frames start there), so the records
    do not depend on how the run is cut.

    Parameters
    ----------
    info, utc_nav0_s, rng, dme, marks : as :func:`record_run`.
    frames : CPU1 frame index of each block's last frame; is_nav: navigation block.
    t_block : navigation time of each block (its last sample's).
    mode_start : navigation time of the first sample of alignment and of navigation
        (NaN for a mode the run does not have).
    t0_s : navigation time of the run's first sample (power-up of the gyro status).
    """

    def __init__(self, info: RunInfo, utc_nav0_s: float, rng: np.random.Generator, frames: np.ndarray,
                 is_nav: np.ndarray, t_block: np.ndarray, mode_start: np.ndarray, t0_s: float,
                 dme=None, marks=()):
        sched = check_schedule(info.schedule)
        if frames.size == 0:
            raise RecorderError("run shorter than one slow block (40 interrupts)")
        self.info, self.sched = info, sched
        self.frames, self.is_nav, self.t_block = frames, is_nav, t_block
        nb = frames.size
        self.mtime = t_block - np.asarray(mode_start)[is_nav.astype(int)]
        self.block = (int(info.block0) + np.arange(nb)) % 2**16
        self.dme_on = any(int(c) for c in info.dme_codes)
        # fast schedule in force per block
        starts = np.array([e.start_s for e in sched]) if sched else np.zeros(0)
        schedix = np.full(nb, -1, np.int64)
        if sched:
            schedix[is_nav] = np.searchsorted(starts, t_block[is_nav] - FRAMES_PER_BLOCK / NAV_HZ + 1e-9,
                                              side="right") - 1
            schedix[is_nav] = np.maximum(schedix[is_nav], 0)
        fastdesc = np.full(nb, L.fastdesc_word(0, NO_FAST_D), np.int64)
        for i, e in enumerate(sched):
            fastdesc[schedix == i] = e.fastdesc
        self.schedix, self.fastdesc = schedix, fastdesc
        self.width = max([e.n * (FRAMES_PER_BLOCK // e.decimation) for i, e in enumerate(sched)
                          if np.any(schedix == i)] + [0])
        self.hhmm, self.sscc = time_code_digits(t_block, utc_nav0_s)
        self.mark_idx, self.event = _mark_records(marks, t_block)
        self.dme_slots = _dme_slots(dme, t_block)
        self.gstat = gyro_status(t_block - t0_s, (self.block % 4) + 1, rng)
        self._done = 0                       # blocks formatted
        self._held = None                    # CPU1 frames after the last block formatted
        self._held_counts = np.zeros((0, 8))
        self._frame0 = 0                     # CPU1 frame index of the first held frame
        self._mode0 = None
        self._parts: list[dict] = []
        self._fast: list[np.ndarray] = []

    @classmethod
    def for_cpu1(cls, info: RunInfo, utc_nav0_s: float, rng: np.random.Generator, cpu, t0_s: float,
                 rate_hz: float = SAMPLE_HZ, dme=None, marks=()) -> "RecorderStream":
        """The recorder of a run that :class:`navsim.cpu1.Cpu1Stream` ``cpu`` will navigate.

        Its frame structure (``cpu.n_af`` 20-Hz alignment frames of 8 samples, then
        ``cpu.n_nf`` 40-Hz navigation frames of 4) fixes the blocks; sample ``i`` is at
        ``t0_s + i / rate_hz`` (as :meth:`navsim.sensors.SensorStream.times`).
        """
        n_af, n_nf = int(cpu.n_af), int(cpu.n_nf)
        frames, is_nav = [], []
        for flag, first, count in ((False, 0, n_af), (True, n_af, n_nf)):
            k = first + np.arange(FRAMES_PER_BLOCK - 1, count, FRAMES_PER_BLOCK, dtype=np.int64)
            frames.append(k)
            is_nav.append(np.full(k.size, flag))
        frames, is_nav = np.concatenate(frames), np.concatenate(is_nav)
        if frames.size == 0:
            raise RecorderError("run shorter than one slow block (40 interrupts)")
        i_switch = n_af * ALIGN_SUBSAMPLES
        sidx = np.where(frames < n_af, ALIGN_SUBSAMPLES * (frames + 1), i_switch + SUBSAMPLES * (frames - n_af + 1))
        mode_start = np.full(2, np.nan)
        if n_af:
            mode_start[0] = t0_s + 0 / rate_hz
        if n_nf:
            mode_start[1] = t0_s + i_switch / rate_hz
        return cls(info, utc_nav0_s, rng, frames, is_nav, t0_s + sidx / rate_hz, mode_start, t0_s + 0 / rate_hz,
                   dme=dme, marks=marks)

    def feed(self, out, frame_counts: np.ndarray) -> int:
        """Format the blocks completed by the next CPU1 frames.

        Parameters
        ----------
        out : ``navsim.cpu1.Cpu1Output`` of the next frames (in order, none skipped).
        frame_counts : (len(out), 8) cumulative counts at each frame's last sample.

        Returns
        -------
        int : blocks formatted by this call.
        """
        if self._mode0 is None and len(out.mode):
            self._mode0 = int(np.asarray(out.mode)[0])
        if self._held is not None and len(self._held.mode):
            out = _concat_frames(self._held, out)
            frame_counts = np.concatenate([self._held_counts, frame_counts])
        n_have = len(out.mode)
        last = self._frame0 + n_have - 1
        b1 = int(np.searchsorted(self.frames, last, side="right"))
        b0 = self._done
        if b1 > b0:
            self._format(out, frame_counts, b0, b1)
        # hold the frames after the last block formatted
        cut = (int(self.frames[b1 - 1]) + 1 - self._frame0) if b1 > 0 else 0
        self._held = _slice_frames(out, cut, n_have)
        self._held_counts = frame_counts[cut:]
        self._frame0 += cut
        self._done = b1
        return b1 - b0

    def _format(self, out, fcounts, b0: int, b1: int) -> None:
        """Slow rows and fast words of blocks b0 .. b1-1 (their frames in ``out`` from
        CPU1 frame ``self._frame0`` on, the first block's window starting at row 0)."""
        info = self.info
        frames = self.frames[b0:b1] - self._frame0          # rows in out
        mode_w = np.asarray(out.mode).astype(np.int64)
        mode_rec = mode_w[frames] | (_DME_ON if self.dme_on else 0)
        schedix = self.schedix[b0:b1]
        nb = b1 - b0
        fast = np.zeros((nb, self.width), np.uint16)
        for i, e in enumerate(self.sched):
            sel = np.flatnonzero(schedix == i)
            if sel.size == 0 or e.n == 0:
                continue
            nfr = FRAMES_PER_BLOCK // e.decimation
            fr = frames[sel][:, None] - (nfr - 1 - np.arange(nfr))[None, :] * e.decimation  # (nsel, F)
            words = np.empty((sel.size, nfr, e.n), np.uint16)
            for j, a in enumerate(e.addresses):
                v = _fast_values(out, fcounts, fr.ravel(), a, info.accel_parity_scale)
                var = L.FAST_BY_ADDRESS[int(a)]
                if var.type == "s16":
                    v = _saturate(v, var.scale)
                words[:, :, j] = L.encode_fast(a, v).reshape(sel.size, nfr)
            fast[sel, : nfr * e.n] = words.reshape(sel.size, -1)
        gmax, gmin = _window_extrema(out.gpar10_counts, frames)
        amax, amin = _window_extrema(np.asarray(out.apar10_counts) * info.accel_parity_scale, frames)
        mat = np.asarray(out.mat_lb)[frames]

        def at(x):
            return np.nan_to_num(np.asarray(x, float)[frames])

        self._parts.append({
            "mode": mode_rec,
            "lat": np.degrees(at(out.lat_rad)),
            "lon": np.degrees(at(out.lon_rad)),
            "alt": np.rint(at(out.alt_m) / FT_M),
            "vn": at(out.vn_mps) / FT_M,
            "ve": at(out.ve_mps) / FT_M,
            "vup": at(out.vu_mps) / FT_M,
            "roll": np.degrees(at(out.roll_rad)),
            "pitch": np.degrees(at(out.pitch_rad)),
            "heading": np.degrees(at(out.heading_rad)),
            "wander": np.degrees(at(out.wander_rad)),
            "baro": np.rint(at(out.baro_alt_m) / FT_M),
            "dcm": np.concatenate([mat[:, 0, :], mat[:, 1, :]], axis=1),
            "gpmax": _sat16(gmax),
            "gpmin": _sat16(gmin),
            "apmax": _sat16(amax),
            "apmin": _sat16(amin),
        })
        self._fast.append(fast)

    def finish(self) -> RunRecording:
        """The run's recording (every block must have been formatted)."""
        nb = self.frames.size
        if self._done != nb:
            raise RecorderError(f"recorder: {nb - self._done} of {nb} blocks never received their frames")
        cat = {k: np.concatenate([p[k] for p in self._parts]) for k in self._parts[0]}
        slow = {
            "block": self.block,
            "mode": cat["mode"],
            "tc1": self.hhmm,
            "tc2": self.sscc,
            "mtime": self.mtime,
            **{k: cat[k] for k in ("lat", "lon", "alt", "vn", "ve", "vup", "roll", "pitch", "heading",
                                   "wander", "baro", "dcm")},
            **self.dme_slots,
            **{k: cat[k] for k in ("gpmax", "gpmin", "apmax", "apmin")},
            "fastdesc": self.fastdesc,
            "schedix": np.maximum(self.schedix, 0),
            "event": self.event,
            "gstat": self.gstat,
        }
        _saturate_slow(slow)
        header = header_values(self.info, int(self._mode0) | (_DME_ON if self.dme_on else 0), self.sched)
        fast = np.concatenate(self._fast) if len(self._fast) > 1 else self._fast[0]
        return RunRecording(header=header, slow=slow, fast=fast, marks=self.mark_idx, t_block_s=self.t_block,
                            frame=self.frames, schedix=self.schedix)


def _slice_frames(out, a: int, b: int):
    """The frames a .. b-1 of a CPU1 output (a shallow object with the recorder's fields)."""
    return _Frames(**{k: np.asarray(getattr(out, k))[a:b] for k in _FRAME_FIELDS})


def _concat_frames(x, y):
    return _Frames(**{k: np.concatenate([np.asarray(getattr(x, k)), np.asarray(getattr(y, k))])
                      for k in _FRAME_FIELDS})


#: The CPU1 output fields the recorder reads.
_FRAME_FIELDS = ("mode", "sample_index", "lat_rad", "lon_rad", "alt_m", "baro_alt_m", "vn_mps", "ve_mps",
                 "vu_mps", "roll_rad", "pitch_rad", "heading_rad", "wander_rad", "mat_lb", "rate_b_rad_s",
                 "f_b_mps2", "gpar_counts", "apar_counts", "gpar10_counts", "apar10_counts")


#: CPU1 frames held by the recorder between feeds: the fields of CPU1's output it reads
#: (:data:`_FRAME_FIELDS`, one array each), made from that one list.
_Frames = make_dataclass("_Frames", [(name, np.ndarray) for name in _FRAME_FIELDS])


def header_values(info: RunInfo, mode0: int, sched: Sequence[ScheduleEntry]) -> dict:
    """Header record values (``tapeformat.HEADER`` keys, tape specification units)."""
    cal = info.calibration
    codes = list(int(c) for c in info.dme_codes) + [0] * 6
    s_start = np.zeros(L.N_SCHED)
    s_desc = np.zeros(L.N_SCHED, np.int64)
    s_addr = np.zeros((L.N_SCHED, L.SCHED_ADDRS), np.int64)
    for i, e in enumerate(sched):
        s_start[i] = e.start_s
        s_desc[i] = e.fastdesc
        s_addr[i, : e.n] = e.addresses
    fsel, fmag, ft = info.failure if info.failure else (0, 0, 0.0)
    return {
        "flight": f"{info.flight[:16]:<16}",
        "date": int(info.date),
        "aircraft": f"{info.aircraft[:8]:<8}",
        "run": int(info.run),
        "mode0": int(mode0),
        "lat0": float(np.degrees(info.lat0_rad)),
        "lon0": float(np.degrees(info.lon0_rad)),
        "alt0": float(np.rint(info.alt0_m / FT_M)),
        "dmechan": np.array(codes[:6], np.int64),
        "nsched": len(sched),
        "sched_start_s": s_start,
        "sched_fastdesc": s_desc,
        "sched_addr": s_addr,
        "gbias": np.asarray(cal.gbias_deg_per_hr, float),
        "abias": np.asarray(cal.abias_ftps2, float),
        "gsf": np.asarray(cal.gsf, float),
        "asf": np.asarray(cal.asf, float),
        "gaxes": np.asarray(cal.gaxes, float).reshape(12),
        "aaxes": np.asarray(cal.aaxes, float).reshape(12),
        "gweight": float(cal.gweight_arcsec),
        "aweight": float(cal.aweight_ftps if cal.aweight_ftps else ACCEL_COUNT_FTPS),
        "failsel": int(fsel),
        "failmag": int(fmag),
        "failt": float(ft),
    }
