"""Benchmark: `tetrad fltst` on the one-hour default tape (20 minutes of 40-Hz raw sums).

Target: under 1 s and under 300 MB peak memory, parquet writing included.

The tape is made by `tetrad simulate` from the default flight (`triangle`) with its fast
schedule replaced by the recorder's default (the eight raw sums at 40 Hz for the first
20 minutes, then slow data only), fault-free and with the `typical` faults; the
unchanged `triangle` tape (ten variables at 10 Hz for the whole flight) is timed too.
Each decode runs in a fresh child process that imports the stage first, so the figures
are the stage's own time (read, repair, unwrap, tables, parquet and JSON writes) and
the child's peak resident memory; the first call and the best of three are shown.

Usage: .venv/bin/python bench/fltst.py [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TARGET_S = 1.0
TARGET_MB = 300.0

CHILD = r"""
import json, sys, time


def hwm_mb():
    # peak resident set of this process (VmHWM: reset by exec, unlike ru_maxrss)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


from pathlib import Path
from pipeline.commands import fltst
from tapeformat.reader import read_tape
tape, out, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
rss0 = hwm_mb()
times = []
for k in range(repeat):
    t0 = time.perf_counter()
    rc = fltst.main([tape, "-o", out])
    times.append(time.perf_counter() - t0)
t0 = time.perf_counter()
read_tape(tape)
t_read = time.perf_counter() - t0
rss = hwm_mb()
print(json.dumps({"times": times, "rc": rc, "rss_mb": rss, "rss_import_mb": rss0, "read_s": t_read}))
"""


def run_child(tape: Path, out: Path, repeat: int) -> dict:
    res = subprocess.run([sys.executable, "-c", CHILD, str(tape), str(out), str(repeat)], capture_output=True,
                         text=True, cwd=ROOT)
    if res.returncode != 0:
        raise SystemExit(f"fltst child failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from navsim.simulate import simulate

    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # the default flight (triangle) records the recorder's default schedule:
        # the eight raw sums at 40 Hz for the first 20 minutes of navigation
        cases = [("default flight, 20 min of 40-Hz sums", "triangle", "none"),
                 ("same, typical tape faults", "triangle", "typical")]
        print(f"{'case':<58} {'tape MB':>8} {'frames':>7} {'first s':>8} {'best s':>7} {'read s':>7} "
              f"{'MB/s':>6} {'peak MB':>8}  rc")
        for label, p, faults in cases:
            d = tmp / re.sub(r"\W+", "-", label)
            res = simulate(p, d, seed=1, faults=faults)
            size_mb = res.tape_bytes / 1e6
            r = run_child(d / "tape.tap", d, args.repeat)
            frames = json.loads((d / "decode.json").read_text())["run"]["fast"]["frames"]
            best = min(r["times"])
            print(f"{label:<58} {size_mb:8.2f} {frames:7d} {r['times'][0]:8.3f} {best:7.3f} {r['read_s']:7.3f} "
                  f"{size_mb / best:6.2f} {r['rss_mb']:8.0f}  {r['rc']}")
            if label.startswith("default flight"):
                ok &= best < TARGET_S and r["rss_mb"] < TARGET_MB
                print(f"  target: < {TARGET_S:g} s and < {TARGET_MB:g} MB peak: best {best:.3f} s "
                      f"({best / TARGET_S:.2f} of the budget), peak {r['rss_mb']:.0f} MB "
                      f"(of which {r['rss_import_mb']:.0f} MB is the interpreter and imports)")
    print("PASS" if ok else "FAIL: over the budget")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
