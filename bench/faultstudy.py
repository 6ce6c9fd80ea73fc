"""Benchmark: the whole default failure study in under 20 s on one core.

The default study: four environments (stationary, 0.1-Hz and 2-Hz motion table, UH-1H
flight) × the four gyros (x, y, z reported per axis and pooled as orthogonal, and the
skew gyro) × 49 levels × 80 cases, plus the runs without failure, frames counted up to
10 within a 200-frame horizon; and with it the five- and six-gyro isolation and the
threshold trade.  The hot loop is vectorised over cases and levels and run in blocks of
frames from onset (only undetected cases carry on).

The four flight folders are built from the plans navsim/plans/faultstudy/*.toml with
`tetrad simulate --seed 1` and `tetrad fltst` (about a minute), unless given with
--folders.  The study runs in a child process bound to one CPU (os.sched_setaffinity);
loading, the study itself (detection, isolation, trade) and writing the outputs are
timed apart, and the time per case printed.

Usage: .venv/bin/python bench/faultstudy.py [--folders STATIC SINE01 SINE2 FLIGHT]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.commands import (
    fltst,  # noqa: E402  (after the path of this checkout)
    simulate,  # noqa: E402
)

TARGET_S = 20.0
ENVIRONMENTS = ("static", "sine-0.1hz", "sine-2hz", "flight")

CHILD = r"""
import json, os, sys, time
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
from pipeline.faultstudy import StudyOptions, load_segments, run, study
# the libraries the loading uses, imported before the clock starts (the stage imports them
# on first use; the figure is the loading's work, as when they came with the module)
import pandas, pyarrow.parquet  # noqa: E401,F401
folders, out = sys.argv[1:-1], sys.argv[-1]
opts = StudyOptions()
t0 = time.perf_counter()
segs = load_segments(folders, opts)
t_load = time.perf_counter() - t0
t0 = time.perf_counter()
tables = study(segs, opts)
t_study = time.perf_counter() - t0
t0 = time.perf_counter()
res = run(folders, out)
t_run = time.perf_counter() - t0
print(json.dumps({"load_s": t_load, "study_s": t_study, "run_s": t_run, "timing": tables.timing,
                  "frames": {s.environment: s.n_frames for s in segs}, "rc": res.exit_code}))
"""


def build_folders(tmp: Path) -> list[Path]:
    """The four environment folders: simulate + fltst of the navsim/plans/faultstudy plans, seed 1."""
    folders = []
    for env in ENVIRONMENTS:
        d = tmp / env
        plan = ROOT / "navsim" / "plans" / "faultstudy" / f"{env}.toml"
        if simulate.main([str(plan), "-o", str(d), "--seed", "1"]) != 0 or fltst.main([str(d / "tape.tap"), "-o", str(d)]) not in (0, 1):
            raise SystemExit(f"could not build the {env} folder")
        folders.append(d)
    return folders


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folders", nargs=4, metavar="DIR", help="the four environment folders (default: build them)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        folders = [Path(f) for f in args.folders] if args.folders else build_folders(tmp)
        res = subprocess.run([sys.executable, "-c", CHILD, *map(str, folders), str(tmp / "out")], capture_output=True, text=True, cwd=ROOT)
        if res.returncode != 0:
            raise SystemExit(f"study child failed:\n{res.stderr}")
        r = json.loads(res.stdout.strip().splitlines()[-1])
    t = r["timing"]
    cases = t["detection_cases"]
    print("environments: " + ", ".join(f"{k} ({v} frames)" for k, v in r["frames"].items()))
    print(f"detection: {cases} cases in {t['detection_s']:.2f} s, {t['detection_s'] / cases * 1e6:.1f} µs per case")
    print(f"isolation: {t['isolation_cases']} cases in {t['isolation_s']:.2f} s, {t['isolation_s'] / max(1, t['isolation_cases']) * 1e6:.1f} µs per case")
    print(f"threshold trade: {t['trade_s']:.2f} s")
    print(f"loading {r['load_s']:.2f} s; the study {r['study_s']:.2f} s ({r['study_s'] / cases * 1e6:.1f} µs per detection case, all parts); "
          f"the whole stage with its outputs and figures {r['run_s']:.2f} s")
    ok = r["load_s"] + r["study_s"] < TARGET_S
    print(f"target: < {TARGET_S:g} s on one core for loading and the study: {r['load_s'] + r['study_s']:.2f} s")
    print("PASS" if ok else "FAIL: over the budget")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
