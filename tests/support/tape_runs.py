"""Shared builders for the tape-format tests (no tests here)."""

from __future__ import annotations

import numpy as np

from tapeformat import RunData, pack_fast
from tapeformat.layout import FAST_BY_NAME, MODE_BITS, fastdesc_word, pack_bits
from tapeformat.synth import synth_run

FAST_NAMES = ["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", "asum4", "p", "ax"]


def small_run(run: int, seed: int, *, align: int = 3, nav: int = 5, names=("gsum1", "p"), d: int = 4,
              marks=(4,)) -> RunData:
    """A tiny run with fast data: ``align`` alignment + ``nav`` navigation records."""
    rng = np.random.default_rng(seed)
    n = align + nav
    navm = np.r_[np.zeros(align, int), np.ones(nav, int)]
    fd = fastdesc_word(len(names), d)
    f = 40 // d
    slow = {
        "block": 100 * run + np.arange(n), "mode": pack_bits(MODE_BITS, nav=navm, tetrad=1),
        "tc1": 1234, "tc2": np.arange(n) * 100 % 6000, "mtime": np.where(navm, np.arange(n) - align + 1.0,
                                                                         2.0 * np.arange(n)),
        "lat": rng.uniform(-90, 90, n), "lon": rng.uniform(-180, 180, n),
        "alt": rng.integers(-1000, 30000, n), "vn": rng.uniform(-500, 500, n), "fastdesc": fd,
        "dme0_valid": np.ones(n, bool), "dme0_range_nmi": rng.integers(0, 99999, n) * 0.01,
        "dme0_channel": 3, "dme0_freq_code": 17, "dme0_tag_cs": rng.integers(0, 65536, n),
        "event": np.where(np.arange(n) == 4, 7, 0), "gstat": rng.integers(0, 65536, (n, 8)),
    }
    frames = {}
    for nm in names:
        v = FAST_BY_NAME[nm]
        if v.type == "wrap16":
            frames[nm] = np.cumsum(rng.integers(-300, 300, (n, f)), axis=1) + 70000
        else:
            frames[nm] = rng.integers(-32768, 32768, (n, f)) * v.scale
    addrs = [FAST_BY_NAME[nm].address for nm in names]
    sched_addr = np.zeros((4, 16), int)
    sched_addr[0, : len(addrs)] = addrs
    header = {"flight": f"T{run}", "date": 19800101 + run, "aircraft": "LAB", "run": run, "nsched": 1,
              "sched_fastdesc": [fd, 0, 0, 0], "sched_addr": sched_addr, "lat0": 37.0, "lon0": -122.0,
              "gweight": 1.57, "aweight": 0.01}
    return RunData(header, slow, pack_fast(addrs, frames), marks=list(marks)), frames


def two_small_runs():
    """Two tiny runs (the truncation and fuzz image)."""
    return [small_run(1, 1)[0], small_run(2, 2, marks=(4, 6))[0]]


def tiny_runs():
    """Two runs of three records each (the truncation image, under 2 kB)."""
    return [small_run(1, 1, align=1, nav=2, names=("gsum1",), d=10, marks=(2,))[0],
            small_run(2, 2, align=1, nav=2, names=("ax",), d=10, marks=(1,))[0]]


def medium_runs(seed: int = 5):
    """Two synthetic runs of plausible data (about 60 records each)."""
    rng = np.random.default_rng(seed)
    return [synth_run(1, rng, align_blocks=10, nav_blocks=50),
            synth_run(2, rng, align_blocks=10, nav_blocks=50, tetrad=True)]
