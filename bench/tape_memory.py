"""Benchmark: peak memory and time of reading a 200-MB tape.

The tape is the default flight's clean simulated tape (``navsim.simulate``, flight
``triangle``) with its data records repeated until the image reaches the target size
(one header, the data records over and over, the logical end).  Each measurement runs
in a fresh child process, so its peak resident memory (VmHWM) is the reader's own
plus the interpreter and imports (printed separately).

Modes: ``read_tape`` (the whole tape decoded into one ``Tape``) and
``read_tape_chunks`` (bounded memory: chunks of decoded records, each dropped after
use).

Usage: python bench/tape_memory.py [--mb 200] [--keep PATH]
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

CHILD = r"""
import json, sys, time


def hwm_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


import numpy as np
import tapeformat.reader as reader
path, mode = sys.argv[1], sys.argv[2]
rss0 = hwm_mb()
t0 = time.perf_counter()
rows = frames = 0
if mode == "read_tape":
    tape = reader.read_tape(path)
    rows = sum(len(r) for r in tape.runs)
    frames = sum(len(r.fast) for r in tape.runs)
else:
    for chunk in reader.read_tape_chunks(path):
        rows += len(chunk)
        frames += len(chunk.fast)
dt = time.perf_counter() - t0
print(json.dumps({"s": dt, "rss_mb": hwm_mb(), "rss0_mb": rss0, "rows": rows, "frames": frames}))
"""


def build_tape(path: Path, target_bytes: int) -> int:
    """Write the repeated clean tape to ``path``; returns its size in bytes."""
    from navsim.simulate import simulate
    from tapeformat.simh import iter_items

    with tempfile.TemporaryDirectory() as tmp:
        simulate("triangle", Path(tmp), seed=1, faults="none")
        img = (Path(tmp) / "tape.tap").read_bytes()
    items = [it for it in iter_items(img)]
    hdr = next(it for it in items if it.kind == "record" and it.length == 512)
    first = next(it for it in items if it.kind == "record" and it.length != 512)
    last_rec = [it for it in items if it.kind == "record"][-1]
    head = img[:first.offset]            # header, header mark
    body = img[first.offset:last_rec.end]  # the data records (and observer marks)
    tail = b"\x00" * 8 + b"\xff" * 4     # TM TM EOM
    reps = max(1, (target_bytes - len(head) - len(tail)) // len(body))
    with open(path, "wb") as fh:
        fh.write(head)
        for _ in range(reps):
            fh.write(body)
        fh.write(tail)
    assert hdr.offset == 0
    return path.stat().st_size


def run_child(path: Path, mode: str) -> dict:
    res = subprocess.run([sys.executable, "-c", CHILD, str(path), mode], capture_output=True, text=True, cwd=ROOT)
    if res.returncode != 0:
        raise SystemExit(f"child ({mode}) failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=200.0, help="tape size, MB (default 200)")
    ap.add_argument("--keep", default=None, help="write the tape here (and reuse it if it exists)")
    ap.add_argument("--modes", default="read_tape,read_tape_chunks")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(args.keep) if args.keep else Path(tmp) / "big.tap"
        size = path.stat().st_size if path.exists() else build_tape(path, int(args.mb * 1e6))
        print(f"tape: {size / 1e6:.1f} MB ({path.name})")
        print(f"{'mode':<18} {'rows':>8} {'frames':>9} {'time s':>7} {'MB/s':>6} {'peak MB':>8} {'imports MB':>10}")
        for mode in args.modes.split(","):
            r = run_child(path, mode)
            print(f"{mode:<18} {r['rows']:8d} {r['frames']:9d} {r['s']:7.2f} {size / 1e6 / r['s']:6.1f} "
                  f"{r['rss_mb']:8.0f} {r['rss0_mb']:10.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
