"""Readout errors of the sensor assembly (navsim.readout): each source against its closed form.

Every source is a reading error e(t_k) at the sample instants, so a frame increment (four
160-Hz samples, h = 1/40 s) carries e(t_{k+1}) − e(t_k).  The tests run the module's own
code (``reading_errors``, and ``simulate_sensors`` for the hook) with seeded generators
and compare the statistics with the formulas derived in the docstrings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navsim import readout as ro
from navsim.plans import load_plan
from navsim.sensors import SensorErrors, errors_for_plan, simulate_sensors
from navsim.truth import build_trajectory
from tetradcore.assembly.calibration import NOMINAL_AXES
from tetradcore.assembly.redundancy import parity_vector
from tetradcore.units import ARCSEC_RAD, SAMPLE_HZ

H_S = 1.0 / SAMPLE_HZ
FRAME_S = 4 * H_S


def _state(rng_seed=0, **kw):
    """A readout state with every source off except those given (fields of SensorErrors)."""
    base = dict(gyro_dither_arcsec=0.0, gyro_dither_strip_residual=0.0, gyro_readout_jitter_s=0.0,
                gyro_sample_skew_s=0.0, accel_readout_jitter_s=0.0, accel_sample_skew_s=0.0)
    base.update(kw)
    errs = SensorErrors(**base)
    return ro.draw_readout(errs, np.random.default_rng(rng_seed))


def _errors(state, t, w_edge, dv=None, chunk=None):
    """reading_errors over edges ``t`` (optionally in chunks), as simulate_sensors calls it."""
    n = t.size - 1
    dv = np.zeros((n, 3)) if dv is None else dv
    chunk = n if chunk is None else chunk
    parts = []
    for c0 in range(0, n, chunk):
        c1 = min(n, c0 + chunk)
        e = ro.reading_errors(state, t[c0:c1 + 1], w_edge[c0:c1 + 1], dv[c0:c1], NOMINAL_AXES, NOMINAL_AXES)
        parts.append(e if not parts else e[1:])          # a chunk's first edge is the last of the previous
    return np.concatenate(parts)


def test_jitter_under_a_steady_rate_gives_variance_2_omega2_sigma2_and_lag1_minus_half():
    """Independent latch-time errors τ_k (σ_t) under a steady rate Ω: frame-increment error
    Ω(τ_{k+1} − τ_k), variance 2Ω²σ_t², lag-1 correlation −½."""
    sigma_t, omega = 40e-6, 0.05                  # s, rad/s (a 3 deg/s turn)
    st = _state(gyro_readout_jitter_s=[sigma_t, 0.0, 0.0, 0.0])
    n = 400_000
    t = np.arange(n + 1) * H_S
    w = np.zeros((n + 1, 3))
    w[:, 0] = omega
    e = _errors(st, t, w, chunk=96_000)[::4, 0]   # frame instants
    d = np.diff(e)
    var_want = 2 * omega**2 * sigma_t**2
    # relative standard error of a variance estimate from m samples of a difference of
    # uniform draws ≈ sqrt(2/m)·… ; 100 000 frames: within 2 %
    assert d.var() == pytest.approx(var_want, rel=0.02)
    rho = np.corrcoef(d[1:], d[:-1])[0, 1]
    assert rho == pytest.approx(-0.5, abs=0.01)
    # the other gyros and the accelerometers stay untouched
    assert np.all(_errors(_state(gyro_readout_jitter_s=[sigma_t, 0, 0, 0]), t[:1001], w[:1001])[:, 1:] == 0.0)


def test_skew_under_a_sinusoidal_rate_gives_the_closed_form_frame_residual():
    """Gyro i read δ late under ω(t) = ω₀ sin 2πft along its axis: its contribution to the
    frame parity residual is a sinusoid of amplitude 2·w·δ·ω₀·|sin(πfh)|, w = v_i."""
    delta, w0, f = 300e-6, 0.0087, 10.5
    for i in range(4):
        skew = np.zeros(4)
        skew[i] = delta
        st = _state(gyro_sample_skew_s=skew)
        n = 16_000
        t = np.arange(n + 1) * H_S
        w_edge = NOMINAL_AXES[i][None, :] * (w0 * np.sin(2 * np.pi * f * t))[:, None]
        e = _errors(st, t, w_edge)[::4, :4]
        v = parity_vector(NOMINAL_AXES)
        r = np.diff(e @ v)                                   # rad, frame parity contribution
        tm = 0.5 * (t[::4][1:] + t[::4][:-1])
        basis = np.column_stack([np.sin(2 * np.pi * f * tm), np.cos(2 * np.pi * f * tm)])
        coef, *_ = np.linalg.lstsq(basis, r, rcond=None)
        amp = math.hypot(*coef)
        want = 2 * abs(v[i]) * delta * w0 * abs(math.sin(math.pi * f * FRAME_S))
        assert amp == pytest.approx(want, rel=1e-9)
        assert np.max(np.abs(r - basis @ coef)) < 1e-9 * want


def test_a_skew_common_to_all_four_gyros_cancels_in_the_parity():
    st = _state(gyro_sample_skew_s=400e-6)
    n = 8000
    t = np.arange(n + 1) * H_S
    rng = np.random.default_rng(4)
    w_edge = np.cumsum(rng.normal(0, 1e-3, (n + 1, 3)), axis=0)
    e = _errors(st, t, w_edge)[:, :4]
    assert np.max(np.abs(e @ parity_vector(NOMINAL_AXES))) < 1e-18


def test_dither_stripping_residual_alternates_with_the_alias_correlation():
    """ε·A sin(2πf t + φ) sampled every frame: increments of amplitude 2εA|sin(πfT)| and
    lag-1 correlation cos(2π f_a T), f_a = f mod 40 Hz; 10-frame window bounded by
    2εA|sin(10πfT)|."""
    amp_arcsec, eps, f = 60.0, 0.03, 418.3
    st = _state(gyro_dither_arcsec=amp_arcsec, gyro_dither_hz=[f, 400.0, 400.0, 400.0],
                gyro_dither_strip_residual=[eps, 0, 0, 0])
    n = 160_000
    t = np.arange(n + 1) * H_S
    e = _errors(st, t, np.zeros((n + 1, 3)), chunk=50_000)[::4, 0]
    d = np.diff(e)
    ea = eps * amp_arcsec * ARCSEC_RAD
    assert np.max(np.abs(d)) == pytest.approx(2 * ea * abs(math.sin(math.pi * f * FRAME_S)), rel=1e-3)
    alias = f % 40.0
    assert np.corrcoef(d[1:], d[:-1])[0, 1] == pytest.approx(math.cos(2 * math.pi * alias * FRAME_S), abs=0.005)
    w10 = e[10:] - e[:-10]
    assert np.max(np.abs(w10)) <= 2 * ea * abs(math.sin(10 * math.pi * f * FRAME_S)) * (1 + 1e-12)
    # the phase is drawn from its own stream: seeded, reproducible
    st2 = _state(gyro_dither_arcsec=amp_arcsec, gyro_dither_hz=[f, 400.0, 400.0, 400.0],
                 gyro_dither_strip_residual=[eps, 0, 0, 0])
    assert np.array_equal(st.gyro_dither_phase_rad, st2.gyro_dither_phase_rad)


def test_jitter_acts_on_the_dither_rate():
    """A counter latched τ late while the dither is stripped on the frame clock reads
    ḋ·τ more: variance A²(2πf)²σ²/2 averaged over the dither phase."""
    amp_arcsec, f, sigma_t = 60.0, 418.3, 1e-6
    st = _state(gyro_dither_arcsec=amp_arcsec, gyro_dither_hz=f, gyro_readout_jitter_s=sigma_t)
    n = 200_000
    t = np.arange(n + 1) * H_S
    e = _errors(st, t, np.zeros((n + 1, 3)), chunk=60_000)[:, :4]
    want = (amp_arcsec * ARCSEC_RAD * 2 * np.pi * f) ** 2 * sigma_t**2 / 2
    assert e.var(axis=0) == pytest.approx(np.full(4, want), rel=0.02)


def test_edge_values_are_exact_for_quadratics_and_chunk_independent():
    rng = np.random.default_rng(8)
    c = rng.normal(size=(3, 3))
    n = 500
    t = np.arange(n + 1) * H_S

    def F(x):                       # antiderivative of c0 + c1 x + c2 x²
        return c[0] * x[:, None] + c[1] * x[:, None] ** 2 / 2 + c[2] * x[:, None] ** 3 / 3

    means = np.diff(F(t), axis=0) / H_S
    vals, _ = ro.edge_values(means)
    exact = c[0] + c[1] * t[:, None] + c[2] * t[:, None] ** 2
    assert np.allclose(vals[3:], exact[3:], rtol=0, atol=1e-9 * np.abs(exact).max())
    a, hist = ro.edge_values(means[:200])
    b, _ = ro.edge_values(means[200:], hist)
    assert np.array_equal(np.concatenate([a, b[1:]]), vals)


def test_accelerometer_skew_under_vibration_matches_the_closed_form_within_the_edge_estimate():
    """Accelerometer i read δ late under f(t) = a₀ sin 2πft along its axis: frame residual
    amplitude 2·w·δ·a₀·|sin(πfh)| (the edge values come from interval means: 2 % here)."""
    delta, a0, f = 400e-6, 0.785, 10.5
    st = _state(accel_sample_skew_s=[0.0, 0.0, 0.0, delta])
    n = 16_000
    t = np.arange(n + 1) * H_S
    u = NOMINAL_AXES[3]
    dv = u[None, :] * (a0 / (2 * np.pi * f) * -np.diff(np.cos(2 * np.pi * f * t)))[:, None]
    e = _errors(st, t, np.zeros((n + 1, 3)), dv)[::4, 4:]
    r = np.diff(e @ parity_vector(NOMINAL_AXES))[10:]
    want = 2 * delta * a0 * abs(math.sin(math.pi * f * FRAME_S))
    assert np.max(np.abs(r)) == pytest.approx(want, rel=0.02)


def test_component_streams_leave_the_parent_generator_untouched():
    g = np.random.default_rng(123)
    ref = np.random.default_rng(123).standard_normal(5)
    a = ro.component_rng(g, "readout.jitter").standard_normal(3)
    b = ro.component_rng(g, "readout.jitter").standard_normal(3)
    c = ro.component_rng(g, "readout.dither").standard_normal(3)
    assert np.array_equal(g.standard_normal(5), ref)           # no draw from the parent
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_simulate_sensors_adds_exactly_the_differenced_reading_errors_and_keeps_earlier_draws():
    traj = build_trajectory(load_plan("triangle"), np.random.default_rng(3))
    off = SensorErrors(gyro_dither_strip_residual=0.0, gyro_readout_jitter_s=0.0, gyro_sample_skew_s=0.0,
                       accel_readout_jitter_s=0.0, accel_sample_skew_s=0.0)
    on = SensorErrors()
    a = simulate_sensors(traj, off, np.random.default_rng(5), 600.0, 660.0, keep_sensed=True)
    b = simulate_sensors(traj, on, np.random.default_rng(5), 600.0, 660.0, keep_sensed=True)
    # every earlier draw (biases, misalignments, drifts, noise, remainders) is unchanged
    for k in ("gyro_bias_deg_per_hr", "accel_bias_ftps2", "gyro_axes", "accel_axes", "initial_remainder_counts"):
        assert a.true_errors[k] == b.true_errors[k]
    st = ro.draw_readout(on, np.random.default_rng(5))
    te = a.t_s
    _, dv, _, w_edge = traj.increments(te)
    ax_g = np.asarray(b.true_errors["gyro_axes"])
    ax_a = np.asarray(b.true_errors["accel_axes"])
    e = ro.reading_errors(st, te, w_edge, dv, ax_g, ax_a)
    assert np.allclose(b.sensed - a.sensed, np.diff(e, axis=0), rtol=0, atol=1e-15)
    # counts move between samples, none are created: the totals differ by the end
    # points' reading errors and the quantisation only
    w = np.r_[np.full(4, 1.57 * ARCSEC_RAD), np.full(4, 0.01 * 0.3048)]
    assert np.all(np.abs(b.counts[-1] - a.counts[-1]) <= 1 + np.abs(e[-1] - e[0]) / w)


def test_eras_by_aircraft_and_date():
    import datetime as dt

    assert ro.era_of("UH-1B", dt.date(1977, 9, 1)) == "1977"
    assert ro.era_of("UH-1H", dt.date(1979, 6, 5)) == "1978-80"
    assert ro.era_of("LAB", dt.date(1977, 12, 6)) == "1977"
    assert ro.era_of("LAB", dt.date(1980, 3, 12)) == "1978-80"
    assert ro.ACCEL_PARITY_RECORD_SCALE["1977"] == 10.0 and ro.ACCEL_PARITY_RECORD_SCALE["1978-80"] == 1.0
    p = load_plan("triangle")
    assert errors_for_plan(p).gyro_dither_arcsec == SensorErrors().gyro_dither_arcsec


def test_compiled_kernel_equals_the_numpy_reference_chunk_by_chunk():
    traj = build_trajectory(load_plan("triangle"), np.random.default_rng(3))
    t = 900.0 + np.arange(5001) * H_S
    _, dv, _, w_edge = traj.increments(t)
    rng = np.random.default_rng(11)
    ax = NOMINAL_AXES + rng.normal(0, 1e-4, (4, 3))
    errs = SensorErrors(gyro_readout_jitter_s=20e-6, accel_readout_jitter_s=20e-6)
    a, b = ro.draw_readout(errs, np.random.default_rng(9)), ro.draw_readout(errs, np.random.default_rng(9))
    for c0, c1 in ((0, 1500), (1500, 1501), (1501, 5000)):
        ea = ro.reading_errors(a, t[c0:c1 + 1], w_edge[c0:c1 + 1], dv[c0:c1], ax, ax)
        eb = ro.reading_errors_reference(b, t[c0:c1 + 1], w_edge[c0:c1 + 1], dv[c0:c1], ax, ax)
        scale = np.abs(eb).max(axis=0) + 1e-30
        # the dither phase 2πft is ~2.4e6 rad at t = 900 s: its own rounding (ulp 5e-10
        # rad) is what the direct evaluation and the kernel's rotations differ by
        assert np.all(np.abs(ea - eb) <= 1e-8 * scale)
    assert np.allclose(a.f_history_mps2, b.f_history_mps2, rtol=1e-14, atol=0)


def test_voting_sums_of_the_readout_errors_alone_stay_below_the_quantisation_term():
    """The readout errors telescope in CPU1's running parity sum: at most quantisation +
    dither + jitter worst cases (6.6 counts with the default budget), below the 8-count
    k0 term of the voting threshold, so they cannot raise an alarm on their own."""
    from navsim.readout import gyro_parity_bound_counts
    from tetradcore.assembly.redundancy import GYRO_THRESHOLDS

    errs = SensorErrors()
    b = gyro_parity_bound_counts(errs, 1)
    # a running sum is a window of any length: the dither term at |sin| = 1
    v = np.abs(parity_vector(NOMINAL_AXES))
    dither_any = float(np.sum(2 * v * np.asarray(errs.gyro_dither_strip_residual) * errs.gyro_dither_arcsec)
                       / errs.gyro_count_arcsec)
    worst = b["quantisation"] + b["jitter_dither"] + dither_any
    assert worst < GYRO_THRESHOLDS.quant_counts, worst


def test_uh1b_1977_flight_parity_extrema_match_table_4(tmp_path):
    """A UH-1B flight of 1977 through the whole airborne chain: the recorded parity extrema
    (slow blocks' APMAX/APMIN in the 1977 recording unit, GPMAX/GPMIN) within 25 % of
    report Table 4's means (gyro +3.48 / -3.71, accel +14.49 / -14.32), CPU1's own voting
    untouched by the recording unit (no alarm), and the gyro as in 1979."""
    from pathlib import Path

    from navsim import simulate

    plan = Path(__file__).parents[1] / "data" / "uh1b-1977.toml"
    res = simulate.simulate(str(plan), tmp_path / "b", seed=1, keep=True)
    run = res.internals[0]
    slow, out = run["recording"].slow, run["cpu1"]
    nav = (np.asarray(slow["mode"]) & 1).astype(bool)
    got = {k: float(np.mean(np.asarray(slow[k], float)[nav])) for k in ("gpmax", "gpmin", "apmax", "apmin")}
    want = {"gpmax": 3.48, "gpmin": -3.71, "apmax": 14.49, "apmin": -14.32}
    for k, w in want.items():
        assert abs(got[k] / w - 1) < 0.25, (k, got[k], w)            # reached: +3.3/-3.3, +13.1/-14.0
    assert not np.any(out.gyro_fail_detected) and not np.any(out.accel_fail_detected)
    # the recording unit: APMAX is ten times CPU1's accelerometer window-sum extremum
    assert np.max(np.asarray(slow["apmax"], float)[nav]) == pytest.approx(
        10.0 * np.max(np.asarray(out.apar10_counts)[np.asarray(out.nav)]), abs=1.0 / 16)


def test_kernel_latch_errors_are_uniform_jitter_draws():
    """The compiled pass makes its latch-time errors from ``Generator.random`` draws as
    ``(−1 + 2u)·√3σ``: the very numbers :func:`navsim.readout.uniform_jitter` (the
    reference's ``Generator.uniform(−1, 1)``) gives from the same generator."""
    sig = np.array([1e-6, 2e-6, 3e-6, 4e-6, 5e-6, 6e-6, 7e-6, 8e-6])
    want = ro.uniform_jitter(np.random.default_rng(3), 1000, sig)
    u = np.random.default_rng(3).random((1000, 8))
    np.testing.assert_array_equal((-1.0 + 2.0 * u) * (np.sqrt(3.0) * sig), want)


def test_era_and_recording_scale_live_in_the_tape_format():
    from tapeformat import era

    assert ro.era_of is era.era_of and ro.ACCEL_PARITY_RECORD_SCALE is era.ACCEL_PARITY_RECORD_SCALE
