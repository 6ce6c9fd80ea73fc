"""Benchmark: epoch fixes per second, and `tetrad dmetoo` on a one-hour flight.

Builds a one-hour synthetic flight folder (tests/support/dmeflight.py: analytic ground track
round the reservoirs, the project's DME receiver model, a state.parquet in the fltst
columns), then times

- the epoch fixes alone (vectorised over epochs; target >= 20,000 fixes per second);
- the whole stage, `tetrad dmetoo DIR` in-process (target < 2 s), smoothed reference.

A first untimed run compiles/loads the numba kernels.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from tests.support.dmeflight import build_flight  # noqa: E402

from pipeline import dmetoo  # noqa: E402
from tetradcore.io import read_parquet  # noqa: E402
from reference import multilat  # noqa: E402
from reference.readings import extract_readings  # noqa: E402


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        fl = build_flight(Path(tmp), duration_s=3600.0, seed=1, false_lock_prob=0.002)
        dmetoo.main([tmp])                                  # warm-up (numba cache, imports)
        state = read_parquet(Path(tmp) / "state.parquet")
        nav = dmetoo.nav_track(state)
        rd = extract_readings(state)
        rd = rd.subset(rd.t_s >= nav.t_s[0])
        best = float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            fx = multilat.epoch_fixes(nav, rd)
            best = min(best, time.perf_counter() - t0)
        n = fx.t_s.size
        rate = n / best
        stage = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            code = dmetoo.main([tmp])
            stage = min(stage, time.perf_counter() - t0)
        print(f"epoch fixes: {n} epochs ({int(fx.ok.sum())} fixed, {len(rd)} readings) in {best * 1e3:.1f} ms "
              f"= {rate:,.0f} fixes/s (target >= 20,000: {'ok' if rate >= 20000 else 'MISSED'})")
        print(f"dmetoo one-hour flight (smoothed reference, dme/residuals parquet, text, plot): {stage:.2f} s "
              f"in-process (target < 2 s: {'ok' if stage < 2.0 else 'MISSED'}), exit {code}")
        import subprocess
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pipeline.cli", "dmetoo", tmp], check=False, capture_output=True)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import pipeline.dmetoo, matplotlib.pyplot"], check=False)
        imports = time.perf_counter() - t0
        print(f"  as a fresh process: {cold:.2f} s, of which interpreter + imports (numpy, pandas, pyarrow, scipy, "
              f"numba, matplotlib) {imports:.2f} s")
        return 0 if rate >= 20000 and stage < 2.0 else 1


if __name__ == "__main__":
    sys.exit(main())
