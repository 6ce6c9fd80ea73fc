"""Tests of the tilt-drift model and its fits (pipeline.tiltdrift)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from pipeline import tiltdrift as td
from tetradcore.earth import MEAN_GRAVITY_MPS2 as G
from tetradcore.earth import MEAN_RADIUS_M as R
from tetradcore.earth import OMEGA_IE_RAD_S
from tetradcore.units import DEG_PER_HR_RAD_PER_S as DPH
from tetradcore.units import DEG_RAD, KNOT_MPS

DATA = Path(__file__).parents[1] / "data"
T_2H = np.arange(60.0, 7200.0 + 1, 60.0)      # 120 samples, as gtonyk samples a 2-hour run
TRUE = {"wn": 0.02 * DPH, "tn": 0.003 * DEG_RAD, "we": -0.012 * DPH, "te": -0.002 * DEG_RAD}


def _icd_ode(t_end, y0, wn, we, an=0.0, ae=0.0, t_eval=None):
    """Integrate the docs/format.md section 10 equations numerically: y = vN, θE, vE, θN, xN, xE."""
    def rhs(_t, y):
        vn, te, ve, tn, _, _ = y
        return [-G * te + an, vn / R + we, G * tn + ae, -ve / R + wn, vn, ve]
    sol = solve_ivp(rhs, (0.0, t_end), y0, t_eval=t_eval, rtol=1e-11, atol=1e-14, method="DOP853")
    return sol.y


def test_closed_form_solves_the_icd_equations():
    t = np.linspace(0.0, 7200.0, 97)
    y = _icd_ode(7200.0, [0.0, TRUE["te"], 0.0, TRUE["tn"], 0.0, 0.0], TRUE["wn"], TRUE["we"], t_eval=t)
    xn = td.model_error(t, TRUE["we"], TRUE["te"], "north", "position")
    xe = td.model_error(t, TRUE["wn"], TRUE["tn"], "east", "position")
    vn = td.model_error(t, TRUE["we"], TRUE["te"], "north", "velocity")
    ve = td.model_error(t, TRUE["wn"], TRUE["tn"], "east", "velocity")
    # errors reach ~km and ~m/s: agreement to 1e-6 m and 1e-9 m/s
    assert np.max(np.abs(y[4] - xn)) < 1e-6 and np.max(np.abs(y[5] - xe)) < 1e-6
    assert np.max(np.abs(y[0] - vn)) < 1e-9 and np.max(np.abs(y[2] - ve)) < 1e-9
    assert np.max(np.abs(xn)) > 1000.0


def test_accelerometer_bias_is_a_tilt():
    """A constant bias a gives exactly the response of a tilt: θ_E − a_N/g, θ_N + a_E/g."""
    t = np.linspace(0.0, 5400.0, 61)
    an, ae = 4e-4, -3e-4
    y = _icd_ode(5400.0, [0.0] * 6, 0.0, 0.0, an, ae, t_eval=t)
    assert np.allclose(y[4], td.model_error(t, 0.0, -an / G, "north"), atol=1e-6)
    assert np.allclose(y[5], td.model_error(t, 0.0, ae / G, "east"), atol=1e-6)
    assert "theta_E - a_N/g" in td.TILT_NOTE and "theta_N + a_E/g" in td.TILT_NOTE and "separate" in td.TILT_NOTE


def test_sign_convention():
    """docs/format.md section 10: a positive east tilt gives a negative north velocity error; a positive
    north drift a positive east velocity error (and nothing on the other channel)."""
    t = np.array([10.0, 600.0, 1200.0])
    assert np.all(td.model_error(t, 0.0, +1e-4, "north", "velocity") < 0)
    assert np.all(td.model_error(t, +1e-7, 0.0, "east", "velocity") > 0)
    # the same from the differential equations, and back through the fit
    y = _icd_ode(1200.0, [0.0, 1e-4, 0.0, 0.0, 0.0, 0.0], 1e-7, 0.0, t_eval=t)
    assert np.all(y[0] < 0) and np.all(y[2] > 0)
    tt = np.arange(60.0, 3601.0, 60.0)
    yy = _icd_ode(3600.0, [0.0, 1e-4, 0.0, 0.0, 0.0, 0.0], 1e-7, 0.0, t_eval=tt)
    fit = td.fit_tilt_drift(tt, yy[0], yy[2], "velocity")
    assert fit.east.tilt_rad == pytest.approx(1e-4, rel=1e-6)
    assert fit.north.drift_rad_s == pytest.approx(1e-7, rel=1e-6)
    assert abs(fit.north.tilt_rad) < 1e-10 and abs(fit.east.drift_rad_s) < 1e-13
    d = fit.icd_dict()
    assert d["east"]["tilt_deg"] > 0 and d["north"]["drift_deg_per_hr"] > 0


def _data(rng, t, kind, sigma):
    n = td.model_error(t, TRUE["we"], TRUE["te"], "north", kind) + rng.normal(0.0, 1.0, t.size) * sigma
    e = td.model_error(t, TRUE["wn"], TRUE["tn"], "east", kind) + rng.normal(0.0, 1.0, t.size) * sigma
    return n, e


@pytest.mark.parametrize("kind,sigma", [("position", 150.0), ("velocity", 0.05)])
@pytest.mark.parametrize("weighted", [False, True])
def test_recovered_within_3_sigma(kind, sigma, weighted):
    rng = np.random.default_rng(11)
    s = sigma * (1.0 + 2.0 * rng.random(T_2H.size)) if weighted else np.full(T_2H.size, sigma)
    n, e = _data(rng, T_2H, kind, s)
    fit = td.fit_tilt_drift(T_2H, n, e, kind, s if weighted else None, s if weighted else None)
    for ch, (w, th) in ((fit.north, ("wn", "tn")), (fit.east, ("we", "te"))):
        sd = np.sqrt(np.diag(ch.cov))
        assert abs(ch.drift_rad_s - TRUE[w]) < 3 * sd[0]
        assert abs(ch.tilt_rad - TRUE[th]) < 3 * sd[1]
        assert sd[0] < 0.05 * abs(TRUE[w])          # and the fit is informative
    g_true = R * np.hypot(TRUE["wn"], TRUE["we"]) / KNOT_MPS
    assert abs(fit.error_growth_knots - g_true) < 3 * fit.error_growth_sigma_knots
    assert fit.n_samples == T_2H.size


@pytest.mark.parametrize("kind,sigma,weighted", [("position", 150.0, False), ("velocity", 0.05, False),
                                                 ("position", 150.0, True)])
def test_one_sigma_coverage_500_trials(kind, sigma, weighted):
    """The covariance is calibrated: 68 % ± 4 % of 500 seeded trials lie within 1 sigma."""
    rng = np.random.default_rng(20260613)
    trials = 500
    s = sigma * (0.5 + 2.5 * rng.random(T_2H.size)) if weighted else np.full(T_2H.size, sigma)
    shares = {}
    for axis, (w, th) in (("north", ("we", "te")), ("east", ("wn", "tn"))):
        x_mat = td.design_matrix(T_2H, axis, kind)
        truth = np.array([TRUE[w], TRUE[th]])
        obs = x_mat @ truth + rng.normal(0.0, 1.0, (trials, T_2H.size)) * s
        d, cov, s2, _ = td.lstsq_batch(x_mat, obs, s if weighted else None)
        sd = np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))
        inside = np.abs(d - truth) < sd
        shares[w], shares[th] = inside.mean(axis=0)
        assert np.mean(s2) == pytest.approx(1.0 if weighted else sigma**2, rel=0.03)
    for name, share in shares.items():
        assert 0.64 <= share <= 0.72, (name, share, shares)


def test_batch_fit_equals_single_fit():
    rng = np.random.default_rng(5)
    n, e = _data(rng, T_2H, "position", 100.0)
    fit = td.fit_channel(T_2H, n, "north")
    d, cov, _, _ = td.lstsq_batch(td.design_matrix(T_2H, "north"), n[None, :])
    assert np.allclose(d[0], [fit.drift_rad_s, fit.tilt_rad], rtol=1e-12)
    assert np.allclose(cov[0], fit.cov, rtol=1e-10)
    # against numpy's lstsq and the textbook covariance
    x_mat = td.design_matrix(T_2H, "north")
    ref, *_ = np.linalg.lstsq(x_mat, n, rcond=None)
    r = n - x_mat @ ref
    ref_cov = (r @ r) / (n.size - 2) * np.linalg.inv(x_mat.T @ x_mat)
    assert np.allclose(ref, d[0], rtol=1e-9) and np.allclose(ref_cov, fit.cov, rtol=1e-6)


def test_report_table_rows():
    """Tables 4, 6, 8, 10: the error growth from the two drift rates equals the table's.

    0.02 knot for the rows printed to 0.01 knot; rows printed to 0.1 knot (Table 6)
    carry an extra rounding of up to 0.045 knot, added to the tolerance.
    """
    rows = pd.read_csv(DATA / "report_tiltdrift_rows.csv", comment="#")
    assert set(rows["table"]) == {4, 6, 8, 10} and len(rows) == 27
    calc = td.error_growth_from_deg_per_hr(rows["drift_n_deg_per_hr"], rows["drift_e_deg_per_hr"])
    tol = 0.02 + (rows["growth_resolution_knots"].to_numpy() - 0.01) / 2.0
    diff = np.abs(calc - rows["growth_knots"].to_numpy())
    bad = rows[diff > tol]
    assert bad.empty, bad.assign(calc=calc[diff > tol])
    fine = rows["growth_resolution_knots"] == 0.01
    assert np.max(diff[fine]) < 0.01          # the 22 two-decimal rows agree to 0.01 knot
    # about 60 knots per deg/hr (docs/format.md section 10)
    assert td.error_growth_from_deg_per_hr(1.0, 0.0) == pytest.approx(60.0, abs=0.1)


def test_error_growth_sigma_propagation():
    rng = np.random.default_rng(3)
    wn, we = 0.02 * DPH, -0.03 * DPH
    sn, se = 0.002 * DPH, 0.001 * DPH
    g, s = td.error_growth_knots(wn, we, sn**2, se**2)
    draws = td.error_growth_knots(wn + sn * rng.normal(size=200000), we + se * rng.normal(size=200000))[0]
    assert np.std(draws) == pytest.approx(s, rel=0.02)
    assert g == pytest.approx(R * np.hypot(wn, we) / KNOT_MPS)


def test_too_few_samples_and_singular():
    with pytest.raises(td.TiltDriftError, match="too few samples: 2"):
        td.fit_channel([60.0, 120.0], [1.0, 2.0], "north")
    with pytest.raises(td.TiltDriftError, match="singular"):
        td.fit_channel([0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 2.0, 3.0], "east")
    with pytest.raises(td.TiltDriftError, match="singular"):
        td.fit_channel([600.0] * 5, [1.0, 2.0, 3.0, 4.0, 5.0], "north")
    n = np.full(T_2H.size, np.nan)
    n[:2] = 1.0
    with pytest.raises(td.TiltDriftError, match="north position error: too few samples: 2"):
        td.fit_tilt_drift(T_2H, n, np.zeros(T_2H.size))


def test_sample_times():
    t = np.arange(-100.0, 300.5, 0.5)
    idx = td.sample_times(t, 60.0)
    assert np.array_equal(t[idx], [60.0, 120.0, 180.0, 240.0, 300.0])
    # a gap: no row within every/2 of 120 s -> that instant is skipped, never an alignment row
    t2 = np.concatenate([np.arange(-50.0, 80.0), np.arange(170.0, 260.0)])
    assert np.array_equal(t2[td.sample_times(t2, 60.0)], [60.0, 180.0, 240.0])


# ------------------------------------------------------------------------------------------
# extended model
# ------------------------------------------------------------------------------------------

def _psi_form_matrix(lat, omega=OMEGA_IE_RAD_S):
    """An independent formulation (psi-angle): r'' = −2Ω×r' − ω_s² r − ψ×f + a, ψ' = −Ω×ψ − ε.

    State: rN, rE, vN, vE, ψN, ψE, ψD, εN, εE, aN, aE, εD.
    """
    on, od = omega * np.cos(lat), -omega * np.sin(lat)
    ws2 = G / R
    f = np.zeros((12, 12))
    f[0, 2] = f[1, 3] = 1.0
    f[2, 3], f[3, 2] = 2 * od, -2 * od                   # −2Ω×v, horizontal
    f[2, 0] = f[3, 1] = -ws2
    f[2, 5], f[3, 4] = G, -G                             # −ψ×f with f = (0, 0, −g)
    f[2, 9] = f[3, 10] = 1.0
    omat = np.array([[0, -od, 0], [od, 0, -on], [0, on, 0]])    # [Ω×]
    f[4:7, 4:7] = -omat
    f[4, 7] = f[5, 8] = f[6, 11] = -1.0
    return f


@pytest.mark.parametrize("lat_deg", [37.4, -20.0])
def test_extended_dynamics_match_psi_angle_form(lat_deg):
    """The phi-angle error model equals the psi-angle one with θ = −(ψ + δθ)."""
    lat = np.deg2rad(lat_deg)
    rng = np.random.default_rng(7)
    x0 = np.zeros(td.N_STATES)
    x0[4:7] = rng.normal(0, 1e-4, 3)
    x0[7:9] = rng.normal(0, 0.02 * DPH, 2)
    x0[9:11] = rng.normal(0, 2e-4, 2)
    x0[11] = 0.01 * DPH
    t = np.linspace(0.0, 4 * 3600.0, 25)
    xs = td.transition_matrices(td.error_state_matrix(lat), t) @ x0
    y0 = x0.copy()
    y0[4:7] = -x0[4:7]                       # δr = 0 at t = 0, so ψ0 = −θ0
    y0[7:9] = x0[7:9]   # ε: same drifts (ψ' = ... − ε, θ' = ... + ε)
    ys = td.transition_matrices(_psi_form_matrix(lat), t) @ y0
    rn, re = ys[:, 0], ys[:, 1]
    theta = -(ys[:, 4:7] + np.stack([re / R, -rn / R, -re * np.tan(lat) / R], axis=1))
    assert np.allclose(xs[:, 0:4], ys[:, 0:4], atol=1e-6 * np.max(np.abs(ys[:, 0:2])))
    assert np.allclose(xs[:, 4:7], theta, atol=1e-9 * 1e3)
    assert np.max(np.abs(xs[:, 4:7] - theta)) < 1e-3 * np.max(np.abs(theta))


def test_extended_eigenfrequencies_schuler_foucault_earth():
    lat = np.deg2rad(37.4)
    lam = np.linalg.eigvals(td.error_state_matrix(lat))
    w = np.sort(np.abs(lam.imag))
    ws = np.sqrt(G / R)
    fs = OMEGA_IE_RAD_S * np.sin(lat)
    # Foucault-modulated Schuler pair √(ω_s² + Ω_D²) ± Ω sin φ, and the 24-hour loop Ω
    for expect in (np.sqrt(ws**2 + fs**2) - fs, np.sqrt(ws**2 + fs**2) + fs, OMEGA_IE_RAD_S):
        assert np.min(np.abs(w - expect)) < 1e-6 * expect
    assert np.max(np.abs(lam.real)) < 1e-9


def test_extended_without_earth_rate_is_classical():
    rng = np.random.default_rng(4)
    n, e = _data(rng, T_2H, "position", 100.0)
    cl = td.fit_tilt_drift(T_2H, n, e)
    # ar1=False: independent samples, the assumption of the classical textbook covariance cov
    ex = td.fit_extended(T_2H, n, e, np.deg2rad(37.4), omega_ie_rad_s=0.0,
                         prior=td.ExtendedPrior(position_m=1e-6, velocity_mps=1e-9), ar1=False)
    assert ex.value("drift_n_rad_s") == pytest.approx(cl.north.drift_rad_s, rel=1e-3)
    assert ex.value("drift_e_rad_s") == pytest.approx(cl.east.drift_rad_s, rel=1e-3)
    (tn, stn), (te, ste) = ex.apparent_tilts()
    assert tn == pytest.approx(cl.north.tilt_rad, rel=1e-3) and te == pytest.approx(cl.east.tilt_rad, rel=1e-3)
    assert stn == pytest.approx(np.sqrt(cl.north.cov[1, 1]), rel=0.05)
    assert ex.sigma("drift_e_rad_s") == pytest.approx(np.sqrt(cl.east.cov[0, 0]), rel=0.05)


def test_static_north_bias_classical_and_extended():
    """Error-free static response (Earth-rate coupled) to a north gyro bias of 0.01 deg/hr.

    The classical model recovers the drift on the biased axis within 2 % in both modes;
    the Earth-rate cross-coupling it ignores appears on the other axis (about 12 % of the
    bias after 2 hours), which the extended model attributes correctly (east drift
    consistent with zero).
    """
    lat = np.deg2rad(37.416)
    x0 = np.zeros(td.N_STATES)
    x0[7] = 0.01 * DPH
    xs = td.transition_matrices(td.error_state_matrix(lat), T_2H) @ x0
    rng = np.random.default_rng(9)
    for kind, rows, noise in (("position", (0, 1), 2.0), ("velocity", (2, 3), 1e-3)):
        n = xs[:, rows[0]] + rng.normal(0, noise, T_2H.size)
        e = xs[:, rows[1]] + rng.normal(0, noise, T_2H.size)
        cl = td.fit_tilt_drift(T_2H, n, e, kind)
        assert cl.north.drift_deg_per_hr == pytest.approx(0.01, rel=0.02)
        assert 0.05 < cl.east.drift_deg_per_hr / 0.01 < 0.2
        ex = td.fit_extended(T_2H, n, e, lat, kind)
        assert ex.value("drift_n_rad_s") / DPH == pytest.approx(0.01, rel=0.01)
        assert abs(ex.value("drift_e_rad_s")) < 3 * ex.sigma("drift_e_rad_s")


def test_residual_autocorrelation_flags_dependent_samples():
    rng = np.random.default_rng(8)
    n, e = _data(rng, T_2H, "position", 100.0)
    fit = td.fit_tilt_drift(T_2H, n, e)
    for ch in (fit.north, fit.east):
        assert abs(ch.lag1_autocorr) < 3.0 / np.sqrt(T_2H.size)
    # a slow error the model does not have (a random walk) shows up as correlated residuals
    walk = np.cumsum(rng.normal(0.0, 80.0, T_2H.size))
    fit2 = td.fit_tilt_drift(T_2H, n + walk, e + walk)
    assert fit2.north.lag1_autocorr > 0.5 and fit2.east.lag1_autocorr > 0.5
    assert set(fit2.icd_dict()["residual_lag1_autocorr"]) == {"north_error", "east_error"}


T_1H = np.arange(60.0, 3600.0 + 1, 60.0)      # 60 samples: gtonyk on a one-hour flight


def _flight_like_errors(rng, trials, t, sigma_m=100.0, phi=0.9, schuler_m=20.0):
    """Correlated residuals as on flights: AR(1), coefficient phi per sample, plus a Schuler-period term."""
    e = np.empty((trials, t.size))
    e[:, 0] = rng.normal(0.0, sigma_m, trials)
    innov = rng.normal(0.0, sigma_m * np.sqrt(1.0 - phi**2), (trials, t.size))
    for i in range(1, t.size):
        e[:, i] = phi * e[:, i - 1] + innov[:, i]
    phase = rng.uniform(0.0, 2.0 * np.pi, (trials, 1))
    return e + schuler_m * np.sin(td.schuler_rad_s() * t[None, :] + phase)


@pytest.mark.slow
def test_one_sigma_coverage_correlated_residuals():
    """On flight-like correlated residuals the reported (AR(1)) sigmas hold: 68 % ± 7 % of
    400 seeded one-hour trials within 1 sigma (the white-noise sigma: about 20 %)."""
    rng = np.random.default_rng(20261218)
    trials = 400
    shares, white = {}, {}
    for axis, (w, th) in (("north", ("we", "te")), ("east", ("wn", "tn"))):
        x_mat = td.design_matrix(T_1H, axis)
        truth = np.array([TRUE[w], TRUE[th]])
        obs = x_mat @ truth + _flight_like_errors(rng, trials, T_1H)
        inside, inside_white = [], []
        for k in range(trials):
            ch = td.fit_channel(T_1H, obs[k], axis)
            d = np.array([ch.drift_rad_s, ch.tilt_rad])
            inside.append(np.abs(d - truth) < np.sqrt(np.diag(ch.cov_ar1)))
            inside_white.append(np.abs(d - truth) < np.sqrt(np.diag(ch.cov)))
            assert ch.drift_sigma_deg_per_hr == pytest.approx(np.sqrt(ch.cov_ar1[0, 0]) / DPH)   # the reported one
        shares[w], shares[th] = np.mean(inside, axis=0)
        white[w], white[th] = np.mean(inside_white, axis=0)
    for name, share in shares.items():
        assert 0.61 <= share <= 0.75, (name, share, shares)
        assert white[name] < 0.35, (name, white)


def test_ar1_covariance_of_white_samples_is_the_textbook_one():
    rng = np.random.default_rng(5)
    x_mat = td.design_matrix(T_2H, "north")
    obs = x_mat @ np.array([TRUE["we"], TRUE["te"]]) + rng.normal(0.0, 100.0, T_2H.size)
    cov, phi, s2 = td.ar1_covariance(T_2H, x_mat, obs)
    _, cov_white, s2_white, _ = td.lstsq_batch(x_mat, obs)
    assert phi < 0.2 and s2 == pytest.approx(s2_white, rel=0.15)
    assert np.sqrt(np.diag(cov)) == pytest.approx(np.sqrt(np.diag(cov_white)), rel=0.2)
    # a gap in the samples is handled in time, not in sample count
    keep = np.r_[0:40, 60:120]
    cov_gap, _, _ = td.ar1_covariance(T_2H[keep], x_mat[keep], obs[keep])
    assert np.all(np.isfinite(cov_gap)) and np.all(np.diag(cov_gap) > 0)


# --------------------------------------------------------------------------------------
# physical model (the navigator's error equations along the flight)
# --------------------------------------------------------------------------------------

def _turning_track(span_s=2400.0, speed_mps=50.0, leg_s=300.0, lat_deg=37.4):
    """A NavTrack flying legs of ``leg_s`` joined by 90° rate-one turns (3°/s, banked)."""
    from reference.multilat import NavTrack

    t = np.arange(0.0, span_s + 0.5, 1.0)
    rate = np.where((t % leg_s) > leg_s - 30.0, np.radians(3.0), 0.0)     # 30 s turns, 90°
    hdg = np.concatenate([[0.0], np.cumsum(rate[:-1])])
    vn, ve = speed_mps * np.cos(hdg), speed_mps * np.sin(hdg)
    roll = np.degrees(np.arctan(speed_mps * rate / G))
    lat = lat_deg + np.cumsum(vn) / R / DEG_RAD
    lon = -121.0 + np.cumsum(ve) / (R * np.cos(np.radians(lat_deg))) / DEG_RAD
    return NavTrack(t, lat, lon, np.full(t.size, 300.0), vn, ve, np.zeros(t.size), roll, np.zeros(t.size),
                    np.degrees(hdg))


def _model_draws(track, ts, n_trials, rng, tau_s=900.0, sigma_m=15.0, noise=True):
    """Draws of the physical fit's state along the event grid from its own prior and process
    noise (transition and noise by the matrix exponential, Van Loan), and the sampled errors."""
    import scipy.linalg

    prior = td.PhysicalPrior()
    qc0, sig0, tau_gm, tau_th = prior.noise_and_sigmas()
    grid, fm, _ = td._physical_events(track, ts, R, OMEGA_IE_RAD_S, tau_gm, tau_th)
    nk = fm.shape[1]
    qc = np.zeros(nk)
    qc[:qc0.size] = qc0 if noise else 0.0
    p0 = np.zeros(nk)
    p0[:sig0.size] = sig0**2
    fm = fm.copy()
    for c in range(2):
        fm[:, td._REF + c, td._REF + c] = -1.0 / tau_s
        qc[td._REF + c] = 2.0 * sigma_m**2 / tau_s
        p0[td._REF + c] = sigma_m**2
    x = rng.standard_normal((n_trials, nk)) * np.sqrt(p0)
    xs = np.empty((grid.size, n_trials, nk))
    xs[0] = x
    for k in range(1, grid.size):
        dt = grid[k] - grid[k - 1]
        a = np.zeros((2 * nk, 2 * nk))
        a[:nk, :nk] = -fm[k] * dt
        a[:nk, nk:] = np.diag(qc) * dt
        a[nk:, nk:] = fm[k].T * dt
        b = scipy.linalg.expm(a)
        phi = b[nk:, nk:].T
        q = phi @ b[:nk, nk:]
        q = 0.5 * (q + q.T)
        w, v = np.linalg.eigh(q)
        x = x @ phi.T + (rng.standard_normal((n_trials, nk)) * np.sqrt(np.clip(w, 0, None))) @ v.T
        xs[k] = x
    j = np.searchsorted(grid, ts)
    zn = xs[j, :, td._PHYS["dn_m"]] + xs[j, :, td._REF] + rng.normal(0, td.WHITE_SIGMA_M, (ts.size, n_trials))
    ze = xs[j, :, td._PHYS["de_m"]] + xs[j, :, td._REF + 1] + rng.normal(0, td.WHITE_SIGMA_M, (ts.size, n_trials))
    return zn.T, ze.T, xs[-1, :, td._MEAN:td._MEAN + 2]


def test_physical_fit_noise_free_recovers_the_mean_level_drift():
    """Errors made by the matrix exponential of the same equations with constant biases (no
    process noise, no reference error): the fit returns the mean level drift C_b^n ε over
    the flight, whose sign is the classical model's (a north drift grows an east error)."""
    track = _turning_track()
    ts = np.arange(60.0, 2400.0 + 1, 60.0)
    rng = np.random.default_rng(5)
    zn, ze, truth = _model_draws(track, ts, 1, rng, sigma_m=0.01, noise=False)
    fit = td.fit_physical(track, ts, zn[0], ze[0], reference_error=((900.0, 900.0), (0.01, 0.01)))
    s = np.sqrt(np.diag(fit.level_cov))
    assert np.all(np.abs(fit.level_drift_rad_s - truth[0]) < 3 * s)
    assert np.all(s < 0.5 * 0.002 * DPH)       # the samples halve the prior (0.002 deg/hr; the rest: bias drift)
    assert fit.residual_rms < 2.0


def test_physical_fit_sign_against_the_classical_model():
    """At rest heading north with a north gyro bias (body x), the physical fit's north drift
    is the classical fit's (the error equations share the sign convention)."""
    from reference.multilat import NavTrack

    t = np.arange(0.0, 3600.0 + 0.5, 1.0)
    z = np.zeros(t.size)
    track = NavTrack(t, np.full(t.size, 37.4), np.full(t.size, -121.0), np.full(t.size, 10.0), z, z, z, z, z, z)
    w = 0.05 * DPH
    ts = np.arange(60.0, 3600.0 + 1, 60.0)
    # the classical model's east error of a north drift, with the extended model's Earth-rate coupling
    ex_f = td.error_state_matrix(np.radians(37.4))
    x0 = np.zeros(td.N_STATES)
    x0[td._I["drift_n_rad_s"]] = w
    xs = td.transition_matrices(ex_f, ts) @ x0
    fit = td.fit_physical(track, ts, xs[:, 0], xs[:, 1], reference_error=((900.0, 900.0), (0.01, 0.01)))
    assert fit.level_drift_rad_s[0] == pytest.approx(w, rel=0.05)


@pytest.mark.slow
def test_physical_fit_one_sigma_coverage_on_model_draws():
    """Flight-like errors (turns, bias drift, a correlated reference error) drawn from the
    model: the printed 1 sigma of the mean level drift covers the truth on about 68 % of
    trials; the classical fit of the same samples, against the same truth, does not."""
    track = _turning_track()
    ts = np.arange(60.0, 2400.0 + 1, 60.0)
    rng = np.random.default_rng(11)
    n = 40
    zn, ze, truth = _model_draws(track, ts, n, rng)
    z_ph, z_cl = [], []
    for i in range(n):
        f = td.fit_physical(track, ts, zn[i], ze[i], reference_error=((900.0, 900.0), (15.0, 15.0)))
        z_ph.append((f.level_drift_rad_s - truth[i]) / np.sqrt(np.diag(f.level_cov)))
        c = td.fit_tilt_drift(ts, zn[i], ze[i])
        z_cl.append((np.array([c.north.drift_rad_s, c.east.drift_rad_s]) - truth[i])
                    / np.sqrt([c.north.cov_reported[0, 0], c.east.cov_reported[0, 0]]))
    inside = np.mean(np.abs(np.array(z_ph)) < 1.0, axis=0)
    assert np.all((inside > 0.50) & (inside < 0.86)), inside          # binomial, n = 40: 0.68 ± 2.2 sd
    inside_cl = np.mean(np.abs(np.array(z_cl)) < 1.0, axis=0)
    assert np.all(inside_cl < 0.45), inside_cl
