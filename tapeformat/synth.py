"""A small synthetic tape: two runs, observer marks, typical faults, plausible slow data.

For the demo (until the simulator exists) and for tests::

    python -m tapeformat.synth OUT.tap [--seed N] [--clean]

Run 1 is a triad run, run 2 a tetrad run, each a short alignment (20 Hz, 2-s blocks)
followed by a few minutes of navigation (1-s blocks with 8 raw sums at 40 Hz) on a
straight, slowly turning track near Moffett Field, with DME readings from one
station and two observer marks per run.  The data are kinematically plausible, not a
simulation of the navigator: ``tetrad simulate`` is the real thing.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

from tapeformat.faults import FaultRates
from tapeformat.layout import FAST_BY_NAME, MODE_BITS, fastdesc_word, pack_bits
from tapeformat.writer import RunData, pack_fast, tape_bytes
from tetradcore import units
from tetradcore.atomic import atomic_write_bytes

_FT_PER_DEG_LAT = 60.0 * units.NMI_M / units.FT_M     # flat-earth, good enough here
_G_FTPS2 = units.G0_MPS2 / units.FT_M
_SUMS = [f"gsum{i}" for i in range(1, 5)] + [f"asum{i}" for i in range(1, 5)]
_STATION = (37.62, -122.37)   # a DME station (deg), for synthetic ranges only


def _bcd_time(utc_s):
    """UTC seconds of day -> (HHMM, SSCC) integers for TC1/TC2."""
    cs = np.rint(np.asarray(utc_s) * 100).astype(np.int64) % (86400 * 100)
    hh, rem = np.divmod(cs, 360000)
    mm, rem = np.divmod(rem, 6000)
    return hh * 100 + mm, rem


def synth_run(run: int, rng: np.random.Generator, *, align_blocks: int = 30, nav_blocks: int = 240,
              utc0_s: float = 17 * 3600.0, tetrad: bool = False, lat0: float = 37.4158,
              lon0: float = -122.0547, heading0_deg: float = 120.0) -> RunData:
    """One run of plausible data (see the module docstring)."""
    n = align_blocks + nav_blocks
    nav = np.r_[np.zeros(align_blocks, bool), np.ones(nav_blocks, bool)]
    align_s = align_blocks * units.SLOW_BLOCK_ALIGN_S
    # navigation time of each block (negative in alignment), MTIME since the mode began
    t_s = np.where(nav, np.arange(n) - align_blocks + 1.0,
                   (np.arange(n) + 1) * units.SLOW_BLOCK_ALIGN_S - align_s)
    mtime = np.where(nav, t_s, t_s + align_s)
    speed_ftps = np.where(nav, np.clip(t_s, 0, 60) / 60 * 150.0, 0.0)       # 0 -> 150 ft/s
    heading = heading0_deg + np.where(nav, 0.05 * np.maximum(t_s, 0), 0.0)  # slow turn
    hr = np.radians(heading)
    vn = speed_ftps * np.cos(hr)
    ve = speed_ftps * np.sin(hr)
    lat = lat0 + np.cumsum(vn) / _FT_PER_DEG_LAT
    lon = lon0 + np.cumsum(ve) / (_FT_PER_DEG_LAT * math.cos(math.radians(lat0)))
    alt = np.where(nav, 40 + np.clip(t_s, 0, 120) / 120 * 960, 40.0)
    vup = np.gradient(alt)
    roll = np.where(nav, 3.0 * np.sin(0.05 * t_s), 0.0) + rng.normal(0, 0.02, n)
    pitch = np.where(nav, 2.0, 0.5) + rng.normal(0, 0.02, n)
    cr, sr = np.cos(np.radians(roll)), np.sin(np.radians(roll))
    cp, sp = np.cos(np.radians(pitch)), np.sin(np.radians(pitch))
    dcm = np.stack([cp, np.zeros(n), -sp, sr * sp, cr, sr * cp], axis=1)   # level-to-body rows 1-2
    # DME: a new reading every 2 s in navigation, shifted through DME0 -> DME1 -> DME2
    dn_ft = (lat - _STATION[0]) * _FT_PER_DEG_LAT
    de_ft = (lon - _STATION[1]) * _FT_PER_DEG_LAT * math.cos(math.radians(lat0))
    rng_nmi = np.round(np.hypot(np.hypot(dn_ft, de_ft), alt) * units.FT_M / units.NMI_M, 2)
    tag = np.rint((utc0_s + align_s + t_s) * 100).astype(np.int64) % 65536
    have = nav & (np.arange(n) % 2 == 0)
    slow = {
        "block": 1000 * run + np.arange(n), "mtime": mtime, "lat": lat, "lon": lon,
        "alt": np.rint(alt).astype(int), "baro": np.rint(alt + rng.normal(0, 5, n)).astype(int),
        "vn": vn, "ve": ve, "vup": vup, "roll": roll, "pitch": pitch, "heading": heading,
        "wander": 0.0, "dcm": dcm,
        "gpmax": np.abs(rng.normal(0, 2, n)), "gpmin": -np.abs(rng.normal(0, 2, n)),
        "apmax": np.abs(rng.normal(0, 2, n)), "apmin": -np.abs(rng.normal(0, 2, n)),
        "schedix": 0, "gstat": rng.integers(0, 2, (n, 8)),
    }
    idx_new = np.maximum.accumulate(np.where(have, np.arange(n), -1))
    for k in range(3):
        src = np.full(n, -1)
        valid = idx_new >= 0
        # k-th previous reading: step back 2k blocks
        src[valid] = idx_new[valid] - 2 * k
        ok = (src >= 0) & nav[np.maximum(src, 0)] & have[np.maximum(src, 0)]
        s = np.maximum(src, 0)
        slow[f"dme{k}_valid"] = ok
        slow[f"dme{k}_range_nmi"] = np.where(ok, rng_nmi[s], 0.0)
        slow[f"dme{k}_freq_code"] = np.where(ok, 200, 0)
        slow[f"dme{k}_channel"] = np.where(ok, 1, 0)
        slow[f"dme{k}_tag_cs"] = np.where(ok, tag[s], 0)
    utc = utc0_s + align_s + t_s
    slow["tc1"], slow["tc2"] = _bcd_time(utc)
    slow["mode"] = pack_bits(MODE_BITS, nav=nav.astype(int), tetrad=int(tetrad), dme_on=1, baro_stab=1)
    fd = fastdesc_word(len(_SUMS), 1)
    slow["fastdesc"] = fd
    # observer marks over landmarks 1 and 4, a third and two thirds into navigation
    marks = [align_blocks + nav_blocks // 3, align_blocks + 2 * nav_blocks // 3]
    event = np.zeros(n, dtype=int)
    event[marks[0]], event[marks[1]] = 1, 4
    slow["event"] = event
    # raw sums: cumulative counts of a level, slowly turning, accelerating aircraft
    f = units.FRAMES_PER_BLOCK
    tf = (t_s[:, None] - (f - 1 - np.arange(f))[None, :] * units.NAV_FRAME_S).ravel()
    yaw_rate = np.where(tf > 0, 0.05, 0.0)                          # deg/s about body z
    gyro_cps = np.stack([np.zeros_like(tf), np.zeros_like(tf), yaw_rate], 1) * 3600 / units.GYRO_COUNT_ARCSEC
    acc = np.stack([np.where((tf > 0) & (tf < 60), 2.5, 0.0), np.zeros_like(tf),
                    -np.full_like(tf, _G_FTPS2)], 1) / units.ACCEL_COUNT_FTPS
    diag = np.array([1.0, 1.0, 1.0]) / units.SQRT3
    rates = np.concatenate([gyro_cps, (gyro_cps @ diag)[:, None], acc, (acc @ diag)[:, None]], 1)
    counts = np.floor(np.cumsum(rates * units.NAV_FRAME_S, axis=0) + rng.normal(0, 0.3, rates.shape))
    frames = {name: counts[:, j].astype(np.int64).reshape(n, f) for j, name in enumerate(_SUMS)}
    addrs = [FAST_BY_NAME[s].address for s in _SUMS]
    fast = pack_fast(addrs, frames)
    sched_addr = np.zeros((4, 16), dtype=int)
    sched_addr[0, : len(addrs)] = addrs
    header = {
        "flight": f"SYNTH-{run}", "date": 19790315, "aircraft": "UH-1H", "run": run,
        "mode0": int(pack_bits(MODE_BITS, tetrad=int(tetrad))), "lat0": lat0, "lon0": lon0,
        "alt0": 40, "dmechan": [200, 0, 0, 0, 0, 0], "nsched": 1,
        "sched_start_s": [0, 0, 0, 0], "sched_fastdesc": [fd, 0, 0, 0], "sched_addr": sched_addr,
        "gbias": [0.01, -0.02, 0.015, 0.0], "abias": [1e-3, -2e-3, 0.0, 1e-3],
        "gsf": [1e-5, -1e-5, 0.0, 2e-5], "asf": [0.0, 0.0, 1e-5, 0.0],
        "gaxes": np.r_[np.eye(3).ravel(), diag], "aaxes": np.r_[np.eye(3).ravel(), diag],
        "gweight": units.GYRO_COUNT_ARCSEC, "aweight": units.ACCEL_COUNT_FTPS,
    }
    return RunData(header=header, slow=slow, fast=fast, marks=marks)


def synth_runs(seed: int = 1) -> list[RunData]:
    """The two runs of the synthetic tape."""
    rng = np.random.default_rng(seed)
    return [synth_run(1, rng, tetrad=False), synth_run(2, rng, tetrad=True, utc0_s=18 * 3600.0,
                                                      heading0_deg=300.0)]


def synth_faults() -> FaultRates:
    """The typical faults of the synthetic tape (every kind of docs/format.md section 7 but truncation)."""
    return FaultRates(flip=3e-3, burst=0.02, random=2e-6, lost=0.01, bad=0.005, bad_bytes=0.005,
                      bad_short=0.005, noise=0.01)


def synth_tape(seed: int = 1, faults: bool = True):
    """Image bytes and fault log of the synthetic tape."""
    rng = np.random.default_rng(seed + 1000)
    return tape_bytes(synth_runs(seed), synth_faults() if faults else None, rng if faults else None)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m tapeformat.synth", description=__doc__.split("\n")[0])
    p.add_argument("out", help="tape image to write")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--clean", action="store_true", help="no faults")
    a = p.parse_args(argv)
    data, log = synth_tape(a.seed, not a.clean)
    if os.path.dirname(a.out):
        os.makedirs(os.path.dirname(a.out), exist_ok=True)
    atomic_write_bytes(a.out, data)
    print(f"{a.out}: {len(data)} bytes, 2 runs; faults: {log.summary() if log else 'none'}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
