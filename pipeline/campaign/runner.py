"""Every selected row and seed of a campaign simulated and reduced in its own flight folder.

One task per (row, seed), on dask.distributed (a :class:`distributed.LocalCluster` of
``workers`` processes by default, an existing scheduler at ``scheduler``), or in this
process one after another (``workers=0``, the serial reference the tests compare with).

A task (:func:`run_flight`) in ``OUT/<flight_id>/`` (``OUT/<flight_id>-s<seed>/`` when
more than one seed is run):

1. ``plan.toml``: the row's plan (the campaign's ``plan_toml``), written only when its
   text changed, so that its modification time says when the flight's input changed;
2. :func:`navsim.simulate.simulate` with the tape faults of ``faults`` (default
   ``typical``) and the seed :func:`simulation_seed` (flight id, seed);
3. FLTST (``pipeline.fltst.run``): state.parquet, performance.json (final errors);
4. flights: DMETOO (``pipeline.dmetoo.run``) then GTONYK (``pipeline.gtonyk.run``,
   position errors against the DME reference); laboratory rows: GTONYK against the rest
   position (``reference="static"``, ``mode="both"``), no DME;
5. with ``plots``: DMETOO's and GTONYK's plots, and YPRGRF, LLPLOT (flights) and MYGRAF;
6. ``campaign-flight.json``: the flight's record (status, reason, figures), written
   last and atomically.

The record's figures (:data:`FIGURES`) are those of the report's Tables 3-10 and 13-14:
the final velocity and position errors of FLTST's performance line (for a flight: the
last observer mark over a surveyed benchmark, position against the benchmark's surveyed
position and velocity against zero, the report's definition; for a laboratory run: the
end of navigation against the table's surveyed position and zero velocity), and GTONYK's
error growth, drift rates, tilts and the parity-sum extrema of the slow blocks (FLTST's
GPMAX ... APMIN columns, as tiltdrift.json reports them).

Every stage writes atomically and a task starts again from the plan when it is run again,
so a task that dask re-runs after a worker died leaves the same files as one run once.

Resumable: a flight whose record is newer than its plan.toml, for the same plan text and
options, is not redone; its record is read back.  A flight that raises is recorded as
``failed`` with a one-line reason and costs no other flight.  Otherwise its status is
decided by what the reduction found (:mod:`pipeline.campaign.status`): ``degraded`` for a
sensor malfunction, a lost navigation, lost data that cost a result or an invalid report
reference, with the reasons; tape records lost and bridged are counted
(``lost_records``, ``lost_blocks``) and make the campaign, not the flight, exit 1.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path

import numpy as np

from pipeline.campaign.status import (
    PARITY_COLUMNS,
    STATE_COLUMNS,
    SUSPECT_COLUMNS,
    assess,
    campaign_exit_code,
    lost_data,
    state_findings,
)
from pipeline.campaign.summary import FIGURES
from tetradcore.errors import EXIT_OK, TetradError
from tetradcore.io import atomic_write_json, atomic_write_text

#: The flight's record, written last in its folder.
RECORD = "campaign-flight.json"
#: Version of the record's layout (a record of another version is redone).
RECORD_VERSION = 2
STATUSES = ("ok", "degraded", "failed")
#: Seconds to wait for an existing scheduler before giving up (``--scheduler``).
CONNECT_TIMEOUT_S = 5.0
#: How many times dask may lose a flight's task with its worker before the flight fails.
ALLOWED_FAILURES = 3

#: FLTST's performance.json key of each final-error figure.
_PERFORMANCE_KEYS = {
    "mode_flown": "mode", "align_heading_deg": "align_heading_deg",
    "align_duration_min": "align_duration_min", "nav_duration_s": "nav_duration_s",
    "flight_duration_s": "flight_duration_s", "gyro_data_s": "fast_recorded_s",
    "final_t_s": "final_t_s", "final_reference": "final_reference",
    "final_north_velocity_error_ft_per_s": "vn_err_ftps", "final_east_velocity_error_ft_per_s": "ve_err_ftps",
    "final_velocity_error_kn": "v_err_knots", "final_north_position_error_nmi": "dn_err_nmi",
    "final_east_position_error_nmi": "de_err_nmi", "final_position_error_nmi": "rss_err_nmi",
}


@dataclass(frozen=True)
class FlightTask:
    """One (row, seed) of the campaign: everything a worker needs, nothing it must import.

    Attributes
    ----------
    flight_id : the row's id.
    seed : the seed number (1 ... seeds).
    folder : absolute path of the flight folder.
    kind : ``flight`` or ``lab``.
    plan_text : the row's plan as TOML text.
    faults : tape-fault preset of the simulation.
    plots : also draw the optional plots (YPRGRF, LLPLOT, MYGRAF).
    row : the campaign row's fields (copied into the record, for the tables).
    """

    flight_id: str
    seed: int
    folder: str
    kind: str
    plan_text: str
    faults: str = "typical"
    plots: bool = False
    row: dict = field(default_factory=dict, compare=False)

    @property
    def name(self) -> str:
        """The flight folder's name."""
        return Path(self.folder).name

    def options(self) -> dict:
        """What, besides the plan, decides the flight's outputs (a change redoes it)."""
        return {"seed": self.seed, "simulation_seed": simulation_seed(self.flight_id, self.seed),
                "faults": self.faults, "plots": self.plots, "kind": self.kind,
                "plan_sha256": hashlib.sha256(self.plan_text.encode()).hexdigest()}


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    out_dir : the campaign folder.
    records : one flight record per (row, seed), in campaign order (dicts: see
        :func:`run_flight`).
    redone, reused : names of the flight folders reduced in this run / read back.
    paths : files of the campaign summary, by name (filled by the summary).
    wall_s, cpu_s : wall-clock time and this process's CPU time of the run.
    """

    out_dir: Path
    records: list[dict]
    redone: list[str]
    reused: list[str]
    paths: dict = field(default_factory=dict)
    wall_s: float = 0.0
    cpu_s: float = 0.0

    def by_status(self, status: str) -> list[dict]:
        return [r for r in self.records if r["status"] == status]

    @property
    def exit_code(self) -> int:
        """0 when every flight is ok and lost no tape data, 1 (``EXIT_DEGRADED``) otherwise
        (:func:`pipeline.campaign.status.campaign_exit_code`)."""
        return campaign_exit_code(self.records)

    @property
    def lost_data(self) -> list[dict]:
        """The records of the flights whose tapes lost records or blocks (bridged)."""
        return [r for r in self.records if r.get("lost_records", 0) or r.get("lost_blocks", 0)]


def simulation_seed(flight_id: str, seed: int) -> int:
    """The simulation seed of seed number ``seed`` of flight ``flight_id``.

    ``SeedSequence([stable_hash(flight_id), seed])`` reduced to one 32-bit word (the
    simulator's own :func:`navsim.simulate.stable_hash`, the same in every process): every
    row and seed draws independently of the others even if two plans had the same name,
    and the same campaign gives the same tapes on any cluster.  The simulator then seeds
    each part of each run from that seed and the plan's name (docs/navsim.md).
    """
    from navsim.simulate import stable_hash

    return int(np.random.SeedSequence([stable_hash(flight_id), int(seed)]).generate_state(1)[0])


def folder_name(flight_id: str, seed: int, seeds: int) -> str:
    """``<flight_id>`` with one seed, ``<flight_id>-s<seed>`` with several."""
    return flight_id if seeds == 1 else f"{flight_id}-s{seed}"


def _row_dict(row) -> dict:
    if is_dataclass(row):
        d = asdict(row)
    elif isinstance(row, dict):
        d = dict(row)
    else:
        d = dict(vars(row))
    return {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in d.items()}


def _default_plan_toml():
    from pipeline.campaign.flights import plan_toml  # the campaign-data module (lazily)

    return plan_toml


def make_tasks(rows: Sequence, out_dir, *, seeds: int = 1, faults: str = "typical", plots: bool = False,
               plan_toml: Callable | None = None) -> list[FlightTask]:
    """The tasks of a campaign, seed by seed, in row order within a seed.

    Every row's plan is made here, before anything runs, so that a row the plan maker
    refuses (an unknown area: :class:`TetradError` naming file, row and column) stops
    the campaign at once (exit 2).
    """
    if int(seeds) < 1:
        raise TetradError(f"--seeds {seeds}: must be at least 1")
    from navsim.tapefaults import PRESETS

    if faults not in PRESETS:
        raise TetradError(f"--faults {faults!r}: choose one of {', '.join(PRESETS)}")
    plan_toml = plan_toml or _default_plan_toml()
    out = Path(out_dir).resolve()
    ids = [r.flight_id for r in rows]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise TetradError(f"flight ids selected more than once: {', '.join(dup)}")
    # seed by seed (every row of seed 1, then of seed 2, ...): a Monte Carlo stopped or
    # still running has whole seeds done, each a complete program
    texts = [plan_toml(row) for row in rows]
    tasks = []
    for s in range(1, int(seeds) + 1):
        for row, text in zip(rows, texts):
            tasks.append(FlightTask(flight_id=row.flight_id, seed=s,
                                    folder=str(out / folder_name(row.flight_id, s, int(seeds))),
                                    kind=row.kind, plan_text=text, faults=faults, plots=bool(plots),
                                    row=_row_dict(row)))
    return tasks


# ------------------------------------------------------------------------------------------
# one flight
# ------------------------------------------------------------------------------------------

def _read_record(folder: Path) -> dict | None:
    try:
        rec = json.loads((folder / RECORD).read_text())
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and rec.get("version") == RECORD_VERSION else None


def up_to_date(task: FlightTask) -> dict | None:
    """The flight's record when it need not be redone, else None.

    Redone unless the record exists, is newer than plan.toml, and was made from the same
    plan text and options (:meth:`FlightTask.options`).  A ``failed`` record is redone.
    """
    folder = Path(task.folder)
    rec = _read_record(folder)
    if rec is None or rec.get("status") == "failed" or rec.get("options") != task.options():
        return None
    try:
        if (folder / RECORD).stat().st_mtime_ns <= (folder / "plan.toml").stat().st_mtime_ns:
            return None
    except OSError:
        return None
    return rec


def _write_plan(task: FlightTask) -> Path:
    """plan.toml, rewritten only when its text changed (its time is the input's time)."""
    path = Path(task.folder) / "plan.toml"
    try:
        same = path.read_text() == task.plan_text
    except (OSError, UnicodeDecodeError):
        same = False
    if not same:
        atomic_write_text(path, task.plan_text)
    return path


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, TetradError) else f"internal error: {type(exc).__name__}: {text}"


def _figures(folder: Path, kind: str) -> dict:
    """The flight's figures from FLTST's performance.json and GTONYK's tiltdrift.json."""
    fig = {name: None for name in FIGURES}
    perf_path, td_path = folder / "performance.json", folder / "tiltdrift.json"
    if perf_path.is_file():
        perf = json.loads(perf_path.read_text())
        for name, key in _PERFORMANCE_KEYS.items():
            fig[name] = perf.get(key)
    if td_path.is_file():
        td = json.loads(td_path.read_text())
        if kind == "lab" and isinstance(td.get("velocity"), dict):
            # a static run: the recorded velocity is the error itself (GTONYK velocity mode)
            td_fit = td["velocity"]
        else:
            td_fit = td
        fig["error_growth_kn"] = td_fit.get("error_growth_knots")
        for axis in ("north", "east"):
            fig[f"{axis}_drift_deg_per_hr"] = td_fit.get(axis, {}).get("drift_deg_per_hr")
            fig[f"{axis}_tilt_deg"] = td_fit.get(axis, {}).get("tilt_deg")
        for name, v in (td.get("parity_counts") or {}).items():
            if name in fig:
                fig[name] = v
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in fig.items()}


def _stages(task: FlightTask, plan_path: Path, stage_codes: dict, timings: dict, notes: dict,
            cpu_timings: dict | None = None) -> None:
    """Simulate and reduce one flight; every stage's exit code into ``stage_codes``, its
    wall-clock seconds into ``timings`` and its CPU seconds (this process) into ``cpu_timings``."""
    cpu_timings = {} if cpu_timings is None else cpu_timings
    from navsim.simulate import simulate

    folder = Path(task.folder)
    argv = ["tetrad", "campaign", task.flight_id, "--seed", str(task.seed)]

    def timed(name, func, *a, **kw):
        t0, c0 = time.perf_counter(), time.process_time()
        notes["running"] = name
        try:
            res = func(*a, **kw)
        finally:
            timings[name] = time.perf_counter() - t0
            cpu_timings[name] = time.process_time() - c0
        del notes["running"]
        code = int(getattr(res, "exit_code", EXIT_OK))
        stage_codes[name] = code
        if code != EXIT_OK:
            text = (getattr(res, "stderr", "") or "") + "\n".join(getattr(res, "lines", []) or [])
            text = text or getattr(res, "stdout", "") or ""
            # the folder as its name: the same flight gives the same record wherever it ran
            notes[name] = " ".join(text.replace(str(folder), folder.name).split())[:300]
        return res

    timed("simulate", simulate, plan_path, folder, seed=simulation_seed(task.flight_id, task.seed),
          faults=task.faults, argv=argv)
    from pipeline import fltst, gtonyk

    timed("fltst", fltst.run, folder / "tape.tap", folder, argv=argv)
    # the stages' own plots (plots/dmetoo.png, plots/gtonyk.png) only when asked for: drawing
    # them was 1-3 s of a flight's 6-10 s of CPU (docs/campaign.md, "Cost")
    if task.kind == "lab":
        timed("gtonyk", gtonyk.run, folder, reference="static", mode="both", argv=argv, plot=task.plots)
    else:
        from pipeline import dmetoo

        timed("dmetoo", dmetoo.run, folder, argv=argv, plot=task.plots)
        timed("gtonyk", gtonyk.run, folder, argv=argv, plot=task.plots)
    if task.plots:
        from pipeline import mygraf, yprgrf

        timed("yprgrf", yprgrf.run, folder, argv=argv)
        if task.kind != "lab":
            from pipeline import llplot

            timed("llplot", llplot.run, folder, argv=argv)
        timed("mygraf", mygraf.run, folder, argv=argv)


def run_flight(task: FlightTask) -> dict:
    """Simulate and reduce one flight (or read its record back when up to date).

    The task a dask worker runs; it never raises for the flight's own problems (they
    become a ``failed`` record), so one bad flight costs no other.

    Returns
    -------
    dict : the record written to ``campaign-flight.json``: ``version``, ``name``,
        ``flight_id``, ``seed``, ``kind``, ``status`` (``ok``, ``degraded``, ``failed``),
        ``reason`` (one line, empty when ok), ``stages`` (stage -> exit code),
        ``figures`` (:data:`FIGURES`), ``row`` (the campaign row), ``options``,
        ``timings_s`` (seconds per stage) and ``cpu_s``.
    """
    os.environ.setdefault("MPLBACKEND", "Agg")
    folder = Path(task.folder)
    folder.mkdir(parents=True, exist_ok=True)
    plan_path = _write_plan(task)
    rec = up_to_date(task)
    if rec is not None:
        return rec
    stage_codes, timings, cpu_timings, notes = {}, {}, {}, {}
    cpu0 = time.process_time()
    status, reason = "ok", ""
    try:
        _stages(task, plan_path, stage_codes, timings, notes, cpu_timings)
    except Exception as exc:  # noqa: BLE001 - a flight's failure is recorded, not raised
        # the folder as its name (as in the notes): the same record wherever the flight ran
        why = _one_line(exc).replace(str(folder), folder.name)
        status, reason = "failed", f"{notes.pop('running', 'campaign')}: {why}"
    figures = _figures(folder, task.kind) if status != "failed" or stage_codes else {name: None for name in FIGURES}
    lost = {"lost_records": 0, "lost_blocks": 0}
    findings: dict = {}
    try:
        lost = lost_data(folder)
        if status == "ok":
            findings = _state_findings(folder)
            reasons = assess(kind=task.kind, references=task.row.get("references", ""), figures=figures,
                             findings=findings, stage_codes=stage_codes, notes=notes,
                             accel_parity_scale=_accel_parity_scale(task.row))
            if reasons:
                status, reason = "degraded", "; ".join(reasons)
    except TetradError as exc:               # a stage's file that cannot be read
        status, reason = ("failed", f"campaign: {_one_line(exc).replace(str(folder), folder.name)}") \
            if status == "ok" else (status, reason)
    notes.pop("running", None)
    rec = {
        "version": RECORD_VERSION, "name": task.name, "flight_id": task.flight_id, "seed": task.seed,
        "kind": task.kind, "status": status, "reason": reason, "stages": stage_codes, "stage_notes": notes,
        **lost, "checks": findings, "figures": figures,
        "row": task.row, "options": task.options(),
        "timings_s": timings, "cpu_timings_s": cpu_timings, "cpu_s": time.process_time() - cpu0,
    }
    atomic_write_json(folder / RECORD, rec)
    return rec


def _state_findings(folder: Path) -> dict:
    """:func:`pipeline.campaign.status.state_findings` of the flight's state.parquet ({} without one)."""
    path = folder / "state.parquet"
    if not path.is_file():
        return {}
    from tetradcore.io import read_parquet

    return state_findings(read_parquet(path, required=STATE_COLUMNS, columns=STATE_COLUMNS + SUSPECT_COLUMNS + PARITY_COLUMNS))


def _accel_parity_scale(row: dict) -> float:
    """Recorded accelerometer-parity counts per sensor count of the row's era (10 in 1977)."""
    import datetime as _dt

    from tapeformat.era import ACCEL_PARITY_RECORD_SCALE, era_of

    try:
        date = _dt.date.fromisoformat(str(row.get("date")))
    except ValueError:
        date = None
    return float(ACCEL_PARITY_RECORD_SCALE[era_of(str(row.get("aircraft", "")), date)])


def failed_record(task: FlightTask, reason: str) -> dict:
    """The record of a flight whose task itself was lost (its workers kept dying)."""
    return {"version": RECORD_VERSION, "name": task.name, "flight_id": task.flight_id, "seed": task.seed,
            "kind": task.kind, "status": "failed", "reason": reason, "stages": {}, "stage_notes": {},
            "lost_records": 0, "lost_blocks": 0, "checks": {}, "figures": {name: None for name in FIGURES}, "row": task.row, "options": task.options(),
            "timings_s": {}, "cpu_timings_s": {}, "cpu_s": 0.0}


# ------------------------------------------------------------------------------------------
# the campaign
# ------------------------------------------------------------------------------------------

def connect(scheduler: str | None, workers: int):
    """A dask client: on an existing scheduler at ``scheduler``, else on a new local cluster.

    Raises
    ------
    TetradError : the scheduler cannot be reached within :data:`CONNECT_TIMEOUT_S`
        ("cannot reach the scheduler at ADDR: why"), or ``workers`` is not positive.
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES})
    if scheduler:
        try:
            return Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            why = " ".join(str(exc).split()) or type(exc).__name__
            raise TetradError(f"cannot reach the scheduler at {scheduler}: {why}") from None
    if int(workers) < 1:
        raise TetradError(f"--workers {workers}: must be at least 1 (0: serial, in this process)")
    cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(cluster)


def _bar(total: int, progress: bool | None):
    show = sys.stderr.isatty() if progress is None else bool(progress)
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=total, file=sys.stderr, unit="flight", desc="campaign", leave=False)


def run_tasks(tasks: Sequence[FlightTask], *, workers: int = 2, scheduler: str | None = None,
              progress: bool | None = None) -> dict[str, dict]:
    """Run the tasks (serially with ``workers=0`` and no scheduler); records by folder name."""
    out: dict[str, dict] = {}
    if not tasks:
        return out
    bar = _bar(len(tasks), progress)
    try:
        if not scheduler and int(workers) == 0:
            for t in tasks:
                out[t.name] = run_flight(t)
                if bar is not None:
                    bar.update(1)
            return out
        from distributed import as_completed

        client = connect(scheduler, workers)
        try:
            futures = {client.submit(run_flight, t, pure=False): t for t in tasks}
            for fut in as_completed(futures):
                t = futures[fut]
                try:
                    out[t.name] = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: the flight fails alone
                    out[t.name] = failed_record(t, _one_line(exc))
                if bar is not None:
                    bar.update(1)
        finally:
            cluster = client.cluster
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        if bar is not None:
            bar.close()
    return out


def run_campaign(rows: Sequence, out_dir, *, seeds: int = 1, workers: int = 2, scheduler: str | None = None,
                 plots: bool = False, progress: bool | None = None, plan_toml: Callable | None = None,
                 faults: str = "typical", summary: bool = True) -> CampaignResult:
    """Simulate and reduce every row and seed of a campaign into ``out_dir``; its summary.

    Parameters
    ----------
    rows : campaign rows (:class:`reference.campaign.CampaignRow`, or anything with the
        same fields).
    out_dir : the campaign folder (one flight folder per row and seed, the summary files).
    seeds : seeds per row (Monte Carlo); folders ``<flight_id>-s<seed>`` when more than 1.
    workers : processes of the local cluster; 0 runs every flight in this process, one
        after the other (no dask).
    scheduler : address of an existing dask scheduler (``tcp://host:8786``) instead.
    plots : also draw the optional plots of every flight.
    progress : progress bar on stderr (None: when stderr is a terminal).
    plan_toml : row -> plan TOML text (default :func:`pipeline.campaign.flights.plan_toml`).
    faults : tape-fault preset of the simulations.
    summary : write campaign.parquet, campaign.txt and plots/ (:mod:`pipeline.campaign.summary`).

    Returns
    -------
    CampaignResult

    Raises
    ------
    TetradError : bad input (a row without a plan, bad ``seeds``/``workers``/``faults``),
        an unreachable scheduler, an unusable output folder.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TetradError(f"{out}: exists and is not a folder")
    tasks = make_tasks(rows, out, seeds=seeds, faults=faults, plots=plots, plan_toml=plan_toml)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TetradError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None
    reused, todo = {}, []
    for t in tasks:
        rec = up_to_date(t) if (Path(t.folder) / "plan.toml").is_file() else None
        if rec is not None:
            reused[t.name] = rec
        else:
            todo.append(t)
    done = run_tasks(todo, workers=workers, scheduler=scheduler, progress=progress)
    records = [reused.get(t.name) or done[t.name] for t in tasks]
    result = CampaignResult(out_dir=out, records=records, redone=[t.name for t in todo],
                            reused=[t.name for t in tasks if t.name in reused])
    if summary:
        from pipeline.campaign.summary import write_summary

        result.paths.update(write_summary(result, plots=True))
    result.wall_s, result.cpu_s = time.perf_counter() - t0, time.process_time() - c0
    return result
