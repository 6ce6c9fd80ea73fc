"""``tetrad simulate PLAN -o DIR``: fly a flight plan (or a lab profile) and write its tape.

The airborne side end to end, per run of the plan: the exact truth trajectory
(navsim.truth.trajectory), the eight sensors' counts (navsim.sensors), the navigation
computer (navsim.cpu1), the DME receiver (navsim.dme; not on the motion table), the
recording computer (navsim.recorder) and the time code (navsim.timecode); then the
tape with the chosen fault preset (navsim.tapefaults, tapeformat.writer).

Each run is flown :data:`CHUNK_S` of flight time at a time (sensors, CPU1 and the
recorder carry their state, :func:`_fly_run`), and truth.parquet is sampled and written a
row group at a time, so memory does not grow with the 160-Hz and 40-Hz data of a long
flight; the outputs do not depend on the chunk length.

Threads (the outputs do not depend on them; :func:`_fly_run`): the trajectory kernels
run in sections on numba's threads (``NUMBA_NUM_THREADS``, by default the machine's
cores; :func:`navsim.truth.trajectory.run_sections`), the next sensor block's increments
while the calling thread makes the last one's counts (``SensorStream(prefetch=True)``);
CPU1's frame loop of a chunk on a worker thread while the next chunk's counts are made
(``Cpu1Stream.feed_start``; the recorder formats a chunk once its CPU1 output is there);
the DME receiver on a thread of its own until the first recorder feed; a background
thread moves the sensors' generator past the noise beside the first blocks; the first
row group of truth.parquet is sampled and made into its columns on one kernel thread from
the end of the run's increments on, beside the last chunks and the tape.
The compiled kernels and numpy's normal draws release the GIL, and every array the
workers fill is made on the calling thread (a worker allocating large arrays would grow
the process by an allocator arena the C library keeps).

Outputs in DIR: ``tape.tap``, ``truth.parquet`` (docs/format.md section 9 columns plus ``run``;
the true sensor errors, DME station biases and the fault log in the provenance) and
``plan.toml`` (the plan as flown).  A short summary goes to stdout; a progress bar to
stderr only on a terminal or with ``--progress``.

Randomness (:func:`random_streams`): every run and every part (trajectory, sensors,
DME, recorder, CPU1 jitter) and the tape faults draw from their own generator, seeded
by ``numpy.random.SeedSequence([seed, stable_hash(plan name), run, stable_hash(part)])``:
the same plan and seed give a byte-identical tape, and different plans flown with one
seed get independent sensor errors, station biases and faults.

Several runs on one tape (``[[runs]]`` in the plan, e.g. a triad run and a tetrad run
flown the same day): each run is the plan flown again from its own power-up, starting
:data:`RUN_GAP_S` after the end of the previous run.
"""

from __future__ import annotations

import datetime as _dt
import sys
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from navsim import recorder as rec_mod
from navsim.cpu1 import Cpu1Config, Cpu1Stream, InitialConditions
from navsim.cpu1.computer import concat_outputs
from navsim.dme import choose_channels, simulate_dme
from navsim.plans import load_plan, plan_source
from navsim.readout import ACCEL_PARITY_RECORD_SCALE, era_of
from navsim.sensors import SensorRecord, SensorStream, errors_for_plan
from navsim.tapefaults import PRESETS, fault_rates
from navsim.tapefaults import describe as describe_faults
from navsim.timecode import utc_nav0_s
from navsim.truth import build_trajectory
from tapeformat.layout import FAST_BY_NAME, fastdesc_fields, mode_nav
from tapeformat.writer import tape_bytes
from tetradcore.assembly.redundancy import SimFailure
from tetradcore.errors import TetradError
from tetradcore.io import atomic_write_bytes, atomic_write_text, provenance
from tetradcore.units import DEG_PER_HR_RAD_PER_S, FRAMES_PER_BLOCK, FT_M, SAMPLE_HZ

#: Ground time between the end of one run and the power-up of the next, s.
RUN_GAP_S = 1200.0
#: Route sampling for the DME channel plan, s.
ROUTE_STEP_S = 10.0
#: Rate of truth.parquet, Hz.
TRUTH_HZ = 40.0
#: Rows of a row group of truth.parquet (an hour at 40 Hz; the table is sampled and
#: written a row group at a time).
TRUTH_ROW_GROUP_ROWS = 144_000

TRUTH_UNITS = {
    "t_s": "s", "lat_deg": "deg", "lon_deg": "deg", "alt_m": "m", "vn_mps": "m/s",
    "ve_mps": "m/s", "vu_mps": "m/s", "roll_deg": "deg", "pitch_deg": "deg",
    "heading_deg": "deg", "run": "1",
}

PARTS = ("truth", "sensors", "cpu1", "dme", "recorder", "tape", "files")
#: The parts of a run that draw random numbers, each from its own stream (:func:`random_streams`).
RANDOM_PARTS = ("truth", "sensors", "dme", "recorder", "cpu1")


def stable_hash(text: str) -> int:
    """A 32-bit hash of ``text`` that is the same in every process (CRC-32 of its UTF-8).

    Python's own ``hash`` of a string is salted per process, so it cannot seed anything.
    """
    return zlib.crc32(str(text).encode("utf-8"))


def random_streams(seed: int, plan_name: str, n_runs: int) -> tuple[list[dict], np.random.Generator]:
    """The simulation's random generators: one per run and part, and one for the tape faults.

    Parameters
    ----------
    seed : the simulation's seed.
    plan_name : the plan's name (a different plan with the same seed draws independently).
    n_runs : number of runs on the tape.

    Returns
    -------
    runs : list of dicts, one per run, part name (:data:`RANDOM_PARTS`) -> Generator, each
        seeded by ``SeedSequence([seed, stable_hash(plan_name), run, stable_hash(part)])``
        (runs numbered from 1).
    tape : Generator of the tape faults (run number 0, part ``"tape"``).
    """
    base = [int(seed), stable_hash(plan_name)]

    def rng(run: int, part: str) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence(base + [run, stable_hash(part)]))

    return [{part: rng(k, part) for part in RANDOM_PARTS} for k in range(1, n_runs + 1)], rng(0, "tape")


@dataclass
class RunSummary:
    """What one run produced (for the printed summary and the bench)."""

    run: int
    mode: str
    start_utc: str
    align_s: float
    nav_s: float
    records: int
    align_records: int
    fast_frames: int
    marks: int
    dme_readings: int
    channels: list


@dataclass
class SimResult:
    """The outcome of :func:`simulate`."""

    plan: object
    out_dir: Path
    runs: list
    tape_bytes: int
    faults: dict
    truth_rows: int
    timings: dict = field(default_factory=dict)
    fault_log: object = None
    #: per run, when ``simulate(keep=True)``: dict with traj, sensors, cpu1, dme, recording
    internals: list = field(default_factory=list)

    def summary(self) -> str:
        plan = self.plan
        lines = [f"simulate: plan {plan.name} ({plan.aircraft}, {plan.date.isoformat()} {plan.start_utc} UTC)"]
        for r in self.runs:
            dme = f", {r.dme_readings} DME readings ({', '.join(r.channels)})" if r.channels else ""
            lines.append(
                f"  run {r.run} ({r.mode}, power-up {r.start_utc} UTC): alignment {r.align_s:.0f} s, "
                f"navigation {r.nav_s:.0f} s ({r.nav_s / 3600:.2f} h); {r.records} records "
                f"({r.align_records} alignment), {r.fast_frames} fast frames, {r.marks} observer marks{dme}")
        fl = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in self.faults.items()) or "none"
        lines.append(f"  tape: {self.out_dir / 'tape.tap'} ({self.tape_bytes / 1e6:.2f} MB); faults injected: {fl}")
        lines.append(f"  truth: {self.out_dir / 'truth.parquet'} ({self.truth_rows} rows at {TRUTH_HZ:g} Hz); "
                     f"plan: {self.out_dir / 'plan.toml'}")
        return "\n".join(lines)


def plan_text(name_or_path) -> str:
    """The TOML text of a built-in plan or a plan file (for the copy in DIR)."""
    return plan_source(name_or_path)[0]


def cpu1_failure(failure):
    """The plan's simulated failure (tape specification units) as CPU1's ``SimFailure`` (SI)."""
    if failure is None:
        return None
    mag = float(failure.magnitude)
    if failure.kind == "bias":
        mag = mag * DEG_PER_HR_RAD_PER_S if failure.sensor == "gyro" else mag * FT_M
    return SimFailure(failure.kind, failure.sensor, int(failure.index), mag, float(failure.onset_s))


def schedule_of(plan) -> tuple:
    """The recorder's fast schedule from the plan's ``[[fast]]`` entries.

    No entries: the default (eight raw sums at 40 Hz for the first 20 minutes).  A
    first entry starting after 0 s gets an empty entry at 0 s in front of it.
    """
    if not plan.fast:
        return rec_mod.DEFAULT_SCHEDULE
    entries = [rec_mod.ScheduleEntry(float(e.start_s), tuple(FAST_BY_NAME[v].address for v in e.variables),
                                     int(e.decimation)) for e in plan.fast]
    if entries[0].start_s > 0:
        entries.insert(0, rec_mod.ScheduleEntry(0.0, (), rec_mod.NO_FAST_D))
    return tuple(entries)


def baro_altitude(traj, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Barometric altitude at the sample instants ``t_s`` (what CPU1's baro input reads).

    :class:`BaroAltimeter` over the span of ``t_s``, read at ``t_s``.
    """
    t = np.asarray(t_s, float)
    return BaroAltimeter(traj, float(t[0]), float(t[-1]), rng).at(t)


@njit(cache=True)
def first_order_filter(w: np.ndarray, phi: float) -> np.ndarray:
    """``y[0] = w[0]``, ``y[j] = w[j] + φ·y[j−1]``: the first-order recursive filter
    ``scipy.signal.lfilter([1], [1, −φ], w)``, bit for bit (its transposed direct form
    computes ``1·w[j] + (0·w[j−1] + φ·y[j−1])``, the same sum: a product by 1 and the
    addition of a zero are exact), without importing scipy.signal (a second or more of
    start-up for one recursion; tests/navsim/test_simulate.py compares the two)."""
    y = np.empty(w.size)
    acc = 0.0
    for j in range(w.size):
        acc = w[j] + phi * acc
        y[j] = acc
    return y


class BaroAltimeter:
    """The barometric altimeter of a run, read a stretch of samples at a time.

    True altitude (sampled at 1 Hz, interpolated) plus a constant offset (N(0, 5 m):
    altimeter setting and static-port error) plus a slowly wandering error (first-order
    Gauss-Markov, 3 m rms, 10-min correlation time: weather and airspeed effects),
    quantised to 1 ft.  Everything is drawn here, at 1 Hz over the run (24 bytes a
    second); :meth:`at` only interpolates, so reading the run in pieces gives the
    values of reading it whole.

    Parameters
    ----------
    traj : the run's trajectory.
    t0_s, t1_s : first and last sample instants of the run.
    rng : the sensors' generator, after the sensor simulation's draws.
    """

    def __init__(self, traj, t0_s: float, t1_s: float, rng: np.random.Generator):
        tk = np.arange(t0_s, t1_s + 1.0, 1.0)
        self.tk = tk
        self.alt_k = traj.sample(tk).alt_m
        sigma_m, tau_s = 3.0, 600.0
        phi = np.exp(-1.0 / tau_s)
        w = rng.normal(0.0, sigma_m * np.sqrt(1 - phi * phi), tk.size)
        w[0] = rng.normal(0.0, sigma_m)
        self.gm = first_order_filter(w, phi)
        self.offset_m = rng.normal(0.0, 5.0)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Barometric altitude (m, whole feet) at the instants ``t_s``."""
        alt = np.interp(t_s, self.tk, self.alt_k)
        err = self.offset_m + np.interp(t_s, self.tk, self.gm)
        return np.round((alt + err) / FT_M) * FT_M


class _Timer:
    """Seconds per part (:data:`PARTS`) and the progress bar's steps."""

    def __init__(self, timings: dict, bar):
        self.timings = timings
        self.bar = bar

    @contextmanager
    def __call__(self, part: str | None, label: str | None = None):
        """Time ``part`` (None: none); a ``label`` makes it a step of the progress bar."""
        if self.bar is not None and label is not None:
            self.bar.set_description(label)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if part is not None:
                self.timings[part] = self.timings.get(part, 0.0) + time.perf_counter() - t0
            if self.bar is not None and label is not None:
                self.bar.update(1)


#: Compute the next sensor block's exact increments on the trajectory's worker threads
#: while CPU1 and the recorder use the last (:class:`navsim.sensors.SensorStream`
#: ``prefetch``: the workers only fill arrays made on the calling thread, so memory holds
#: one more block's increments, 12 MB, and no worker's allocator arena).  The outputs are
#: the same either way.
PREFETCH = True

#: Flight time simulated at a time (sensors, CPU1, recorder), s: the memory of a run does
#: not grow with its length.  Any value gives the same outputs (a multiple of the 1/160-s
#: sample interval is used).
CHUNK_S = 600.0


def _fly_run(plan, k: int, mode: str, start: _dt.datetime, rngs: dict, step, chunk_s: float = CHUNK_S,
             keep: bool = False):
    """Truth, sensors, CPU1, DME and recorder for run ``k`` (1-based); ``rngs``: part -> Generator.

    The sensors, CPU1 and the recorder run ``chunk_s`` of flight time at a time, each
    carrying its state (:class:`navsim.sensors.SensorStream`,
    :class:`navsim.cpu1.Cpu1Stream`, :class:`navsim.recorder.RecorderStream`): the
    160-Hz counts and CPU1's 40-Hz outputs of one chunk are all that is held (two chunks'
    counts while CPU1 runs one on its worker thread and the next is made).  With
    ``keep`` the chunks are kept and joined (``internals``: the whole-run arrays).

    Returns (traj, sens, dme, recording, summary, internal, truth_first): ``truth_first``
    the first row group of the run's truth.parquet rows, started on the kernels' worker
    threads once the sensors' last increments were (``Trajectory.truth_rows_start``).
    """
    rng_traj, rng_sens, rng_dme, rng_rec, rng_cpu = (rngs[p] for p in ("truth", "sensors", "dme", "recorder", "cpu1"))
    lab = plan.aircraft == "LAB"
    with step("truth", f"run {k}: truth"):
        traj = build_trajectory(plan, rng_traj)
    align_s = float(-traj.t_start_s)
    start_utc_s = start.hour * 3600 + start.minute * 60 + start.second + start.microsecond * 1e-6
    nav0 = utc_nav0_s(start_utc_s, traj.t_start_s)
    # the DME receiver (its own generator) on a worker thread beside the sensors' set-up
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="navsim-dme")
    dme_job = pool.submit(_fly_dme, traj, nav0, rng_dme) if not lab else None
    pool.shutdown(wait=False)
    # the sensors' generator moved past the noise on a background thread while the first
    # sensor blocks are made
    background = ThreadPoolExecutor(max_workers=1, thread_name_prefix="navsim-noise")
    with step("sensors"):
        sens = SensorStream(traj, errors_for_plan(plan), rng_sens, prefetch=PREFETCH, background=background)
        t_first, t_last = float(sens.times(0, 1)[0]), float(sens.times(sens.n, sens.n + 1)[0])
    background.shutdown(wait=False)
    with step("cpu1"):
        init = InitialConditions(plan.start_lat_rad, plan.start_lon_rad, plan.start_alt_m)
        # CPU1 compensates the accelerometers' size effect with the assembly's lever arms,
        # as the Tetrad's did (docs/cpu1.md); without it a motion-table run rectifies the
        # centripetal accelerations into a velocity error (lab-sweep, seed 1: 2.6 kn instead of 1.6)
        cfg = Cpu1Config(mode=mode, align_s=align_s, accel_lever_m=sens.lever_arms_b_m)
        try:
            cpu = Cpu1Stream(sens.calibration, init, sens.n, cfg, cpu1_failure(plan.failure), baro=True,
                             rng=rng_cpu)
        except ValueError as exc:
            raise TetradError(f"{plan.source}: run {k}: {exc}") from None

    def make_recorder():
        """The run's recorder, once the DME receiver's readings are there (its worker
        runs beside the first chunk's sensors and CPU1)."""
        with step("dme", f"run {k}: DME"):
            dme, channels = (None, []) if dme_job is None else dme_job.result()
        with step("recorder"):
            f = plan.failure
            failure = None if f is None else rec_mod.failure_words(f.kind, f.sensor, f.index, f.magnitude, f.onset_s)
            info = rec_mod.RunInfo(
                flight=plan.flight_id, date=int(start.strftime("%Y%m%d")), aircraft=plan.aircraft, run=k,
                lat0_rad=plan.start_lat_rad, lon0_rad=plan.start_lon_rad, alt0_m=plan.start_alt_m,
                dme_codes=[s.freq_code for s in channels] or (0,) * 6, schedule=schedule_of(plan),
                calibration=sens.calibration, failure=failure,
                accel_parity_scale=ACCEL_PARITY_RECORD_SCALE[era_of(plan.aircraft, plan.date)])
            try:
                recorder = rec_mod.RecorderStream.for_cpu1(info, nav0, rng_rec, cpu, sens.t0_s, sens.rate_hz,
                                                           dme=dme, marks=traj.marks)
            except rec_mod.RecorderError as exc:
                raise TetradError(f"{plan.source}: run {k}: {exc}") from None
        return recorder, dme, channels

    chunk = max(1, int(round(float(chunk_s) * SAMPLE_HZ)))
    kept_counts, kept_out = [], []
    # CPU1's frame loop of a chunk on a worker thread while the next chunk's counts are
    # made; the recorder formats a chunk once its CPU1 output is there
    cpu_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="navsim-cpu1")
    recorder = None

    def record(a0, counts, started):
        """Wait for CPU1's frames of the chunk from sample ``a0`` and format its blocks."""
        nonlocal recorder, dme, channels
        with step("cpu1"):
            out = started.wait()
        if recorder is None:
            recorder, dme, channels = make_recorder()
        with step("recorder"):
            try:
                recorder.feed(out, counts[out.sample_index - a0])
            except rec_mod.RecorderError as exc:
                raise TetradError(f"{plan.source}: run {k}: {exc}") from None
        if keep:
            kept_counts.append(counts)
            kept_out.append(out)

    dme = channels = truth_first = None
    try:
        with step(None, f"run {k}: sensors, CPU1, recorder"):
            a = 0                                   # first sample of the chunk
            baro = last = None
            while a <= sens.n:
                with step("sensors"):
                    if a == 0:
                        counts = np.concatenate([np.zeros((1, 8), np.int64), sens.take(chunk - 1)])
                    else:
                        counts = sens.take(chunk)
                    if truth_first is None and sens.increments_started:
                        # the first row group of truth.parquet on the kernels' worker threads
                        # once they have the run's last increments: beside the last chunks'
                        # sensors, CPU1 and recorder and the tape, not after them
                        # (one section: the other core is the last chunks' critical path)
                        truth_first = traj.truth_rows_start(TRUTH_HZ, 0, min(traj.truth_rows(TRUTH_HZ),
                                                                             TRUTH_ROW_GROUP_ROWS), one_section=True)
                    if baro is None:                # its draws follow the sensors' noise
                        sens.release_rng()
                        baro = BaroAltimeter(traj, t_first, t_last, rng_sens)
                    b = a + counts.shape[0]
                    alt = baro.at(sens.times(a, b))
                if last is not None:
                    record(*last)
                with step("cpu1"):
                    last = (a, counts, cpu.feed_start(counts, alt, executor=cpu_pool))
                a = b
            record(*last)
    finally:
        cpu_pool.shutdown(wait=True)
    with step("recorder"):
        try:
            recording = recorder.finish()
        except rec_mod.RecorderError as exc:
            raise TetradError(f"{plan.source}: run {k}: {exc}") from None
    nav = mode_nav(recording.slow["mode"])
    n_var, dec = fastdesc_fields(recording.slow["fastdesc"])
    n_fast = int(np.sum(np.where(nav, FRAMES_PER_BLOCK // dec, 0) * (n_var > 0)))
    summary = RunSummary(
        run=k, mode=mode, start_utc=start.strftime("%H:%M:%S"), align_s=align_s,
        nav_s=float(traj.t_end_s), records=recording.n_records, align_records=int(np.count_nonzero(~nav)),
        fast_frames=n_fast, marks=len(recording.marks), dme_readings=0 if dme is None else len(dme),
        channels=[s.name for s in channels])
    internal = None
    if keep:
        srec = SensorRecord(sens.times(0, sens.n + 1), np.concatenate(kept_counts), sens.calibration,
                            sens.true_errors, sens.lever_arms_b_m)
        internal = {"traj": traj, "sensors": srec, "cpu1": concat_outputs(kept_out), "dme": dme,
                    "recording": recording}
    return traj, sens, dme, recording, summary, internal, truth_first


def _fly_dme(traj, nav0_s: float, rng: np.random.Generator):
    """The DME channel plan along the route (sampled every :data:`ROUTE_STEP_S`) and the
    receiver's readings (:func:`navsim.dme.simulate_dme`): (readings, channels)."""
    tr = traj.sample(np.arange(traj.t_start_s, traj.t_end_s, ROUTE_STEP_S))
    channels = choose_channels(np.degrees(tr.lat_rad), np.degrees(tr.lon_rad), tr.alt_m)
    return simulate_dme(traj, channels, nav0_s, rng), channels


def simulate(plan_arg, out_dir, seed: int = 0, faults: str = "none", progress: bool = False,
             argv=None, timings: dict | None = None, keep: bool = False, chunk_s: float = CHUNK_S) -> SimResult:
    """Fly ``plan_arg`` (built-in name or TOML path) and write DIR/tape.tap etc.

    Parameters
    ----------
    plan_arg : built-in plan name or path of a TOML plan.
    out_dir : output folder (created).
    seed : seed of the whole simulation.
    faults : tape-fault preset (``none``, ``typical``, ``harsh``).
    progress : show a progress bar on stderr even when it is not a terminal.
    argv : command line, for the provenance.
    timings : dict to accumulate the seconds spent in each part (:data:`PARTS`).
    keep : keep every run's trajectory, sensor record, CPU1 output, DME readings and
        recording in ``SimResult.internals`` (for tests).
    chunk_s : flight time simulated at a time (memory, not the outputs, depends on it).

    Raises
    ------
    TetradError
        A bad plan, an over-budget fast schedule, an unknown preset.
    """
    if faults not in PRESETS:
        raise TetradError(f"unknown --faults preset {faults!r} (known: {', '.join(PRESETS)})")
    if int(seed) < 0:
        raise TetradError(f"--seed {seed}: must be a non-negative integer")
    timings = {} if timings is None else timings
    plan = load_plan(plan_arg)
    text = plan_text(plan_arg)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise TetradError(f"{out_dir}: exists and is not a folder")
    try:                                 # before the minutes of simulation, not after
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TetradError(f"{out_dir}: cannot create the output folder ({exc.strerror or exc})") from None
    n_runs = len(plan.runs)
    show = progress or sys.stderr.isatty()
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=3 * n_runs + 2, file=sys.stderr, unit="step", leave=False)
    step = _Timer(timings, bar)
    run_rngs, rng_tape = random_streams(int(seed), plan.name, n_runs)
    start = _dt.datetime.combine(plan.date, _dt.time()) + _dt.timedelta(seconds=plan.start_utc_s)
    runs, recs, truths, errors, internals, truth_first = [], [], [], [], [], []
    try:
        for k, run in enumerate(plan.runs, start=1):
            traj, sens, dme, recording, summary, internal, first = _fly_run(
                plan, k, run.mode, start, run_rngs[k - 1], step, chunk_s=chunk_s, keep=keep)
            truth_first.append(first)
            if keep:
                internals.append(internal)
            runs.append(summary)
            recs.append(recording)
            truths.append(traj)
            errors.append({
                "run": k,
                "sensor_errors": sens.true_errors,
                "dme_station_bias_m": {} if dme is None else dme.station_bias_m,
                "dme_false_locks": 0 if dme is None else int(np.count_nonzero(dme.false_lock)),
            })
            start = start + _dt.timedelta(seconds=traj.t_end_s - traj.t_start_s + RUN_GAP_S)
        # every run's first row group of truth.parquet is sampled on the kernels' worker
        # threads from the end of its sensors' increments on (_fly_run), beside the tape
        with step("tape", "tape"):
            words = sum(r.words_total() for r in recs) / max(1, sum(r.n_records for r in recs))
            rates = fault_rates(faults, words)
            image, log = tape_bytes([r.run_data() for r in recs], faults=rates,
                                    rng=rng_tape if rates is not None else None)
            fault_counts = describe_faults(log)
        with step("files", "files"):
            atomic_write_bytes(out_dir / "tape.tap", image)
            prov = provenance("simulate", argv,
                              parameters={"plan": plan.name, "plan_source": plan.source, "seed": int(seed),
                                          "faults": faults, "runs": [r.mode for r in plan.runs]},
                              quality={"true_errors": errors, "tape_faults": fault_counts,
                                       "tape_truncated_at": None if log is None else log.truncate_at})
            truth_rows = write_truth(out_dir / "truth.parquet", truths, prov, first=truth_first)
            atomic_write_text(out_dir / "plan.toml", text)
    finally:
        if bar is not None:
            bar.close()
    return SimResult(plan=plan, out_dir=out_dir, runs=runs, tape_bytes=len(image), faults=fault_counts,
                     truth_rows=truth_rows, timings=timings, fault_log=log, internals=internals)


def truth_chunks(trajs, rows_per_group: int = TRUTH_ROW_GROUP_ROWS, first=None):
    """The rows of truth.parquet, ``rows_per_group`` at a time (a generator of column
    dicts in :data:`TRUTH_UNITS` order): every run's trajectory sampled at
    :data:`TRUTH_HZ`, with its run number; each next row group sampled on the worker
    threads while the caller uses the last
    (:meth:`navsim.truth.trajectory.Trajectory.truth_table_chunks`).  ``first``: per run,
    its first row group already started (``Trajectory.truth_rows_start``), or None."""
    names = list(TRUTH_UNITS)
    for k, traj in enumerate(trajs, start=1):
        started = None if first is None else first[k - 1]           # None: started here
        for tab in traj.truth_table_chunks(TRUTH_HZ, rows_per_group, first=started):
            tab["run"] = np.full(tab["t_s"].size, k, np.int64)
            yield {c: tab[c] for c in names}


def write_truth(path: Path, trajs, prov: dict, rows_per_group: int = TRUTH_ROW_GROUP_ROWS,
                first=None) -> int:
    """Write truth.parquet from the runs' trajectories, ``rows_per_group`` rows at a time
    (one row group each; sampled at :data:`TRUTH_HZ` as it is written: the table is never
    held whole, :func:`truth_chunks`), with :class:`tetradcore.io.ParquetStream` (units,
    provenance, zstd, page checksums, atomic rename, as every parquet file of a flight
    folder).  ``first``: per run, its first row group already started (:func:`simulate`
    samples it beside the sensors), or None.

    Returns the number of rows.
    """
    from tetradcore.io import ParquetStream

    with ParquetStream(path, TRUTH_UNITS, prov=prov) as out:
        for tab in truth_chunks(trajs, rows_per_group, first=first):
            out.write(tab)
        out.close()
    return out.rows
