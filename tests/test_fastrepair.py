"""Fast raw-sum repair and unwrapping on synthetic sums from smooth rates + vibration."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.fastrepair import (
    FLIP_MASKS,
    WRAP,
    _design,
    predict_gap,
    repair_flips,
    segment_starts,
    unwrap_sum,
)
from tapeformat.units import ACCEL_COUNT_FTPS, GYRO_COUNT_ARCSEC, NAV_HZ

VIB_RAD_S = 2 * np.pi * 10.8  # UH-1H 2/rev


def gyro_counts(t_s, vib_deg_s=0.5, offset=12345):
    """Cumulative counts of a gyro seeing 5 + 20 sin(2 pi t / 30) deg/s + vibration."""
    amp, period = 20 * 3600.0, 30.0
    ang_arcsec = (amp * period / (2 * np.pi)) * (1 - np.cos(2 * np.pi * t_s / period)) + 5 * 3600.0 * t_s
    ang_arcsec += vib_deg_s * 3600.0 * (1 - np.cos(VIB_RAD_S * t_s)) / VIB_RAD_S
    return np.floor(ang_arcsec / GYRO_COUNT_ARCSEC).astype(np.int64) + offset


def accel_counts(t_s, vib_g=0.1, period_s=120.0):
    """Cumulative counts of a vertical accelerometer: 1 g +- 5 % slowly, plus vibration."""
    v_ftps = 32.174 * (t_s - 0.05 * period_s / (2 * np.pi) * (np.cos(2 * np.pi * t_s / period_s) - 1))
    v_ftps += vib_g * 32.174 * (1 - np.cos(VIB_RAD_S * t_s)) / VIB_RAD_S
    return np.floor(v_ftps / ACCEL_COUNT_FTPS).astype(np.int64)


def lose_records(n_frames, rng, n_lost, frames_per_record=40):
    keep = np.ones(n_frames, bool)
    for b in rng.choice(n_frames // frames_per_record, n_lost, replace=False):
        keep[b * frames_per_record : (b + 1) * frames_per_record] = False
    return keep


def flip(raw, rng, n):
    pos = rng.choice(raw.size, n, replace=False)
    masks = rng.choice(FLIP_MASKS, n)
    bad = raw.copy()
    bad[pos] ^= masks.astype(np.uint16)
    truth = np.zeros(raw.size, np.int64)
    truth[pos] = masks
    return bad, truth


def test_design_is_exact_for_cubics():
    for left, right in [(6, 6), (3, 6), (6, 2), (0, 4), (5, 0), (1, 1)]:
        h = _design(left, right)
        offs = np.concatenate([np.arange(-6, 0), np.arange(1, 7)])
        deg = min(3 if (left and right) else 2, left + right - 1)
        for p in range(deg + 1):
            assert np.dot(h, offs.astype(float) ** p) == pytest.approx(1.0 if p == 0 else 0.0, abs=1e-9)
        assert np.all(h[(offs < -left) | (offs > right)] == 0)


def test_clean_sums_unwrap_exactly_beyond_2_16():
    t = np.arange(120 * 40) / NAV_HZ
    c = gyro_counts(t)
    assert c[-1] - c[0] > 20 * WRAP
    res = unwrap_sum((c % WRAP).astype(np.uint16), t)
    assert np.array_equal(res.counts - res.counts[0], c - c[0])
    assert res.counts[0] == c[0] % WRAP
    assert res.n_repaired == 0 and res.gaps == []


@pytest.mark.parametrize("vib", [0.5, 2.0])
def test_flips_repaired_and_gaps_unwrapped(vib):
    rng = np.random.default_rng(7)
    t = np.arange(600 * 40) / NAV_HZ
    c = gyro_counts(t, vib)
    bad, truth = flip((c % WRAP).astype(np.uint16), rng, 60)
    keep = lose_records(t.size, rng, 25)
    res = unwrap_sum(bad[keep], t[keep], segment_starts(t[keep], 1 / NAV_HZ),
                     max_accel_counts_s2=10 * 3600 / GYRO_COUNT_ARCSEC)
    ck = c[keep]
    assert np.array_equal(res.flip_mask, truth[keep])             # every flip, no false repair
    assert np.array_equal(res.counts - res.counts[0], ck - ck[0])  # total count exact across gaps
    assert len(res.gaps) >= 20 and res.n_ambiguous == 0
    for g in res.gaps:                                             # prediction well inside +-2^15
        assert abs(g.predicted_counts - g.chosen_counts) < 0.05 * WRAP


def test_adjacent_flip_pair_is_repaired():
    t = np.arange(40 * 40) / NAV_HZ
    c = gyro_counts(t)
    raw = (c % WRAP).astype(np.uint16)
    bad = raw.copy()
    bad[500] ^= 4096
    bad[501] ^= 4096 | 32                                          # a burst across two frames
    bad[900] ^= 32
    bad[901] ^= 32
    res = unwrap_sum(bad, t)
    assert np.flatnonzero(res.flip_mask).tolist() == [500, 501, 900, 901]
    assert np.array_equal(res.counts - res.counts[0], c - c[0])


def test_flip_next_to_a_gap_is_repaired():
    t = np.arange(60 * 40) / NAV_HZ
    c = gyro_counts(t)
    keep = lose_records(t.size, np.random.default_rng(3), 1)
    keep[800:840] = False
    raw = (c % WRAP).astype(np.uint16)[keep]
    tk = t[keep]
    i_before = np.searchsorted(tk, t[799])                          # last frame before the gap
    i_after = i_before + 1
    bad = raw.copy()
    bad[i_before] ^= 4096
    bad[i_after + 1] ^= 32
    res = unwrap_sum(bad, tk, segment_starts(tk, 1 / NAV_HZ))
    assert res.flip_mask[i_before] == 4096 and res.flip_mask[i_after + 1] == 32
    assert res.n_repaired == 2
    assert np.array_equal(res.counts - res.counts[0], c[keep] - c[keep][0])


def test_accelerometer_long_gap_with_wraps():
    """A 60-s gap holds three wraps of the vertical accelerometer; still exact."""
    t = np.arange(200 * 40) / NAV_HZ
    c = accel_counts(t)
    keep = np.ones(t.size, bool)
    keep[3000:5400] = False
    tk = t[keep]
    res = unwrap_sum((c[keep] % WRAP).astype(np.uint16), tk, segment_starts(tk, 1 / NAV_HZ))
    (gap,) = res.gaps
    assert gap.wraps == 3 and not gap.ambiguous
    assert np.array_equal(res.counts - res.counts[0], c[keep] - c[keep][0])


def test_ambiguous_gap_is_marked():
    """A long gap during a manoeuvre unseen from either side cannot be resolved: flagged."""
    t = np.arange(120 * 40) / NAV_HZ
    rate = np.where((t > 50) & (t < 70), 20.0 * np.sin(np.pi * (t - 50) / 20) ** 2, 0.0) + 2.0   # deg/s
    ang = np.cumsum(rate) / NAV_HZ * 3600.0
    c = np.floor(ang / GYRO_COUNT_ARCSEC).astype(np.int64)
    keep = (t < 48) | (t > 72)
    tk = t[keep]
    accel = 10 * 3600 / GYRO_COUNT_ARCSEC                            # 10 deg/s^2 in counts/s^2
    res = unwrap_sum((c[keep] % WRAP).astype(np.uint16), tk, segment_starts(tk, 1 / NAV_HZ), max_accel_counts_s2=accel)
    assert res.n_ambiguous == 1 and res.gap_ambiguous.sum() == 1
    assert res.gap_ambiguous[np.searchsorted(tk, 72.0, side="right")]


def test_decimation_change_is_a_segment_break_without_loss():
    t1 = np.arange(0, 30, 0.025)
    t2 = np.arange(30 + 0.1, 90, 0.1)          # D = 4 after t = 30 s
    t = np.concatenate([t1, t2])
    dt = np.concatenate([np.full(t1.size, 0.025), np.full(t2.size, 0.1)])
    starts = segment_starts(t, dt)
    assert np.flatnonzero(starts).tolist() == [0, t1.size]
    c = gyro_counts(t, vib_deg_s=0.2)
    res = unwrap_sum((c % WRAP).astype(np.uint16), t, starts)
    assert np.array_equal(res.counts - res.counts[0], c - c[0])


def test_predict_gap_closed_form_cubic():
    t_b = np.arange(0, 2, 0.025)
    t_a = np.arange(3, 5, 0.025)
    f = lambda t: 1000 + 5000 * t + 300 * t**2 - 40 * t**3  # noqa: E731
    pred, unc = predict_gap(t_b, f(t_b), t_a, f(t_a) - 777.0)
    assert pred == pytest.approx(f(3.0) - f(t_b[-1]), abs=1e-6)
    assert unc < 0.05 * WRAP


def test_repair_flips_on_a_constant_series_without_flips_does_nothing():
    x = np.full(500, 1000, np.int64)
    assert not repair_flips(x, x % WRAP, segment_starts(np.arange(500.0), 1.0)).any()
