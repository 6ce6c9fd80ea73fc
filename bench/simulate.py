"""Benchmark: `tetrad simulate` of the default flight end to end (truth, sensors, CPU1,
DME, CPU2, tape), with the share of each part; and its scaling with flight length.

Target: at least 5000x real time in-process on the default flight (1300-3300x before
the chunked simulation).  The default flight (`triangle`) is longer than an hour; the
figure is also given per hour of flight.  A first warm-up run compiles the numba
kernels (cached on disk), so the timed runs measure the steady state.  CPU time is the
figure to compare on a shared machine; wall time is printed beside it.

``--hours 0.5,1,2,4,8,24``: the scaling table instead.  For each size a plan of that
many flight hours (the default flight's circuit of the reservoirs flown round and
round, then a landing; at most ``--max-run-hours`` per run, more as several runs on
one tape: a run never spans more than 24 h) is simulated in a child process of its
own, which reports its CPU and wall time and its peak memory (``ru_maxrss``); the
memory of a child that has only imported the simulator and warmed its kernels is
printed as the floor.

Threads: the trajectory kernels run on numba's threads (``NUMBA_NUM_THREADS``, by
default the machine's cores; ``--threads N`` sets it, 1 for everything in sequence), the
next sensor block's increments while CPU1 and the recorder use the last; CPU1's frame
loop, the DME receiver and the sensors' noise skip each on a worker thread of its own
(navsim/simulate.py).  CPU time (all threads) is what the work costs; wall time is what
the parallel parts save when the cores are free.  Both are printed, with the ratio to
the figure before the threads (:data:`BASELINE_X`) and the load average; and the CPU
time of the calling thread, the serial path: on two free cores the wall time is at
least the larger of it and half the CPU time (the bound printed), whatever the load of
a shared machine does to the measured wall time.

``--serial``: also estimate the wall time on two free cores from a loaded machine: a
sampler thread reads every ~0.5 ms each thread's state (running or runnable, or not) and
its CPU time (``/proc/self/task/*/schedstat``, ns); the CPU spent while at most one thread
of the process could run is the serial work S, the rest P could use both cores, so the
quiet wall is about S + P / 2 (best of ``--repeat``; the sampler's own CPU is left out;
an estimate, to within a few hundredths of a second: the samples are coarse).

``--command``: also time ``tetrad simulate PLAN -o DIR --seed 1 --faults P`` as a user
runs it, in a child process (its CPU time with the imports and numba's loading of the
cached kernels, which the in-process figures leave out).

Usage: .venv/bin/python bench/simulate.py [PLAN] [--repeat N] [--faults P] [--threads N] [--serial] [--command]
       .venv/bin/python bench/simulate.py --hours 0.5,1,2,4,8,24 [--chunk-s S]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
if "--threads" in sys.argv[:-1]:                 # before numba is imported (children inherit it)
    os.environ["NUMBA_NUM_THREADS"] = sys.argv[sys.argv.index("--threads") + 1]

#: Real time over CPU time of the default flight before the threaded simulation (the
#: previous session's figure; 1.744 s of CPU per flight hour).
BASELINE_X = 2064.0

#: The default flight's circuit: its legs from the first to the last 'cruise to the
#: Moffett Field DME' (index range in navsim/plans/triangle.toml's [[legs]]).
CIRCUIT = slice(3, -1)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def _table(name: str, d: dict) -> str:
    return f"[[{name}]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in d.items())


def long_plan_text(hours: float, max_run_hours: float = 12.0) -> tuple[str, int]:
    """A plan of about ``hours`` of flight in all: the default flight's take-off, its
    circuit of the reservoirs repeated (whole legs, cut where the time is reached), the
    cruise back to the Moffett Field DME and the landing; split into equal runs of at
    most ``max_run_hours`` (each run flies the plan).  Returns (TOML text, runs)."""
    import tomllib

    import numpy as np

    from navsim.plans import load_plan
    from navsim.truth import build_trajectory

    src = tomllib.loads((ROOT / "navsim" / "plans" / "triangle.toml").read_text())
    legs = src["legs"]
    head, circuit, land = legs[:CIRCUIT.start], legs[CIRCUIT], legs[-1]
    back = legs[CIRCUIT][0]                                   # cruise to the Moffett Field DME
    n_runs = max(1, int(np.ceil(hours / max_run_hours - 1e-9)))
    per_run_s = hours * 3600.0 / n_runs

    def text(leg_list, runs) -> str:
        hdr = {k: v for k, v in src.items() if not isinstance(v, (dict, list))}
        hdr["name"] = f"endurance-{hours:g}h"
        hdr["description"] = f"the default flight's circuit flown for about {hours:g} h"
        out = "".join(f"{k} = {_toml_value(v)}\n" for k, v in hdr.items())
        out += "\n[alignment]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in src["alignment"].items())
        out += "\n" + "\n".join(_table("runs", {"mode": "tetrad"}) for _ in range(runs))
        out += "\n" + "\n".join(_table("legs", leg) for leg in leg_list)
        return out

    # the legs' durations from one circuit (the flight model is deterministic; only the
    # turbulence draws from the generator)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "one.toml"
        p.write_text(text(head + circuit + [land], 1))
        traj = build_trajectory(load_plan(p), np.random.default_rng(0))
    seg = {s["leg"]: s["t_end_s"] - s["t_start_s"] for s in traj.segments}
    fixed_s = sum(seg[i + 1] for i in range(len(head))) + seg[len(legs)] + seg[len(head) + 1]
    durations = [seg[len(head) + 1 + i] for i in range(len(circuit))]
    chosen, flown = [], fixed_s
    cycle = list(range(1, len(circuit)))                      # leg 0 of the circuit is 'back'
    while True:
        j = cycle[len(chosen) % len(cycle)]
        if flown + durations[j] / 2 > per_run_s:
            break
        chosen.append(circuit[j])
        flown += durations[j]
    return text(head + [back] + chosen + ([back] if chosen else []) + [land], n_runs), n_runs


def child(plan: str, chunk_s: float | None, faults: str) -> int:
    """Simulate ``plan`` once (after a warm-up of the kernels on a short plan) and print
    one JSON line: flown hours, CPU and wall seconds, peak RSS (MB)."""
    from navsim.simulate import simulate

    kw = {} if chunk_s is None else {"chunk_s": chunk_s}
    with tempfile.TemporaryDirectory() as tmp:
        c0 = time.process_time()
        simulate("lab-static", Path(tmp) / "w", seed=1, faults=faults)    # load the kernels
        warm = time.process_time() - c0
        if plan == "-":                              # the floor: imports and warm kernels only
            print(json.dumps({"maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                              "warm_cpu_s": warm}))
            return 0
        c0, t0 = time.process_time(), time.perf_counter()
        res = simulate(plan, Path(tmp) / "o", seed=1, faults=faults, **kw)
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    flown_s = sum(r.align_s + r.nav_s for r in res.runs)
    print(json.dumps({"flown_h": flown_s / 3600, "runs": len(res.runs), "cpu_s": cpu, "wall_s": wall,
                      "records": sum(r.records for r in res.runs), "tape_mb": res.tape_bytes / 1e6,
                      "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
    return 0


def _run_child(args: list[str]) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", *args], capture_output=True, text=True,
                         cwd=ROOT)
    if out.returncode != 0:
        raise SystemExit(f"child {args} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def scaling(hours: list[float], chunk_s: float | None, faults: str, max_run_hours: float) -> int:
    fl = _run_child(["-", "", faults])
    print(f"simulate scaling (faults {faults}; chunk {chunk_s or 'default'} s; each size in a child process, "
          f"timed after a warm-up on lab-static; a child that only imported and warmed up peaks at "
          f"{fl['maxrss_mb']:.0f} MB, its warm-up took {fl['warm_cpu_s']:.2f} s CPU)")
    print(f"{'hours':>6} {'runs':>4} {'flown h':>8} {'CPU s':>8} {'wall s':>8} {'CPU s/h':>8} "
          f"{'x real (CPU)':>12} {'peak MB':>8} {'tape MB':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for h in hours:
            text, _ = long_plan_text(h, max_run_hours)
            p = Path(tmp) / f"endurance-{h:g}h.toml"
            p.write_text(text)
            r = _run_child([str(p), "" if chunk_s is None else str(chunk_s), faults])
            print(f"{h:>6g} {r['runs']:>4} {r['flown_h']:>8.2f} {r['cpu_s']:>8.2f} {r['wall_s']:>8.2f} "
                  f"{r['cpu_s'] / r['flown_h']:>8.3f} {r['flown_h'] * 3600 / r['cpu_s']:>12.0f} "
                  f"{r['maxrss_mb']:>8.0f} {r['tape_mb']:>8.2f}", flush=True)
    return 0


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        plan, chunk, faults = sys.argv[2:5]
        return child(plan, float(chunk) if chunk else None, faults)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan", nargs="?", default="triangle")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--faults", default="typical")
    ap.add_argument("--hours", help="comma-separated flight hours: the scaling table")
    ap.add_argument("--chunk-s", type=float, default=None, help="flight time simulated at a time")
    ap.add_argument("--max-run-hours", type=float, default=12.0, help="longest run of a scaling plan")
    ap.add_argument("--threads", type=int, default=None, help="NUMBA_NUM_THREADS (set before numba loads)")
    ap.add_argument("--command", action="store_true", help="also time the tetrad simulate command (child process)")
    ap.add_argument("--serial", action="store_true", help="also estimate the wall time on two free cores")
    args = ap.parse_args()
    if args.hours:
        return scaling([float(h) for h in args.hours.split(",")], args.chunk_s, args.faults, args.max_run_hours)

    from navsim.simulate import PARTS, simulate

    kw = {} if args.chunk_s is None else {"chunk_s": args.chunk_s}
    with tempfile.TemporaryDirectory() as tmp:
        simulate(args.plan, Path(tmp) / "warm", seed=1, faults=args.faults)   # compile / warm caches
        best, best_wall = None, float("inf")
        for k in range(args.repeat):
            timings: dict = {}
            c0, t0, m0 = time.process_time(), time.perf_counter(), time.thread_time()
            res = simulate(args.plan, Path(tmp) / f"r{k}", seed=1, faults=args.faults, timings=timings, **kw)
            cpu, wall, main_cpu = time.process_time() - c0, time.perf_counter() - t0, time.thread_time() - m0
            if best is None or cpu < best[0]:
                best = (cpu, wall, timings, res, main_cpu)
            best_wall = min(best_wall, wall)
    cpu, wall, timings, res, main_cpu = best
    flown_s = sum(r.align_s + r.nav_s for r in res.runs)
    print(f"simulate {args.plan} (faults {args.faults}): {flown_s / 3600:.2f} h flown "
          f"({sum(r.records for r in res.runs)} records, {res.tape_bytes / 1e6:.2f} MB tape)")
    from navsim.truth.trajectory import kernel_threads

    print(f"  CPU {cpu:.3f} s (best of {args.repeat}) = {flown_s / cpu:.0f}x real time, "
          f"{cpu * 3600.0 / flown_s:.3f} s per flight hour (target >= 5000x); "
          f"wall {wall:.3f} s = {flown_s / wall:.0f}x")
    print(f"  ratio to the baseline ({BASELINE_X:.0f}x): CPU {flown_s / cpu / BASELINE_X:.2f}  "
          f"wall {flown_s / wall / BASELINE_X:.2f};  threads {kernel_threads()}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; best wall {best_wall:.3f} s")
    bound = max(cpu / 2.0, main_cpu)
    print(f"  calling thread {main_cpu:.3f} s of CPU (the serial path); two free cores: wall >= "
          f"max(CPU / 2, calling thread) = {bound:.3f} s = {flown_s / bound:.0f}x")
    total = sum(timings.get(p, 0.0) for p in PARTS)
    for part in PARTS:
        v = timings.get(part, 0.0)
        print(f"  {part:<9} {v:7.3f} s wall  {100 * v / wall:5.1f} %  (waits for its worker thread)"
              if part == "dme" else f"  {part:<9} {v:7.3f} s wall  {100 * v / wall:5.1f} %")
    other = wall - total
    print(f"  {'other':<9} {other:7.3f} s wall  {100 * other / wall:5.1f} %  (plan parsing, setup)")
    if args.serial:
        serial_estimate(args.plan, args.faults, args.repeat, flown_s, kw)
    if args.command:
        command(args.plan, args.faults, args.repeat, flown_s)
    return 0


def _task_states(skip: int) -> dict:
    """tid -> (runnable, CPU ns) of this process's threads but ``skip``."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        if int(tid) == skip:
            continue
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                st = f.read()
            with open(f"/proc/self/task/{tid}/schedstat") as f:
                ns = int(f.read().split()[0])
        except OSError:                              # the thread ended
            continue
        out[tid] = (st[st.rindex(")") + 2] == "R", ns)
    return out


def serial_estimate(plan: str, faults: str, repeat: int, flown_s: float, kw: dict) -> None:
    """Print the serial and parallel CPU of the simulation and the two-core wall they
    imply (see the module docstring, ``--serial``), best of ``repeat``."""
    import threading

    from navsim.simulate import simulate

    best = None
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat):
            samples, stop, me = [], threading.Event(), []

            def sampler():
                me.append(threading.get_native_id())
                while not stop.is_set():
                    samples.append(_task_states(me[0]))
                    time.sleep(0.0005)

            th = threading.Thread(target=sampler)
            th.start()
            time.sleep(0.01)
            n0 = len(samples)
            t0 = time.perf_counter()
            simulate(plan, Path(tmp) / f"s{k}", seed=1, faults=faults, **kw)
            wall = time.perf_counter() - t0
            n1 = len(samples)
            stop.set()
            th.join()
            ser = par = 0.0
            for a, b in zip(samples[max(n0 - 1, 0):n1], samples[max(n0, 1):n1 + 1]):
                cpu = sum(b[t][1] - a[t][1] for t in b if t in a) / 1e9
                if sum(r for r, _ in a.values()) <= 1:
                    ser += cpu
                else:
                    par += cpu
            if best is None or ser + par / 2 < best[0]:
                best = (ser + par / 2, ser, par, wall)
    est, ser, par, wall = best
    print(f"  two free cores (--serial, best of {repeat}): serial {ser:.3f} s + parallel {par:.3f} s / 2 = "
          f"{est:.3f} s = {flown_s / est:.0f}x (measured here {wall:.3f} s, load average {os.getloadavg()[0]:.1f})")


def command(plan: str, faults: str, repeat: int, flown_s: float) -> None:
    """Time the ``tetrad simulate`` command in child processes (best of ``repeat`` by CPU)."""
    best = None
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "pipeline.cli", "simulate", plan, "-o", str(Path(tmp) / f"c{k}"),
                            "--seed", "1", "--faults", faults], cwd=ROOT, check=True, capture_output=True)
            wall = time.perf_counter() - t0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            if best is None or cpu < best[0]:
                best = (cpu, wall)
    cpu, wall = best
    print(f"  command: tetrad simulate {plan} --faults {faults} (child process, best of {repeat}): "
          f"CPU {cpu:.2f} s = {flown_s / cpu:.0f}x, wall {wall:.2f} s (imports and numba's cache loads included)")


if __name__ == "__main__":
    sys.exit(main())
