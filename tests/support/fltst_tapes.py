"""TEST FIXTURE for the fltst tests: synthetic runs with known values, written as tapes.

Not a simulator.  :func:`make_run` builds the header, slow-block values (already on
each word's LSB grid, so a decode must return them exactly), fast raw sums (cumulative
counts of smooth rates plus a 10.8-Hz vibration, wrapping on tape) and the expected
decoded values; :func:`write_run_tape` writes them with tapeformat's writer, optionally
with fault injection.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tapeformat.layout import SEMI16_DEG, SEMI32_DEG, fastdesc_word

GSUMS = (0o101, 0o102, 0o103, 0o104)
ASUMS = (0o111, 0o112, 0o113, 0o114)


@dataclass
class RunSpec:
    n_align: int = 20                 #: alignment blocks (2 s each)
    n_nav: int = 240                  #: navigation blocks (1 s each)
    nav_start_utc_s: float = 12 * 3600 + 30 * 60   #: UTC seconds of day at t_s = 0 (whole hundredths)
    date: int = 19790315
    run: int = 1
    addresses: tuple = GSUMS + ASUMS + (0o131,)
    decimation: int = 1
    fast_from_s: float = 0.0          #: fast data from this navigation time on
    marks: dict = field(default_factory=lambda: {100.0: 4, 200.0: 1})   #: t_s -> landmark
    dme_channels: tuple = (190, 192, 0, 0, 0, 0)
    seed: int = 3


def _q(v, lsb):
    return np.round(np.asarray(v, float) / lsb) * lsb


def sensor_counts(t_s: np.ndarray) -> np.ndarray:
    """(n, 8) cumulative counts: gyros 1-4 then accelerometers 1-4."""
    w = 2 * np.pi * 10.8
    out = np.zeros((t_s.size, 8), np.int64)
    for k in range(4):
        amp = (3 + 2 * k) * 3600.0          # arcsec/s slow rate amplitude
        ang = amp * 40 / (2 * np.pi) * (1 - np.cos(2 * np.pi * t_s / 40 + k)) + 1000.0 * k * t_s
        ang += 0.4 * 3600 * (1 - np.cos(w * t_s + k)) / w
        out[:, k] = np.floor(ang / 1.57) + 7000 * k
        vel = (32.174 if k == 2 else 1.0 + k) * t_s + 0.1 * 32.174 * (1 - np.cos(w * t_s + 2 * k)) / w
        out[:, 4 + k] = np.floor(vel / 0.01) + 500 * k
    return out


def make_run(spec: RunSpec | None = None):
    """(header, slow, fast words, marks, expected) of one synthetic run (default ``RunSpec()``)."""
    spec = RunSpec() if spec is None else spec
    rng = np.random.default_rng(spec.seed)
    t_al = -2.0 * spec.n_align + 2.0 * np.arange(spec.n_align)
    t_nav = 1.0 + np.arange(spec.n_nav)
    t = np.concatenate([t_al, t_nav])
    n = t.size
    nav = t > 0
    align_start = -2.0 * spec.n_align - 2.0
    mtime = np.where(nav, t, t - align_start)
    cs = np.round((spec.nav_start_utc_s + t) * 100).astype(np.int64) % 8_640_000
    s = cs // 100
    tc1 = (s // 3600) * 100 + (s // 60) % 60
    tc2 = (s % 60) * 100 + cs % 100
    fd_word = fastdesc_word(len(spec.addresses), spec.decimation)
    has_fast = nav & (t >= spec.fast_from_s)
    mode = np.where(nav, 0b11 | (1 << 12) | (1 << 13), 0b10)
    slow = {
        "block": (np.arange(n) + 65500) % 65536,
        "mode": mode,
        "tc1": tc1, "tc2": tc2, "mtime": mtime,
        "lat": _q(37.40 + 0.01 * np.sin(t / 200), SEMI32_DEG),
        "lon": _q(-121.9 - 0.2 * np.clip(t, 0, None) / 1000, SEMI32_DEG),
        "alt": np.round(np.where(nav, 150 + 800 * np.sin(np.clip(t, 0, None) / 300), 150)),
        "vn": _q(np.where(nav, 60 * np.sin(t / 60), 0.0), 2.0**-3),
        "ve": _q(np.where(nav, -40 * np.cos(t / 90), 0.0), 2.0**-3),
        "vup": _q(np.where(nav, 3 * np.cos(t / 30), 0.0), 2.0**-3),
        "roll": _q(15 * np.sin(t / 25), SEMI16_DEG),
        "pitch": _q(3 * np.cos(t / 35), SEMI16_DEG),
        "heading": _q(((t * 1.3 + 40) + 180) % 360 - 180, SEMI16_DEG),
        "wander": _q(np.full(n, 12.5), SEMI16_DEG),
        "baro": np.round(np.where(nav, 160 + 800 * np.sin(np.clip(t, 0, None) / 300), 160)),
        "dcm": _q(np.column_stack([np.cos(t / 50), np.sin(t / 50), np.zeros(n), -np.sin(t / 50), np.cos(t / 50),
                                   np.zeros(n)]) * 0.999, 2.0**-30),
        "gpmax": _q(rng.uniform(0, 3, n), 2.0**-4), "gpmin": _q(rng.uniform(-3, 0, n), 2.0**-4),
        "apmax": _q(rng.uniform(0, 3, n), 2.0**-4), "apmin": _q(rng.uniform(-3, 0, n), 2.0**-4),
        "fastdesc": np.where(has_fast, fd_word, 0), "schedix": 0,
        "event": np.zeros(n, np.int64),
        "gstat": rng.integers(0, 65536, (n, 8)),
    }
    # DME: a reading every block on channel 1 or 2, taken 0.3 s before the block
    for k in range(3):
        tk = t - k                          # the reading k blocks ago (approximately)
        valid = nav & (t > k)
        ch = 1 + (np.round(tk).astype(int) % 2)
        slow[f"dme{k}_valid"] = valid
        slow[f"dme{k}_range_nmi"] = np.where(valid, _q(12.0 + 0.05 * tk, 0.01), 0)
        slow[f"dme{k}_freq_code"] = np.where(valid, np.where(ch == 1, spec.dme_channels[0], spec.dme_channels[1]), 0)
        slow[f"dme{k}_channel"] = np.where(valid, ch, 0)
        tag_cs = (np.round((spec.nav_start_utc_s + tk - 0.3) * 100).astype(np.int64) % 8_640_000) % 65536
        slow[f"dme{k}_tag_cs"] = np.where(valid, tag_cs, 0)
    marks = []
    for tm, lm in spec.marks.items():
        i = int(np.argmin(np.abs(t - tm)))
        slow["event"][i] = lm
        marks.append(i)
    # fast frames
    d = spec.decimation
    f = 40 // d
    nvar = len(spec.addresses)
    frame_t = t[:, None] - (f - 1 - np.arange(f))[None, :] * d * 0.025        # (n, F)
    counts = sensor_counts(frame_t.ravel()).reshape(n, f, 8)
    from tapeformat.writer import pack_fast

    values = {}
    from tapeformat.layout import FAST_BY_ADDRESS

    for a in spec.addresses:
        name = FAST_BY_ADDRESS[a].name
        if a in GSUMS:
            values[name] = counts[:, :, GSUMS.index(a)]
        elif a in ASUMS:
            values[name] = counts[:, :, 4 + ASUMS.index(a)]
        else:
            values[name] = _q(20 * np.sin(frame_t), 2.0**-6)
    fast = np.zeros((n, f * nvar), np.uint16)
    fast[has_fast] = pack_fast(spec.addresses, {k: v[has_fast] for k, v in values.items()})
    sched_addr = np.zeros((4, 16), np.int64)
    sched_addr[0, :nvar] = spec.addresses
    axes = np.array([1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 1, 1], float)
    axes[9:] = _q(1 / np.sqrt(3), 2.0**-30)
    header = {
        "flight": "SYN-7", "date": spec.date, "aircraft": "UH-1H", "run": spec.run, "mode0": 0b10,
        "lat0": _q(37.40, SEMI32_DEG), "lon0": _q(-121.9, SEMI32_DEG), "alt0": 150,
        "dmechan": list(spec.dme_channels), "nsched": 1,
        "sched_start_s": [int(spec.fast_from_s), 0, 0, 0], "sched_fastdesc": [fd_word, 0, 0, 0],
        "sched_addr": sched_addr,
        "gbias": _q([0.01, -0.02, 0.005, 0.0], 2.0**-20), "abias": _q([1e-4, 0, -2e-4, 0], 2.0**-20),
        "gsf": _q([1e-5, 0, 0, -1e-5], 2.0**-30), "asf": 0.0,
        "gaxes": axes, "aaxes": axes, "gweight": _q(1.57, 2.0**-24), "aweight": _q(0.01, 2.0**-30),
    }
    expected = {"t_s": t, "nav": nav, "slow": slow, "frame_t": frame_t, "counts": counts,
                "has_fast": has_fast, "values": values, "align_start_t_s": align_start}
    return header, slow, fast, marks, expected


def write_run_tape(path, specs=None, faults=None, rng=None):
    """Write one or more synthetic runs (default one ``RunSpec()``); returns (FaultLog or None,
    [expected per run])."""
    specs = (RunSpec(),) if specs is None else specs
    from tapeformat.writer import RunData, write_tape

    runs, exp = [], []
    for spec in specs:
        header, slow, fast, marks, expected = make_run(spec)
        runs.append(RunData(header=header, slow=slow, fast=fast, marks=marks))
        exp.append(expected)
    log = write_tape(path, runs, faults=faults, rng=rng)
    return log, exp
