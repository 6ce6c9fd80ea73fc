"""TEST FIXTURE: a small synthetic flight folder in the fltst output format.

Not a simulator: the tests of mygraf, foorea, spectra and the notebook use it until they
can run on (and in addition to) folders made by ``tetrad simulate`` + ``tetrad fltst``.
It writes, with tetradcore.io.write_parquet and the docs/files.md columns:

* ``fast.parquet``: cumulative raw counts at 40 Hz of four gyros and four
  accelerometers on the nominal ortho-skew axes, for a constant body rate and specific
  force plus a sinusoidal vibration (closed-form integrals), angle random walk and
  accelerometer white noise, quantized with the remainder kept (floor of the
  accumulated value), optionally a bias step on one gyro; and ``gpar_counts`` /
  ``apar_counts`` quantized to 1/16 count;
* ``state.parquet``: one row a second with the parity-sum extrema;
* ``header.json``: aircraft, flight, run and a nominal calibration;
* ``decode.json``: a per-record report in a minimal form.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.flightdir import calibration_to_header
from tetradcore.assembly.calibration import NOMINAL_AXES, Calibration
from tetradcore.io import provenance, write_parquet
from tetradcore.units import ACCEL_COUNT_MPS, DEG_PER_HR_RAD_PER_S, DEG_RAD, G0_MPS2, GYRO_COUNT_RAD, NAV_FRAME_S


@dataclass
class SynthSpec:
    duration_s: float = 60.0
    aircraft: str = "UH-1H"
    rate_b_rad_s: tuple = (2e-5, -3e-5, 4e-5)            # constant body rate (Earth-rate sized)
    f_b_mps2: tuple = (0.0, 0.0, -G0_MPS2)                # level, at rest
    vib_hz: float = 10.5                                  # 2/rev of the report
    vib_rate_amp_rad_s: float = 0.01                      # angular vibration amplitude, every axis
    vib_acc_amp_mps2: float = 0.5                         # linear vibration amplitude, every axis
    low_hz: float = 0.0                                   # an extra sinusoid (a lab table), 0 = none
    low_rate_amp_rad_s: float = 0.0
    arw_deg_per_sqrt_hr: float = 0.01
    accel_noise_mps2_per_sqrt_hz: float = 2e-4
    step_gyro: int = 0                                    # 1-4: sensor with a bias step, 0 none
    step_deg_per_hr: float = 0.0
    step_onset_s: float = 0.0
    seed: int = 1


def _axes_integral(spec: SynthSpec, t: np.ndarray, const: np.ndarray, amp: float, phase0: float) -> np.ndarray:
    """(n, 3) exact integral from 0 to t of const + amp·sin(2π f t + φ_axis) per axis."""
    out = np.outer(t, const)
    w = 2 * math.pi * spec.vib_hz
    for k in range(3):
        ph = phase0 + k * 0.9
        out[:, k] += amp / w * (math.cos(ph) - np.cos(w * t + ph))
    if spec.low_hz and spec.low_rate_amp_rad_s and amp == spec.vib_rate_amp_rad_s:
        wl = 2 * math.pi * spec.low_hz
        for k in range(2):      # pitch and roll, as the lab's 2-Hz profile
            out[:, k] += spec.low_rate_amp_rad_s / wl * (1 - np.cos(wl * t))
    return out


def make_flight(folder: Path, spec: SynthSpec | None = None) -> Path:
    """Write the synthetic flight folder (``spec`` default: ``SynthSpec()``); returns the folder."""
    spec = SynthSpec() if spec is None else spec
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(spec.seed)
    n = int(round(spec.duration_s / NAV_FRAME_S))
    t = np.arange(n + 1) * NAV_FRAME_S                     # frame ends; row 0 is t = 0
    theta = _axes_integral(spec, t, np.asarray(spec.rate_b_rad_s), spec.vib_rate_amp_rad_s, 0.3)
    vel = _axes_integral(spec, t, np.asarray(spec.f_b_mps2), spec.vib_acc_amp_mps2, 1.1)
    ang = theta @ NOMINAL_AXES.T                            # (n+1, 4) per-sensor true angle
    dv = vel @ NOMINAL_AXES.T
    arw = spec.arw_deg_per_sqrt_hr * DEG_RAD / 60.0         # rad/sqrt(s)
    noise = rng.standard_normal((n, 4)) * arw * math.sqrt(NAV_FRAME_S)
    ang += np.vstack([np.zeros((1, 4)), np.cumsum(noise, axis=0)])
    anoise = rng.standard_normal((n, 4)) * spec.accel_noise_mps2_per_sqrt_hz * math.sqrt(NAV_FRAME_S)
    dv += np.vstack([np.zeros((1, 4)), np.cumsum(anoise, axis=0)])
    if spec.step_gyro:
        ang[:, spec.step_gyro - 1] += spec.step_deg_per_hr * DEG_PER_HR_RAD_PER_S * np.clip(t - spec.step_onset_s, 0, None)
    phase_g = rng.uniform(0, 1, 4)
    phase_a = rng.uniform(0, 1, 4)
    gcounts = np.floor(ang / GYRO_COUNT_RAD + phase_g).astype(np.int64)
    acounts = np.floor(dv / ACCEL_COUNT_MPS + phase_a).astype(np.int64)
    gcounts -= gcounts[0]
    acounts -= acounts[0]
    t_s = t[1:] + 100.0                                     # navigation started 100 s before
    cols = {"t_s": t_s, "block": (np.floor(t_s) + 1000).astype(np.int64)}
    units = {"t_s": "s", "block": "1"}
    for i in range(4):
        cols[f"gsum{i + 1}_counts"] = gcounts[1:, i] + 123456   # an arbitrary origin
        units[f"gsum{i + 1}_counts"] = "count"
    for i in range(4):
        cols[f"asum{i + 1}_counts"] = acounts[1:, i] - 98765
        units[f"asum{i + 1}_counts"] = "count"
    cal = Calibration()
    # recorded parity (LSB 1/16 count), from the same documented formula
    from pipeline.mygraf import window_sum
    from tetradcore.assembly.parity import frame_parity_counts

    gp, ap = frame_parity_counts(np.diff(gcounts, axis=0), np.diff(acounts, axis=0), np.full(n, NAV_FRAME_S), cal)
    cols["gpar_counts"] = np.round(gp * 16) / 16
    cols["apar_counts"] = np.round(ap * 16) / 16
    units["gpar_counts"] = units["apar_counts"] = "count"
    write_parquet(folder / "fast.parquet", cols, units, provenance("fltst", ["synthetic"]))
    # STATE: one row a second with parity extrema
    gs, as_ = window_sum(gp, 10), window_sum(ap, 10)
    sec = np.floor(t[1:]).astype(int)
    blocks = np.unique(sec)
    st = {"t_s": blocks + 100.0 + 1.0, "block": blocks.astype(np.int64) + 1000}
    import pandas as pd

    for name, s in (("gp", gs), ("ap", as_)):
        grp = pd.Series(s).groupby(sec)
        st[f"{name}max_counts"] = grp.max().reindex(blocks).fillna(0.0).to_numpy()
        st[f"{name}min_counts"] = grp.min().reindex(blocks).fillna(0.0).to_numpy()
    st["lat_deg"] = np.full(len(blocks), 37.4)
    st["q_block_gap"] = np.zeros(len(blocks), np.int64)
    st_units = {k: "count" for k in st}
    st_units.update({"t_s": "s", "block": "1", "lat_deg": "deg", "q_block_gap": "1"})
    write_parquet(folder / "state.parquet", st, st_units, provenance("fltst", ["synthetic"]))
    header = {
        "flight": "SYNTH-1",
        "date": "1979-06-12",
        "aircraft": spec.aircraft,
        "run": 1,
        "calibration": calibration_to_header(cal),
    }
    (folder / "header.json").write_text(json.dumps(header, indent=2))
    decode = {
        "records": [{"index": i, "offset": 100 + 1000 * i, "status": "used"} for i in range(len(blocks))],
        "summary": {"records": len(blocks), "used": len(blocks), "repaired": 0, "rejected": 0},
    }
    (folder / "decode.json").write_text(json.dumps(decode, indent=2))
    return folder


# --------------------------------------------------------------------------- full chain

#: Short flight plans for the end-to-end tests (tetrad simulate + tetrad fltst), fast
#: data at 40 Hz (D = 1) so that the 2/rev (10.5 Hz) is below the Nyquist frequency.
_FAST_40HZ = '''
[[fast]]
start_s = 0
decimation = 1
variables = ["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", "asum4", "gpar", "apar"]
'''

#: Skew-gyro hardware bias step of the "heli" plan: 628 deg/hr = 10 counts per frame.
HELI_STEP_ONSET_S = 50.0
HELI_STEP_DEG_PER_HR = 628.0

PLANS = {
    # a UH-1H hover in calm air (the default turbulence's 1.4-Hz component would
    # otherwise dominate the pitch-rate spectrum), with a bias step on gyro 4
    "heli": f'''
name = "test-heli"
description = "test: short UH-1H hover in calm air with a skew-gyro bias step"
date = "1979-08-14"
start_utc = "17:10:00"
aircraft = "UH-1H"
flight = "TEST-HELI"
start = "MOFFETT-A"

[alignment]
duration_s = 30
heading_deg = 60
rotor = true

[turbulence]
attitude_deg = 0.02
linear_mps2 = 0.02

[sensor_errors]
faults = [{{kind = "bias", sensor = "gyro", index = 4, onset_s = {HELI_STEP_ONSET_S}, magnitude = {HELI_STEP_DEG_PER_HR}}}]
{_FAST_40HZ}
[[legs]]
type = "ground"
duration_s = 10

[[legs]]
type = "takeoff"
hover_ft = 10

[[legs]]
type = "hover"
duration_s = 60

[[legs]]
type = "land"
at = "MOFFETT-A"
''',
    # the laboratory's 2-Hz pitch-and-roll run, shortened
    "lab2hz": f'''
name = "test-lab-2hz"
description = "test: motion table, 2-Hz pitch and roll sinusoid"
date = "1980-03-12"
start_utc = "18:30:00"
aircraft = "LAB"
flight = "TEST-LAB2"
start = "MOFFETT-A"
start_offset_m = [-380.0, -820.0]

[alignment]
duration_s = 30
heading_deg = 0
rotor = false
{_FAST_40HZ}
[[legs]]
type = "static"
duration_s = 5

[[legs]]
type = "sine"
axes = ["pitch", "roll"]
freq_hz = 2.0
amplitude_deg = 1.0
duration_s = 60

[[legs]]
type = "static"
duration_s = 5
''',
}

def write_fast_from_counts(folder: Path, t_s: np.ndarray, counts: np.ndarray, cal: Calibration, aircraft: str = "LAB") -> Path:
    """fast.parquet (raw sums only) and header.json from frame-end cumulative counts
    (n, 8), as FLTST writes them for a schedule of the eight sums at D = 1."""
    folder = Path(folder)
    cols = {"t_s": np.asarray(t_s, float), "block": (np.floor(t_s) + 1).astype(np.int64)}
    for i in range(4):
        cols[f"gsum{i + 1}_counts"] = np.asarray(counts[:, i], np.int64)
    for i in range(4):
        cols[f"asum{i + 1}_counts"] = np.asarray(counts[:, 4 + i], np.int64)
    units = {k: ("s" if k == "t_s" else "1" if k == "block" else "count") for k in cols}
    write_parquet(folder / "fast.parquet", cols, units, provenance("test-fixture", []))
    header = {"flight": "FIXTURE", "aircraft": aircraft, "run": 1, "calibration": calibration_to_header(cal)}
    (folder / "header.json").write_text(json.dumps(header))
    return folder


#: A 10-minute test flight (take-off, cruise, a turn over D, landing on A just before
#: midnight), used by the fltst tests on simulated tapes (seed 4).
SHORT_PLAN = """
name = "fltst-short"
description = "a 10-minute test flight that lands on benchmark A just before midnight"
date = "1979-07-02"
start_utc = "23:55:00"
aircraft = "UH-1H"
flight = "FLTST-SHORT"
start = "MOFFETT-A"
[alignment]
duration_s = 60
heading_deg = 320
rotor = true
[[runs]]
mode = "tetrad"
[[legs]]
type = "ground"
duration_s = 10
[[legs]]
type = "takeoff"
[[legs]]
type = "hover"
duration_s = 20
[[legs]]
type = "cruise"
lat_deg = 37.44
lon_deg = -122.08
speed_kt = 80
altitude_ft = 1000
[[legs]]
type = "cruise"
to = "MOFFETT-D"
speed_kt = 70
altitude_ft = 800
mark = true
[[legs]]
type = "turn360"
at = "MOFFETT-D"
direction = "left"
rate_deg_s = 6.0
[[legs]]
type = "land"
at = "MOFFETT-A"
approach_kt = 40
duration_s = 30
"""
