"""``tetrad run DIR``: every stage after the simulation over one flight folder, on both cores, incrementally.

``make`` runs each stage as its own process, so that a change re-runs only what depends
on it; each process pays the imports again (numpy, pandas, pyarrow, numba, matplotlib:
about half of the demo's CPU time).  This runs the same chain as the Makefile's rules,
with the same options, over a folder that holds ``tape.tap`` (as ``tetrad simulate``
leaves it), paying the imports once:

quicklook (``--every 60``, into ``quicklook.txt``), fltst, then for a flight dmetoo,
yprgrf, llplot, gtonyk (DME residuals), for a laboratory run (header aircraft ``LAB``)
yprgrf and gtonyk against the rest position (``--reference static --mode both``), then
mygraf, foorea and the flight report.

The stage graph
---------------
:data:`STAGES` is the one table of the chain: every stage with the files it reads and
writes (and, as the Makefile, the code files whose change re-runs it).  A stage needs
the stages that write one of its inputs (the report: every other stage), so on the
default flight::

    tape -> quicklook
    tape -> fltst -> dmetoo -> yprgrf, llplot, gtonyk --\\
                 \\-> mygraf, foorea ------------------- -> report

Schedule
--------
With ``jobs`` = 1 the stages run in this process in the table's order (the serial
order of make's demo).  With ``jobs`` = N > 1 the process is a list scheduler: whenever
fewer than N stages run and a stage's inputs are done, it forks a child that runs the
ready stage of the longest remaining path (:func:`priorities`: the sum of the rough
costs :attr:`Stage.cost_s` down to the report), e.g. dmetoo on one core while mygraf
then foorea run on the other, then yprgrf and llplot side by side.  A stage with a part
that needs fewer inputs (:attr:`Stage.ahead`: the report's interactive time series, which
read only STATE, truth, DMETOO's residuals and the header) has that part run as a step of
its own (``report.ahead``, :func:`_prepare`) once those inputs are done, beside the other
stages; its value (the page drawn so far, a few MB) comes back through the pipe, and the
stage's own child, forked later, inherits it (``run(folder, series=value)``; the page is the
same bytes as the report alone draws, ``tests/pipeline/test_report.py``).  The children are
forked (``multiprocessing.get_context("fork")``) from a process that has imported what
they use: while it waits, the parent imports the modules of the stages still to start,
the next first, then the libraries they draw with (:data:`PRELOAD`), one module at a
time, checking the children between two; so the imports overlap the first stages' work
(fltst and quicklook import their own modules while the parent imports the others'), and
a later child pays none of them.  Before each fork the parent freezes its
objects (:func:`gc.freeze`), so that a child's garbage collections do not touch, and copy,
the pages it inherited.

Fork safety (checked on this project's stack): the parent starts no Python thread and
reads no parquet file (its arrow thread pools are never started) before a fork; the
native threads alive at a fork (``/proc/self/task``) are OpenBLAS's idle workers
(numpy's and scipy's; OpenBLAS's own fork handler stops them, the child starts its own on
its first BLAS call) and
jemalloc's background thread (pyarrow; jemalloc's own fork handlers), and numba runs no
``parallel=True`` kernel, so its threading layer is never started; its compiled kernels
are loaded from the on-disk cache, in the parent or in the child.  (Called from a process
that runs threads of its own, e.g. a notebook's kernel, a fork copies only the calling
thread; ``jobs=1`` forks nothing.)  Each child writes its
own outputs (atomically, :mod:`tetradcore.io`), as the stage's command would: the files
are the same bytes as the serial run's (``tests/pipeline/test_chain.py``).

Incremental
-----------
A stage whose outputs all exist and are at least as new as every input that exists
(the tape included) and its code files (:func:`up_to_date`) is not run: it is printed as
"up to date" and its exit code counts as 0, as a no-op ``make`` exits 0.  ``force``
re-runs every stage.  Since a stage runs only after those it needs, each output is newer
than what it was made from, so the Makefile's pattern rules agree with ``tetrad run``
about what is up to date.

Exit code
---------
Like make's demo, a stage that ends degraded (exit 1) does not stop the chain; a stage
that refuses its input (:class:`tetradcore.errors.TetradError`) stops it there, naming
the stage (the stages already running finish, no new one starts); a child that crashes
(an exception that is our bug, or a signal) stops it likewise, as one line, exit 3
(:class:`StageCrashed`; a Python traceback is printed by the child first).  The exit
code is the worst of the stages'.
"""

from __future__ import annotations

import importlib
import os
import resource
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.flightdir import open_folder
from pipeline.results import StageResult
from pipeline.tables import LAB_AIRCRAFT
from tetradcore.errors import EXIT_INTERNAL, EXIT_OK, TetradError
from tetradcore.io import atomic_write_text

STAGE = "run"
#: The options make's rules give (Makefile, "the reduction chain").
QUICKLOOK_EVERY = 60
#: Inputs standing for "every other stage's outputs" (the report shows them all).
EVERY_OUTPUT = "*"
#: Folder inputs the simulation writes (not a stage of the chain).
TAPE = "tape.tap"


@dataclass(frozen=True)
class Stage:
    """One stage of the chain: what it reads and writes in the flight folder.

    Attributes
    ----------
    name : the stage (module ``pipeline.<name>``, command ``tetrad <name>``).
    inputs : the folder files it reads (those absent are ignored, e.g. no truth.parquet on a
        recorded flight); :data:`EVERY_OUTPUT` for every other stage's outputs.
    outputs : the files it always writes; make's target(s) for the stage first.
    sources : the code files (globs under ``pipeline/``) whose change re-runs it, as the
        Makefile's prerequisites.
    flight_only : left out of a laboratory run (no DME).
    cost_s : rough CPU time on the default flight, s: it only orders the ready stages.
    ahead : the inputs of the part of the stage that can be done before all its inputs
        exist: its module's ``prepare(folder)``, whose value ``run(folder, series=value)``
        takes (the report's time series, :func:`pipeline.report.prepare`).  With jobs > 1
        the chain runs it in a child of its own as soon as the stages writing these are done
        (the step :func:`ahead_name`, costing ``ahead_cost_s``), beside the others.
    """

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    sources: tuple[str, ...] = ()
    flight_only: bool = False
    cost_s: float = 1.0
    ahead: tuple[str, ...] = ()
    ahead_cost_s: float = 0.0


#: The chain, in the serial order (make's demo).  The one table of stage -> inputs, outputs.
STAGES: tuple[Stage, ...] = (
    Stage("quicklook", (TAPE,), ("quicklook.txt",), cost_s=0.1),
    Stage("fltst", (TAPE,), ("state.parquet", "fast.parquet", "fltst.txt", "header.json", "decode.json",
                             "performance.json"),
          sources=("fltst.py", "decode/*.py", "fastrepair.py", "tables.py", "suspects.py"), cost_s=1.0),
    Stage("dmetoo", ("state.parquet", "header.json"),
          ("dme.parquet", "residuals.parquet", "dmetoo.txt", "plots/dmetoo.png"), flight_only=True, cost_s=4.4),
    Stage("yprgrf", ("state.parquet", "truth.parquet", "residuals.parquet", "header.json"), ("plots/yprgrf.png",),
          cost_s=1.1),
    Stage("llplot", ("state.parquet", "dme.parquet", "truth.parquet", "header.json"), ("plots/llplot.png",),
          flight_only=True, cost_s=1.1),
    Stage("gtonyk", ("residuals.parquet", "state.parquet", "header.json"),
          ("tiltdrift.json", "gtonyk.txt", "plots/gtonyk.png"), cost_s=0.3),
    Stage("mygraf", ("fast.parquet", "header.json", "state.parquet"),
          ("parity.parquet", "plots/mygraf-gyro.png", "plots/mygraf-accel.png", "plots/mygraf-parity.png"),
          cost_s=1.9),
    Stage("foorea", ("fast.parquet", "header.json"), ("foorea-gyro2.csv", "plots/foorea-gyro2.png"), cost_s=1.6),
    Stage("report", (EVERY_OUTPUT, "truth.parquet"), ("report.html",), sources=("report.py",), cost_s=0.2,
          ahead=("state.parquet", "truth.parquet", "residuals.parquet", "header.json"), ahead_cost_s=1.0),
)
BY_NAME = {s.name: s for s in STAGES}
#: The stages a flight runs, in the serial order (a laboratory run leaves out those that need the DME).
FLIGHT_STEPS = tuple(s.name for s in STAGES)
LAB_STEPS = tuple(s.name for s in STAGES if not s.flight_only)
#: What the stages import when they draw (lazily, inside their functions): the parent
#: imports these while it waits, so that the children it forks later share them.
PRELOAD = ("matplotlib.pyplot", "bokeh.plotting", "bokeh.models", "bokeh.layouts", "bokeh.embed",
           "bokeh.resources", "jinja2")
PACKAGE = Path(__file__).resolve().parent


class StageCrashed(TetradError):
    """A stage's child process died of our bug (an exception, or a signal): exit 3."""

    exit_code = EXIT_INTERNAL


@dataclass(kw_only=True)
class ChainResult(StageResult):
    """What ``tetrad run`` did.

    Attributes
    ----------
    folder : the flight folder.
    lab : True for a laboratory run (no DME stages).
    jobs : stages run at once at most (1: in this process).
    codes : exit code of every stage, in the serial order (0 for one up to date).
    skipped : the stages that were up to date (not run).
    started_s : when each stage run started, s after the chain started.
    seconds : wall time of every stage run, s.
    cpu_seconds : CPU time of every stage run (its process, all threads), s.
    ahead : for a stage whose part ahead ran in a child of its own (the report's time
        series): (started, wall, CPU) of that part, s; not in ``started_s``, ``seconds``,
        ``cpu_seconds``.
    wall_s, cpu_s : the whole chain's wall time, and its CPU time (this process and its
        children), s.
    """

    folder: Path
    lab: bool
    jobs: int = 1
    codes: dict[str, int] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)
    started_s: dict[str, float] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    cpu_seconds: dict[str, float] = field(default_factory=dict)
    ahead: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    wall_s: float = 0.0
    cpu_s: float = 0.0


def default_jobs() -> int:
    """Two, or the machine's core count (the cores this process may use) if smaller."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:          # pragma: no cover (not Linux)
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


def _is_lab(folder: Path) -> bool:
    """A laboratory run: FLTST's header.json names the motion table (aircraft ``LAB``)."""
    import json

    try:
        header = json.loads((folder / "header.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(header, dict) and str(header.get("aircraft", "")).strip().upper() == LAB_AIRCRAFT


def inputs_of(stage: Stage, active: tuple[Stage, ...]) -> tuple[str, ...]:
    """The folder files ``stage`` reads, :data:`EVERY_OUTPUT` expanded over the ``active`` stages."""
    out = []
    for name in stage.inputs:
        out += [o for s in active if s is not stage for o in s.outputs] if name == EVERY_OUTPUT else [name]
    return tuple(dict.fromkeys(out))


def needs(stage: Stage, active: tuple[Stage, ...]) -> set[str]:
    """The stages among ``active`` that write one of ``stage``'s inputs."""
    ins = set(inputs_of(stage, active))
    return {s.name for s in active if s is not stage and ins.intersection(s.outputs)}


def priorities(active: tuple[Stage, ...]) -> dict[str, float]:
    """Each stage's longest path to the end of the chain, its own cost included (s):
    the list schedule starts the ready stage with the largest first."""
    after = {s.name: [t for t in active if s.name in needs(t, active)] for s in active}
    level: dict[str, float] = {}
    for s in reversed(active):                  # the table is in a dependency order
        level[s.name] = s.cost_s + max((level[t.name] for t in after[s.name]), default=0.0)
    return level


def _source_files(stage: Stage) -> list[Path]:
    return [p for pattern in stage.sources for p in sorted(PACKAGE.glob(pattern))]


def up_to_date(folder: Path, stage: Stage, active: tuple[Stage, ...]) -> bool:
    """True when every output of ``stage`` exists and none is older than the tape, an
    existing input, or one of its code files (make's rule: a prerequisite newer than a
    target re-makes it)."""
    try:
        oldest = min((folder / o).stat().st_mtime_ns for o in stage.outputs)
    except FileNotFoundError:
        return False
    made_from = [folder / TAPE, *(folder / i for i in inputs_of(stage, active)), *_source_files(stage)]
    newest = max((p.stat().st_mtime_ns for p in made_from if p.exists()), default=0)
    return oldest >= newest


def stage_module(name: str) -> str:
    """The module of a stage (what the parent imports before forking it)."""
    return f"pipeline.{name}"


#: The suffix of the step that does a stage's :attr:`Stage.ahead` part.
AHEAD = ".ahead"


def ahead_name(stage: Stage) -> str:
    """The name of the step that runs ``stage``'s part ahead (``report.ahead``)."""
    return stage.name + AHEAD


def ahead_steps(active: tuple[Stage, ...]) -> dict[str, Stage]:
    """The steps run ahead of their stages among ``active`` (jobs > 1), by name: each a
    :class:`Stage` reading the owner's :attr:`Stage.ahead` inputs and writing nothing."""
    return {ahead_name(s): Stage(ahead_name(s), s.ahead, (), cost_s=s.ahead_cost_s) for s in active if s.ahead}


def _prepare(name: str, folder: Path):
    """Run stage ``name``'s part ahead: its module's ``prepare(folder)`` (with make's options,
    the defaults); the value goes to its ``run`` as ``series``."""
    return importlib.import_module(stage_module(name)).prepare(folder)


def _step(name: str, folder: Path, argv: list[str], lab: bool, **ahead) -> StageResult:
    """Run one stage's library ``run`` with make's options (``ahead``: ``series=`` the value
    of its part run ahead, :func:`_prepare`)."""
    mod = importlib.import_module(stage_module(name))
    tape = folder / TAPE
    if name == "quicklook":
        res = mod.run(tape, every=QUICKLOOK_EVERY, argv=argv)
        atomic_write_text(folder / "quicklook.txt", res.stdout)
        res.stdout, res.paths = "", {"txt": folder / "quicklook.txt"}
        return res
    if name == "fltst":
        return mod.run(tape, folder, argv=argv)
    if name == "gtonyk" and lab:
        return mod.run(folder, reference="static", mode="both", argv=argv)
    return mod.run(folder, argv=argv, **ahead)


def _warnings(res) -> str:
    """What a stage's command prints on stderr: its ``stderr`` text (FLTST: the line of each
    degraded run)."""
    if hasattr(res, "stderr"):
        return (res.stderr or "").rstrip("\n")
    return "\n".join(r.line for r in getattr(res, "runs", ()) if r.degraded)


@dataclass
class _Done:
    """What the chain keeps of a stage run (what a child sends back)."""

    code: int
    paths: dict[str, str]
    said: str
    cpu_s: float
    value: object = None            # a step run ahead: what it made (the owner's ``series``)


def _summary(res: StageResult, cpu_s: float) -> _Done:
    written = res.paths or {}
    items = written.items() if isinstance(written, dict) else ((Path(p).name, p) for p in written)
    return _Done(code=int(res.exit_code), paths={k: str(p) for k, p in items}, said=_warnings(res), cpu_s=cpu_s)


def _self_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _child(name: str, folder: Path, argv: list[str], lab: bool, conn, ahead: dict) -> None:
    """A forked child: run one stage (or a stage's part ahead, ``name`` ending in
    :data:`AHEAD`), send ``("done", _Done)``, ``("refused", message, code)`` or
    ``("crashed", message)``.  Its CPU counters start at zero at the fork."""
    try:
        if name.endswith(AHEAD):
            value = _prepare(name[:-len(AHEAD)], folder)
            conn.send(("done", _Done(code=EXIT_OK, paths={}, said="", cpu_s=_self_cpu_s(), value=value)))
            return
        res = _step(name, folder, argv, lab, **ahead)
        conn.send(("done", _summary(res, _self_cpu_s())))
    except TetradError as exc:
        conn.send(("refused", str(exc), int(exc.exit_code)))
    except KeyboardInterrupt:               # Ctrl-C reaches every process of the group: no traceback
        conn.send(("crashed", "interrupted"))
    except BaseException as exc:            # our bug: the traceback on stderr, one line to the parent
        traceback.print_exc()
        conn.send(("crashed", f"{type(exc).__name__}: {exc}".splitlines()[0]))
    finally:
        conn.close()


class _Forks:
    """The running children of the parallel schedule, and the imports done between forks."""

    def __init__(self, folder: Path, argv: list[str]):
        import multiprocessing

        self.ctx = multiprocessing.get_context("fork")
        self.folder, self.argv = folder, argv
        self.running: dict[str, tuple] = {}      # name -> (process, connection, t0)
        self.preload: list[str] = []

    def start(self, name: str, lab: bool, ahead: dict) -> None:
        import gc

        gc.freeze()             # the child's collections leave the inherited objects (and their pages) alone
        recv, send = self.ctx.Pipe(duplex=False)
        proc = self.ctx.Process(target=_child, args=(name, self.folder, self.argv, lab, send, ahead),
                                name=f"tetrad-run-{name}", daemon=True)
        proc.start()
        send.close()                                        # the child holds the only writing end
        self.running[name] = (proc, recv, time.perf_counter())

    def wait(self) -> tuple[str, tuple, float]:
        """The next stage to finish: (name, its message, wall s).  Imports what is left to
        preload while every child is busy."""
        from multiprocessing.connection import wait

        conns = {v[1]: k for k, v in self.running.items()}
        ready = wait(list(conns), timeout=0)
        while not ready and self.preload:
            importlib.import_module(self.preload.pop(0))
            ready = wait(list(conns), timeout=0)
        ready = ready or wait(list(conns))
        name = conns[ready[0]]
        proc, recv, t0 = self.running.pop(name)
        try:
            message = recv.recv()
        except EOFError:                                    # died without a word: a signal, os._exit
            message = None
        recv.close()
        proc.join()
        wall = time.perf_counter() - t0
        if message is None:
            code = proc.exitcode
            how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"
            message = ("crashed", f"its process ended without a result ({how})")
        return name, message, wall


class _Chain:
    """One run of the chain: the active stages, what is done, and the result being filled."""

    def __init__(self, folder: Path, jobs: int, force: bool, argv: list[str]):
        self.d, self.jobs, self.force, self.argv = folder, jobs, force, argv
        self.lab = False
        self.done: dict[str, _Done | None] = {}            # None: up to date
        self.out = ChainResult(folder=folder, lab=False, jobs=jobs)
        self.t0 = time.perf_counter()
        self._activate(STAGES)

    def _activate(self, active: tuple[Stage, ...]) -> None:
        """The stages of this run (and with jobs > 1 the steps run ahead of them), ranked."""
        self.active = active
        self.aheads = ahead_steps(active) if self.jobs > 1 else {}
        self.rank = (priorities(active) if self.jobs > 1 else {s.name: -i for i, s in enumerate(active)})
        for name, step in self.aheads.items():               # then the rest of its stage's path
            self.rank[name] = step.cost_s + self.rank[name[:-len(AHEAD)]]

    def _needs(self, stage: Stage) -> set[str]:
        """What ``stage`` (or a step ahead) waits for: the stages writing its inputs, and its
        own step ahead if it has one."""
        own = ahead_name(stage)
        return needs(stage, self.active) | ({own} if own in self.aheads else set())

    def ready(self, running) -> list[Stage]:
        waiting = [s for s in (*self.active, *self.aheads.values()) if s.name not in self.done and s.name not in running]
        ok = [s for s in waiting if self._needs(s) <= set(self.done)]
        return sorted(ok, key=lambda s: -self.rank[s.name])

    def finish(self, name: str, done: _Done | None, wall_s: float = 0.0) -> None:
        """Record a stage done (``None``: up to date); after fltst, the flight's kind."""
        self.done[name] = done
        if name in self.aheads:
            if done is not None:
                self.out.ahead[name[:-len(AHEAD)]] = (self.out.started_s.pop(name), wall_s, done.cpu_s)
            return
        if done is not None:
            self.out.seconds[name] = wall_s
            self.out.cpu_seconds[name] = done.cpu_s
            self.out.paths.update({f"{name}.{k}": Path(p) for k, p in done.paths.items()})
        else:
            self.out.skipped.append(name)
        if name == "fltst" and _is_lab(self.d):
            self.lab = self.out.lab = True
            self._activate(tuple(s for s in STAGES if not s.flight_only))

    def skip_if_up_to_date(self, stage: Stage) -> bool:
        """Record ``stage`` up to date if it is (a step ahead: if its stage is)."""
        owner = BY_NAME[stage.name[:-len(AHEAD)]] if stage.name in self.aheads else stage
        if self.force or not up_to_date(self.d, owner, self.active):
            return False
        self.finish(stage.name, None)
        return True

    def ahead_of(self, name: str) -> dict:
        """What stage ``name``'s run takes from its step ahead: ``{"series": value}``, or nothing."""
        done = self.done.get(name + AHEAD)
        return {"series": done.value} if done is not None else {}

    def preload(self, running) -> list[str]:
        """What the parent imports while it waits: the modules of the stages still to start,
        the next first (by :func:`priorities`), then the libraries they draw with."""
        later = sorted((s for s in self.active if s.name not in self.done and s.name not in running),
                       key=lambda s: -self.rank[s.name])
        have = _imported()
        return [m for m in dict.fromkeys([*(stage_module(s.name) for s in later), *PRELOAD]) if m not in have]

    def serial(self) -> None:
        """jobs = 1: every stage in this process, in the table's order."""
        while todo := self.ready(()):
            stage = todo[0]
            if self.skip_if_up_to_date(stage):
                continue
            self.out.started_s[stage.name] = time.perf_counter() - self.t0
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                res = _step(stage.name, self.d, self.argv, self.lab)
            except TetradError as exc:
                raise TetradError(f"{stage.name}: {exc}") from None
            self.finish(stage.name, _summary(res, time.process_time() - c0), time.perf_counter() - t0)

    def parallel(self) -> None:
        """jobs > 1: a list schedule over forked children (see the module's docstring)."""
        import gc

        try:
            self._parallel()
        finally:
            gc.unfreeze()               # a long-lived caller (a notebook) collects them again

    def _parallel(self) -> None:
        forks = _Forks(self.d, self.argv)
        stop: TetradError | None = None
        while True:
            todo = [] if stop else self.ready(forks.running)
            if todo and len(forks.running) < self.jobs:
                stage = todo[0]
                if not self.skip_if_up_to_date(stage):
                    self.out.started_s[stage.name] = time.perf_counter() - self.t0
                    forks.start(stage.name, self.lab, self.ahead_of(stage.name))
                    forks.preload = self.preload(forks.running)
                continue
            if not forks.running:
                break
            name, message, wall = forks.wait()
            if message[0] == "done":
                self.finish(name, message[1], wall)
            elif stop is None:              # the first failure stops the chain; the others finish
                name = name.removesuffix(AHEAD)             # the stage whose part ahead failed
                stop = (TetradError(f"{name}: {message[1]}") if message[0] == "refused"
                        else StageCrashed(f"{name}: crashed: {message[1]}"))
                if message[0] == "refused":
                    stop.exit_code = message[2]
        if stop is not None:
            raise stop

    def result(self) -> ChainResult:
        out = self.out
        for s in self.active:
            if s.name in self.done:
                d = self.done[s.name]
                out.codes[s.name] = EXIT_OK if d is None else d.code
        out.skipped = [name for name in out.codes if self.done[name] is None]
        out.wall_s = time.perf_counter() - self.t0
        lines, errs = [], []
        for name in out.codes:
            d = self.done[name]
            if d is None:
                lines.append(f"  {name:<10} {'up to date':<22}")
                continue
            if d.said:
                errs.append(d.said)
            state = "ok" if d.code == EXIT_OK else "degraded (see above)" if d.code == 1 else f"exit {d.code}"
            at = f"  at {out.started_s[name]:5.2f} s" if self.jobs > 1 else ""
            if name in out.ahead:
                t, wall, cpu = out.ahead[name]
                at += f"; ahead {wall:.2f} s, {cpu:.2f} s CPU at {t:.2f} s"
            lines.append(f"  {name:<10} {state:<22} {out.seconds[name]:6.2f} s  {out.cpu_seconds[name]:6.2f} s CPU{at}")
        ran = len(out.codes) - len(out.skipped)
        how = "in one process" if self.jobs == 1 else f"on {self.jobs} processes"
        kind = "laboratory run" if out.lab else "flight"
        head = f"tetrad run {self.d}: {kind}, {len(out.codes)} stages, {ran} run {how}"
        if out.skipped:
            head += f", {len(out.skipped)} up to date"
        out.stdout = "\n".join([head, *lines, f"  {'total':<10} {'':<22} {out.wall_s:6.2f} s  {out.cpu_s:6.2f} s CPU"
                                "  (wall; CPU of every process)"]) + "\n"
        out.stderr = "\n".join(errs) + ("\n" if errs else "")
        out.exit_code = max(out.codes.values(), default=EXIT_OK)
        return out


def _imported() -> set[str]:
    import sys

    return set(sys.modules)


def run(folder, *, jobs: int | None = None, force: bool = False, argv: list[str] | None = None) -> ChainResult:
    """Reduce a simulated (or recorded) flight folder through every stage.

    Parameters
    ----------
    folder : the flight folder holding ``tape.tap`` (``truth.parquet`` too when simulated).
    jobs : stages run at once at most (default :func:`default_jobs`); 1 runs them in this
        process in the serial order.
    force : run every stage, even those up to date.
    argv : the command line, recorded in every output's provenance.

    Returns
    -------
    ChainResult
        ``stdout``: one line per stage (its exit code, wall and CPU time, or "up to date");
        ``stderr``: what the stages said of a degraded result.

    Raises
    ------
    TetradError
        No such folder or no tape in it, ``jobs`` < 1; or a stage refused its input (the
        message names it).
    StageCrashed
        A stage's child process crashed (exit 3; the message names the stage).
    """
    d = open_folder(folder)
    if not (d / TAPE).is_file():
        raise TetradError(f"{d}: no tape.tap (simulate a plan into it first: tetrad simulate PLAN -o {d})")
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise TetradError(f"--jobs {jobs}: must be at least 1")
    chain = _Chain(d, jobs, force, list(argv or []))
    c0 = _self_cpu_s() + _children_cpu_s()
    try:
        chain.serial() if jobs == 1 else chain.parallel()
    finally:
        chain.out.cpu_s = _self_cpu_s() + _children_cpu_s() - c0
    return chain.result()
