"""Benchmark: every stage's time and peak memory against flight length.

For each size a plan of that many hours (alignment included) is generated
(:func:`bench.simulate.long_plan_text`: the default flight's take-off, its circuit of
the reservoirs flown round and round, the cruise back and the landing; one run, a run
lasts at most 24 h), simulated and reduced by every stage in the order ``make`` runs
them: simulate, quicklook, fltst, dmetoo, yprgrf, llplot, gtonyk, mygraf, foorea.

Each stage runs as a child process of its own (``python -m pipeline.cli STAGE ...``,
this checkout's code); :func:`os.wait4` gives that child's own resource usage: wall
time, CPU time (user + system) and peak resident memory (``ru_maxrss``).  The plans and
flights are written under ``scale-*`` in the system's temporary folder (``--out``), never into the repository, and
are kept for a second look unless ``--clean``.  Exit 1 when a stage failed (exit other
than 0 or 1) or peaked above ``--limit-mb`` (1.5 GB).

The machine may be shared: CPU time is the figure to compare, wall time is printed
beside it.  Run it under ``nice -n 10``.

Usage: python bench/scale.py [--hours 0.5,1,2,4,8,24] [--stages dmetoo,...] [--out DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))          # this checkout's code, as the other benchmarks

#: The stages in the order make runs them, with their arguments (``{d}`` the flight folder).
STAGES = (
    ("simulate", ["simulate", "{plan}", "-o", "{d}", "--seed", "1", "--faults", "typical"]),
    ("quicklook", ["quicklook", "{d}/tape.tap", "--every", "60"]),
    ("fltst", ["fltst", "{d}/tape.tap", "-o", "{d}"]),
    ("dmetoo", ["dmetoo", "{d}"]),
    ("yprgrf", ["yprgrf", "{d}"]),
    ("llplot", ["llplot", "{d}"]),
    ("gtonyk", ["gtonyk", "{d}"]),
    ("mygraf", ["mygraf", "{d}"]),
    ("foorea", ["foorea", "{d}"]),
)
#: Alignment of the default flight (navsim/plans/triangle.toml), part of a run's hours.
ALIGN_H = 300.0 / 3600.0
#: Longest run: the time code counts one day.
MAX_RUN_H = 24.0


def _long_plan_text():
    spec = importlib.util.spec_from_file_location("bench_simulate", ROOT / "bench" / "simulate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.long_plan_text


def plan_text(hours: float, long_plan_text) -> str:
    """The plan of about ``hours`` (alignment included) in one run.  The circuit is cut
    at whole legs (up to half a leg long), so the flight asked for is shortened, a
    quarter of an hour at a time, until the run ends within the day a run may span
    (the 24-h row is the longest such flight; the table prints the hours flown)."""
    import numpy as np

    from navsim.plans import PlanError, load_plan
    from navsim.truth import build_trajectory

    ask = max(hours - ALIGN_H, 0.1)
    while True:
        text, runs = long_plan_text(ask, MAX_RUN_H)
        if runs != 1:
            raise SystemExit(f"{hours:g} h: {runs} runs; this bench flies one run (at most {MAX_RUN_H:g} h)")
        if hours < MAX_RUN_H - 2.0:         # far from the limit: no need to build the flight here
            return text
        with tempfile.TemporaryDirectory() as tmp:
            p = Path(tmp) / "p.toml"
            p.write_text(text)
            try:
                build_trajectory(load_plan(p), np.random.default_rng(0))
                return text
            except PlanError:
                ask -= 0.25


def run_stage(argv: list[str], log: Path) -> dict:
    """One stage as a child process: exit code, wall s, CPU s, peak RSS MB (its own)."""
    t0 = time.perf_counter()
    with open(log, "wb") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "pipeline.cli", *argv], stdout=fh, stderr=subprocess.STDOUT,
                                cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
        _, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {"exit": proc.returncode, "wall_s": time.perf_counter() - t0, "cpu_s": ru.ru_utime + ru.ru_stime,
            "rss_mb": ru.ru_maxrss / 1024.0}


def flight(hours: float, out: Path, stages: list[str]) -> list[tuple[str, dict]]:
    """Generate, simulate and reduce one flight of ``hours``; the rows of the table."""
    d = out / f"endurance-{hours:g}h"
    d.mkdir(parents=True, exist_ok=True)
    plan = out / f"endurance-{hours:g}h.toml"
    # in a child process: a process's peak memory counts from its parent's at the exec
    # (Linux carries the parent's high-water mark into the child's ru_maxrss), so this
    # process stays small and builds no flight itself
    subprocess.run([sys.executable, __file__, "--plan-child", str(hours), str(plan)], check=True, cwd=ROOT)
    rows = []
    for name, args in STAGES:
        if name not in stages:
            continue
        r = run_stage([a.format(plan=plan, d=d) for a in args], d / f"{name}.log")
        rows.append((name, r))
        print(f"{hours:>6g} {name:<10} {r['exit']:>4} {r['wall_s']:>8.1f} {r['cpu_s']:>8.1f} {r['rss_mb']:>8.0f}",
              flush=True)
        if r["exit"] not in (0, 1):
            print(f"       {name} failed (exit {r['exit']}), see {d / (name + '.log')}", flush=True)
            break
    tape, log = d / "tape.tap", d / "simulate.log"
    if tape.exists() and log.exists():
        flown = re.findall(r"alignment (\d+) s, navigation (\d+) s", log.read_text())
        flown_h = sum(int(a) + int(b) for a, b in flown) / 3600.0
        print(f"{hours:>6g} {'(flight)':<10} {flown_h:.2f} h flown, tape {tape.stat().st_size / 1e6:.1f} MB", flush=True)
    return rows


def main() -> int:
    if len(sys.argv) == 4 and sys.argv[1] == "--plan-child":
        Path(sys.argv[3]).write_text(plan_text(float(sys.argv[2]), _long_plan_text()))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", default="0.5,1,2,4,8,24", help="comma-separated flight hours (alignment included)")
    ap.add_argument("--stages", default=",".join(s for s, _ in STAGES), help="comma-separated stages to run")
    ap.add_argument("--out", default=os.path.join(tempfile.gettempdir(), f"scale-{os.getpid()}"), help="where the plans and flights go")
    ap.add_argument("--limit-mb", type=float, default=1500.0, help="peak memory a stage may reach")
    ap.add_argument("--warm", type=float, default=0.25, help="hours of an untimed warm-up flight first (0: none)")
    ap.add_argument("--clean", action="store_true", help="remove each flight after its row")
    args = ap.parse_args()
    out = Path(args.out)
    if ROOT in out.resolve().parents:
        raise SystemExit(f"--out {out}: not inside the repository")
    stages = args.stages.split(",")
    unknown = sorted(set(stages) - {s for s, _ in STAGES})
    if unknown:
        raise SystemExit(f"--stages: unknown {', '.join(unknown)}")
    print(f"every stage as its own process; flights under {out}; this process peaks at "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB (a child's peak counts from it)")
    print(f"{'hours':>6} {'stage':<10} {'exit':>4} {'wall s':>8} {'CPU s':>8} {'peak MB':>8}")
    if args.warm:       # a short flight first, not in the table: numba's caches filled, files cached
        print(f"(warm-up: a {args.warm:g}-h flight through the same stages, not tabulated)", flush=True)
        with contextlib.redirect_stdout(io.StringIO()):
            flight(args.warm, out / "warm", stages)
    table = {}
    for h in [float(x) for x in args.hours.split(",")]:
        table[h] = flight(h, out, stages)
        if args.clean:
            shutil.rmtree(out / f"endurance-{h:g}h", ignore_errors=True)
    hours = list(table)
    print("\npeak MB (CPU s) per stage against flight hours")
    print(f"{'stage':<10}" + "".join(f"{h:>14g}" for h in hours))
    bad = False
    for name, _ in STAGES:
        cells = []
        for h in hours:
            r = dict(table[h]).get(name)
            if r is None:
                cells.append(f"{'-':>14}")
                continue
            bad |= r["exit"] not in (0, 1) or r["rss_mb"] > args.limit_mb
            cells.append(f"{r['rss_mb']:>7.0f} ({r['cpu_s']:>4.0f})" if r["exit"] in (0, 1) else f"{'exit ' + str(r['exit']):>14}")
        if any(c.strip() != "-" for c in cells):
            print(f"{name:<10}" + "".join(cells))
    print(f"limit {args.limit_mb:.0f} MB per stage: {'MISSED' if bad else 'ok'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
