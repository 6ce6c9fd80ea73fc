"""Benchmark: truth and counts of a one-hour flight (576,000 samples × 8 sensors).

Prints the best-of-N wall and CPU time of :func:`navsim.sensors.simulate_sensors` over
one hour of the ``triangle`` flight (exact increments by quadrature of the analytic
trajectory, size effect, biases, noise, quantisation) and the ratio to a numpy
baseline of the same size: ``np.cumsum`` over a 576,000 × 8 float64 array.

Run: ``.venv/bin/python bench/sensors.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from navsim.plans import load_plan  # noqa: E402
from navsim.sensors import simulate_sensors  # noqa: E402
from navsim.truth import build_trajectory  # noqa: E402


def best_of(fn, repeat):
    wall, cpu = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    plan = load_plan("triangle")
    w0 = time.perf_counter()
    traj = build_trajectory(plan, np.random.default_rng(1))
    build_s = time.perf_counter() - w0
    t0, t1 = 0.0, 3600.0
    n = int((t1 - t0) * 160)

    simulate_sensors(traj, None, np.random.default_rng(2), t0, t0 + 10.0)   # compile / warm up
    sim_wall, sim_cpu = best_of(lambda: simulate_sensors(traj, None, np.random.default_rng(2), t0, t1),
                                args.repeat)
    edges = t0 + np.arange(n + 1) / 160.0
    inc_wall, inc_cpu = best_of(lambda: traj.increments(edges), args.repeat)
    a = np.random.default_rng(0).standard_normal((n, 8))
    cs_wall, cs_cpu = best_of(lambda: np.cumsum(a, axis=0), max(args.repeat, 5))

    print(f"trajectory build (triangle, {traj.duration_s / 3600:.2f} h, nominal model + knots): {build_s:.3f} s")
    print(f"one hour, {n} samples x 8 sensors:")
    print(f"  exact increments (truth)      wall {inc_wall:.3f} s  cpu {inc_cpu:.3f} s")
    print(f"  simulate_sensors (truth+counts) wall {sim_wall:.3f} s  cpu {sim_cpu:.3f} s")
    print(f"  np.cumsum over ({n}, 8)       wall {cs_wall:.4f} s  cpu {cs_cpu:.4f} s")
    print(f"  ratio simulate_sensors / cumsum: wall {sim_wall / cs_wall:.1f}  cpu {sim_cpu / max(cs_cpu, 1e-9):.1f}")
    print(f"  target: under 1 s on one core -> {'met' if sim_cpu < 1.0 else 'NOT met'} (cpu time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
