"""Benchmark: `tetrad simulate` of the default flight end to end (truth, sensors, CPU1,
DME, CPU2, tape), with the share of each part.

Target: a one-hour flight in under 3 s wall on this machine, that is at least
1200x real time (aim: 5000x).  The default flight (`triangle`) is longer than an hour;
the figure is also given per hour of flight.  A first warm-up run compiles the numba
kernels (cached on disk), so the timed runs measure the steady state.

Usage: .venv/bin/python bench/simulate.py [PLAN] [--repeat N]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from navsim.simulate import PARTS, simulate  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan", nargs="?", default="triangle")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--faults", default="typical")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        simulate(args.plan, Path(tmp) / "warm", seed=1, faults=args.faults)   # compile / warm caches
        best, best_t = None, None
        for k in range(args.repeat):
            timings: dict = {}
            t0 = time.perf_counter()
            res = simulate(args.plan, Path(tmp) / f"r{k}", seed=1, faults=args.faults, timings=timings)
            wall = time.perf_counter() - t0
            if best is None or wall < best:
                best, best_t, best_res = wall, timings, res
    flown_s = sum(r.align_s + r.nav_s for r in best_res.runs)
    per_hour = best * 3600.0 / flown_s
    print(f"simulate {args.plan} (faults {args.faults}): {flown_s / 3600:.2f} h flown "
          f"({sum(r.records for r in best_res.runs)} records, {best_res.tape_bytes / 1e6:.2f} MB tape)")
    print(f"  wall {best:.3f} s (best of {args.repeat}) = {flown_s / best:.0f}x real time; "
          f"{per_hour:.3f} s per flight hour (target < 3 s, i.e. >= 1200x; aim 5000x)")
    other = best - sum(best_t.values())
    for part in PARTS:
        v = best_t.get(part, 0.0)
        print(f"  {part:<9} {v:7.3f} s  {100 * v / best:5.1f} %")
    print(f"  {'other':<9} {other:7.3f} s  {100 * other / best:5.1f} %  (plan parsing, setup)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
