"""Benchmark CPU1 navigation: one hour of 160-Hz counts (576,000 samples, 144,000
40-Hz frames) through navsim.cpu1.run_cpu1, after JIT warm-up, on one core.

Input: the triangle plan's first hour (rotor vibration, turbulence) through the sensor
model (navsim.sensors, default error budget); CPU1 initialized from truth at t = 0.
Prints samples/s, the time per frame, and the speed-up over the pure-Python reference
step (navsim.cpu1.navigate.nav_step_reference) extrapolated to the same hour.

Target: under 0.45 s, i.e. at least 1.3 M samples/s.

Usage: ``python bench/navigate.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402

from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1  # noqa: E402
from navsim.cpu1.navigate import mat_ew_init, nav_step_reference, vertical_gains  # noqa: E402
from navsim.plans import load_plan  # noqa: E402
from navsim.sensors import SensorErrors, simulate_sensors  # noqa: E402
from navsim.truth import build_trajectory  # noqa: E402

TARGET_S = 0.45


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    plan = load_plan("triangle")
    traj = build_trajectory(plan, np.random.default_rng(1))
    rec = simulate_sensors(traj, SensorErrors(), np.random.default_rng(2), t_start_s=0.0,
                           t_end_s=3600.0)
    n_samples = rec.counts.shape[0] - 1
    s0 = traj.sample(np.array([0.0]))
    init = InitialConditions(float(s0.lat_rad[0]), float(s0.lon_rad[0]), float(s0.alt_m[0]),
                             heading_rad=float(s0.heading_rad[0]), roll_rad=float(s0.roll_rad[0]),
                             pitch_rad=float(s0.pitch_rad[0]), vel_ned_mps=tuple(s0.vel_ned_mps[0]))
    baro = traj.sample(rec.t_s).alt_m
    cfg = Cpu1Config(align_s=0, accel_lever_m=rec.lever_arms_b_m)

    def once():
        return run_cpu1(rec.counts, rec.t_s, rec.calibration, init, cfg, baro_alt_m=baro)

    t0 = time.perf_counter()
    out = once()                                  # JIT warm-up (or cache load)
    warm = time.perf_counter() - t0
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        out = once()
        times.append(time.perf_counter() - t0)
    best = min(times)
    n_frames = len(out)

    # pure-Python reference step, timed on a few hundred frames
    rng = np.random.default_rng(0)
    c_wb = np.eye(3)
    c_ew = np.empty((3, 3))
    mat_ew_init(init.lat_rad, init.lon_rad, 0.0, c_ew)
    vel = np.array([30.0, 5.0, 0.0])
    vc = np.array([500.0, 0.0])
    k = vertical_gains(60.0)
    dth = rng.normal(size=(4, 3)) * 1e-4
    dv = rng.normal(size=(4, 3)) * 1e-3 + [0, 0, -0.0613]
    n_ref = 300
    t0 = time.perf_counter()
    for _ in range(n_ref):
        c_wb, c_ew, vel, vc = nav_step_reference(c_wb, c_ew, vel, vc, dth, dv, 0.025, 500.0,
                                                 True, *k)
    ref_per_frame = (time.perf_counter() - t0) / n_ref

    print(f"CPU1 navigation, one hour: {n_samples} samples, {n_frames} frames")
    print(f"  first call (JIT warm-up/cache load): {warm:.2f} s")
    print(f"  best of {args.repeat}: {best:.3f} s  (median {np.median(times):.3f} s; "
          f"target < {TARGET_S} s: {'met' if best < TARGET_S else 'NOT met'})")
    print(f"  {n_samples / best / 1e6:.2f} M samples/s, {best / n_frames * 1e6:.2f} µs per frame")
    print(f"  pure-Python reference step: {ref_per_frame * 1e6:.0f} µs per frame "
          f"({ref_per_frame * n_frames:.0f} s for the hour); speed-up {ref_per_frame * n_frames / best:.0f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
