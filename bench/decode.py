"""Benchmark: decode a one-hour tape (3600 navigation records, 8 raw sums at 40 Hz).

Prints the decode rate in MB/s, the time for the hour, and the ratio to a bare
``np.frombuffer(..., '>u2')`` plus complement of the same bytes; also the time to
encode an hour (3600 navigation + 1800 alignment records), which the simulator pays.
Targets: >= 100 MB/s, the hour in < 50 ms, encoding well under 0.3 s.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from tapeformat import RunData, pack_fast, read_tape, tape_bytes  # noqa: E402
from tapeformat.layout import FAST_BY_NAME, MODE_BITS, fastdesc_word, pack_bits  # noqa: E402

#: decode rate by CPU time: the target, and the figure before the performance work, MB/s
TARGET_MB_S_CPU = 150.0
BASELINE_MB_S_CPU = 125.0

SUMS = [f"gsum{i}" for i in range(1, 5)] + [f"asum{i}" for i in range(1, 5)]


def hour_run(n_align: int, n_nav: int, seed: int = 1) -> RunData:
    rng = np.random.default_rng(seed)
    n = n_align + n_nav
    nav = np.r_[np.zeros(n_align, int), np.ones(n_nav, int)]
    fd = fastdesc_word(len(SUMS), 1)
    slow = {
        "block": np.arange(n), "mode": pack_bits(MODE_BITS, nav=nav, tetrad=1), "tc1": 1200, "tc2": 0,
        "mtime": np.where(nav, np.arange(n) - n_align + 1.0, 2.0 * np.arange(n)),
        "lat": 37 + rng.random(n), "lon": -122 + rng.random(n), "alt": rng.integers(0, 5000, n),
        "vn": rng.uniform(-200, 200, n), "ve": rng.uniform(-200, 200, n), "heading": rng.uniform(-180, 180, n),
        "roll": rng.uniform(-30, 30, n), "pitch": rng.uniform(-10, 10, n), "dcm": rng.uniform(-1, 1, (n, 6)),
        "dme0_valid": True, "dme0_range_nmi": 12.34, "dme0_channel": 2, "dme0_freq_code": 99,
        "dme0_tag_cs": np.arange(n) % 65536, "fastdesc": fd, "gstat": rng.integers(0, 65536, (n, 8)),
    }
    frames = {s: np.cumsum(rng.integers(-50, 50, (n, 40)), axis=1) for s in SUMS}
    addrs = [FAST_BY_NAME[s].address for s in SUMS]
    sched = np.zeros((4, 16), int)
    sched[0, :8] = addrs
    header = {"flight": "BENCH", "date": 19790315, "aircraft": "UH-1H", "run": 1, "nsched": 1,
              "sched_fastdesc": [fd, 0, 0, 0], "sched_addr": sched}
    return RunData(header, slow, pack_fast(addrs, frames))


def best(fn, repeat=7, clock=time.perf_counter):
    """Best of ``repeat`` runs (wall clock by default; ``time.process_time`` for CPU)."""
    ts = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        ts.append(clock() - t0)
    return min(ts)


def main() -> int:
    run = hour_run(0, 3600)
    img, _ = tape_bytes([run])
    mb = len(img) / 1e6

    def decode():
        tape = read_tape(img)
        r = tape.runs[0]
        assert len(r) == 3600 and len(r.fast) == 3600 * 40
        return tape

    def bare():
        return np.bitwise_not(np.frombuffer(img, dtype=">u2", count=len(img) // 2))

    decode()  # warm up
    t_dec = best(decode)
    t_cpu = best(decode, repeat=11, clock=time.process_time)
    t_bare = best(bare, repeat=21)
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "hour.tap")
        with open(p, "wb") as fh:
            fh.write(img)
        t_file = best(lambda: read_tape(p), repeat=3)
    full = hour_run(1800, 3600)
    t_enc = best(lambda: tape_bytes([full]), repeat=3)
    print(f"one-hour tape: 3600 navigation records, 8 raw sums at 40 Hz, {mb:.2f} MB")
    print(f"decode (bytes):  {t_dec * 1e3:7.1f} ms  {mb / t_dec:7.1f} MB/s wall clock "
          f"(target >= 100 MB/s, < 50 ms)")
    print(f"decode (bytes):  {t_cpu * 1e3:7.1f} ms  {mb / t_cpu:7.1f} MB/s CPU time of this process "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    print(f"  by CPU time: target >= {TARGET_MB_S_CPU:g} MB/s: {mb / t_cpu / TARGET_MB_S_CPU:.2f} of it; "
          f"{mb / t_cpu / BASELINE_MB_S_CPU:.2f}x the baseline {BASELINE_MB_S_CPU:g} MB/s")
    print(f"decode (file):   {t_file * 1e3:7.1f} ms  {mb / t_file:7.1f} MB/s")
    print(f"bare frombuffer + complement: {t_bare * 1e3:.2f} ms ({mb / t_bare:.0f} MB/s); "
          f"decode / bare = {t_dec / t_bare:.1f}x")
    print(f"encode one hour (3600 navigation + 1800 alignment records): {t_enc * 1e3:.1f} ms "
          f"(target well under 300 ms)")
    return 0 if mb / t_cpu >= TARGET_MB_S_CPU else 1


if __name__ == "__main__":
    sys.exit(main())
