"""reference.smoother: the smoothed reference against the simulator's truth."""

import numpy as np
import pytest

from pipeline.dmetoo import nav_track
from reference import catalog, geodesy, multilat, smoother
from reference.readings import extract_readings
from tests.support.dmeflight import build_flight, schuler_error
from tetradcore.io import read_parquet

SEEDS = tuple(range(51, 59))    # eight one-hour flights


def _run(tmp, seed):
    fl = build_flight(tmp, duration_s=3600.0, seed=seed, false_lock_prob=0.01)
    state = read_parquet(fl.dir / "state.parquet")
    nav = nav_track(state)
    rd = extract_readings(state)
    rd = rd.subset(rd.t_s >= nav.t_s[0])
    fx = multilat.epoch_fixes(nav, rd)
    ev = state[(state.event > 0) & state.nav]
    lms = smoother.landmark_fixes(nav, ev.t_s.to_numpy(), ev.event.to_numpy())
    sm = smoother.smooth(nav, rd, lms, fx.t_s, fx.dn_m, fx.de_m, exclude=fx.reading_rejected)
    tr = fl.traj.sample(sm.t_s)
    dn, de = geodesy.ne_offset_m(sm.lat_deg, sm.lon_deg, np.degrees(tr.lat_rad), np.degrees(tr.lon_rad))
    return fl, sm, dn, de


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return [_run(tmp_path_factory.mktemp(f"sm{s}"), s) for s in SEEDS]


def test_smoothed_rms_at_most_100_m(runs):
    for fl, sm, dn, de in runs:
        rms = np.sqrt(np.mean(dn**2 + de**2))
        assert rms <= 100.0, rms
        assert len(sm.landmarks) == 5 and sm.counts["ranges_used"] > 4000


def test_sigmas_honest_share_within_one_sigma(runs):
    # The reference error of one flight is dominated by its six station-bias estimates
    # (errors correlated over the whole flight), so the share of one flight scatters
    # widely (0.1 to 1.0); it is pooled over eight one-hour flights.
    zn = np.concatenate([dn / sm.sigma_n_m for fl, sm, dn, de in runs])
    ze = np.concatenate([de / sm.sigma_e_m for fl, sm, dn, de in runs])
    share_n, share_e = np.mean(np.abs(zn) < 1), np.mean(np.abs(ze) < 1)
    assert 0.60 <= share_n <= 0.76, share_n
    assert 0.60 <= share_e <= 0.76, share_e
    assert 0.8 < np.sqrt(np.mean(zn**2)) < 1.2 and 0.8 < np.sqrt(np.mean(ze**2)) < 1.2


def test_station_biases_recovered_within_sigmas(runs):
    z = []
    for fl, sm, dn, de in runs:
        for i, b, s in zip(sm.station, sm.bias_m, sm.bias_sigma_m):
            true = fl.readings.station_bias_m[catalog.stations()[i].name]
            z.append((b - true) / s)
            assert s < 0.3 * smoother.SmootherConfig().errors.bias_sigma_m   # informative: well below the prior
    z = np.array(z)
    assert np.all(np.abs(z) < 3.0), z
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.3


def test_residuals_are_the_navigator_error(runs):
    fl, sm, dn, de = runs[0]
    en, ee = schuler_error(sm.t_s)
    # navigator minus reference = navigator error - reference error
    assert np.allclose(sm.dn_m - en, -dn, atol=0.5) and np.allclose(sm.de_m - ee, -de, atol=0.5)


def test_numba_filter_matches_reference_step():
    rng = np.random.default_rng(0)
    n = 8
    a = rng.normal(size=(n, n))
    p0 = a @ a.T + n * np.eye(n)
    x0 = rng.normal(size=n)
    h = rng.normal(size=n)
    q = np.array([1e-3, 2e-3, 1e-8, 3e-8])
    t = np.array([0.0, 0.7])
    hrow = np.stack([np.zeros(n), h])
    xs, ps, gated, innov, ll = smoother.kalman_rts(t, hrow, np.array([0.0, 1.3]), np.array([0.0, 0.5]), x0, p0, q,
                                                   1e9, False)
    xr, pr = smoother.kalman_step_reference(x0, p0, 0.7, h, 1.3, 0.5, q)
    assert np.allclose(xs[1], xr) and np.allclose(ps[1], pr)
    assert not gated.any()
