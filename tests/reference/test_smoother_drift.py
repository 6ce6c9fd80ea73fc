"""reference.smoother: the running integral of the level drift J (physical model)."""

import numpy as np
import pytest
import scipy.linalg

from pipeline import tiltdrift as td
from reference import smoother
from tetradcore.earth import MEAN_GRAVITY_MPS2, MEAN_RADIUS_M
from tetradcore.units import DEG_PER_HR_RAD_PER_S as DPH
from tetradcore.units import G0_MPS2


def _inputs(heading_deg, lat_deg=37.4):
    """At rest, level, the given heading(s) (one per instant)."""
    h = np.radians(np.atleast_1d(np.asarray(heading_deg, float)))
    n = h.size
    f = np.zeros((n, 3))
    f[:, 2] = -MEAN_GRAVITY_MPS2
    return {"lat_rad": np.full(n, np.radians(lat_deg)), "vn_mps": np.zeros(n), "ve_mps": np.zeros(n),
            "f_ned_mps2": f, "c_bn": smoother.body_to_ned(np.zeros(n), np.zeros(n), h)}


def _index(cfg):
    return {name: k for k, name in enumerate(smoother.physical_states(cfg))}


def _propagate(fk, t, x0):
    """kalman_rts with no measurements and no noise: the state's deterministic propagation."""
    n = x0.size
    z = np.zeros(t.size)
    xs, _, _, _, _ = smoother.kalman_rts(t, fk, np.zeros(fk.shape[1]), np.zeros((t.size, n)), z, z, x0,
                                         np.eye(n) * 1e-30, 1e9, False)
    return xs


@pytest.mark.parametrize("gyro_model", smoother.GYRO_MODELS)
def test_constant_heading_constant_bias_mean_is_c_eps(gyro_model):
    # J' = (C ε)_(N,E): at a constant heading with a constant body bias, J(T)/T = (C ε)_(N,E)
    # exactly (the integrator's rows have no higher powers of F), over uneven intervals
    cfg = smoother.SmootherConfig(gyro_model=gyro_model)
    i = _index(cfg)
    t = np.concatenate([[0.0, 0.0], np.cumsum(np.tile([0.3, 1.0, 2.7], 400))])
    fk = smoother.physical_block(_inputs(np.full(t.size, 57.0)), cfg)
    eps = np.array([0.02, -0.01, 0.015]) * DPH
    x0 = np.zeros(fk.shape[1])
    x0[i["gyro_x_rad_s"]:i["gyro_x_rad_s"] + 3] = eps
    xs = _propagate(fk, t, x0)
    w, _ = smoother.level_drift(t[0], t[-1], xs[-1, [i["jn_rad"], i["je_rad"]]], np.zeros((2, 2)))
    c = smoother.body_to_ned(0.0, 0.0, np.radians(57.0))
    assert np.allclose(w, (c @ eps)[:2], rtol=1e-12, atol=0.0)


def test_transient_and_drift_integrate_as_their_decay():
    # components: the start-up transient ε_h and the Gauss-Markov drift (no noise here)
    # decay with τ_h, τ_d: J(T) = C ε (τ (1 - exp(-T/τ))) for each
    cfg = smoother.SmootherConfig()
    m = cfg.navigator
    i = _index(cfg)
    t = np.arange(0.0, 3600.0 + 0.5, 1.0)
    fk = smoother.physical_block(_inputs(np.full(t.size, -120.0)), cfg)
    c = smoother.body_to_ned(0.0, 0.0, np.radians(-120.0))
    for name, tau in (("gyro_th_x_rad_s", m.gyro_thermal_tau_s), ("gyro_gm_x_rad_s", m.gyro_drift_tau_s)):
        eps = np.array([0.006, 0.004, -0.002]) * DPH
        x0 = np.zeros(fk.shape[1])
        x0[i[name]:i[name] + 3] = eps
        xs = _propagate(fk, t, x0)
        expected = (c @ eps)[:2] * tau * (1.0 - np.exp(-t[-1] / tau))
        assert np.allclose(xs[-1, [i["jn_rad"], i["je_rad"]]], expected, rtol=1e-9), name


def test_sign_a_north_drift_grows_an_east_error():
    # the classical model's convention (docs/gtonyk.md): x_E = +R ω_N (t - sin(ω_s t)/ω_s);
    # at the equator, at rest, heading north, a body-x bias is a north drift ω_N
    cfg = smoother.SmootherConfig()
    i = _index(cfg)
    t = np.arange(0.0, 600.0 + 0.5, 1.0)
    fk = smoother.physical_block(_inputs(np.zeros(t.size), lat_deg=0.0), cfg)
    w_n = 0.05 * DPH
    x0 = np.zeros(fk.shape[1])
    x0[i["gyro_x_rad_s"]] = w_n
    xs = _propagate(fk, t, x0)
    assert xs[-1, i["jn_rad"]] / t[-1] == pytest.approx(w_n, rel=1e-12)
    ws = td.schuler_rad_s()
    x_e = MEAN_RADIUS_M * w_n * (t[-1] - np.sin(ws * t[-1]) / ws)
    assert xs[-1, i["de_m"]] > 0 and xs[-1, i["de_m"]] == pytest.approx(x_e, rel=0.03)
    assert abs(xs[-1, i["dn_m"]]) < 0.05 * x_e


def test_j_sigma_against_monte_carlo():
    # Monte Carlo of the model itself: 48 half-hour runs, turning at 0.2 deg/s, priors and
    # process noise of the error budget, position errors observed every 10 s with 2 m
    # noise; the smoothed J(T)/T against the true one, normalised by the smoother's sigma
    cfg = smoother.SmootherConfig()
    qc, sig = smoother.physical_block_noise(cfg)
    i = _index(cfg)
    dt, n_ev = 10.0, 181
    t = np.arange(n_ev) * dt
    fk = smoother.physical_block(_inputs(0.2 * t), cfg)
    nk = fk.shape[1]
    steps = []
    for k in range(1, n_ev):        # exact transition and noise (Van Loan), F at the interval's end
        a = np.zeros((2 * nk, 2 * nk))
        a[:nk, :nk] = -fk[k] * dt
        a[:nk, nk:] = np.diag(qc) * dt
        a[nk:, nk:] = fk[k].T * dt
        b = scipy.linalg.expm(a)
        phi = b[nk:, nk:].T
        q = phi @ b[:nk, nk:]
        lam, v = np.linalg.eigh(0.5 * (q + q.T))
        steps.append((phi, v * np.sqrt(np.clip(lam, 0.0, None))))     # Q = L Lᵀ
    rng = np.random.default_rng(7)
    r_m2 = 4.0
    hrow = np.zeros((2 * n_ev, nk))
    hrow[0::2, i["dn_m"]] = 1.0
    hrow[1::2, i["de_m"]] = 1.0
    t_ev = np.repeat(t, 2)
    fk_ev = np.repeat(fk, 2, axis=0)
    z = []
    for _ in range(48):
        x = rng.normal(size=nk) * sig
        x[-2:] = 0.0
        ys = []
        for k in range(n_ev):
            if k:
                phi, lq = steps[k - 1]
                x = phi @ x + lq @ rng.normal(size=nk)
            ys += [x[i["dn_m"]] + rng.normal(0.0, 2.0), x[i["de_m"]] + rng.normal(0.0, 2.0)]
        xs, ps, _, _, _ = smoother.kalman_rts(t_ev, fk_ev, qc, hrow, np.array(ys), np.full(2 * n_ev, r_m2),
                                              np.zeros(nk), np.diag(sig**2), 1e9, True)
        jj = [i["jn_rad"], i["je_rad"]]
        w, cov = smoother.level_drift(t[0], t[-1], xs[-1, jj], ps[-1][np.ix_(jj, jj)])
        w_true = x[jj] / (t[-1] - t[0])
        z.append((w - w_true) / np.sqrt(np.diag(cov)))
    z = np.array(z)
    rms = np.sqrt(np.mean(z**2))
    print(f"J/T z rms {rms:.3f}, within 1 sigma {np.mean(np.abs(z) < 1.0):.3f}")
    assert 0.8 < rms < 1.2, rms
    assert 0.55 < np.mean(np.abs(z) < 1.0) < 0.81
    # informative: the posterior sigma is well below the prior's spread of a level drift
    assert np.median(np.sqrt(np.diag(cov))) < 0.5 * sig[i["gyro_x_rad_s"]]


def test_smoother_outputs_level_drift_and_components_keep_dmetoo_unchanged_by_j(tmp_path):
    # J feeds nothing back: the reference with the integrator equals the reference without it
    # (a model whose J rows are zero), to rounding; and the output carries J(T)/T and its span
    from pipeline.dmetoo import nav_track
    from reference import multilat
    from reference.readings import extract_readings
    from tests.support.dmeflight import build_flight
    from tetradcore.io import read_parquet

    fl = build_flight(tmp_path, duration_s=900.0, seed=61)
    state = read_parquet(fl.dir / "state.parquet")
    nav = nav_track(state)
    rd = extract_readings(state)
    rd = rd.subset(rd.t_s >= nav.t_s[0])
    fx = multilat.epoch_fixes(nav, rd)
    sm = smoother.smooth(nav, rd, [], fx.t_s, fx.dn_m, fx.de_m, exclude=fx.reading_rejected)
    assert sm.level_drift_span_s == (float(nav.t_s[0]), float(nav.t_s[-1]))
    assert sm.level_drift_rad_s.shape == (2,) and np.all(np.linalg.eigvalsh(sm.level_drift_cov) > 0)
    orig = smoother.physical_block

    def no_integral(inputs, cfg, *a):
        fm = orig(inputs, cfg, *a)
        fm[:, -2:, :] = 0.0
        return fm

    smoother.physical_block = no_integral
    try:
        sm0 = smoother.smooth(nav, rd, [], fx.t_s, fx.dn_m, fx.de_m, exclude=fx.reading_rejected)
    finally:
        smoother.physical_block = orig
    assert np.allclose(sm.dn_m, sm0.dn_m, atol=1e-6) and np.allclose(sm.sigma_e_m, sm0.sigma_e_m, rtol=1e-9)
    assert np.allclose(sm0.level_drift_rad_s, 0.0, atol=1e-15)


def test_unknown_gyro_model():
    with pytest.raises(ValueError, match="unknown gyro model 'rw'"):
        smoother.physical_states(smoother.SmootherConfig(gyro_model="rw"))


def test_accel_components_enter_the_velocity_error_as_the_bias_does():
    # accel_model="components" (tried, docs/gtonyk.md): drift and transient take the bias's
    # columns of C_b^n in the velocity rows and decay with their time constants; J ignores them
    cfg = smoother.SmootherConfig(accel_model="components")
    i = _index(cfg)
    m = cfg.navigator
    fk = smoother.physical_block(_inputs([33.0]), cfg)[0]
    c = smoother.body_to_ned(0.0, 0.0, np.radians(33.0))
    qc, sig = smoother.physical_block_noise(cfg)
    for key, tau, s in (("gm", m.accel_drift_tau_s, m.accel_drift_ug), ("th", m.accel_thermal_tau_s,
                                                                       m.accel_thermal_ug * np.exp(-cfg.alignment_s / m.accel_thermal_tau_s))):
        k = i[f"accel_{key}_x_mps2"]
        assert np.array_equal(fk[i["dvn_mps"]:i["dve_mps"] + 1, k:k + 3], c[:2])
        assert np.allclose(np.diag(fk)[k:k + 3], -1.0 / tau)
        assert not fk[i["jn_rad"]:, k:k + 3].any()
        assert sig[k] == pytest.approx(s * 1e-6 * G0_MPS2)
    assert qc[i["accel_x_mps2"]] == 0.0 and qc[i["accel_gm_x_mps2"]] > 0.0 and qc[i["accel_th_x_mps2"]] == 0.0
