"""Fast raw-sum repair and unwrapping on synthetic sums from smooth rates + vibration."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.fastrepair import (
    FLIP_MASKS,
    WRAP,
    _design,
    _fitted_predictor,
    _Predictor,
    parity_departure,
    parity_weights,
    predict_gap,
    repair_flips,
    segment_starts,
    unwrap_group,
    unwrap_sum,
)
from tetradcore.assembly.calibration import NOMINAL_AXES
from tetradcore.units import ACCEL_COUNT_FTPS, GYRO_COUNT_ARCSEC, NAV_HZ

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


# --- group repair with the parity of four sums --------------------------------------------

ROTOR_HZ = 10.5                                          # the simulator's 2/rev


def gyro_group(t_s, vib_deg_s, rng, axes=None):
    """Counts (n, 4) of four ortho-skew gyros: 2 + 20 sin(2 pi t / 30) deg/s, 1 deg/s at 0.7 Hz and
    a 2/rev of ``vib_deg_s`` per axis (random phases) with a 4/rev of 0.3 of it (21 Hz,
    which 40-Hz frames see at 19 Hz)."""

    axes = NOMINAL_AXES if axes is None else axes
    ang = np.zeros((t_s.size, 3))                                       # body angle, arcsec
    for a in range(3):
        ang[:, a] = 20 * 3600.0 * 30 / (2 * np.pi) * (1 - np.cos(2 * np.pi * t_s / 30 + a)) + 2 * 3600.0 * t_s
        for hz, amp in ((ROTOR_HZ, vib_deg_s), (2 * ROTOR_HZ, 0.3 * vib_deg_s), (0.7, 1.0)):
            w = 2 * np.pi * hz
            ang[:, a] += amp * 3600.0 * np.sin(w * t_s + rng.uniform(0, 2 * np.pi)) / w
    return np.floor(ang @ np.asarray(axes).T / GYRO_COUNT_ARCSEC + rng.uniform(0, 1, 4)).astype(np.int64) + 12345


def flip_group(raw, rng, n_single, n_burst):
    """Single flips in random sums and frames, and bursts over consecutive words of the
    frames (gsum1..4 of frame k, on into frame k+1), each word getting bit 5, 12 or both."""
    n = raw.shape[0]
    truth = np.zeros(raw.shape, np.int64)
    pos = rng.choice(n * 4, n_single, replace=False)
    truth.reshape(-1)[pos] ^= rng.choice(FLIP_MASKS, n_single)
    for k in rng.choice(np.arange(1, n - 2), n_burst, replace=False):
        w0 = rng.integers(0, 4)
        words = k * 4 + w0 + np.arange(rng.integers(2, 7))              # 2-6 consecutive words
        truth.reshape(-1)[words] ^= rng.choice(FLIP_MASKS, words.size)
    return raw ^ truth, truth


def test_parity_weights_nominal_and_estimated_axes():

    s3 = np.sqrt(3.0)
    np.testing.assert_allclose(parity_weights(NOMINAL_AXES), [-1 / s3, -1 / s3, -1 / s3, 1.0], atol=1e-15)
    rng = np.random.default_rng(1)
    axes = NOMINAL_AXES + rng.normal(0, 1e-3, (4, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    sf = rng.normal(0, 1e-4, 4)
    w = parity_weights(axes, sf)
    assert w @ (axes / (1 + sf)[:, None]) == pytest.approx(np.zeros(3), abs=1e-15)   # blind to any motion


def test_parity_departure_is_quantisation_only_under_strong_vibration():
    rng = np.random.default_rng(2)
    t = np.arange(120 * 40) / NAV_HZ
    c = gyro_group(t, 2.0, rng)
    e, usable = parity_departure(c - c[0], segment_starts(t, 1 / NAV_HZ), parity_weights(_nominal()))
    assert usable.all()
    assert np.abs(e).max() < (1 + np.sqrt(3)) / 2 + 0.5                # vs 18.5 for the smallest flip


def _nominal():

    return NOMINAL_AXES


@pytest.mark.parametrize("vib", [0.5, 1.0, 2.0])
def test_group_repair_under_strong_vibration_with_bursts(vib):
    """Flips in 1 % of the words, a quarter of them in bursts over several sums of a frame,
    and 20 lost records: every flip repaired, no false repair, totals exact across gaps."""
    rng = np.random.default_rng(int(vib * 10))
    t = np.arange(600 * 40) / NAV_HZ
    axes = _nominal() + rng.normal(0, 5e-4, (4, 3))                      # estimated axes (header)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    c = gyro_group(t, vib, rng, axes)
    bad, truth = flip_group((c % WRAP).astype(np.int64), rng, 720, 60)
    keep = lose_records(t.size, rng, 20)
    seg = segment_starts(t[keep], 1 / NAV_HZ)
    res = unwrap_group(bad[keep], t[keep], parity_weights(axes), seg)
    tk, ck = truth[keep], c[keep]
    got = np.stack([r.flip_mask for r in res], 1)
    assert np.count_nonzero(tk) > 850 and np.count_nonzero((tk != 0).sum(axis=1) >= 3) > 40
    assert np.array_equal(got, tk)                                       # every flip, no false repair
    for j, r in enumerate(res):
        assert np.array_equal(r.counts - r.counts[0], ck[:, j] - ck[0, j])
        assert r.n_ambiguous == 0
    if vib == 1.0:                  # a geometry made once (shared by the groups of a solve): the same repair
        from pipeline.fastrepair import repair_group_flips, segment_geometry

        raw = bad[keep] & 0xFFFF
        assert np.array_equal(repair_group_flips(raw, seg, parity_weights(axes), base=segment_geometry(seg)), got)
        with pytest.raises(ValueError, match="geometry of 10 frames"):
            repair_group_flips(raw, seg, parity_weights(axes), base=segment_geometry(seg[:10]))
    # the sums' own predictors, fitted to their vibration, tell sensors 1-3 apart: one flip of 32
    # in sensor 1 and one in sensor 2 at the same frame of equal sign look the same to the parity
    # as nothing at all if the signs are opposite: both still found (covered above by the bursts)


def test_fitted_predictor_predicts_the_vibration_lines():
    """The fixed design amplifies the 4/rev (21 Hz, seen at 19 Hz in 40-Hz frames): at 2 deg/s
    of 2/rev its residuals are tens of counts, where a 32-count spike drowns; the weights fitted
    to the series leave the quantisation."""

    rng = np.random.default_rng(5)
    t = np.arange(300 * 40) / NAV_HZ
    x = gyro_group(t, 2.0, rng)[:, 0].astype(float)
    seg = segment_starts(t, 1 / NAV_HZ)
    fixed = _Predictor(seg).residuals(x)[10:-10]
    fitted = _fitted_predictor(x, seg).residuals(x)[10:-10]
    assert np.median(np.abs(fixed)) > 20.0
    assert np.median(np.abs(fitted)) < 0.5 and np.abs(fitted).max() < 2.5
    # and the per-sum repair with it finds single flips of every size
    bad, truth = flip_group((x.astype(np.int64) % WRAP)[:, None].repeat(4, 1), rng, 200, 0)
    assert np.array_equal(unwrap_sum(bad[:, 1], t).flip_mask, truth[:, 1])


def test_random_bit_error_is_not_explained_by_flips_in_other_sums():
    rng = np.random.default_rng(6)
    t = np.arange(60 * 40) / NAV_HZ
    c = gyro_group(t, 1.0, rng)
    raw = (c % WRAP).astype(np.int64)
    raw[1000, 2] ^= 64                                                   # bit 6: no repair word fixes it
    raw[1500, 0] ^= 32
    raw[1500, 1] ^= 32                                                   # a burst: two sums, one frame
    res = unwrap_group(raw, t, parity_weights(_nominal()))
    got = np.stack([r.flip_mask for r in res], 1)
    assert np.flatnonzero(got.any(axis=1)).tolist() == [1500]
    assert got[1500].tolist() == [32, 32, 0, 0]


def test_group_whose_parity_does_not_hold_falls_back_to_the_per_sum_repair():
    """Four independent sums (no ortho-skew group, or a failed sensor): the parity is not used."""
    rng = np.random.default_rng(8)
    t = np.arange(120 * 40) / NAV_HZ
    c = np.stack([gyro_counts(t, 0.5, offset=1000 * j) + 7 * j * np.arange(t.size) for j in range(4)], 1)
    bad, truth = flip_group((c % WRAP).astype(np.int64), rng, 40, 0)
    seg = segment_starts(t, 1 / NAV_HZ)
    _, usable = parity_departure(bad, seg, parity_weights(_nominal()))
    assert not usable.any()
    res = unwrap_group(bad, t, parity_weights(_nominal()), seg)
    for j in range(4):
        assert np.array_equal(res[j].flip_mask, unwrap_sum(bad[:, j], t, seg).flip_mask)
        assert np.array_equal(res[j].flip_mask, truth[:, j])


@pytest.mark.parametrize("n", [1, 2, 5, 12, 13])
def test_short_series(n):
    """Shorter than the predictor's span: the per-sum repair still works (no parity there)."""
    t = np.arange(n) / NAV_HZ
    raw = (12345 + np.arange(n)[:, None] * np.array([100, 200, 300, 346])) % WRAP
    bad = raw.copy()
    if n >= 5:
        bad[n // 2, 1] ^= 32
    res = unwrap_group(bad, t, parity_weights(_nominal()))
    got = np.stack([r.flip_mask for r in res], 1)
    assert np.array_equal(got, bad ^ raw)
    for j, r in enumerate(res):
        assert np.array_equal(r.counts - r.counts[0], raw[:, j] - raw[0, j])


# --- the running median (numba) against its pure-Python reference, and pandas ------------------


@pytest.mark.parametrize("window,min_periods", [(5, 1), (401, 20), (3, 2)])
def test_rolling_median_matches_reference_step_and_pandas(window, min_periods):
    """Every sample of the compiled running median equals the pure-Python step and the
    pandas rolling median it replaced (NaN skipped, min_periods, centred, ends)."""
    import pandas as pd

    from pipeline.fastrepair import rolling_median, rolling_median_step

    rng = np.random.default_rng(3)
    for n in (0, 1, 4, 700):
        x = np.round(rng.normal(size=n) * 8.0)            # ties, as |residuals| in counts have
        x[rng.random(n) < 0.3] = np.nan
        got = rolling_median(x, window, min_periods)
        ref = pd.Series(x).rolling(window, center=True, min_periods=min_periods).median().to_numpy()
        assert np.array_equal(got, ref, equal_nan=True)
        steps = [rolling_median_step(x, i, window, min_periods) for i in range(n)]
        assert np.array_equal(got, np.array(steps, float), equal_nan=True)


def test_chunk_medians_match_nanmedian():
    import warnings

    from pipeline.fastrepair import _chunk_medians

    rng = np.random.default_rng(4)
    for width in (50, 5, 1):
        v = np.round(rng.normal(size=(300, width)) * 4.0)      # ties
        v[rng.random(v.shape) < 0.5] = np.nan
        v[7] = np.nan                                      # a chunk without a finite value
        v[20:60] = rng.normal(size=(40, width))            # chunks all finite (the one-pass rows)
        v[61, 0] = np.inf                                  # an infinite value is not counted
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ref = np.nanmedian(np.where(np.isinf(v), np.nan, v), axis=1)
        assert np.array_equal(_chunk_medians(v), ref, equal_nan=True), width
        assert np.array_equal(_chunk_medians(v.copy(), overwrite=True), ref, equal_nan=True), width


def test_rolling_median_refuses_an_even_window():
    from pipeline.fastrepair import rolling_median

    with pytest.raises(ValueError, match="window 4 must be odd"):
        rolling_median(np.zeros(5), 4)


@pytest.mark.parametrize("block", [4096, 64, 7])
def test_segment_median_matches_its_reference_step_and_the_gathered_median(monkeypatch, block):
    """The windowed median inside segments (the parity's trend) equals the pure-Python step at
    every sample and the median of the gathered windows it replaced, short segments included,
    whatever the blocks it is computed in."""
    from pipeline import fastrepair
    from pipeline.fastrepair import segment_median, segment_median_step

    monkeypatch.setattr(fastrepair, "MEDIAN_BLOCK", block)

    rng = np.random.default_rng(5)
    starts = np.zeros(400, bool)
    starts[[0, 5, 6, 40, 41, 43, 200, 390]] = True          # segments of 5, 1, 34, 1, 2, 157, 190, 10
    q = np.round(rng.normal(size=400) * 3.0)
    seg = np.cumsum(starts) - 1
    b = np.flatnonzero(starts)
    lo, hi = b[seg], np.append(b[1:], 400)[seg]
    k = 6
    got = segment_median(q, lo, hi, k)
    assert np.array_equal(got, [segment_median_step(q, lo[i], hi[i], i, k) for i in range(400)])
    centre = np.clip(np.arange(400), lo + k, np.maximum(hi - 1 - k, lo + k))
    idx = np.clip(centre[:, None] + np.arange(-k, k + 1)[None, :], lo[:, None], (hi - 1)[:, None])
    assert np.array_equal(got, np.median(q[idx], axis=1))


def test_short_rolling_median_is_the_running_median():
    from pipeline.fastrepair import rolling_median, short_rolling_median

    rng = np.random.default_rng(6)
    for n in (1, 2, 4, 5, 7, 500):
        for nan_fraction in (0.4, 0.0):                    # all finite: the slices' path
            x = np.round(rng.normal(size=n) * 4.0)
            x[rng.random(n) < nan_fraction] = np.nan
            for window in (3, 5, 7):
                assert np.array_equal(short_rolling_median(x, window), rolling_median(x, window, 1),
                                      equal_nan=True), (n, nan_fraction, window)


def test_every_class_null_space_lies_in_the_quadratic_one():
    """_adaptive_table's shortcut a N = (a Q)(Qᵀ N) holds only if each class's (zero-padded)
    null space lies in the span of Q; and the fit equals the direct per-class least squares."""
    from pipeline.fastrepair import (
        HALF_TAPS,
        _adaptive_table,
        _exact_null_space,
        _null_in_quadratic,
        _offsets,
        _quadratic_null_space,
    )

    q = _quadratic_null_space()
    m = HALF_TAPS
    for lo in range(m + 1):
        for ro in range(2 - min(lo, 2), m + 1):                    # classes with two taps or more
            sel, null, _ = _exact_null_space(lo, ro)
            if null.shape[1] == 0:
                continue
            full = np.zeros((2 * m, null.shape[1]))
            full[sel] = null
            assert np.allclose(q @ _null_in_quadratic(lo, ro), full, atol=1e-12), (lo, ro)
    # the direct normal equations (the form before the shortcut) on a series with short segments
    rng = np.random.default_rng(8)
    t = np.arange(3000) / NAV_HZ
    x = gyro_group(t, 2.0, rng)[:, 0].astype(float)
    seg = segment_starts(t, 1 / NAV_HZ)
    seg[[700, 709, 2000]] = True
    pr = _Predictor(seg)
    got = _adaptive_table(x, pr, np.zeros(x.size, bool))
    ok = np.flatnonzero(pr.interior)                                  # the sample (no stride at 3000 frames)
    off = _offsets()
    a_all = x[ok[:, None] + off] - x[ok][:, None]
    checked = 0
    for c in np.unique((pr.left * (m + 1) + pr.right)[pr.usable]):
        lo, ro = divmod(int(c), m + 1)
        sel, null, _ = _exact_null_space(lo, ro)
        if null.shape[1] == 0:
            assert np.array_equal(got[lo, ro], pr.table[lo, ro])
            continue
        a, h0 = a_all[:, sel], pr.table[lo, ro][sel]
        an = a @ null
        rho = 0.05 * ok.size
        z = np.linalg.solve(an.T @ an + rho * np.eye(null.shape[1]), -(an.T @ (a @ h0)) - rho * (null.T @ h0))
        assert np.allclose(got[lo, ro][sel], h0 + null @ z, rtol=0, atol=1e-9), (lo, ro)
        checked += 1
    assert checked >= 13


def test_select_middle_is_the_median_of_each_column():
    """The pruned compare-exchange network picks the same value as a partition, ties included."""
    from pipeline.fastrepair import _median_network, select_middle

    rng = np.random.default_rng(9)
    for size in (1, 3, 5, 9, 13, 17):
        x = np.round(rng.normal(size=(size, 3000)) * 2.0)
        assert np.array_equal(select_middle(list(x)), np.partition(x, size // 2, axis=0)[size // 2]), size
    assert len(_median_network(13)) < 63                     # pruned: Batcher's 16-wire network has 63
    with pytest.raises(ValueError, match="4 inputs, need an odd number"):
        select_middle([np.zeros(2)] * 4)


def test_signed16_mask_equals_the_modulo_form():
    from pipeline.fastrepair import HALF_WRAP, _signed16

    d = np.array([-200000, -65537, -32769, -32768, -1, 0, 1, 32767, 32768, 65535, 65536, 200001], np.int64)
    assert np.array_equal(_signed16(d), ((d + HALF_WRAP) % WRAP) - HALF_WRAP)
    assert np.array_equal(_signed16(d.astype(float)), ((d + HALF_WRAP) % WRAP) - HALF_WRAP)
    assert int(_signed16(np.int64(40000))) == 40000 - WRAP


def test_predictor_residuals_equal_the_per_frame_weights():
    """The shifted-slice interior filter and the gathered edge designs equal x[i] - Σ w_i,o x[i+o]
    with each frame's own weights (weights_at), segments of every length included."""
    from pipeline.fastrepair import _offsets

    rng = np.random.default_rng(10)
    n = 300
    x = np.cumsum(rng.normal(size=n) * 50.0)
    seg = np.zeros(n, bool)
    seg[[0, 3, 4, 30, 31, 33, 150]] = True
    pr = _Predictor(seg)
    off = _offsets()
    j = np.arange(n)
    w = pr.weights_at(j)
    ref = x - np.sum(w * x[np.clip(j[:, None] + off, 0, n - 1)], axis=1)
    ref[~pr.usable] = 0.0
    assert np.allclose(pr.residuals(x), ref, rtol=0, atol=1e-9)
    assert np.array_equal(_Predictor(np.ones(1, bool)).residuals(np.ones(1)), [0.0])


def test_running_max_equals_scipy_maximum_filter1d():
    """The numpy running maximum gives scipy.ndimage's figures in both ways the repair uses
    it: flags with the default ``reflect`` ends, scores with ``constant`` -inf (or 0 for
    values >= 0) beyond them; every length against every window, shorter ones included."""
    from scipy.ndimage import maximum_filter1d

    from pipeline.fastrepair import running_max

    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 12, 13, 24, 25, 26, 101):
        for size in (1, 3, 13, 25, 49):
            score = rng.normal(size=n)
            score[rng.random(n) < 0.3] = -np.inf
            flags = (rng.random(n) < 0.1).astype(np.uint8)
            z = np.abs(rng.normal(size=n))
            assert np.array_equal(running_max(score, size), maximum_filter1d(score, size, mode="constant", cval=-np.inf))
            assert np.array_equal(running_max(flags, size), maximum_filter1d(flags, size))
            assert np.array_equal(running_max(z, size), maximum_filter1d(z, size, mode="constant", cval=0.0))
    with pytest.raises(ValueError, match="must be odd"):
        running_max(np.zeros(4), 4)


def test_local_unwrap_in_place_is_the_signed_difference_sum():
    """_local_unwrap: signed 16-bit increments summed, zero at every segment start."""
    from pipeline.fastrepair import _local_unwrap, _signed16

    rng = np.random.default_rng(4)
    raw = rng.integers(0, WRAP, size=(200, 4))
    seg = np.zeros(200, bool)
    seg[[0, 57, 58, 150]] = True
    inc = np.zeros_like(raw)
    inc[1:] = _signed16(np.diff(raw, axis=0))
    inc[seg] = 0
    assert np.array_equal(_local_unwrap(raw, seg), np.cumsum(inc, axis=0))


@pytest.mark.parametrize("n", [3000, 3003, 40])          # 589 and 590 frames sampled; too few
def test_class_gains_equal_the_per_frame_median_form(n):
    """The edge designs' gains, a table by class applied to the edge frames only, equal the
    per-frame form they replaced: np.median of each design's residuals on the sampled
    interior frames (an odd and an even sample; too few interior frames: 4 everywhere)."""
    from pipeline.fastrepair import HALF_TAPS, _apply_class_gains, _class_gains, _local_scale, _offsets

    rng = np.random.default_rng(11)
    t = np.arange(n) / NAV_HZ
    x = gyro_group(t, 2.0, rng)[:, 1].astype(float)
    seg = segment_starts(t, 1 / NAV_HZ)
    seg[[k for k in (17, 700, 709, 2000) if k < n]] = True
    pr = _Predictor(seg)
    scale = _local_scale(np.abs(pr.residuals(x)), pr.interior)
    m = HALF_TAPS
    inner = np.flatnonzero(pr.interior)
    inner = inner[:: max(5, inner.size // 2000)]
    if inner.size < 8:
        gain = np.full(n, 4.0)
    else:
        designs = pr.table.reshape(-1, 2 * m)[np.concatenate([[m * (m + 1) + m], pr.edge_classes])]
        pred = np.einsum("ck,sk->cs", designs, x[inner[:, None] + _offsets()[None, :]])
        med = np.median(np.abs(x[inner][None, :] - pred), axis=1)
        by_class = np.ones((m + 1) ** 2)
        by_class[pr.edge_classes] = np.maximum(1.0, med[1:] / (med[0] + 1e-9))
        gain = by_class[pr.cls]
        assert gain[pr.edge].max() > 1.0
    assert np.array_equal(_apply_class_gains(scale.copy(), pr, _class_gains(x, pr)), scale * gain)


def test_combine_is_the_sum_over_the_combinations():
    """The group repair's scores of the 256 combinations by broadcasting equal the sum of
    the gathered per-sensor terms they replaced, bit for bit (zeros' signs included)."""
    from pipeline.fastrepair import _COMBOS, _combine

    rng = np.random.default_rng(12)
    v = rng.normal(size=(50, 4, 4)) * 10.0 ** rng.integers(-3, 4, size=(50, 4, 4))
    v[:5] = -0.0                                            # the parity change of an unflipped sensor
    v[5, :, 0] = [-0.0, -0.0, -0.0, 0.0]
    ref = sum(v[:, j, _COMBOS[:, j]] for j in range(4))
    got = _combine(v)
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))


def test_residual_update_equals_the_full_recomputation():
    """After a few frames change, the residuals recomputed only around them equal those of
    the whole series bit for bit (interior, edge and unusable rows; fixed and fitted weights)."""
    from pipeline.fastrepair import _adaptive_table

    rng = np.random.default_rng(13)
    n = 900
    t = np.arange(n) / NAV_HZ
    x = gyro_group(t, 2.0, rng)[:, 2].astype(float)
    seg = segment_starts(t, 1 / NAV_HZ)
    seg[[3, 4, 30, 31, 33, 200, 207, 890]] = True                   # segments of 1, 2, 7 frames...
    base = _Predictor(seg)
    for pr in (base, base.with_table(_adaptive_table(x, base, np.zeros(n, bool)))):
        y = x.copy()
        r = pr.residuals(y)
        for frames in ([0], [5, 6, 29], [31, 32, 200, 201, 450, 899], rng.choice(n, 40, replace=False)):
            y[frames] += rng.choice([32.0, -4096.0, 4128.0], len(frames))
            r = pr.update(r, y, np.asarray(frames))
            assert np.array_equal(r.view(np.int64), pr.residuals(y).view(np.int64)), frames


def test_window_medians_two_at_a_time_equal_the_sorted_middle():
    """The sliding medians taken in pairs (the shared values' two middle ranks, then one more
    value each) equal the middle of each sorted window, ties included, for odd and even
    counts; the selection network's wires hold the ranks asked for."""
    from pipeline.fastrepair import _apply_network, _selection_network, _window_medians

    rng = np.random.default_rng(14)
    for k in (0, 1, 2, 6, 7):
        padded = np.round(rng.normal(size=60 + 2 * k) * 2.0)
        for s, e in ((0, 60), (3, 40), (5, 6), (10, 10)):
            want = [np.sort(padded[i:i + 2 * k + 1])[k] for i in range(s, e)]
            assert np.array_equal(_window_medians(padded, s, e, k), want), (k, s, e)
    x = np.round(rng.normal(size=(12, 500)) * 2.0)
    steps, slots = _selection_network(12, (5, 6))
    got = _apply_network(list(x), steps)
    srt = np.sort(x, axis=0)
    assert np.array_equal(got[slots[0]], srt[5]) and np.array_equal(got[slots[1]], srt[6])
