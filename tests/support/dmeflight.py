"""TEST FIXTURE: a synthetic flight for the DME receiver, dmetoo and llplot tests.

Not the simulator: a smooth analytic ground track (a cubic spline through waypoints,
from Moffett Field benchmark A round the three reservoirs and back), readings from the
project's receiver model (navsim.dme), and a ``state.parquet`` in the docs/files.md
columns written with tetradcore.io.write_parquet: the newest three readings of each block
as DME0, DME1, DME2 (so each reading shifts DME0 -> DME1 -> DME2), the navigator position
= truth + a known Schuler-like error, baro altitude = truth + offset + noise, observer
marks at the waypoints.  ``truth.parquet`` (docs/format.md section 9) and ``header.json`` are
written too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline

from navsim import dme as dme_mod
from reference import catalog, geodesy
from tetradcore.io import provenance, write_parquet
from tetradcore.units import DME_FREQ_BASE_MHZ, DME_FREQ_STEP_MHZ, NMI_M

SCHULER_RAD_S = 2.0 * np.pi / 5064.0
DATE = "1979-05-10"
UTC_NAV0_S = 17 * 3600.0 + 5 * 60.0          # 17:05:00 UTC at navigation start


@dataclass
class Sample:
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    vel_ned_mps: np.ndarray


class SynthTrajectory:
    """Moffett A -> Calaveras -> San Antonio -> Del Valle -> Calaveras -> Moffett A."""

    def __init__(self, duration_s: float = 3600.0, align_s: float = 60.0, route=(1, 12, 13, 14, 12, 1), alt_m=900.0):
        lms = [catalog.landmark(n) for n in route]
        self.origin = lms[0]
        e, n, _ = geodesy.to_enu([lm.lat_deg for lm in lms], [lm.lon_deg for lm in lms], 0.0,
                                 self.origin.lat_deg, self.origin.lon_deg, 0.0)
        legs = np.hypot(np.diff(e), np.diff(n))
        # taxi/climb 120 s, then constant-ish speed to fill the duration, 120 s at the end
        t_way = np.concatenate([[120.0], 120.0 + np.cumsum(legs) / legs.sum() * (duration_s - 300.0)])
        t_knots = np.concatenate([[0.0], t_way, [duration_s]])
        e_k = np.concatenate([[e[0]], e, [e[-1]]])
        n_k = np.concatenate([[n[0]], n, [n[-1]]])
        self._se = CubicSpline(t_knots, e_k, bc_type="clamped")
        self._sn = CubicSpline(t_knots, n_k, bc_type="clamped")
        self.t_start_s = -float(align_s)
        self.t_end_s = float(duration_s)
        self.duration_s = float(duration_s)
        self.alt_cruise_m = alt_m
        #: observer marks over each landmark of the route after the start
        self.marks = [(float(t), int(num)) for t, num in zip(t_way[1:], route[1:])]

    def sample(self, t_s):
        t = np.clip(np.asarray(t_s, float), 0.0, self.duration_s)
        e, n = self._se(t), self._sn(t)
        ve, vn = self._se(t, 1), self._sn(t, 1)
        # climb over 100 s after take-off at 60 s, descend over the last 200 s
        ground = self.origin.alt_m + 1.5
        up = 0.5 * (1 + np.tanh((t - 110.0) / 25.0)) * 0.5 * (1 + np.tanh((self.duration_s - 140.0 - t) / 25.0))
        alt = ground + (self.alt_cruise_m - ground) * up
        lat, lon, _ = geodesy.from_enu(e, n, 0.0, self.origin.lat_deg, self.origin.lon_deg, 0.0)
        still = np.asarray(t_s, float) < 0
        ve = np.where(still, 0.0, ve)
        vn = np.where(still, 0.0, vn)
        return Sample(np.radians(lat), np.radians(lon), alt, np.stack([vn, ve, np.zeros_like(vn)], axis=-1))


def schuler_error(t_s, amp_n_m=900.0, amp_e_m=-600.0, ramp_e_mps=0.25):
    """A known Schuler-like navigator position error (north, east), m; 0 at t = 0."""
    t = np.maximum(np.asarray(t_s, float), 0.0)
    wt = SCHULER_RAD_S * t
    dn = amp_n_m * (1.0 - np.cos(wt)) + 120.0 * np.sin(wt)
    de = amp_e_m * np.sin(wt) + ramp_e_mps * t * 0.3
    return dn, de


@dataclass
class Flight:
    dir: Path
    traj: SynthTrajectory
    readings: dme_mod.DmeReadings
    state: pd.DataFrame
    channels: list


def build_flight(out_dir, duration_s=1800.0, seed=1, false_lock_prob=0.002, dropout_prob=0.03,
                 no_dme=False, write_truth=True, errors=None) -> Flight:
    """Write state.parquet (+ truth.parquet, header.json) of a synthetic flight into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    traj = SynthTrajectory(duration_s)
    tr = np.linspace(0, duration_s, 200)
    s = traj.sample(tr)
    channels = dme_mod.choose_channels(np.degrees(s.lat_rad), np.degrees(s.lon_rad), s.alt_m)
    cfg = dme_mod.DmeConfig(false_lock_prob=false_lock_prob, dropout_prob=dropout_prob,
                            **({} if errors is None else {"errors": errors}))
    rd = dme_mod.simulate_dme(traj, channels, UTC_NAV0_S, rng, cfg)
    # blocks: every 2 s in alignment, every 1 s in navigation
    t_b = np.concatenate([np.arange(traj.t_start_s, 0.0, 2.0), np.arange(0.0, duration_s + 0.5, 1.0)])
    nb = t_b.size
    tru = traj.sample(t_b)
    lat_t, lon_t = np.degrees(tru.lat_rad), np.degrees(tru.lon_rad)
    dn, de = schuler_error(t_b)
    dlat, dlon = geodesy.offset_deg(lat_t, tru.alt_m, dn, de)
    nav = t_b >= 0
    cols: dict = {"t_s": t_b}
    utc = pd.Timestamp(DATE, tz="UTC") + pd.to_timedelta(np.floor((UTC_NAV0_S + t_b) * 100 + 1e-6) / 100, unit="s")
    cols["utc"] = utc
    cols["block"] = np.arange(nb, dtype=np.int64) + 100
    cols["mode"] = np.where(nav, 0x2003, 0x2002).astype(np.int64)
    for name, val in [("nav", nav), ("tetrad", np.ones(nb, bool)), ("gyro_fail_detected", np.zeros(nb, bool)),
                      ("accel_fail_detected", np.zeros(nb, bool)), ("sim_gyro_fail", np.zeros(nb, bool)),
                      ("sim_accel_fail", np.zeros(nb, bool)), ("baro_stab", np.ones(nb, bool)),
                      ("dme_on", np.ones(nb, bool))]:
        cols[name] = val
    cols["excluded_gyro"] = np.zeros(nb, np.int64)
    cols["excluded_accel"] = np.zeros(nb, np.int64)
    cols["mtime_s"] = np.where(nav, t_b, t_b - traj.t_start_s)
    cols["lat_deg"] = lat_t + dlat
    cols["lon_deg"] = lon_t + dlon
    baro = tru.alt_m + 8.0 + rng.normal(0.0, 3.0, nb)
    cols["alt_m"] = baro + 1.0
    cols["baro_alt_m"] = baro
    cols["vn_mps"], cols["ve_mps"], cols["vu_mps"] = tru.vel_ned_mps[:, 0], tru.vel_ned_mps[:, 1], np.zeros(nb)
    for c in ("roll_deg", "pitch_deg", "heading_deg", "wander_deg"):
        cols[c] = np.zeros(nb)
    for c in ("c11", "c12", "c13", "c21", "c22", "c23", "c31", "c32", "c33"):
        cols[c] = np.full(nb, 1.0 if c in ("c11", "c22", "c33") else 0.0)
    t_r = rd.t_s if not no_dme else np.zeros(0)
    n_avail = np.searchsorted(t_r, t_b, side="right")
    for k in range(3):
        i = n_avail - 1 - k
        valid = i >= 0
        ii = np.maximum(i, 0)
        p = f"dme{k}_"
        if t_r.size:
            cols[p + "valid"] = valid
            cols[p + "range_m"] = np.where(valid, rd.range_nmi[ii] * NMI_M, np.nan)
            code = np.where(valid, rd.freq_code[ii], 0)
            cols[p + "freq_mhz"] = np.where(valid, DME_FREQ_BASE_MHZ + DME_FREQ_STEP_MHZ * code, np.nan)
            cols[p + "freq_code"] = code.astype(np.int64)
            cols[p + "channel"] = np.where(valid, rd.channel[ii], 0).astype(np.int64)
            cols[p + "tag_cs"] = np.where(valid, rd.tag_cs[ii], 0).astype(np.int64)
            cols[p + "t_s"] = np.where(valid, np.floor((rd.t_s[ii] + UTC_NAV0_S) * 100 + 1e-6) / 100 - UTC_NAV0_S, np.nan)
        else:
            cols[p + "valid"] = np.zeros(nb, bool)
            cols[p + "range_m"] = np.full(nb, np.nan)
            cols[p + "freq_mhz"] = np.full(nb, np.nan)
            for c in ("freq_code", "channel", "tag_cs"):
                cols[p + c] = np.zeros(nb, np.int64)
            cols[p + "t_s"] = np.full(nb, np.nan)
    for c in ("gpmax_counts", "gpmin_counts", "apmax_counts", "apmin_counts"):
        cols[c] = np.zeros(nb)
    for c in ("fastdesc", "fast_n", "fast_d", "schedix"):
        cols[c] = np.zeros(nb, np.int64)
    event = np.zeros(nb, np.int64)
    for tm, num in traj.marks:
        j = np.searchsorted(t_b, tm, side="left")
        if j < nb:
            event[j] = num
    cols["event"] = event
    cols["gstat_gyro"] = (cols["block"] % 4 + 1).astype(np.int64)
    for i in range(8):
        cols[f"gstat{i}"] = np.zeros(nb, np.int64)
    cols["q_words_repaired"] = np.zeros(nb, np.int64)
    cols["q_bits_repaired"] = np.zeros(nb, np.int64)
    cols["q_block_gap"] = np.zeros(nb, np.int64)
    cols["q_bad_record"] = np.zeros(nb, bool)
    units = {c: _unit(c) for c in cols}
    write_parquet(out / "state.parquet", cols, units, provenance("fltst", ["synthetic"]))
    if write_truth:
        tt = np.arange(traj.t_start_s, duration_s + 1e-9, 1.0)
        ts = traj.sample(tt)
        tcols = {"t_s": tt, "lat_deg": np.degrees(ts.lat_rad), "lon_deg": np.degrees(ts.lon_rad), "alt_m": ts.alt_m,
                 "vn_mps": ts.vel_ned_mps[:, 0], "ve_mps": ts.vel_ned_mps[:, 1], "vu_mps": np.zeros(tt.size),
                 "roll_deg": np.zeros(tt.size), "pitch_deg": np.zeros(tt.size), "heading_deg": np.zeros(tt.size)}
        write_parquet(out / "truth.parquet", tcols, {c: _unit(c) for c in tcols}, provenance("simulate", ["synthetic"]))
    (out / "header.json").write_text(json.dumps({"flight": "SYNTH", "date": DATE, "aircraft": "UH-1H", "run": 1,
                                                 "dmechan": [int(s.freq_code) for s in channels]}))
    return Flight(out, traj, rd, pd.DataFrame(cols), channels)


def _unit(c: str) -> str:
    if c == "utc":
        return "UTC"
    if c.endswith("_s"):
        return "s"
    if c.endswith("_m"):
        return "m"
    if c.endswith("_deg"):
        return "deg"
    if c.endswith("_mps"):
        return "m/s"
    if c.endswith("_mhz"):
        return "MHz"
    if c.endswith("_counts"):
        return "count"
    if c.endswith("_cs"):
        return "0.01 s"
    return "1"
