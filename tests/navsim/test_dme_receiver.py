"""navsim.dme: the six-channel fast-switching receiver against its specification."""

import numpy as np
import pytest

from navsim import dme
from navsim.timecode import receiver_tag_cs
from reference import geodesy
from reference.readings import DEFAULT_ERRORS
from tests.support.dmeflight import UTC_NAV0_S, SynthTrajectory
from tetradcore.units import NMI_M


@pytest.fixture(scope="module")
def flight():
    traj = SynthTrajectory(1800.0)
    t = np.linspace(0, 1800, 100)
    s = traj.sample(t)
    ch = dme.choose_channels(np.degrees(s.lat_rad), np.degrees(s.lon_rad), s.alt_m)
    rd = dme.simulate_dme(traj, ch, UTC_NAV0_S, np.random.default_rng(7), dme.DmeConfig(false_lock_prob=0.01))
    return traj, ch, rd


def test_channel_plan_six_stations_in_view(flight):
    traj, ch, rd = flight
    assert len(ch) == 6 and len({c.name for c in ch}) == 6
    assert ch[0].name == "Moffett Field"           # nearest and always in view on this route
    assert set(rd.channel) <= set(range(1, 7))
    assert {c.name for c in ch} == set(rd.station_bias_m)


def test_ranges_within_resolution_and_noise_of_true_slant_range(flight):
    traj, ch, rd = flight
    good = ~rd.false_lock
    bias = np.array([rd.station_bias_m[ch[c - 1].name] for c in rd.channel])
    resid = rd.range_nmi * NMI_M - rd.true_range_m - bias
    # quantised to 0.01 n.mi.
    assert np.allclose(rd.range_nmi * 100, np.round(rd.range_nmi * 100), atol=1e-6)
    z = resid[good] / DEFAULT_ERRORS.noise_sigma_m
    assert abs(z.mean()) < 0.1 and 0.9 < z.std() < 1.1
    assert np.all(np.abs(resid[good]) < 6 * DEFAULT_ERRORS.noise_sigma_m + 0.005 * NMI_M)
    # true range is the straight line from the aircraft to the antenna at the reading time
    s = traj.sample(rd.t_s[:50])
    st = [ch[c - 1] for c in rd.channel[:50]]
    exp = geodesy.slant_range_m(np.degrees(s.lat_rad), np.degrees(s.lon_rad), s.alt_m,
                                [x.lat_deg for x in st], [x.lon_deg for x in st], [x.alt_m for x in st])
    assert np.allclose(rd.true_range_m[:50], exp)
    # false locks are gross errors
    fl = rd.false_lock
    assert 0.004 < fl.mean() < 0.02
    assert np.all(np.abs(rd.range_nmi[fl] * NMI_M - rd.true_range_m[fl]) > 0.9 * NMI_M)


def test_stepping_lockup_and_time_tags(flight):
    traj, ch, rd = flight
    dt = np.diff(rd.t_s)
    cfg = dme.DmeConfig()
    assert dt.min() >= cfg.lock_min_s + cfg.switch_s - 1e-9
    # consecutive readings: the next channel after at most (skipped channels) timeouts + one lock-up of <= 1 s
    skipped = (rd.channel[1:] - rd.channel[:-1] - 1) % 6
    assert np.all(dt <= skipped * (cfg.lock_max_s + cfg.switch_s) + cfg.switch_s + cfg.lock_max_s + 1e-9)
    assert np.array_equal(rd.tag_cs, receiver_tag_cs(rd.t_s, UTC_NAV0_S))
    assert rd.tag_cs.dtype == np.uint16
    # 1-3 readings a second
    rate = len(rd) / (traj.t_end_s - traj.t_start_s)
    assert 1.0 < rate < 3.0


def test_no_reading_beyond_line_of_sight():
    # low-level flight (50 m) near Moffett: Fresno, Friant and Los Banos are far below the horizon
    traj = SynthTrajectory(600.0, alt_m=50.0)
    from reference import catalog
    ch = [catalog.station(n) for n in ("Moffett Field", "Fresno", "Friant", "San Jose", "Los Banos", "Sacramento")]
    rd = dme.simulate_dme(traj, ch, UTC_NAV0_S, np.random.default_rng(3))
    s = traj.sample(rd.t_s)
    st = [ch[c - 1] for c in rd.channel]
    horizon = geodesy.radio_horizon_m(s.alt_m, [x.alt_m for x in st])
    assert np.all(rd.true_range_m <= horizon)
    heard = {ch[c - 1].name for c in rd.channel}
    assert "Moffett Field" in heard and "Fresno" not in heard and "Friant" not in heard


def test_same_seed_same_readings_and_simulator_trajectory():
    from navsim.plans import load_plan
    from navsim.truth import build_trajectory

    traj = build_trajectory(load_plan("triangle"), np.random.default_rng(1))
    t = np.linspace(traj.t_start_s, traj.t_end_s, 300)
    s = traj.sample(t)
    ch = dme.choose_channels(np.degrees(s.lat_rad), np.degrees(s.lon_rad), s.alt_m)
    cfg = dme.DmeConfig(t_start_s=0.0, t_end_s=600.0)
    a = dme.simulate_dme(traj, ch, UTC_NAV0_S, np.random.default_rng(5), cfg)
    b = dme.simulate_dme(traj, ch, UTC_NAV0_S, np.random.default_rng(5), cfg)
    assert np.array_equal(a.range_nmi, b.range_nmi) and np.array_equal(a.t_s, b.t_s)
    assert len(a) > 300 and a.t_s.min() >= 0.0 and a.t_s.max() <= 600.0


def _dwell_reference(t0, t1, grid_t0, grid_dt, visible, lock_u, drop_u, lock_min, lock_max, switch_s, p_drop):
    """Plain-Python reference of the receiver's stepping recursion."""
    t, ch, out = t0, 0, []
    for k in range(lock_u.size):
        if t >= t1:
            break
        t_lock = t + lock_min + (lock_max - lock_min) * lock_u[k]
        gi = min(int((t_lock - grid_t0) / grid_dt + 0.5), visible.shape[0] - 1)
        if t_lock <= t1 and visible[gi, ch] and drop_u[k] >= p_drop:
            out.append((t_lock, ch))
            t = t_lock + switch_s
        else:
            t = t + lock_max + switch_s
        ch = (ch + 1) % visible.shape[1]
    return out


def test_numba_dwell_recursion_matches_python_reference():
    rng = np.random.default_rng(9)
    visible = rng.random((400, 6)) < 0.7
    lock_u, drop_u = rng.random(300), rng.random(300)
    args = (0.0, 38.0, 0.0, 0.1, visible, lock_u, drop_u, 0.2, 1.0, 0.05, 0.03)
    t, ch = dme._dwell_sequence(*args)
    ref = _dwell_reference(*args)
    assert len(ref) > 20
    assert np.allclose(t, [r[0] for r in ref]) and np.array_equal(ch, [r[1] for r in ref])
