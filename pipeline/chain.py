"""``tetrad run DIR``: every stage after the simulation over one flight folder, in one process.

``make`` runs each stage as its own process, so that a change re-runs only what depends
on it; each process pays the imports again (numpy, pandas, pyarrow, numba, matplotlib:
about half of the demo's CPU time).  This runs the same chain as the
Makefile's demo rules, with the same options, in one process over a folder that holds
``tape.tap`` (as ``tetrad simulate`` leaves it):

quicklook (``--every 60``, into ``quicklook.txt``), fltst, then for a flight dmetoo,
yprgrf, llplot, gtonyk (DME residuals), for a laboratory run (header aircraft ``LAB``)
yprgrf and gtonyk against the rest position (``--reference static --mode both``), then
mygraf, foorea and the flight report.

Like make's demo, a stage that ends degraded (exit 1) does not stop the chain; a stage
that refuses its input (:class:`tetradcore.errors.TetradError`) stops it there, naming
the stage.  The exit code is the worst of the stages'.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.flightdir import open_folder
from pipeline.results import StageResult
from tetradcore.errors import EXIT_OK, TetradError
from tetradcore.io import atomic_write_text

STAGE = "run"
#: The stages a flight runs, in order (a laboratory run leaves out those that need the DME).
FLIGHT_STEPS = ("quicklook", "fltst", "dmetoo", "yprgrf", "llplot", "gtonyk", "mygraf", "foorea", "report")
LAB_STEPS = ("quicklook", "fltst", "yprgrf", "gtonyk", "mygraf", "foorea", "report")
#: The options make's rules give (Makefile, "the reduction chain").
QUICKLOOK_EVERY = 60


@dataclass(kw_only=True)
class ChainResult(StageResult):
    """What ``tetrad run`` did.

    Attributes
    ----------
    folder : the flight folder.
    lab : True for a laboratory run (no DME stages).
    codes : exit code of every stage run, in order.
    seconds : wall time of every stage, s.
    cpu_seconds : CPU time of every stage (this process, all threads), s.
    """

    folder: Path
    lab: bool
    codes: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    cpu_seconds: dict[str, float] = field(default_factory=dict)


def _is_lab(folder: Path) -> bool:
    """A laboratory run: FLTST's header.json names the motion table (aircraft ``LAB``)."""
    import json

    try:
        header = json.loads((folder / "header.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(header, dict) and str(header.get("aircraft", "")).strip().upper() == "LAB"


def _step(name: str, folder: Path, argv: list[str]) -> StageResult:
    """Run one stage's library ``run`` with make's options."""
    mod = importlib.import_module(f"pipeline.{name}")
    tape = folder / "tape.tap"
    if name == "quicklook":
        res = mod.run(tape, every=QUICKLOOK_EVERY, argv=argv)
        atomic_write_text(folder / "quicklook.txt", res.stdout)
        res.stdout = ""
        return res
    if name == "fltst":
        return mod.run(tape, folder, argv=argv)
    if name == "gtonyk" and _is_lab(folder):
        return mod.run(folder, reference="static", mode="both", argv=argv)
    return mod.run(folder, argv=argv)


def _warnings(res) -> str:
    """What a stage's command prints on stderr: its ``stderr`` text (FLTST: the line of each
    degraded run)."""
    if hasattr(res, "stderr"):
        return (res.stderr or "").rstrip("\n")
    return "\n".join(r.line for r in getattr(res, "runs", ()) if r.degraded)


def run(folder, *, argv: list[str] | None = None) -> ChainResult:
    """Reduce a simulated (or recorded) flight folder through every stage, in one process.

    Parameters
    ----------
    folder : the flight folder holding ``tape.tap`` (``truth.parquet`` too when simulated).
    argv : the command line, recorded in every output's provenance.

    Returns
    -------
    ChainResult
        ``stdout``: one line per stage (its exit code and time); ``stderr``: what the
        stages said of a degraded result.

    Raises
    ------
    TetradError
        No such folder or no tape in it; or a stage refused its input (the message names it).
    """
    d = open_folder(folder)
    if not (d / "tape.tap").is_file():
        raise TetradError(f"{d}: no tape.tap (simulate a plan into it first: tetrad simulate PLAN -o {d})")
    argv = list(argv or [])
    out = ChainResult(folder=d, lab=False)
    lines, errs = [], []
    steps = FLIGHT_STEPS
    for name in FLIGHT_STEPS:
        if name not in steps:
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            res = _step(name, d, argv)
        except TetradError as exc:
            raise TetradError(f"{name}: {exc}") from None
        out.seconds[name] = time.perf_counter() - t0
        out.cpu_seconds[name] = time.process_time() - c0
        out.codes[name] = int(res.exit_code)
        written = res.paths or {}
        items = written.items() if isinstance(written, dict) else ((Path(p).name, p) for p in written)
        out.paths.update({f"{name}.{k}": Path(p) for k, p in items})
        said = _warnings(res)
        if said:
            errs.append(said)
        state = "ok" if res.exit_code == EXIT_OK else "degraded (see above)" if res.degraded else f"exit {res.exit_code}"
        lines.append(f"  {name:<10} {state:<22} {out.seconds[name]:6.2f} s  {out.cpu_seconds[name]:6.2f} s CPU")
        if name == "fltst" and _is_lab(d):
            out.lab, steps = True, LAB_STEPS
    total, total_cpu = sum(out.seconds.values()), sum(out.cpu_seconds.values())
    out.stdout = "\n".join([f"tetrad run {d}: {'laboratory run' if out.lab else 'flight'}, "
                            f"{len(out.codes)} stages in one process", *lines,
                            f"  {'total':<10} {'':<22} {total:6.2f} s  {total_cpu:6.2f} s CPU"]) + "\n"
    out.stderr = "\n".join(errs) + ("\n" if errs else "")
    out.exit_code = max(out.codes.values(), default=EXIT_OK)
    return out
