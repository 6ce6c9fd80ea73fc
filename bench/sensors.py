"""Benchmark: truth and counts of a one-hour flight (576,000 samples × 8 sensors).

Prints the best-of-N wall and CPU time of :func:`navsim.sensors.simulate_sensors` over
one hour of the ``triangle`` flight (exact increments by quadrature of the analytic
trajectory, size effect, biases, noise, quantisation) and the ratio to a numpy
baseline of the same size: ``np.cumsum`` over a 576,000 × 8 float64 array.

With ``--growth``: the error-growth distribution of the default budget over 2000 draws
(R·|horizontal drift| of the least-squares gyro combination, the figure quoted in
docs/navsim.md) and, on the triangle flight (seed 1), CPU1's horizontal position error
with and without the readout errors of navsim.readout.  With ``--parity``: the parity
extrema table of docs/navsim.md ("Parity residual"): per plan, the mean over the slow
blocks of the 10-frame window-sum extrema (what the report's Tables 4 and 8 tabulate,
docs/navsim.md) and the extremes over the run, gyro and accelerometer, the
accelerometer in recorded units (1977: thousandths of a ft/s).

The ratios printed: to ``np.cumsum`` (the size baseline) and to this bench's figure
before the threaded, fused sensor path (:data:`BASELINE_CPU_S`, CPU seconds per
flight hour of ``simulate_sensors``).  ``exact increments`` run on numba's threads
(``NUMBA_NUM_THREADS``, by default the machine's cores; ``--threads`` sets it), so
their wall time can be below their CPU time; the load average is printed beside.

Run: ``.venv/bin/python bench/sensors.py [--repeat N] [--threads N] [--growth] [--parity]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
if "--threads" in sys.argv[:-1]:                 # before numba is imported
    os.environ["NUMBA_NUM_THREADS"] = sys.argv[sys.argv.index("--threads") + 1]

import numpy as np  # noqa: E402

from navsim.plans import load_plan  # noqa: E402
from navsim.sensors import simulate_sensors  # noqa: E402
from navsim.truth import build_trajectory  # noqa: E402

#: CPU seconds of ``simulate_sensors`` over one flight hour before this version (the
#: previous session's figure, one thread, quiet machine).
BASELINE_CPU_S = 1.00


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
    ap.add_argument("--growth", action="store_true", help="error growth of the budget (2000 draws) and a CPU1 check")
    ap.add_argument("--parity", action="store_true", help="parity extrema of the flights and laboratory runs")
    ap.add_argument("--threads", type=int, default=None, help="NUMBA_NUM_THREADS (set before numba loads)")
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
    print(f"  ratio to the baseline ({BASELINE_CPU_S:.2f} s cpu): cpu {sim_cpu / BASELINE_CPU_S:.2f}  "
          f"wall {sim_wall / BASELINE_CPU_S:.2f}")
    print(f"  target: under 1 s of cpu per flight hour -> {'met' if sim_cpu < 1.0 else 'NOT met'} "
          f"(aim 0.75 s: {'met' if sim_cpu <= 0.75 else 'not met'}); threads {_threads()}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    off = readout_off()
    simulate_sensors(traj, off, np.random.default_rng(2), t0, t0 + 10.0)
    off_wall, off_cpu = best_of(lambda: simulate_sensors(traj, off, np.random.default_rng(2), t0, t1), args.repeat)
    print(f"  of which readout errors (navsim.readout): cpu {sim_cpu - off_cpu:+.3f} s "
          f"(without them: wall {off_wall:.3f} s  cpu {off_cpu:.3f} s)")
    if args.growth:
        error_growth()
    if args.parity:
        parity_table()
    return 0


def _threads() -> int:
    from navsim.truth.trajectory import kernel_threads

    return kernel_threads()


def readout_off():
    """The default budget without the readout errors (quantisation-only parity)."""
    from navsim.sensors import SensorErrors

    return SensorErrors(gyro_dither_strip_residual=0.0, gyro_readout_jitter_s=0.0, gyro_sample_skew_s=0.0,
                        accel_readout_jitter_s=0.0, accel_sample_skew_s=0.0)


def error_growth(draws: int = 2000):
    """R·|horizontal drift| of the least-squares combination of the residual gyro biases."""
    from navsim.sensors import SensorErrors, draw_truth
    from tetradcore import earth
    from tetradcore.assembly.calibration import NOMINAL_AXES
    from tetradcore.units import DEG_PER_HR_RAD_PER_S, KNOT_MPS

    p = np.linalg.solve(NOMINAL_AXES.T @ NOMINAL_AXES, NOMINAL_AXES.T)
    g = []
    for seed in range(draws):
        tr = draw_truth(SensorErrors(), np.random.default_rng(seed))
        d = p @ (tr.gyro_bias_rad_s - tr.calibration.gbias_deg_per_hr * DEG_PER_HR_RAD_PER_S)
        g.append(earth.MEAN_RADIUS_M * np.hypot(d[0], d[1]) / KNOT_MPS)
    g = np.asarray(g)
    print(f"error growth of the budget, {draws} draws: {g.mean():.2f} +- {g.std(ddof=1):.2f} kn "
          f"(median {np.median(g):.2f}; report 1.96 +- 1.09)")
    for name, errs in (("with readout errors", None), ("quantisation only", readout_off())):
        err = _nav_error("triangle", 1, errs)
        print(f"  triangle seed 1, CPU1 {name}: horizontal error {err[-1]:.0f} m at the end "
              f"({err[-1] / (err.size / 40.0) * 3600 / 1852:.2f} kn mean growth), max {err.max():.0f} m")


def _flight(plan_name, seed, errors=None):
    """Sensors and CPU1 of one plan, seeded as ``tetrad simulate`` seeds run 1."""
    from navsim import simulate as sim
    from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1
    from navsim.plans import load_plan
    from navsim.sensors import errors_for_plan, simulate_sensors
    from navsim.truth import build_trajectory

    plan = load_plan(plan_name)
    rt, rs, _, _, rc = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(len(plan.runs) + 1)[0].spawn(5))
    traj = build_trajectory(plan, rt)
    srec = simulate_sensors(traj, errors_for_plan(plan) if errors is None else errors, rs)
    baro = sim.baro_altitude(traj, srec.t_s, rs)
    init = InitialConditions(plan.start_lat_rad, plan.start_lon_rad, plan.start_alt_m)
    cfg = Cpu1Config(mode=plan.runs[0].mode, align_s=-traj.t_start_s, accel_lever_m=srec.lever_arms_b_m)
    out = run_cpu1(srec.counts, srec.t_s, srec.calibration, init, cfg, sim.cpu1_failure(plan.failure),
                   baro_alt_m=baro, rng=rc)
    return plan, traj, srec, out


def _nav_error(plan_name, seed, errors):
    from tetradcore import earth

    _, traj, srec, out = _flight(plan_name, seed, errors)
    nav = np.asarray(out.nav)
    tr = traj.sample(srec.t_s[np.asarray(out.sample_index)[nav]])
    d = earth.ned_displacement_m(tr.lat_rad, tr.lon_rad, tr.alt_m, np.asarray(out.lat_rad)[nav],
                                 np.asarray(out.lon_rad)[nav], np.asarray(out.alt_m)[nav])
    return np.hypot(d[:, 0], d[:, 1])


def parity_extrema(out, accel_scale=1.0, block_frames=40):
    """(gyro, accel) dicts: mean over blocks of the window-sum max and min, and the extremes."""
    nav = np.asarray(out.nav)
    res = []
    for x, k in ((out.gpar10_counts, 1.0), (out.apar10_counts, accel_scale)):
        x = np.asarray(x)[nav] * k
        nb = x.size // block_frames
        b = x[: nb * block_frames].reshape(nb, block_frames)
        res.append({"block_max": b.max(1).mean(), "block_min": b.min(1).mean(), "max": x.max(), "min": x.min()})
    r = np.asarray(out.gpar_counts)[nav][1:]
    res.append(float(np.corrcoef(r[1:], r[:-1])[0, 1]))
    return res


def parity_table(seed: int = 1):
    from pathlib import Path

    from navsim.readout import ACCEL_PARITY_RECORD_SCALE, era_of

    plans = ["triangle", "moffett-local", str(Path(__file__).resolve().parents[1] / "tests" / "data" / "uh1b-1977.toml"),
             "lab-static", "lab-sine-0.1hz", "lab-sine-2hz", "lab-sweep"]
    print(f"parity extrema, seed {seed}, counts (block mean of the 10-frame sum's max / min; extremes over the run)")
    print(f"  {'plan':16s} {'era':8s} {'gyro block':>13s} {'gyro run':>13s} {'accel block':>14s} {'accel run':>14s} {'lag-1':>6s}")
    for name in plans:
        plan, _, _, out = _flight(name, seed)
        era = era_of(plan.aircraft, plan.date)
        g, a, rho = parity_extrema(out, ACCEL_PARITY_RECORD_SCALE[era])
        print(f"  {plan.name:16s} {era:8s} {g['block_max']:+6.2f}/{g['block_min']:+6.2f} {g['max']:+6.2f}/{g['min']:+6.2f} "
              f"{a['block_max']:+6.2f}/{a['block_min']:+7.2f} {a['max']:+6.2f}/{a['min']:+7.2f} {rho:+6.2f}")
    print("  report Table 8 (1979, UH-1H) means: gyro +3.53/-3.61, accel +1.24/-1.31; "
          "Table 4 (1977, UH-1B): gyro +3.48/-3.71, accel +14.49/-14.32")


if __name__ == "__main__":
    raise SystemExit(main())
