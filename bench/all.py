"""Every bench in bench/ (quick mode where a bench has one), then one summary table.

``make bench`` runs this. Each bench runs as a child process; its wall time and CPU time
(the child's user + system, from ``resource.getrusage(RUSAGE_CHILDREN)``) are measured
here, its headline figures are read from what it prints (:data:`BENCHES`: a pattern per
figure), and the table lists each figure with its target, its ratio to the baseline (the
figure before the performance work: issue "Performance and scale", and ``tetrad run`` on
the default flight measured before the start-up work) and pass/fail. The machine is
shared, so CPU time is the fairer clock; the load average is printed with the table.

Besides the benches, ``demo`` times ``tetrad run --jobs 2`` (every stage after the
simulation, the demo's chain, on two forked processes; every stage run, nothing up to
date) on the default flight: ``out/triangle-s1-typical`` when ``make`` has built it, else
a flight simulated into a temporary folder first.

Left out by default, as too long for a routine run (``--long`` adds them): the campaign
and the two calibrations.

Usage: .venv/bin/python bench/all.py [--only NAME,...] [--long] [--list]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FLIGHT = ROOT / "out" / "triangle-s1-typical"


@dataclass(frozen=True)
class Figure:
    """One headline figure of a bench, read from its output.

    Attributes
    ----------
    label : what it is, with its unit.
    pattern : a regular expression whose first group is the value (commas allowed).
    target : the value to reach.
    higher_is_better : True for a rate, False for a time or a size.
    baseline : the figure before the performance work, or None (no figure recorded).
    """

    label: str
    pattern: str
    target: float | None
    higher_is_better: bool
    baseline: float | None = None

    def read(self, text: str) -> float | None:
        m = re.search(self.pattern, text)
        return float(m.group(1).replace(",", "")) if m else None

    def passed(self, value: float | None) -> bool | None:
        if value is None or self.target is None:
            return None
        return value >= self.target if self.higher_is_better else value <= self.target


@dataclass(frozen=True)
class Bench:
    """A bench script, its quick-mode arguments and its figures (``long``: only with --long)."""

    name: str
    argv: tuple[str, ...]
    figures: tuple[Figure, ...]
    long: bool = False


#: ``tetrad run`` on the default flight, before this work: 22.45 s CPU, 47.8 s wall with
#: the machine's load average at 7 (2 cores); 19.4 s wall when it was quiet.
DEMO_BASELINE_CPU_S = 22.45
DEMO_BASELINE_WALL_S = 19.4

BENCHES: tuple[Bench, ...] = (
    Bench("decode", (), (
        Figure("decode, MB/s by CPU time", r"([\d.]+) MB/s CPU time", 150.0, True, 125.0),)),
    Bench("fltst", ("--skip-big", "--repeat", "3"), (
        Figure("fltst in-process, default tape, s CPU", r"in-process, default tape: [\d.]+ s wall, ([\d.]+) s CPU",
               0.15, False, 0.46),
        Figure("fltst at BER 1e-3 / clean, CPU ratio", r"/ clean: [\d.]+x wall, ([\d.]+)x CPU", 3.0, False))),
    Bench("dmetoo", (), (
        Figure("dmetoo epoch fixes/s by CPU time", r"= ([\d,]+) fixes/s", 50000.0, True, 17000.0),
        Figure("dmetoo one-hour stage in-process, s CPU", r"wall, ([\d.]+) s CPU in-process", 1.0, False))),
    Bench("navigate", ("--repeat", "2"), (
        Figure("CPU1 navigation of one hour, best s", r"best of \d+: ([\d.]+) s", 0.45, False),)),
    Bench("sensors", ("--repeat", "2"), (
        Figure("sensor simulation of one hour, s CPU", r"simulate_sensors \(truth\+counts\)\s+wall [\d.]+ s\s+cpu ([\d.]+) s",
               None, False),)),
    Bench("simulate", ("--repeat", "1"), (
        Figure("simulate, x real time by CPU", r"= (\d+)x real time", 5000.0, True, 2300.0),)),
    Bench("tape_memory", ("--mb", "50"), (
        Figure("read_tape_chunks of a 50-MB tape, peak MB", r"read_tape_chunks\s+\d+\s+\d+\s+[\d.]+\s+[\d.]+\s+(\d+)",
               None, False),)),
    Bench("faultstudy", (), (
        Figure("fault study, loading + study, s", r"for loading and the study: ([\d.]+) s", 20.0, False),)),
    Bench("demo", (), (
        # measured 2026-12-18, load average 9 (two nice-0 test workers on both cores): 18.6 s CPU,
        # 112 s wall (--jobs 1: 17.6 s CPU); main's nine-process make demo beside it: 30.9 s CPU, 144 s wall
        Figure("tetrad run --jobs 2 (demo's chain), s CPU", r"CPU ([\d.]+) s", 0.4 * DEMO_BASELINE_CPU_S, False,
               DEMO_BASELINE_CPU_S),
        Figure("tetrad run --jobs 2 (demo's chain), s wall", r"wall ([\d.]+) s", 8.0, False,
               DEMO_BASELINE_WALL_S))),
    Bench("campaign", ("--subset", "20"), (), long=True),
    Bench("calibrate_dmetoo", ("--seeds", "1-2"), (), long=True),
    Bench("calibrate_gtonyk", ("--seeds", "1-2"), (), long=True),
)


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(argv: list[str], cwd: Path, timeout_s: float = 1800.0) -> tuple[int, str, float, float]:
    """Run a child; (exit code, stdout + stderr, wall s, CPU s of the child and its children)."""
    c0, t0 = _children_cpu_s(), time.perf_counter()
    res = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout_s,
                         env={**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)})
    return res.returncode, res.stdout + res.stderr, time.perf_counter() - t0, _children_cpu_s() - c0


def run_demo() -> tuple[int, str, float, float]:
    """``tetrad run`` on a copy of the default flight's simulation outputs, in a child process."""
    with tempfile.TemporaryDirectory(prefix="tetrad-bench-demo-") as tmp:
        folder = Path(tmp) / "triangle-s1-typical"
        folder.mkdir()
        if (DEFAULT_FLIGHT / "tape.tap").is_file():
            for name in ("tape.tap", "truth.parquet", "plan.toml"):
                if (DEFAULT_FLIGHT / name).is_file():
                    shutil.copy2(DEFAULT_FLIGHT / name, folder / name)
        else:
            code, text, _, _ = _run([sys.executable, "-m", "pipeline.cli", "simulate", "triangle", "-o", str(folder),
                                     "--seed", "1", "--faults", "typical"], ROOT)
            if code != 0:
                return code, text, 0.0, 0.0
        code, text, wall, cpu = _run([sys.executable, "-m", "pipeline.cli", "run", str(folder), "--jobs", "2"], ROOT)
    # exit 1: the default flight's tape loses a record (typical faults), as in make's demo
    return (0 if code in (0, 1) else code), f"{text}\nwall {wall:.2f} s CPU {cpu:.2f} s\n", wall, cpu


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.3g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", default=None, help="comma-separated bench names (default: all but the long ones)")
    ap.add_argument("--long", action="store_true", help="also the campaign and the calibrations (long)")
    ap.add_argument("--list", action="store_true", help="list the benches and their figures, run nothing")
    args = ap.parse_args(argv)
    chosen = [b for b in BENCHES if (b.name in args.only.split(",") if args.only else args.long or not b.long)]
    if args.list:
        for b in BENCHES:
            print(f"{b.name:<18} {' '.join(b.argv):<22} {'(long) ' if b.long else ''}"
                  + "; ".join(f.label for f in b.figures))
        return 0
    rows, runs = [], []
    for b in chosen:
        print(f"== {b.name} {' '.join(b.argv)}", flush=True)
        if b.name == "demo":
            code, text, wall, cpu = run_demo()
        else:
            code, text, wall, cpu = _run([sys.executable, str(ROOT / "bench" / f"{b.name}.py"), *b.argv], ROOT)
        print(text.rstrip("\n"), flush=True)
        runs.append((b.name, code, wall, cpu))
        for f in b.figures:
            v = f.read(text)
            rows.append((f, v, f.passed(v)))
    load = os.getloadavg()
    print(f"\nSUMMARY (load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores)")
    print(f"{'bench':<18} {'exit':>4} {'wall s':>8} {'CPU s':>8}")
    for name, code, wall, cpu in runs:
        print(f"{name:<18} {code:>4} {wall:8.1f} {cpu:8.1f}")
    print()
    print(f"{'figure':<46} {'value':>9} {'target':>9} {'baseline':>9} {'/baseline':>9}  result")
    failed = False
    for f, v, ok in rows:
        ratio = v / f.baseline if v is not None and f.baseline else None
        word = "n/a" if ok is None and v is not None else "PASS" if ok else "FAIL" if ok is not None else "MISSING"
        failed |= word in ("FAIL", "MISSING")
        sign = ">=" if f.higher_is_better else "<="
        target = f"{sign}{_fmt(f.target)}" if f.target is not None else "-"
        print(f"{f.label:<46} {_fmt(v):>9} {target:>9} {_fmt(f.baseline):>9} {_fmt(ratio):>9}  {word}")
    crashed = [name for name, code, _, _ in runs if code not in (0, 1)]
    if crashed:
        print(f"benches that failed to run: {', '.join(crashed)}")
    return 1 if failed or crashed else 0


if __name__ == "__main__":
    sys.exit(main())
