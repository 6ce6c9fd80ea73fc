"""reference.multilat: epoch fixes against the simulator's truth."""

import numpy as np
import pytest

from pipeline.dmetoo import nav_track
from reference import catalog, geodesy, multilat
from reference.readings import DEFAULT_ERRORS, Readings, extract_readings
from tests.support.dmeflight import build_flight
from tetradcore.io import read_parquet

SEEDS = (11, 12, 13)       # 13 has a 3-sigma station bias (San Jose, -342 m)


def _fly(tmp, seed):
    fl = build_flight(tmp, duration_s=3600.0, seed=seed, false_lock_prob=0.01)
    state = read_parquet(fl.dir / "state.parquet")
    nav = nav_track(state)
    rd = extract_readings(state)
    rd = rd.subset(rd.t_s >= nav.t_s[0])          # readings of the navigation part (as dmetoo)
    return fl, rd, nav, multilat.epoch_fixes(nav, rd)


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    return [_fly(tmp_path_factory.mktemp(f"ml{s}"), s) for s in SEEDS]


def test_epoch_error_consistent_with_hdop_times_range_error(flights):
    for fl, rd, nav, fx in flights:
        ok = fx.ok
        assert ok.mean() > 0.97
        tr = fl.traj.sample(fx.t_s[ok])
        dn, de = geodesy.ne_offset_m(fx.lat_deg[ok], fx.lon_deg[ok], np.degrees(tr.lat_rad), np.degrees(tr.lon_rad))
        ratio = np.sqrt(np.mean((dn**2 + de**2) / (fx.hdop[ok] * DEFAULT_ERRORS.total_sigma_m) ** 2))
        assert 0.8 < ratio < 1.35, ratio
        # and with the per-axis covariance; no wild fix
        zn, ze = dn / fx.sigma_n_m[ok], de / fx.sigma_e_m[ok]
        assert 0.7 < np.sqrt(np.mean(zn**2)) < 1.4 and 0.7 < np.sqrt(np.mean(ze**2)) < 1.4
        assert np.max(np.hypot(zn, ze)) < 6.0
        assert 0.8 < np.median(fx.hdop[ok]) < 2.0


def test_false_locks_all_rejected_and_no_good_reading(flights):
    n_false = 0
    for fl, rd, nav, fx in flights:
        sim = fl.readings
        key_sim = np.floor(sim.t_s * 100 + 1e-6).astype(np.int64) * 10 + sim.channel
        key_rd = np.round(rd.t_s * 100).astype(np.int64) * 10 + rd.channel
        false = np.isin(key_rd, key_sim[sim.false_lock])
        assert np.array_equal(fx.reading_rejected, false)
        assert not np.any(fx.reading_used & false)
        n_false += false.sum()
    assert n_false >= 120


def test_two_range_ambiguity_resolved_by_previous_fix():
    # two stations; the aircraft on one side of the line joining them, a prior on that side
    st = [catalog.station("Moffett Field"), catalog.station("Oakland")]
    idx = [catalog.stations().index(s) for s in st]
    lat_t, lon_t, h = 37.55, -121.80, 900.0
    t = np.arange(0.0, 20.0)
    rng = geodesy.slant_range_m(lat_t, lon_t, h, [s.lat_deg for s in st], [s.lon_deg for s in st], [s.alt_m for s in st])
    # navigator 800 m north of the truth
    dlat, _ = geodesy.offset_deg(lat_t, h, 800.0, 0.0)
    nav = multilat.NavTrack(t, np.full(t.size, lat_t + dlat), np.full(t.size, lon_t), np.full(t.size, h))
    rd = Readings(t_s=np.array([0.5, 0.9]), range_m=np.asarray(rng), station=np.array(idx), freq_code=np.zeros(2, int),
                  channel=np.array([1, 2]), tag_cs=np.zeros(2, int))
    fx = multilat.epoch_fixes(nav, rd, t_e=np.array([1.0]))
    assert fx.status[0] == multilat.OK and fx.n_ranges[0] == 2
    dn, de = geodesy.ne_offset_m(fx.lat_deg, fx.lon_deg, lat_t, lon_t)
    assert np.hypot(dn, de)[0] < 1.0
    assert fx.dn_m[0] == pytest.approx(800.0, abs=1.0)


def test_geometry_screening_rejects_shallow_crossings():
    # two stations almost in line with the aircraft: crossing angle near 0 or 180 deg
    st = [catalog.station("San Jose"), catalog.station("Moffett Field")]
    idx = [catalog.stations().index(s) for s in st]
    a = np.array([st[0].lat_deg, st[0].lon_deg])
    b = np.array([st[1].lat_deg, st[1].lon_deg])
    p = b + 0.5 * (b - a)                                 # beyond Moffett on the San Jose-Moffett line
    rng = geodesy.slant_range_m(p[0], p[1], 900.0, [s.lat_deg for s in st], [s.lon_deg for s in st], [s.alt_m for s in st])
    t = np.arange(0.0, 5.0)
    nav = multilat.NavTrack(t, np.full(t.size, p[0]), np.full(t.size, p[1]), np.full(t.size, 900.0))
    rd = Readings(np.array([0.2, 0.6]), np.asarray(rng), np.array(idx), np.zeros(2, int), np.array([1, 2]), np.zeros(2, int))
    fx = multilat.epoch_fixes(nav, rd, t_e=np.array([1.0]))
    assert fx.status[0] == multilat.GEOMETRY and np.isnan(fx.lat_deg[0])
