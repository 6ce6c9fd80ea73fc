"""The airborne DME receiver: a six-channel fast-switching receiver (report, Sierra Research).

Model
-----
- Six preselected stations (:func:`choose_channels` picks them from the stations in view
  of a route), stepped through in turn 1, 2, ..., 6, 1, ...
- On each channel the receiver searches and locks; the lock-up time is uniform between
  ``lock_min_s`` and ``lock_max_s`` (at most 1 s, as the report specifies); the range is
  measured at lock and output with the channel, frequency code and the receiver time
  tag; then it switches to the next channel (``switch_s``).  A station out of radio line
  of sight (4/3-Earth horizon from the station antenna and aircraft heights) or a
  dropout (probability ``dropout_prob`` per dwell: fading, blade modulation, a busy
  transponder) gives no reading: the receiver times out after ``lock_max_s``.
- The range is the straight-line slant range from the aircraft reference point to the
  station antenna (catalog altitude, taken as the antenna height above the ellipsoid),
  plus the station's bias, plus noise, rounded to 0.01 n.mi. (report: 18.5 m
  resolution).  Error budget, :class:`reference.readings.RangeErrorModel`: 0.06 n.mi.
  1 sigma per-station bias (constant over the flight) and 0.08 n.mi. 1 sigma random
  noise per reading, 0.10 n.mi. overall.
- A false lock (probability ``false_lock_prob`` per reading) replaces the range by the
  true one plus a gross error of 1 to 20 n.mi. (either sign, uniform magnitude).
- Time tag: the receiver clock is the UTC time-code generator; the tag of a reading is
  UTC seconds of day at the measurement x 100 mod 65536 (docs/format.md section 5), truncated to
  whole hundredths (:func:`navsim.timecode.receiver_tag_cs`).

The dwell sequence is a recursion (each dwell's length depends on whether the station
was in view) and runs under numba; everything else is vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from navsim.timecode import receiver_tag_cs
from reference import catalog, geodesy
from reference.catalog import Station
from reference.readings import DEFAULT_ERRORS, RangeErrorModel
from tetradcore.units import DME_RESOLUTION_NMI, NMI_M

N_CHANNELS = 6
#: Largest range the tape's BCD reading can hold (hundreds digit + 4 digits), n.mi.
MAX_RANGE_NMI = 999.99


@dataclass(frozen=True)
class DmeConfig:
    """Receiver parameters (see the module docstring)."""

    errors: RangeErrorModel = DEFAULT_ERRORS
    lock_min_s: float = 0.2
    lock_max_s: float = 1.0
    switch_s: float = 0.05
    dropout_prob: float = 0.03
    false_lock_prob: float = 0.002
    t_start_s: float | None = None     #: default: the trajectory's start
    t_end_s: float | None = None       #: default: the trajectory's end
    visibility_step_s: float = 0.1     #: grid on which line of sight is evaluated


@dataclass
class DmeReadings:
    """Readings of one flight, in time order (arrays of one length)."""

    t_s: np.ndarray             #: navigation time of the measurement
    tag_cs: np.ndarray          #: u16 receiver time tag
    range_nmi: np.ndarray       #: recorded range, quantised to 0.01 n.mi.
    freq_code: np.ndarray       #: station frequency code (tape specification DMECHAN coding)
    channel: np.ndarray         #: receiver channel 1-6
    true_range_m: np.ndarray    #: true slant range at t_s
    false_lock: np.ndarray      #: bool: gross error injected
    station_bias_m: dict = field(default_factory=dict)   #: station name -> bias, m
    channels: list = field(default_factory=list)         #: the six stations, channel order

    def __len__(self) -> int:
        return int(self.t_s.size)


def _route_visibility(lat_deg, lon_deg, alt_m, stations):
    """(n_points, n_stations) line-of-sight flags and slant ranges (m)."""
    lat = np.asarray(lat_deg, float)[:, None]
    lon = np.asarray(lon_deg, float)[:, None]
    alt = np.asarray(alt_m, float)[:, None]
    s_lat = np.array([s.lat_deg for s in stations])[None, :]
    s_lon = np.array([s.lon_deg for s in stations])[None, :]
    s_alt = np.array([s.alt_m for s in stations])[None, :]
    rng = geodesy.slant_range_m(lat, lon, alt, s_lat, s_lon, s_alt)
    # the chord is shorter than the ground distance by < 1e-4 at these ranges: negligible
    vis = rng <= geodesy.radio_horizon_m(alt, s_alt)
    return vis, rng


def choose_channels(route_lat_deg, route_lon_deg, route_alt_m) -> list[Station]:
    """The six stations to preselect for a route: most often in view, then nearest.

    Parameters
    ----------
    route_lat_deg, route_lon_deg, route_alt_m : points along the planned route.

    Returns
    -------
    Six catalog stations, in channel order 1-6 (channel 1 the best).
    """
    stations = catalog.stations()
    vis, rng = _route_visibility(route_lat_deg, route_lon_deg, route_alt_m, stations)
    frac = vis.mean(axis=0)
    mean_rng = rng.mean(axis=0)
    order = sorted(range(len(stations)), key=lambda i: (-round(float(frac[i]), 1), float(mean_rng[i])))
    return [stations[i] for i in order[:N_CHANNELS]]


@njit(cache=True)
def _dwell_sequence(t0, t1, grid_t0, grid_dt, visible, lock_u, drop_u, lock_min, lock_max, switch_s, p_drop):
    """Reading times and channel indices (0-5) of the stepping receiver."""
    n_max = lock_u.size
    t_out = np.empty(n_max)
    ch_out = np.empty(n_max, np.int64)
    n_grid = visible.shape[0]
    n_ch = visible.shape[1]
    t = t0
    ch = 0
    k = 0
    n = 0
    while t < t1 and k < n_max:
        lock = lock_min + (lock_max - lock_min) * lock_u[k]
        t_lock = t + lock
        gi = int((t_lock - grid_t0) / grid_dt + 0.5)
        if gi >= n_grid:
            gi = n_grid - 1
        if t_lock <= t1 and visible[gi, ch] and drop_u[k] >= p_drop:
            t_out[n] = t_lock
            ch_out[n] = ch
            n += 1
            t = t_lock + switch_s
        else:
            t = t + lock_max + switch_s
        ch = (ch + 1) % n_ch
        k += 1
    return t_out[:n], ch_out[:n]


#: Trajectory points sampled at a time (the full truth sample of a point is 200 bytes).
SAMPLE_BLOCK = 65_536


def _sample_deg(traj, t):
    """Latitude, longitude (deg) and height (m) at the times ``t``, sampled a block at a time."""
    t = np.asarray(t, float)
    lat, lon, alt = np.empty(t.size), np.empty(t.size), np.empty(t.size)
    for a in range(0, t.size, SAMPLE_BLOCK):
        b = min(t.size, a + SAMPLE_BLOCK)
        s = traj.sample(t[a:b])
        lat[a:b] = np.degrees(np.asarray(s.lat_rad))
        lon[a:b] = np.degrees(np.asarray(s.lon_rad))
        alt[a:b] = np.asarray(s.alt_m, float)
    return lat, lon, alt


def simulate_dme(traj, channels, utc0_s: float, rng: np.random.Generator, config: DmeConfig | None = None) -> DmeReadings:
    """Fly the receiver along a trajectory.

    Parameters
    ----------
    traj : object with ``t_start_s``, ``t_end_s`` and ``sample(t_s)`` returning
        ``lat_rad``, ``lon_rad``, ``alt_m`` (``navsim.truth.trajectory.Trajectory``).
    channels : the six stations (:func:`choose_channels`), channel order.
    utc0_s : UTC seconds of day at navigation time 0 (for the time tags).
    rng : seeded generator.
    config : :class:`DmeConfig`.
    """
    cfg = config or DmeConfig()
    err = cfg.errors
    channels = list(channels)
    if not 1 <= len(channels) <= N_CHANNELS:
        raise ValueError(f"the receiver has {N_CHANNELS} channels, got {len(channels)} stations")
    t0 = float(traj.t_start_s if cfg.t_start_s is None else cfg.t_start_s)
    t1 = float(traj.t_end_s if cfg.t_end_s is None else cfg.t_end_s)
    # draws in a fixed order: biases, dwell lock/dropout uniforms, then per-reading draws
    bias = rng.normal(0.0, err.bias_sigma_m, len(channels))
    n_max = int((t1 - t0) / (cfg.lock_min_s + cfg.switch_s)) + 16
    lock_u = rng.random(n_max)
    drop_u = rng.random(n_max)
    step = cfg.visibility_step_s
    tg = t0 + step * np.arange(int(np.ceil((t1 - t0) / step)) + 2)
    tg = np.minimum(tg, t1)
    vis, _ = _route_visibility(*_sample_deg(traj, tg), channels)
    t_read, ch = _dwell_sequence(t0, t1, t0, step, vis, lock_u, drop_u, cfg.lock_min_s, cfg.lock_max_s,
                                 cfg.switch_s, cfg.dropout_prob)
    n = t_read.size
    lat, lon, alt = _sample_deg(traj, t_read)
    s_lat = np.array([s.lat_deg for s in channels])[ch]
    s_lon = np.array([s.lon_deg for s in channels])[ch]
    s_alt = np.array([s.alt_m for s in channels])[ch]
    true_m = geodesy.slant_range_m(lat, lon, alt, s_lat, s_lon, s_alt)
    noise = rng.normal(0.0, err.noise_sigma_m, n)
    false = rng.random(n) < cfg.false_lock_prob
    gross = rng.uniform(err.false_lock_min_m, err.false_lock_max_m, n) * np.where(rng.random(n) < 0.5, -1.0, 1.0)
    meas_m = true_m + bias[ch] + noise
    meas_m = np.where(false, np.abs(true_m + gross), meas_m)
    q = DME_RESOLUTION_NMI
    range_nmi = np.clip(np.round(meas_m / NMI_M / q) * q, 0.0, MAX_RANGE_NMI)
    codes = np.array([s.freq_code for s in channels], dtype=np.int64)
    return DmeReadings(
        t_s=t_read,
        tag_cs=receiver_tag_cs(t_read, utc0_s),
        range_nmi=np.round(range_nmi, 2),
        freq_code=codes[ch],
        channel=ch + 1,
        true_range_m=true_m,
        false_lock=false,
        station_bias_m={s.name: float(b) for s, b in zip(channels, bias)},
        channels=channels,
    )
