"""Benchmark: `tetrad fltst` in-process on the default one-hour tape, at a bit-error rate, and on a 200-MB tape.

Figures (each with wall-clock and CPU time, and its ratio to the target; the machine is
shared, so CPU time is the fairer clock):

1. the default flight (`triangle`, seed 1, no tape faults: 20 minutes of the eight raw
   sums at 40 Hz, then slow data only): the whole stage in-process (read, repair,
   unwrap, tables, parquet and JSON writes), best of ``--repeat`` after a first call
   that pays the imports and the numba cache; MB/s of tape; target < 0.15 s;
2. the same tape with the `typical` faults (for the record, no target);
3. the clean tape with every bit of the image flipped with probability 1e-3 (length
   words included; seeded): time against the clean tape's, target <= 3x;
4. a 200-MB tape (the default flight's data records repeated, as `bench/tape_memory.py`
   builds it): one fltst in a fresh child process, its time and peak resident memory
   (VmHWM, imports included and printed apart), target < 1 GB.

Each case runs in a child process that imports the stage first.

Usage: .venv/bin/python bench/fltst.py [--repeat N] [--mb 200] [--skip-big] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

TARGET_S = 0.15          #: the default tape in-process, s
BASELINE_S = 0.46        #: the same before the performance work (0.38-0.54 s CPU), s
TARGET_BER_RATIO = 3.0   #: time at a 1e-3 bit-error rate over the clean time
TARGET_MB = 1000.0       #: peak memory on the 200-MB tape, MB
BER = 1e-3

CHILD = r"""
import json, sys, time


def hwm_mb():
    # peak resident set of this process (VmHWM: reset by exec, unlike ru_maxrss)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


from pipeline import fltst
tape, out, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
rss0 = hwm_mb()
wall, cpu = [], []
for k in range(repeat):
    t0, c0 = time.perf_counter(), time.process_time()
    res = fltst.run(tape, out)
    wall.append(time.perf_counter() - t0)
    cpu.append(time.process_time() - c0)
print(json.dumps({"wall": wall, "cpu": cpu, "rc": res.exit_code, "rss_mb": hwm_mb(), "rss_import_mb": rss0,
                  "frames": sum(r.fast_frames for r in res.runs), "blocks": sum(r.blocks for r in res.runs)}))
"""


def run_child(tape: Path, out: Path, repeat: int) -> dict:
    res = subprocess.run([sys.executable, "-c", CHILD, str(tape), str(out), str(repeat)], capture_output=True,
                         text=True, cwd=ROOT)
    if res.returncode != 0:
        raise SystemExit(f"fltst child failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def bit_errors(src: Path, dst: Path, ber: float, seed: int = 5) -> int:
    """``src`` with every bit flipped with probability ``ber`` written to ``dst``; returns the flips."""
    a = np.frombuffer(src.read_bytes(), np.uint8).copy()
    rng = np.random.default_rng(seed)
    k = int(rng.binomial(a.size * 8, ber))
    pos = rng.choice(a.size * 8, k, replace=False)
    np.bitwise_xor.at(a, pos // 8, (1 << (pos % 8)).astype(np.uint8))
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_bytes(a.tobytes())
    return k


def best(r: dict, first: bool = False) -> tuple[float, float]:
    """(wall, CPU) of the best timed call (the calls after the first when there are several)."""
    w, c = r["wall"], r["cpu"]
    if not first and len(w) > 1:
        w, c = w[1:], c[1:]
    return min(w), min(c)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=4, help="calls per in-process case (the first is a warm-up)")
    ap.add_argument("--mb", type=float, default=200.0, help="size of the big tape, MB")
    ap.add_argument("--skip-big", action="store_true", help="leave out the big tape")
    ap.add_argument("--keep", default=None, help="folder for the tapes (reused when present)")
    args = ap.parse_args()
    from navsim.simulate import simulate

    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        tapes = {}
        for name, faults in (("clean", "none"), ("typical", "typical")):
            d = root / name
            if not (d / "tape.tap").exists():
                simulate("triangle", d, seed=1, faults=faults)
            tapes[name] = d / "tape.tap"
        tapes["ber"] = root / "ber" / "tape.tap"
        if not tapes["ber"].exists():
            bit_errors(tapes["clean"], tapes["ber"], BER)
        print(f"{'case':<44} {'tape MB':>8} {'frames':>7} {'wall s':>7} {'CPU s':>7} {'MB/s CPU':>8} "
              f"{'peak MB':>8}  rc")
        res = {}
        for name, label in (("clean", "default flight, clean"), ("typical", "default flight, typical faults"),
                            ("ber", f"default flight, bit-error rate {BER:g}")):
            r = res[name] = run_child(tapes[name], root / f"out-{name}", args.repeat)
            mb = tapes[name].stat().st_size / 1e6
            w, c = best(r)
            print(f"{label:<44} {mb:8.2f} {r['frames']:7d} {w:7.3f} {c:7.3f} {mb / c:8.2f} {r['rss_mb']:8.0f}  {r['rc']}")
        w, c = best(res["clean"])
        ok &= c < TARGET_S
        print(f"  in-process, default tape: {w:.3f} s wall, {c:.3f} s CPU; target < {TARGET_S:g} s: "
              f"{w / TARGET_S:.2f} (wall), {c / TARGET_S:.2f} (CPU) of it; {c / BASELINE_S:.2f}x the baseline "
              f"{BASELINE_S:g} s CPU")
        wb, cb = best(res["ber"])
        ok &= cb / c <= TARGET_BER_RATIO
        print(f"  bit-error rate {BER:g} / clean: {wb / w:.2f}x wall, {cb / c:.2f}x CPU; target <= "
              f"{TARGET_BER_RATIO:g}x: {cb / c / TARGET_BER_RATIO:.2f} (CPU) of it")
        if not args.skip_big:
            import tape_memory

            big = root / "big.tap"
            size = big.stat().st_size if big.exists() else tape_memory.build_tape(big, int(args.mb * 1e6))
            r = run_child(big, root / "out-big", 1)
            w, c = best(r, first=True)
            ok &= r["rss_mb"] < TARGET_MB
            print(f"  {size / 1e6:.0f}-MB tape ({r['blocks']} blocks, {r['frames']} fast frames): {w:.1f} s wall, "
                  f"{c:.1f} s CPU ({size / 1e6 / c:.1f} MB/s CPU), peak {r['rss_mb']:.0f} MB (imports "
                  f"{r['rss_import_mb']:.0f} MB); target < {TARGET_MB:g} MB: {r['rss_mb'] / TARGET_MB:.2f} of it, rc {r['rc']}")
    print("PASS" if ok else "FAIL: over a target")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
