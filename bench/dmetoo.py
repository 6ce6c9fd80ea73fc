"""Benchmark: epoch fixes per second, and `tetrad dmetoo` on a one-hour flight.

Builds the default one-hour flight folder with the simulator (the triangle plan, seed 1,
typical tape faults: :func:`navsim.simulate.simulate`, then `tetrad fltst`), then times

- the epoch fixes alone (vectorised over epochs; target >= 50,000 fixes per second);
- the smoother alone (:func:`reference.smoother.smooth`, three passes of the lean smoother);
- the whole stage, `tetrad dmetoo DIR` in-process (target < 1 s), smoothed reference;

each as wall and CPU time (the machine may be shared: CPU time is the figure then).

A first untimed run compiles/loads the numba kernels.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))          # this checkout's code, as the other benchmarks

from navsim.simulate import simulate
from pipeline import cli, dmetoo
from pipeline.commands import dmetoo as dmetoo_cmd
from reference import multilat, smoother
from reference.readings import extract_readings
from tetradcore.io import read_parquet


def build_folder(folder: Path) -> None:
    """The default flight (triangle, seed 1, typical faults) simulated and decoded into ``folder``."""
    simulate("triangle", folder, seed=1, faults="typical")
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["fltst", str(folder / "tape.tap"), "-o", str(folder)])
    if code not in (0, 1):                  # exit 1: typical faults lose records
        raise SystemExit(f"fltst failed on the simulated tape (exit {code})")


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "triangle"
        build_folder(folder)
        dmetoo_cmd.main([str(folder)])                      # warm-up (numba cache, imports)
        state = read_parquet(folder / "state.parquet")
        nav = dmetoo.nav_track(state)
        rd = extract_readings(state)
        rd = rd.subset(rd.t_s >= nav.t_s[0])
        best = best_cpu = float("inf")
        for _ in range(5):
            t0, c0 = time.perf_counter(), time.process_time()
            fx = multilat.epoch_fixes(nav, rd)
            best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
        n = fx.t_s.size
        rate = n / best_cpu
        ev = state[(state["event"].to_numpy() > 0) & state["nav"].to_numpy(bool)]
        scfg = dmetoo.smoother_config(state)
        lms = smoother.landmark_fixes(nav, ev["t_s"].to_numpy(float), ev["event"].to_numpy(int), scfg)
        sm_cpu = float("inf")
        for _ in range(3):
            c0 = time.process_time()
            smoother.smooth(nav, rd, lms, fx.t_s, fx.dn_m, fx.de_m, exclude=fx.reading_rejected, config=scfg)
            sm_cpu = min(sm_cpu, time.process_time() - c0)
        stage = stage_cpu = float("inf")
        for _ in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            code = dmetoo_cmd.main([str(folder)])
            stage, stage_cpu = min(stage, time.perf_counter() - t0), min(stage_cpu, time.process_time() - c0)
        hours = (nav.t_s[-1] - nav.t_s[0]) / 3600.0
        print(f"epoch fixes: {n} epochs ({int(fx.ok.sum())} fixed, {len(rd)} readings) in {best * 1e3:.1f} ms wall, "
              f"{best_cpu * 1e3:.1f} ms CPU = {rate:,.0f} fixes/s by CPU time "
              f"(target >= 50,000: {'ok' if rate >= 50000 else 'MISSED'}, ratio {rate / 50000:.2f})")
        print(f"smoother ({len(rd)} readings, {nav.t_s.size} output instants, three passes): {sm_cpu:.2f} s CPU")
        print(f"dmetoo {hours:.2f}-hour flight (smoothed reference, dme/residuals parquet, text, plot): {stage:.2f} s "
              f"wall, {stage_cpu:.2f} s CPU in-process (target < 1 s: {'ok' if stage_cpu < 1.0 else 'MISSED'}, "
              f"ratio {stage_cpu:.2f}), exit {code}")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pipeline.cli", "dmetoo", str(folder)], check=False, capture_output=True,
                       cwd=ROOT)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import pipeline.dmetoo, matplotlib.pyplot"], check=False, cwd=ROOT)
        imports = time.perf_counter() - t0
        print(f"  as a fresh process: {cold:.2f} s, of which interpreter + imports (numpy, pandas, pyarrow, scipy, "
              f"numba, matplotlib) {imports:.2f} s")
        return 0 if rate >= 50000 and stage_cpu < 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
