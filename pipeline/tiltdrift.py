"""The tilt-drift error model (report Appendix A; docs/format.md section 10) and its fits.

Classical model
---------------
The one-dimensional Schuler error model of each horizontal channel, with the sign
convention of docs/format.md section 10 (and the flight-test report): a positive east tilt gives
a negative north velocity error, a positive north drift a positive east velocity error.

    dv_N/dt = -g θ_E + a_N,   dθ_E/dt =  v_N/R + ω_E
    dv_E/dt = +g θ_N + a_E,   dθ_N/dt = -v_E/R + ω_N

From rest (zero initial velocity and position error; vertical drift neglected), with
the Schuler frequency ω_s = √(g/R):

    v_N(t) = -R ω_E (1 - cos ω_s t) - θ_E R ω_s sin ω_s t
    x_N(t) = -R ω_E (t - sin(ω_s t)/ω_s) - θ_E R (1 - cos ω_s t)
    v_E(t) = +R ω_N (1 - cos ω_s t) + θ_N R ω_s sin ω_s t
    x_E(t) = +R ω_N (t - sin(ω_s t)/ω_s) + θ_N R (1 - cos ω_s t)

So the north error is driven by the east-axis parameters (ω_E, θ_E) and the east
error by the north-axis parameters (ω_N, θ_N).  A constant horizontal accelerometer
bias enters exactly like an initial tilt and cannot be separated from it: the fitted
tilts are θ_E − a_N/g and θ_N + a_E/g (in the one-dimensional form, θ − a/g).

Each channel is fitted by (weighted) least squares, d̂ = (XᵀWX)⁻¹XᵀWx (W = I for
the ordinary fit; for the weighted fit W = diag(1/σ_i²)).  Two covariances:

- ``ChannelFit.cov``: σ̂²(XᵀWX)⁻¹, σ̂² = (x − Xd̂)ᵀW(x − Xd̂)/(N − 2), right for
  independent samples (the textbook one);
- ``ChannelFit.cov_ar1`` (the one reported, :func:`ar1_covariance`): the samples' errors
  are taken as a first-order autoregressive sequence in time (coefficient φ per
  sample interval, estimated with σ² by restricted maximum likelihood), and the
  covariance of the same estimate d̂ is A⁺ σ² V(φ) A⁺ᵀ, V_ij = φ^(|t_i − t_j|/Δ),
  A⁺ = (AᵀA)⁻¹Aᵀ, A = W^½X.  On flights the residuals of the model are correlated
  from sample to sample (lag-1 0.8-0.99: the model leaves out the vehicle's motion and
  the reference's own slowly varying error), and the textbook sigma is 5-10 times too
  small; see docs/gtonyk.md.

The error growth is R √(ω_N² + ω_E²) with its sigma propagated to first order (the two
channels are fitted independently, so their drifts are uncorrelated).

Extended model
--------------
:func:`fit_extended`: an error-state model of a navigator at rest on the rotating Earth
(phi-angle form, the tilts with the sign of the classical model): position, velocity,
the three attitude errors (level tilts and azimuth), constant level gyro drifts and
constant horizontal accelerometer biases, coupled by the Earth rate (Coriolis, the
Earth-rate cross-coupling of tilts and azimuth, and the latitude-error feedback of the
24-hour loop), and a constant vertical gyro drift feeding the azimuth error.  Without process noise, the fixed-interval (Rauch-Tung-Striebel)
smoother of this linear model is the batch maximum a posteriori estimate of the initial
state and the constant biases, which is how it is computed here (state transition
matrices by the matrix exponential, all sample times at once).  Accelerometer bias
and tilt remain nearly inseparable in a run of a few hours; their priors decide the
split and the posterior sigmas say so.  The vehicle's own motion (specific force of
manoeuvres, transport rate) is not modelled.

Physical model
--------------
:func:`fit_physical`: the navigator's error equations along the flight (DMETOO's
physical smoother model, ``reference.smoother.physical_dynamics``: −ψ × f in every turn
and acceleration, body-axis gyro and accelerometer biases turned with the recorded
attitude), with the gyro error as turn-on bias + Gauss-Markov in-run drift + start-up
transient from the sensor error budget, running-mean states whose final value is the
mean level drift (1/T)∫C_b^n ε dt, and the samples' own error as a Gauss-Markov process
(maximum likelihood).  A Kalman filter and RTS smoother; the drift rates it prints are
the mean level drift the navigator felt, with the covariance of the filter (the
residuals' correlation is in the model).  On flights these, not the classical ones,
estimate the gyro drift (docs/gtonyk.md has the coverage on 48 simulated flights).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reference import smoother  # its kernels compile on first use (no numba at import)
from reference.multilat import NavTrack
from reference.smoother import (
    PHYSICAL_STATES,
    NavigatorErrorModel,
    SmootherConfig,
    model_noise,
    navigator_inputs,
    physical_dynamics,
)
from tetradcore import earth
from tetradcore.earth import MEAN_GRAVITY_MPS2, MEAN_RADIUS_M, OMEGA_IE_RAD_S
from tetradcore.units import DEG_PER_HR_RAD_PER_S, DEG_RAD, G0_MPS2, KNOT_MPS

#: The statement that goes into every output of the tilt-drift fit.
TILT_NOTE = (
    "fitted tilts include the horizontal accelerometer biases, which the model cannot "
    "separate from them: east tilt = theta_E - a_N/g, north tilt = theta_N + a_E/g"
)

#: Axis of the position/velocity error -> axis of the parameters that drive it.
PARAM_AXIS = {"north": "east", "east": "north"}
KINDS = ("position", "velocity")


class TiltDriftError(ValueError):
    """A fit that cannot be made: too few samples or a singular design matrix."""


def schuler_rad_s(radius_m: float = MEAN_RADIUS_M, gravity_mps2: float = MEAN_GRAVITY_MPS2) -> float:
    """Schuler frequency ω_s = √(g/R), rad/s (period about 84.4 min); tetradcore.earth's."""
    return earth.schuler_rad_s(radius_m, gravity_mps2)


def design_matrix(
    t_s,
    error_axis: str,
    kind: str = "position",
    radius_m: float = MEAN_RADIUS_M,
    gravity_mps2: float = MEAN_GRAVITY_MPS2,
) -> np.ndarray:
    """Design matrix X (n, 2) of one channel: error = X @ (drift_rad_s, tilt_rad).

    Parameters
    ----------
    t_s : array_like
        Navigation times, s (0 at the start of navigation).
    error_axis : {"north", "east"}
        Axis of the observed error.  The parameters are those of the other axis
        (:data:`PARAM_AXIS`): the north error is driven by (ω_E, θ_E).
    kind : {"position", "velocity"}
        Observed quantity: position error (m) or velocity error (m/s).
    radius_m, gravity_mps2 : float
        Earth radius and gravity of the Schuler loop (defaults from tetradcore.earth).

    Returns
    -------
    ndarray, shape (n, 2)
        Columns: sensitivity to the drift (per rad/s) and to the tilt (per rad).
    """
    if error_axis not in PARAM_AXIS:
        raise ValueError(f"error_axis must be 'north' or 'east', not {error_axis!r}")
    if kind not in KINDS:
        raise ValueError(f"kind must be 'position' or 'velocity', not {kind!r}")
    t = np.asarray(t_s, dtype=float)
    ws = schuler_rad_s(radius_m, gravity_mps2)
    wt = ws * t
    if kind == "position":
        cols = (radius_m * (t - np.sin(wt) / ws), radius_m * (1.0 - np.cos(wt)))
    else:
        cols = (radius_m * (1.0 - np.cos(wt)), radius_m * ws * np.sin(wt))
    sign = -1.0 if error_axis == "north" else 1.0
    return sign * np.stack(cols, axis=-1)


def model_error(t_s, drift_rad_s, tilt_rad, error_axis: str, kind: str = "position",
                radius_m: float = MEAN_RADIUS_M, gravity_mps2: float = MEAN_GRAVITY_MPS2) -> np.ndarray:
    """Modelled error of one channel (m or m/s) for given drift (rad/s) and tilt (rad)."""
    x = design_matrix(t_s, error_axis, kind, radius_m, gravity_mps2)
    return x @ np.array([drift_rad_s, tilt_rad], dtype=float)


def lstsq_batch(x_mat: np.ndarray, obs: np.ndarray, sigma: np.ndarray | None = None):
    """Least squares with the covariance σ̂²(XᵀWX)⁻¹ for many data sets at once.

    Parameters
    ----------
    x_mat : ndarray, shape (n, p)
        Design matrix, shared by all data sets.
    obs : ndarray, shape (..., n)
        Observations, one data set per leading index.
    sigma : ndarray, shape (n,), optional
        Measurement sigmas for the weighted fit (W = diag(1/σ²)); ordinary if None.

    Returns
    -------
    d : ndarray (..., p)
        Estimates.
    cov : ndarray (..., p, p)
        Covariance σ̂²(XᵀWX)⁻¹.
    s2 : ndarray (...)
        σ̂² = rᵀWr / (n − p) (reduced chi-square in the weighted fit).
    rss : ndarray (...)
        Unweighted residual sum of squares |x − Xd̂|².

    Raises
    ------
    TiltDriftError
        Fewer than p + 1 observations, or a rank-deficient design.
    """
    x_mat = np.asarray(x_mat, dtype=float)
    obs = np.asarray(obs, dtype=float)
    n, p = x_mat.shape
    if n < p + 1:
        raise TiltDriftError(f"too few samples: {n} (need at least {p + 1})")
    w = np.ones(n) if sigma is None else 1.0 / np.square(np.asarray(sigma, dtype=float))
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise TiltDriftError("weights need finite, positive sigmas")
    sw = np.sqrt(w)
    a = x_mat * sw[:, None]
    # Scale the columns (drift ~1e10, tilt ~1e7) before judging the rank.
    scale = np.linalg.norm(a, axis=0)
    if np.any(scale == 0):
        raise TiltDriftError("singular fit: a parameter has no effect on the samples")
    a_n = a / scale
    sv = np.linalg.svd(a_n, compute_uv=False)
    if sv[-1] < 1e-9 * sv[0]:
        raise TiltDriftError(f"singular fit: condition number {sv[0] / sv[-1]:.3g}")
    ata_inv = np.linalg.inv(a_n.T @ a_n)
    b = obs * sw
    d_n = np.einsum("ij,...j->...i", ata_inv @ a_n.T, b)
    d = d_n / scale
    r = obs - np.einsum("ij,...j->...i", x_mat, d)
    s2 = np.einsum("...i,i->...", r * r, w) / (n - p)
    cov_unit = ata_inv / np.outer(scale, scale)
    cov = s2[..., None, None] * cov_unit
    rss = np.sum(r * r, axis=-1)
    return d, cov, s2, rss


@dataclass(frozen=True)
class ChannelFit:
    """Fit of one channel.  ``param_axis`` names the axis of drift and tilt."""

    param_axis: str
    kind: str
    drift_rad_s: float
    tilt_rad: float
    cov: np.ndarray          #: 2x2 covariance of (drift_rad_s, tilt_rad)
    n_samples: int
    residual_rms: float      #: unweighted RMS of x − Xd̂ (m, or m/s in velocity mode)
    reduced_chi2: float      #: σ̂² (ordinary: the residual variance itself)
    lag1_autocorr: float = float("nan")   #: lag-1 autocorrelation of the residuals (time order)
    #: covariance with the residuals' autocorrelation (AR(1), :func:`ar1_covariance`); the reported one
    cov_ar1: np.ndarray | None = None
    ar1_phi: float = 0.0     #: AR(1) coefficient per sample interval (restricted maximum likelihood)

    @property
    def cov_reported(self) -> np.ndarray:
        """The covariance the outputs give: ``cov_ar1`` (``cov`` when it is absent)."""
        return self.cov if self.cov_ar1 is None else self.cov_ar1

    @property
    def drift_deg_per_hr(self) -> float:
        return self.drift_rad_s / DEG_PER_HR_RAD_PER_S

    @property
    def tilt_deg(self) -> float:
        return self.tilt_rad / DEG_RAD

    @property
    def drift_sigma_deg_per_hr(self) -> float:
        return float(np.sqrt(self.cov_reported[0, 0])) / DEG_PER_HR_RAD_PER_S

    @property
    def tilt_sigma_deg(self) -> float:
        return float(np.sqrt(self.cov_reported[1, 1])) / DEG_RAD

    def icd_dict(self) -> dict:
        """The four keys of docs/format.md section 10 for this axis."""
        return {
            "drift_deg_per_hr": self.drift_deg_per_hr,
            "tilt_deg": self.tilt_deg,
            "drift_sigma_deg_per_hr": self.drift_sigma_deg_per_hr,
            "tilt_sigma_deg": self.tilt_sigma_deg,
        }


def fit_channel(t_s, obs, error_axis: str, kind: str = "position", sigma=None,
                radius_m: float = MEAN_RADIUS_M, gravity_mps2: float = MEAN_GRAVITY_MPS2) -> ChannelFit:
    """Fit drift and tilt to one channel's errors (see :func:`design_matrix`).

    Raises :class:`TiltDriftError` with fewer than 3 samples or a singular design.
    """
    x_mat = design_matrix(t_s, error_axis, kind, radius_m, gravity_mps2)
    try:
        d, cov, s2, rss = lstsq_batch(x_mat, obs, sigma)
    except TiltDriftError as exc:
        raise TiltDriftError(f"{error_axis} {kind} error: {exc}") from None
    n = x_mat.shape[0]
    order = np.argsort(np.asarray(t_s, dtype=float), kind="stable")
    r = (np.asarray(obs, dtype=float) - x_mat @ d)[order]
    cov_ar1, phi, _ = ar1_covariance(t_s, x_mat, obs, sigma)
    return ChannelFit(PARAM_AXIS[error_axis], kind, float(d[0]), float(d[1]), cov,
                      n, float(np.sqrt(rss / n)), float(s2), lag1_autocorrelation(r), cov_ar1, phi)


#: Grid of the AR(1) coefficient searched by :func:`ar1_covariance` (per sample interval).
AR1_GRID = np.concatenate([np.linspace(0.0, 0.9, 91), np.linspace(0.905, 0.995, 19)])


def _ar1_whiten(a, coef):
    """Prais-Winsten transform of the rows of ``a`` (..., n, k) for per-row coefficients (..., n)."""
    out = np.empty(np.broadcast_shapes(a.shape, coef.shape + a.shape[-1:]))
    out[..., 0, :] = a[..., 0, :]
    c = coef[..., 1:, None]
    out[..., 1:, :] = (a[..., 1:, :] - c * a[..., :-1, :]) / np.sqrt(1.0 - c * c)
    return out


def ar1_covariance(t_s, x_mat, obs, sigma=None, grid=AR1_GRID):
    """Covariance of the least-squares estimate when the errors are AR(1) in time.

    The errors of the (weighted) samples e_i are modelled as a stationary first-order
    autoregression, corr(e_i, e_j) = φ^(|t_i − t_j|/Δ), Δ the median sample interval
    (gaps are handled exactly).  φ and the variance σ² are estimated by restricted
    maximum likelihood (profile over ``grid``; the generalised least-squares fit of the
    Prais-Winsten-transformed samples at each φ), then the covariance of the ordinary
    (or weighted) estimate d̂ = A⁺b is A⁺ σ²V A⁺ᵀ (A = W^½X, b = W^½x).

    Parameters
    ----------
    t_s : array_like (n,)
        Sample times (any order).
    x_mat : ndarray (n, p)
    obs : array_like (n,)
    sigma : array_like (n,), optional
        Sample sigmas of the weighted fit.
    grid : array_like
        Candidate coefficients, each in [0, 1).

    Returns
    -------
    cov : ndarray (p, p)
    phi : float
        The most likely coefficient per median sample interval.
    s2 : float
        The variance of the (weighted) errors, likelihood-averaged.
    """
    t = np.asarray(t_s, dtype=float)
    order = np.argsort(t, kind="stable")
    t = t[order]
    sw = np.ones(t.size) if sigma is None else 1.0 / np.asarray(sigma, dtype=float)[order]
    a = np.asarray(x_mat, dtype=float)[order] * sw[:, None]
    b = np.asarray(obs, dtype=float)[order] * sw
    n, p = a.shape
    scale = np.linalg.norm(a, axis=0)
    a_n = a / scale
    dt = np.diff(t)
    spacing = float(np.median(dt)) if dt.size else 1.0
    g = np.asarray(grid, dtype=float)
    coef = np.zeros((g.size, n))
    coef[:, 1:] = g[:, None] ** (dt[None, :] / spacing)
    ab = _ar1_whiten(np.concatenate([a_n, b[:, None]], axis=1)[None], coef)
    aw, bw = ab[..., :p], ab[..., p]
    ata = np.einsum("gij,gik->gjk", aw, aw)
    beta = np.linalg.solve(ata, np.einsum("gij,gi->gj", aw, bw)[..., None])[..., 0]
    rw = bw - np.einsum("gij,gj->gi", aw, beta)
    rss = np.sum(rw * rw, axis=-1)
    logdet_v = np.sum(np.log1p(-coef[:, 1:] ** 2), axis=-1)
    reml = -0.5 * (logdet_v + np.linalg.slogdet(ata)[1] + (n - p) * np.log(np.maximum(rss, 1e-300)))
    # the covariance averaged over φ's restricted likelihood (uniform prior in φ): the
    # uncertainty of φ itself, large from an hour's samples, is part of the sigma
    wt = np.exp(reml - reml.max()) * np.gradient(g)
    wt /= wt.sum()
    s2_g = rss / (n - p)
    lag = np.abs(t[:, None] - t[None, :]) / spacing
    pinv = np.linalg.solve(a_n.T @ a_n, a_n.T)
    keep = wt > 1e-6 * wt.max()
    v = np.exp(np.log(np.maximum(g[keep], 1e-300))[:, None, None] * lag[None])    # φ^lag (φ = 0: identity)
    cov_g = (pinv @ v @ pinv.T) * s2_g[keep, None, None]
    cov_n = np.einsum("g,gij->ij", wt[keep] / wt[keep].sum(), cov_g)
    k = int(np.argmax(reml))
    return cov_n / np.outer(scale, scale), float(g[k]), float(np.sum(wt * s2_g))


def lag1_autocorrelation(r) -> float:
    """Lag-1 autocorrelation of a residual sequence, Σ r_i r_(i+1) / Σ r_i².

    Near 0 for independent samples; near 1 when the model misses a slow error or the
    samples are too close together, in which case the least-squares sigmas, which assume
    independent samples, are too small (by roughly √((1 + ρ)/(1 − ρ)) for AR(1) errors).
    """
    r = np.asarray(r, dtype=float)
    den = float(r @ r)
    if r.size < 3 or den == 0.0:
        return float("nan")
    return float(r[:-1] @ r[1:]) / den


def error_growth_knots(drift_n_rad_s, drift_e_rad_s, cov_n=0.0, cov_e=0.0,
                       radius_m: float = MEAN_RADIUS_M):
    """Navigational error growth R√(ω_N² + ω_E²) in knots, and its propagated sigma.

    Parameters
    ----------
    drift_n_rad_s, drift_e_rad_s : float or ndarray
        North and east drift rates, rad/s.
    cov_n, cov_e : float or ndarray
        Their variances, (rad/s)² (independent).

    Returns
    -------
    growth_knots, sigma_knots : float or ndarray
        First-order sigma; at zero drift the sigma is R√((σ_N² + σ_E²)/2) (the RMS
        of the gradient's directions), a conservative stand-in for the undefined
        linearisation.
    """
    wn = np.asarray(drift_n_rad_s, dtype=float)
    we = np.asarray(drift_e_rad_s, dtype=float)
    mag = np.hypot(wn, we)
    growth = radius_m * mag / KNOT_MPS
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.where(mag > 0, (wn**2 * cov_n + we**2 * cov_e) / np.where(mag > 0, mag, 1.0) ** 2,
                       0.5 * (np.asarray(cov_n) + np.asarray(cov_e)))
    sigma = radius_m * np.sqrt(var) / KNOT_MPS
    if growth.ndim == 0:
        return float(growth), float(sigma)
    return growth, sigma


def level_drift_growth_knots(drift_rad_s, cov, radius_m: float = MEAN_RADIUS_M,
                             magnitude_bias: bool = True) -> tuple[float, float]:
    """Error growth R|w| in knots of a mean level drift w = (ω_N, ω_E) with covariance ``cov``.

    The sigma is the delta method's, along the estimate: σ∥² = uᵀ C u with u = w/|w| (at
    w = 0, tr C / 2); with ``magnitude_bias`` (the physical fit's convention) plus in
    quadrature the upward bias of a magnitude from the spread across it, σ⊥²/(2|w|) with
    σ⊥² = tr C − σ∥² (E|w + e| ≈ |w| + σ⊥²/(2|w|) to second order), at most σ⊥.  On the
    simulated flights the delta method alone is the closer to calibrated for DMETOO's
    drift (docs/gtonyk.md), which is how GTONYK prints that one.  Unlike
    :func:`error_growth_knots` the drifts may be correlated (a full 2 × 2 covariance).

    Returns
    -------
    growth_knots, sigma_knots : float
    """
    w = np.asarray(drift_rad_s, float)
    c = np.asarray(cov, float)
    mag = float(np.hypot(*w))
    tr = float(np.trace(c))
    var1 = float((w / mag) @ c @ (w / mag)) if mag > 0 else 0.5 * tr
    var_perp = max(tr - var1, 0.0)
    bias = min(var_perp / (2.0 * mag), np.sqrt(var_perp)) if mag > 0 else np.sqrt(var_perp)
    if not magnitude_bias:
        bias = 0.0
    return float(radius_m * mag / KNOT_MPS), float(radius_m * np.sqrt(var1 + bias**2) / KNOT_MPS)


def error_growth_from_deg_per_hr(drift_n_deg_per_hr, drift_e_deg_per_hr, radius_m: float = MEAN_RADIUS_M):
    """Error growth in knots from drift rates in deg/hr (the report's tables)."""
    g, _ = error_growth_knots(np.asarray(drift_n_deg_per_hr) * DEG_PER_HR_RAD_PER_S,
                              np.asarray(drift_e_deg_per_hr) * DEG_PER_HR_RAD_PER_S, radius_m=radius_m)
    return g


@dataclass(frozen=True)
class TiltDriftFit:
    """Classical fit of both channels (docs/format.md section 10)."""

    kind: str
    north: ChannelFit        #: ω_N, θ_N (fitted to the east error)
    east: ChannelFit         #: ω_E, θ_E (fitted to the north error)
    error_growth_knots: float
    error_growth_sigma_knots: float
    n_samples: int
    residual_rms: float      #: RMS over both channels (m, or m/s in velocity mode)
    weighted: bool = False
    radius_m: float = MEAN_RADIUS_M
    gravity_mps2: float = MEAN_GRAVITY_MPS2

    def icd_dict(self) -> dict:
        """The content of ``tiltdrift.json`` required by docs/format.md section 10.

        In velocity mode ``residual_rms_m`` is the RMS of the model's position error
        against ``position_obs`` if given to :func:`fit_tilt_drift`, else None; the
        velocity residual is in ``residual_rms_mps``.
        """
        out = {
            "north": self.north.icd_dict(),
            "east": self.east.icd_dict(),
            "error_growth_knots": self.error_growth_knots,
            "error_growth_sigma_knots": self.error_growth_sigma_knots,
            "n_samples": self.n_samples,
        }
        # extra key (after the tape specification ones): residual correlation of the north (ω_E, θ_E)
        # and east (ω_N, θ_N) error channels, a check of the independence assumption
        out["residual_lag1_autocorr"] = {"north_error": self.east.lag1_autocorr,
                                         "east_error": self.north.lag1_autocorr}
        # the sigmas above are those of AR(1)-correlated residuals with these coefficients
        # per sample interval (ChannelFit.cov_ar1); the white-noise sigmas for comparison
        out["residual_ar1_phi"] = {"north_error": self.east.ar1_phi, "east_error": self.north.ar1_phi}
        out["white_noise_sigma"] = {
            axis: {"drift_sigma_deg_per_hr": float(np.sqrt(ch.cov[0, 0])) / DEG_PER_HR_RAD_PER_S,
                   "tilt_sigma_deg": float(np.sqrt(ch.cov[1, 1])) / DEG_RAD}
            for axis, ch in (("north", self.north), ("east", self.east))}
        if self.kind == "position":
            out["residual_rms_m"] = self.residual_rms
        else:
            out["residual_rms_m"] = self.extra.get("position_residual_rms_m")
            out["residual_rms_mps"] = self.residual_rms
        return out

    extra: dict = field(default_factory=dict)

    def model(self, t_s, kind: str | None = None):
        """Modelled (north, east) errors at ``t_s`` (position m or velocity m/s)."""
        kind = kind or self.kind
        n = model_error(t_s, self.east.drift_rad_s, self.east.tilt_rad, "north", kind,
                        self.radius_m, self.gravity_mps2)
        e = model_error(t_s, self.north.drift_rad_s, self.north.tilt_rad, "east", kind,
                        self.radius_m, self.gravity_mps2)
        return n, e


def fit_tilt_drift(t_s, err_n, err_e, kind: str = "position", sigma_n=None, sigma_e=None,
                   radius_m: float = MEAN_RADIUS_M, gravity_mps2: float = MEAN_GRAVITY_MPS2,
                   position_obs=None) -> TiltDriftFit:
    """Fit the classical tilt-drift model to sampled north and east errors.

    Parameters
    ----------
    t_s : array_like (n,)
        Sample times, s since the start of navigation.
    err_n, err_e : array_like (n,)
        North and east errors (m in position mode, m/s in velocity mode); NaN samples
        are dropped per channel.
    kind : {"position", "velocity"}
    sigma_n, sigma_e : array_like (n,), optional
        Measurement sigmas: both given -> weighted fit.
    position_obs : (t_s, dn_m, de_m), optional
        In velocity mode, position errors against which the velocity-fitted model's
        position RMS is reported (``residual_rms_m``).

    Raises
    ------
    TiltDriftError
        Fewer than 3 usable samples in a channel, or a singular design.
    """
    t = np.asarray(t_s, dtype=float)
    chans = {}
    for axis, obs, sig in (("north", err_n, sigma_n), ("east", err_e, sigma_e)):
        obs = np.asarray(obs, dtype=float)
        ok = np.isfinite(t) & np.isfinite(obs)
        if sig is not None:
            sig = np.asarray(sig, dtype=float)
            ok &= np.isfinite(sig) & (sig > 0)
            sig = sig[ok]
        chans[axis] = fit_channel(t[ok], obs[ok], axis, kind, sig, radius_m, gravity_mps2)
    fn, fe = chans["east"], chans["north"]   # parameter axes
    growth, gsig = error_growth_knots(fn.drift_rad_s, fe.drift_rad_s, fn.cov_reported[0, 0], fe.cov_reported[0, 0],
                                      radius_m)
    n_tot = fn.n_samples + fe.n_samples
    rms = float(np.sqrt((fn.residual_rms**2 * fn.n_samples + fe.residual_rms**2 * fe.n_samples) / n_tot))
    fit = TiltDriftFit(kind, fn, fe, growth, gsig, int(max(fn.n_samples, fe.n_samples)), rms,
                       weighted=sigma_n is not None, radius_m=radius_m, gravity_mps2=gravity_mps2)
    if position_obs is not None:
        tp, pn, pe = (np.asarray(a, dtype=float) for a in position_obs)
        mn, me = fit.model(tp, "position")
        r = np.concatenate([pn - mn, pe - me])
        r = r[np.isfinite(r)]
        if r.size:
            fit.extra["position_residual_rms_m"] = float(np.sqrt(np.mean(r * r)))
    return fit


def sample_times(t_s, every_s: float, t0_s: float = 0.0) -> np.ndarray:
    """Indices of the rows of ``t_s`` nearest to t0 + k·every (k ≥ 1), within every/2.

    Rows before ``t0_s`` (alignment) are never chosen; each grid instant picks at most
    one row and a row at most once.
    """
    t = np.asarray(t_s, dtype=float)
    if every_s <= 0:
        raise ValueError("every_s must be positive")
    ok = np.flatnonzero(np.isfinite(t) & (t >= t0_s))
    if ok.size == 0:
        return ok
    tt = t[ok]
    order = np.argsort(tt, kind="stable")
    ok, tt = ok[order], tt[order]
    grid = t0_s + every_s * np.arange(1, int(np.floor((tt[-1] - t0_s) / every_s + 0.5)) + 1)
    if grid.size == 0:
        return grid.astype(int)
    j = np.clip(np.searchsorted(tt, grid), 1, tt.size - 1) if tt.size > 1 else np.zeros(grid.size, int)
    if tt.size > 1:
        left = j - 1
        j = np.where(np.abs(tt[left] - grid) <= np.abs(tt[j] - grid), left, j)
    near = np.abs(tt[j] - grid) <= 0.5 * every_s
    idx = np.unique(j[near])
    return ok[idx]


# --------------------------------------------------------------------------------------
# Extended error-state model
# --------------------------------------------------------------------------------------

#: State of the extended model: position (m), velocity (m/s), tilts and azimuth (rad,
#: signs as in the classical model), level gyro drifts (rad/s), accelerometer biases (m/s²),
#: vertical gyro drift (rad/s).
STATE_NAMES = ("pn_m", "pe_m", "vn_mps", "ve_mps", "tilt_n_rad", "tilt_e_rad", "azimuth_rad",
               "drift_n_rad_s", "drift_e_rad_s", "accel_n_mps2", "accel_e_mps2", "drift_d_rad_s")
N_STATES = len(STATE_NAMES)
_I = {name: i for i, name in enumerate(STATE_NAMES)}


def error_state_matrix(lat_rad: float, radius_m: float = MEAN_RADIUS_M,
                       gravity_mps2: float = MEAN_GRAVITY_MPS2,
                       omega_ie_rad_s: float = OMEGA_IE_RAD_S) -> np.ndarray:
    """Dynamics matrix F (12x12) of the extended model at rest on the rotating Earth.

    With Ω_N = Ω cos φ, Ω_D = −Ω sin φ and the tilts θ of the classical model
    (θ = −φ of the phi-angle form):

        dp_N = v_N                          dp_E = v_E
        dv_N = −g θ_E + 2Ω_D v_E + a_N       dv_E = g θ_N − 2Ω_D v_N + a_E
        dθ_N = Ω_D θ_E − v_E/R + Ω sin φ p_N/R + ω_N
        dθ_E = −Ω_D θ_N + Ω_N θ_D + v_N/R + ω_E
        dθ_D = −Ω_N θ_E + v_E tan φ/R + Ω cos φ p_N/R + ω_D
        drifts (ω_N, ω_E, ω_D) and biases constant.

    With ``omega_ie_rad_s = 0`` it is exactly the classical model.
    """
    f = np.zeros((N_STATES, N_STATES))
    i = _I
    om_n = omega_ie_rad_s * np.cos(lat_rad)
    om_d = -omega_ie_rad_s * np.sin(lat_rad)
    r, g = radius_m, gravity_mps2
    f[i["pn_m"], i["vn_mps"]] = 1.0
    f[i["pe_m"], i["ve_mps"]] = 1.0
    f[i["vn_mps"], i["tilt_e_rad"]] = -g
    f[i["vn_mps"], i["ve_mps"]] = 2.0 * om_d
    f[i["vn_mps"], i["accel_n_mps2"]] = 1.0
    f[i["ve_mps"], i["tilt_n_rad"]] = g
    f[i["ve_mps"], i["vn_mps"]] = -2.0 * om_d
    f[i["ve_mps"], i["accel_e_mps2"]] = 1.0
    f[i["tilt_n_rad"], i["tilt_e_rad"]] = om_d
    f[i["tilt_n_rad"], i["ve_mps"]] = -1.0 / r
    f[i["tilt_n_rad"], i["pn_m"]] = -om_d / r
    f[i["tilt_n_rad"], i["drift_n_rad_s"]] = 1.0
    f[i["tilt_e_rad"], i["tilt_n_rad"]] = -om_d
    f[i["tilt_e_rad"], i["azimuth_rad"]] = om_n
    f[i["tilt_e_rad"], i["vn_mps"]] = 1.0 / r
    f[i["tilt_e_rad"], i["drift_e_rad_s"]] = 1.0
    f[i["azimuth_rad"], i["tilt_e_rad"]] = -om_n
    f[i["azimuth_rad"], i["ve_mps"]] = np.tan(lat_rad) / r
    f[i["azimuth_rad"], i["pn_m"]] = om_n / r
    f[i["azimuth_rad"], i["drift_d_rad_s"]] = 1.0
    return f


def transition_matrices(f: np.ndarray, t_s) -> np.ndarray:
    """Φ(t) = exp(F t) for every t (vectorised), shape (n, N, N)."""
    import scipy.linalg  # 0.3 s of imports, for this one call

    t = np.asarray(t_s, dtype=float)
    return scipy.linalg.expm(f[None, :, :] * t[:, None, None])


@dataclass(frozen=True)
class ExtendedPrior:
    """1-sigma priors of the extended model's initial state and constant biases."""

    position_m: float = 1.0           #: initial position error (the classical model assumes 0)
    velocity_mps: float = 0.01        #: initial velocity error (neglected in the classical model)
    tilt_rad: float = 1.0e-3          #: initial level tilts
    azimuth_rad: float = 1.0e-2       #: initial azimuth error
    drift_rad_s: float = 1.0 * DEG_PER_HR_RAD_PER_S   #: gyro drift, broad (1 deg/hr)
    accel_mps2: float = 1.0e-3        #: accelerometer bias (about 100 µg)
    vertical_drift_rad_s: float = 0.1 * DEG_PER_HR_RAD_PER_S   #: vertical gyro drift

    def sigmas(self) -> np.ndarray:
        return np.array([self.position_m, self.position_m, self.velocity_mps, self.velocity_mps,
                         self.tilt_rad, self.tilt_rad, self.azimuth_rad, self.drift_rad_s,
                         self.drift_rad_s, self.accel_mps2, self.accel_mps2, self.vertical_drift_rad_s])


@dataclass(frozen=True)
class ExtendedFit:
    """Extended-model estimate: initial state and biases with their covariance."""

    kind: str
    lat_rad: float
    x0: np.ndarray           #: (12,) estimate, order :data:`STATE_NAMES`
    cov: np.ndarray          #: (12, 12) posterior covariance
    sigma_n: float           #: measurement sigma used, north channel (m or m/s)
    sigma_e: float
    n_samples: int
    residual_rms: float
    f: np.ndarray = field(repr=False, default=None)
    radius_m: float = MEAN_RADIUS_M
    gravity_mps2: float = MEAN_GRAVITY_MPS2

    def value(self, name: str) -> float:
        return float(self.x0[_I[name]])

    def sigma(self, name: str) -> float:
        return float(np.sqrt(self.cov[_I[name], _I[name]]))

    def apparent_tilts(self):
        """Tilt combinations comparable with the classical fit, rad, with sigmas.

        Returns ((θ_N + a_E/g, σ), (θ_E − a_N/g, σ)).
        """
        g = self.gravity_mps2
        out = []
        for tilt, acc, s in (("tilt_n_rad", "accel_e_mps2", 1.0), ("tilt_e_rad", "accel_n_mps2", -1.0)):
            j = np.zeros(N_STATES)
            j[_I[tilt]] = 1.0
            j[_I[acc]] = s / g
            out.append((float(j @ self.x0), float(np.sqrt(j @ self.cov @ j))))
        return tuple(out)

    def error_growth(self):
        """(knots, sigma knots) from the extended drifts (their covariance included)."""
        wn, we = self.value("drift_n_rad_s"), self.value("drift_e_rad_s")
        c = self.cov[np.ix_([_I["drift_n_rad_s"], _I["drift_e_rad_s"]], [_I["drift_n_rad_s"], _I["drift_e_rad_s"]])]
        mag = np.hypot(wn, we)
        g = self.radius_m * mag / KNOT_MPS
        jac = np.array([wn, we]) / mag if mag > 0 else np.full(2, np.sqrt(0.5))
        return float(g), float(self.radius_m * np.sqrt(jac @ c @ jac) / KNOT_MPS)

    def model(self, t_s, kind: str | None = None):
        """Modelled (north, east) errors at ``t_s``."""
        kind = kind or self.kind
        phi = transition_matrices(self.f, t_s)
        xs = phi @ self.x0
        if kind == "position":
            return xs[:, _I["pn_m"]], xs[:, _I["pe_m"]]
        return xs[:, _I["vn_mps"]], xs[:, _I["ve_mps"]]

    def summary(self) -> dict:
        """JSON-ready summary in the report's units."""
        (tn, stn), (te, ste) = self.apparent_tilts()
        g, gs = self.error_growth()
        d = lambda n: self.value(n) / DEG_PER_HR_RAD_PER_S  # noqa: E731
        ds = lambda n: self.sigma(n) / DEG_PER_HR_RAD_PER_S  # noqa: E731
        return {
            "north": {"drift_deg_per_hr": d("drift_n_rad_s"), "drift_sigma_deg_per_hr": ds("drift_n_rad_s"),
                      "tilt_deg": self.value("tilt_n_rad") / DEG_RAD, "tilt_sigma_deg": self.sigma("tilt_n_rad") / DEG_RAD,
                      "apparent_tilt_deg": tn / DEG_RAD, "apparent_tilt_sigma_deg": stn / DEG_RAD,
                      "accel_bias_ug": self.value("accel_n_mps2") / G0_MPS2 * 1e6,
                      "accel_bias_sigma_ug": self.sigma("accel_n_mps2") / G0_MPS2 * 1e6},
            "east": {"drift_deg_per_hr": d("drift_e_rad_s"), "drift_sigma_deg_per_hr": ds("drift_e_rad_s"),
                     "tilt_deg": self.value("tilt_e_rad") / DEG_RAD, "tilt_sigma_deg": self.sigma("tilt_e_rad") / DEG_RAD,
                     "apparent_tilt_deg": te / DEG_RAD, "apparent_tilt_sigma_deg": ste / DEG_RAD,
                     "accel_bias_ug": self.value("accel_e_mps2") / G0_MPS2 * 1e6,
                     "accel_bias_sigma_ug": self.sigma("accel_e_mps2") / G0_MPS2 * 1e6},
            "vertical_drift_deg_per_hr": d("drift_d_rad_s"),
            "vertical_drift_sigma_deg_per_hr": ds("drift_d_rad_s"),
            "azimuth_deg": self.value("azimuth_rad") / DEG_RAD,
            "azimuth_sigma_deg": self.sigma("azimuth_rad") / DEG_RAD,
            "error_growth_knots": g,
            "error_growth_sigma_knots": gs,
            "latitude_deg": self.lat_rad / DEG_RAD,
            "n_samples": self.n_samples,
            "residual_rms": self.residual_rms,
            "sigma_north": self.sigma_n,
            "sigma_east": self.sigma_e,
            "note": "accelerometer bias (accel_bias_ug, on the named axis) and tilt are nearly "
                    "inseparable; their split follows the priors, apparent_tilt_deg is the "
                    "combination the data determine (comparable with the classical tilt)",
        }


def _ar1_coefficients(t_s, phi: float):
    """Time order of samples and the Prais-Winsten coefficient of each (φ per median interval)."""
    order = np.argsort(t_s, kind="stable")
    dt = np.diff(np.asarray(t_s, dtype=float)[order])
    coef = np.zeros(order.size)
    if phi > 0 and dt.size:
        coef[1:] = phi ** (dt / np.median(dt))
    return order, coef


def _map_solve(t, zn, ze, sn, se, kind, f, prior, phi_n=0.0, phi_e=0.0):
    """MAP estimate of x0 from (north, east) samples with per-sample sigmas.

    ``phi_n``, ``phi_e``: AR(1) coefficients of each channel's errors per sample interval
    (the samples are Prais-Winsten transformed, a generalised least squares); returns
    also the transformed residuals (independent under that model) for the noise level.
    """
    phi = transition_matrices(f, t)
    rows = (_I["pn_m"], _I["pe_m"]) if kind == "position" else (_I["vn_mps"], _I["ve_mps"])
    blocks, white = [], []
    for row, z, sg, ph in ((rows[0], zn, sn, phi_n), (rows[1], ze, se, phi_e)):
        ok = np.isfinite(z)
        order, coef = _ar1_coefficients(t[ok], ph)
        h = (phi[:, row, :][ok] / sg[ok, None])[order]
        blocks.append((ok, order, coef, _ar1_whiten(np.concatenate([h, (z[ok] / sg[ok])[order, None]], axis=1), coef)))
    a = np.concatenate([blk[3][:, :-1] for blk in blocks])
    b = np.concatenate([blk[3][:, -1] for blk in blocks])
    ps = prior.sigmas()
    # Normalise the states by their prior sigmas for conditioning.
    a_n = a * ps
    info = a_n.T @ a_n + np.eye(N_STATES)
    cov_n = np.linalg.inv(info)
    x_n = cov_n @ (a_n.T @ b)
    x0 = x_n * ps
    cov = cov_n * np.outer(ps, ps)
    res = []
    for (ok, order, coef, ab), row, z, sg in zip(blocks, rows, (zn, ze), (sn, se)):
        res.append(z[ok] - phi[:, row, :][ok] @ x0)
        white.append(ab[:, -1] - ab[:, :-1] @ x0)        # transformed residual / sigma
    return x0, cov, res[0], res[1], white[0], white[1]


def fit_extended(t_s, err_n, err_e, lat_rad: float, kind: str = "position", sigma_n=None, sigma_e=None,
                 prior: ExtendedPrior | None = None, radius_m: float = MEAN_RADIUS_M,
                 gravity_mps2: float = MEAN_GRAVITY_MPS2, omega_ie_rad_s: float = OMEGA_IE_RAD_S,
                 ar1: bool = True) -> ExtendedFit:
    """Fit the extended error-state model (fixed-interval smoother without process noise).

    With ``ar1`` (default) each channel's errors are an AR(1) sequence with the
    coefficient the classical fit estimates for that channel (:func:`ar1_covariance`),
    and the fit is the generalised least-squares (Prais-Winsten) MAP estimate; without
    it the samples are independent.

    Parameters
    ----------
    t_s, err_n, err_e : array_like (n,)
        Sample times (s since navigation start) and north/east errors (m, or m/s in
        velocity mode).
    lat_rad : float
        Latitude of the run (Earth-rate coupling).
    sigma_n, sigma_e : array_like, optional
        Measurement sigmas (relative weights).  The overall noise level of each
        channel is estimated from the residuals (two passes), as in the classical fit.
    prior : ExtendedPrior, optional

    Raises
    ------
    TiltDriftError
        Fewer than 3 usable samples in a channel.
    """
    prior = prior or ExtendedPrior()
    t = np.asarray(t_s, dtype=float)
    zn = np.asarray(err_n, dtype=float).copy()
    ze = np.asarray(err_e, dtype=float).copy()
    zn[~np.isfinite(t)] = np.nan
    ze[~np.isfinite(t)] = np.nan
    t = np.where(np.isfinite(t), t, 0.0)
    for name, z in (("north", zn), ("east", ze)):
        if np.count_nonzero(np.isfinite(z)) < 3:
            raise TiltDriftError(f"{name} {kind} error: too few samples: "
                                 f"{np.count_nonzero(np.isfinite(z))} (need at least 3)")
    wn = np.ones_like(t) if sigma_n is None else np.asarray(sigma_n, dtype=float)
    we = np.ones_like(t) if sigma_e is None else np.asarray(sigma_e, dtype=float)
    f = error_state_matrix(lat_rad, radius_m, gravity_mps2, omega_ie_rad_s)
    # Pass 1 with the classical fit's noise level, pass 2 with the residuals of pass 1.
    cl = fit_tilt_drift(t, zn, ze, kind, None if sigma_n is None else wn, None if sigma_e is None else we,
                        radius_m, gravity_mps2)
    scale_n = np.sqrt(cl.east.reduced_chi2)
    scale_e = np.sqrt(cl.north.reduced_chi2)
    # the residuals' autocorrelation: the classical fit's AR(1) coefficients of the same channels
    phis = (cl.east.ar1_phi, cl.north.ar1_phi) if ar1 else (0.0, 0.0)
    for _ in range(2):
        x0, cov, rn, re, wrn, wre = _map_solve(t, zn, ze, wn * scale_n, we * scale_e, kind, f, prior, *phis)
        scale_n = max(scale_n * np.sqrt(np.sum(wrn**2) / max(rn.size - 2, 1)), 1e-12)
        scale_e = max(scale_e * np.sqrt(np.sum(wre**2) / max(re.size - 2, 1)), 1e-12)
    x0, cov, rn, re, _, _ = _map_solve(t, zn, ze, wn * scale_n, we * scale_e, kind, f, prior, *phis)
    r = np.concatenate([rn, re])
    return ExtendedFit(kind, float(lat_rad), x0, cov, float(scale_n * np.median(wn)),
                       float(scale_e * np.median(we)), int(max(rn.size, re.size)),
                       float(np.sqrt(np.mean(r * r))), f, radius_m, gravity_mps2)


# --------------------------------------------------------------------------------------
# Physical model: the navigator's error equations along the flown motion
# --------------------------------------------------------------------------------------

#: States of the physical fit: the 13 of DMETOO's physical smoother (reference.smoother:
#: position and velocity errors, tilts and azimuth in the phi-angle form, body-axis gyro
#: and accelerometer biases), the gyros' in-run drift (first-order Gauss-Markov) and
#: start-up transient (exponential decay), body axes, the running means of the level
#: drift (north, east) and the reference's own error (north, east).
PHYSICAL_FIT_STATES = PHYSICAL_STATES + ("gyro_gm_x_rad_s", "gyro_gm_y_rad_s", "gyro_gm_z_rad_s",
                                         "gyro_th_x_rad_s", "gyro_th_y_rad_s", "gyro_th_z_rad_s",
                                         "mean_drift_n_rad_s", "mean_drift_e_rad_s", "ref_n_m", "ref_e_m")
_PHYS = {name: i for i, name in enumerate(PHYSICAL_FIT_STATES)}
_NP = len(PHYSICAL_STATES)
_GY = _PHYS["gyro_x_rad_s"]
_GM = _PHYS["gyro_gm_x_rad_s"]
_TH = _PHYS["gyro_th_x_rad_s"]
_MEAN = _PHYS["mean_drift_n_rad_s"]
_PHI0 = _PHYS["phi_n_rad"]
_REF = _PHYS["ref_n_m"]
#: Bounds of the reference error's correlation time, s, and sigma, m (maximum likelihood).
REF_TAU_BOUNDS_S = (10.0, 36000.0)
REF_SIGMA_BOUNDS_M = (0.01, 5000.0)
#: White part of each sample's error, m (the STATE positions' resolution and the
#: reference's sample-to-sample noise; below the AR(1) part on every flight).
WHITE_SIGMA_M = 0.5
#: Interval of the physical fit's filter events, s (the dynamics averaged over each).
EVENT_STEP_S = 20.0


def nav_track_from_state(nav) -> NavTrack:
    """The navigator's track (reference.multilat.NavTrack) from STATE's navigation rows."""
    get = lambda c: nav[c].to_numpy(float) if c in nav.columns else None  # noqa: E731
    alt = get("baro_alt_m")
    if alt is None:
        alt = get("alt_m")
    return NavTrack(nav["t_s"].to_numpy(float), nav["lat_deg"].to_numpy(float), nav["lon_deg"].to_numpy(float),
                    alt, get("vn_mps"), get("ve_mps"), get("vu_mps"), get("roll_deg"), get("pitch_deg"),
                    get("heading_deg"))


@dataclass(frozen=True)
class PhysicalPrior:
    """Priors and process noise of the physical fit: the sensor assembly's error budget.

    The numbers are those DMETOO's smoother uses (``reference.smoother.NavigatorErrorModel``,
    kept equal to navsim's defaults by a test).  Each body-axis gyro error is the sum of
    a constant residual bias (prior ``gyro_bias_deg_per_hr``), an in-run first-order
    Gauss-Markov drift (stationary σ and τ of the budget) and the start-up transient,
    an exponential decay with the budget's time constant whose amplitude at navigation
    start has the prior σ_th exp(−age/τ_th), age = the alignment's duration (power-on
    at the start of alignment); the angle random walk drives the attitude errors.  The
    accelerometer biases, a nuisance here, keep the smoother's form (prior = bias,
    drift and transient together, random walk of PSD Σ 2σ²/τ), and the velocity random
    walk drives the velocity errors.  The initial position and velocity errors are
    those of a ground alignment at rest at a surveyed point.
    """

    position_m: float = 1.0
    velocity_mps: float = 0.01
    alignment_s: float = 300.0    #: age of the start-up transient at navigation start
    navigator: NavigatorErrorModel = NavigatorErrorModel()

    def noise_and_sigmas(self):
        """(PSDs, prior sigmas, Gauss-Markov and transient time constants) of the gyro/navigator states."""
        m = self.navigator
        qc13, sig13 = model_noise(SmootherConfig(navigator=m))
        n = _MEAN
        qc = np.zeros(n)
        sig = np.zeros(n)
        qc[:_NP], sig[:_NP] = qc13, sig13
        sig[:2] = self.position_m
        sig[2:4] = self.velocity_mps
        d = DEG_PER_HR_RAD_PER_S
        qc[_GY:_GY + 3] = 0.0
        sig[_GY:_GY + 3] = m.gyro_bias_deg_per_hr * d
        sig[_GM:_GM + 3] = m.gyro_drift_deg_per_hr * d
        qc[_GM:_GM + 3] = 2.0 * (m.gyro_drift_deg_per_hr * d) ** 2 / m.gyro_drift_tau_s
        sig[_TH:_TH + 3] = m.gyro_thermal_deg_per_hr * d * np.exp(-self.alignment_s / m.gyro_thermal_tau_s)
        return qc, sig, m.gyro_drift_tau_s, m.gyro_thermal_tau_s


@dataclass(frozen=True)
class PhysicalFit:
    """Physical-model fit of one flight's position errors (:func:`fit_physical`).

    ``level_drift_rad_s`` (north, east) and ``level_cov`` are the mean level drift rates
    over the navigation time, (1/T) ∫ C_b^n(t) ε(t) dt over the rows N and E, with their
    covariance given all samples (the filter's running-mean states at the end).
    """

    level_drift_rad_s: np.ndarray
    level_cov: np.ndarray
    x0: np.ndarray               #: smoothed state at navigation start (:data:`PHYSICAL_FIT_STATES`)
    cov0: np.ndarray
    t_grid_s: np.ndarray = field(repr=False)
    d_grid_m: np.ndarray = field(repr=False)   #: smoothed navigator position error (n, 2) on the grid
    ref_tau_s: tuple = (0.0, 0.0)              #: the reference error's correlation time per channel
    ref_sigma_m: tuple = (0.0, 0.0)            #: and its sigma (maximum likelihood)
    n_samples: int = 0
    residual_rms: float = float("nan")         #: RMS of samples minus smoothed navigator error, m
    lat_rad: float = 0.0
    kind: str = "position"
    radius_m: float = MEAN_RADIUS_M

    def value(self, name: str) -> float:
        return float(self.x0[_PHYS[name]])

    def sigma(self, name: str) -> float:
        return float(np.sqrt(self.cov0[_PHYS[name], _PHYS[name]]))

    def error_growth(self):
        """(knots, sigma knots) of R |mean level drift| (:func:`level_drift_growth_knots`)."""
        return level_drift_growth_knots(self.level_drift_rad_s, self.level_cov, self.radius_m)

    def model(self, t_s, kind: str | None = None):
        """Smoothed navigator (north, east) position error at ``t_s``, m."""
        t = np.asarray(t_s, float)
        return np.interp(t, self.t_grid_s, self.d_grid_m[:, 0]), np.interp(t, self.t_grid_s, self.d_grid_m[:, 1])

    def summary(self) -> dict:
        """JSON-ready summary in the report's units."""
        w = self.level_drift_rad_s / DEG_PER_HR_RAD_PER_S
        s = np.sqrt(np.diag(self.level_cov)) / DEG_PER_HR_RAD_PER_S
        g, gs = self.error_growth()
        body = {ax: {"gyro_bias_deg_per_hr": self.value(f"gyro_{ax}_rad_s") / DEG_PER_HR_RAD_PER_S,
                     "gyro_bias_sigma_deg_per_hr": self.sigma(f"gyro_{ax}_rad_s") / DEG_PER_HR_RAD_PER_S,
                     "accel_bias_ug": self.value(f"accel_{ax}_mps2") / G0_MPS2 * 1e6,
                     "accel_bias_sigma_ug": self.sigma(f"accel_{ax}_mps2") / G0_MPS2 * 1e6} for ax in "xyz"}
        corr = float(self.level_cov[0, 1] / np.sqrt(self.level_cov[0, 0] * self.level_cov[1, 1]))
        return {
            "north": {"drift_deg_per_hr": float(w[0]), "drift_sigma_deg_per_hr": float(s[0]),
                      "tilt_deg": -self.value("phi_n_rad") / DEG_RAD, "tilt_sigma_deg": self.sigma("phi_n_rad") / DEG_RAD},
            "east": {"drift_deg_per_hr": float(w[1]), "drift_sigma_deg_per_hr": float(s[1]),
                     "tilt_deg": -self.value("phi_e_rad") / DEG_RAD, "tilt_sigma_deg": self.sigma("phi_e_rad") / DEG_RAD},
            "drift_correlation": corr,
            "azimuth_deg": self.value("psi_rad") / DEG_RAD,
            "azimuth_sigma_deg": self.sigma("psi_rad") / DEG_RAD,
            "body_at_start": body,
            "error_growth_knots": g,
            "error_growth_sigma_knots": gs,
            "latitude_deg": self.lat_rad / DEG_RAD,
            "n_samples": self.n_samples,
            "residual_rms": self.residual_rms,
            "reference_error_tau_s": {"north": float(self.ref_tau_s[0]), "east": float(self.ref_tau_s[1])},
            "reference_error_sigma_m": {"north": float(self.ref_sigma_m[0]), "east": float(self.ref_sigma_m[1])},
            "note": "drift rates: the gyro biases the navigator integrated (body axes, with their in-run drift), "
                    "turned to north and east with the recorded attitude and averaged over the navigation "
                    "time; tilts and azimuth at navigation start (tilt = -phi)",
        }


def _physical_events(nav: NavTrack, t_s, radius_m, omega_ie_rad_s, tau_gm_s, tau_th_s,
                     step_s: float = EVENT_STEP_S):
    """Event grid and the dynamics of the 17-state model over the interval ending at each event.

    The dynamics are evaluated at the midpoints of the fine grid (navigation start,
    STATE's navigation rows and the sample times) and averaged, weighted by duration,
    over the intervals of the coarse event grid (every ``step_s`` and the sample times):
    the transition over an interval is then exact for states constant over it, and the
    neglected commutator terms (a turn's specific force changing within the interval)
    are below a few centimetres for ψ of a milliradian and 20-s intervals.
    """
    tn = np.asarray(nav.t_s, float)
    t = np.asarray(t_s, float)
    fine = np.union1d(np.concatenate([[0.0], tn[tn >= 0.0]]), t)
    mid = 0.5 * (fine[1:] + fine[:-1])
    inp = navigator_inputs(nav, mid)
    n_st = len(PHYSICAL_FIT_STATES)
    ff = np.zeros((mid.size, n_st, n_st))
    ff[:, :_NP, :_NP] = physical_dynamics(inp, radius_m, omega_ie_rad_s)
    c = inp["c_bn"]
    span = max(float(fine[-1]), 1.0)
    for blk in (_GM, _TH):      # the drift and the transient turn the attitude as the bias does
        ff[:, _PHI0:_PHI0 + 3, blk:blk + 3] = -c
    # running mean of the level drift: s' = (C_b^n ε_total)_(N,E) / T, so s(T) = mean (level drift
    # = C ε with the classical sign: the phi-angle rate is -C ε and the tilt is -phi)
    for blk in (_GY, _GM, _TH):
        ff[:, _MEAN:_MEAN + 2, blk:blk + 3] = c[:, :2, :] / span
    ff[:, np.arange(_GM, _GM + 3), np.arange(_GM, _GM + 3)] = -1.0 / tau_gm_s
    ff[:, np.arange(_TH, _TH + 3), np.arange(_TH, _TH + 3)] = -1.0 / tau_th_s
    # coarse events: the first fine instant of every step, the samples, the end
    cell = np.floor(fine / step_s)
    keep = np.concatenate([[True], cell[1:] != cell[:-1]]) | np.isin(fine, t)
    keep[-1] = True
    ev = np.flatnonzero(keep)
    dt = np.diff(fine)
    fw = ff * dt[:, None, None]
    fm = np.zeros((ev.size, n_st, n_st))
    fm[1:] = np.add.reduceat(fw, ev[:-1], axis=0) / np.diff(fine[ev])[:, None, None]
    return fine[ev], fm, inp


def _physical_run(grid, fm, qc0, sig0, t_obs, zn, ze, rw_n, rw_e, tau, sigma, backward=False):
    """One filter (and smoother) pass with reference-error parameters ``tau``, ``sigma`` (per channel)."""
    nk = fm.shape[1]
    fk = fm.copy()
    qc = np.zeros(nk)
    qc[:qc0.size] = qc0
    for c in range(2):
        fk[:, _REF + c, _REF + c] = -1.0 / tau[c]
        qc[_REF + c] = 2.0 * sigma[c] ** 2 / tau[c]
    p0 = np.zeros(nk)
    p0[:sig0.size] = sig0**2
    p0[_REF:_REF + 2] = np.asarray(sigma, float) ** 2
    # events: every grid instant (prediction), and two scalar updates at each sample
    j = np.searchsorted(grid, t_obs)
    n_ev = grid.size + 2 * t_obs.size
    order = np.argsort(np.concatenate([np.arange(grid.size) * 3.0, j * 3.0 + 1.0, j * 3.0 + 2.0]), kind="stable")
    src = np.concatenate([np.arange(grid.size), j, j])[order]
    t_ev = grid[src]
    f_ev = fk[src]
    h = np.zeros((n_ev, nk))
    y = np.zeros(n_ev)
    rv = np.zeros(n_ev)
    kind = np.concatenate([np.zeros(grid.size), np.ones(t_obs.size), np.full(t_obs.size, 2.0)])[order]
    obs = np.concatenate([np.zeros(grid.size), zn, ze])[order]
    rwh = np.concatenate([np.zeros(grid.size), rw_n, rw_e])[order]
    for c, (dstate, rstate) in enumerate(((_PHYS["dn_m"], _REF), (_PHYS["de_m"], _REF + 1))):
        m = kind == c + 1
        h[m, dstate] = 1.0
        h[m, rstate] = 1.0
        y[m] = obs[m]
        rv[m] = rwh[m]
    out = smoother.kalman_rts(t_ev, f_ev, qc, h, y, rv, np.zeros(nk), np.diag(p0), 1e9, backward)
    return out, t_ev, kind


def fit_physical(nav: NavTrack, t_s, err_n, err_e, sigma_n=None, sigma_e=None,
                 prior: PhysicalPrior | None = None, radius_m: float = MEAN_RADIUS_M,
                 omega_ie_rad_s: float = OMEGA_IE_RAD_S, reference_error=None) -> PhysicalFit:
    """Fit the navigator's error equations along the flight to sampled position errors.

    A Kalman filter and Rauch-Tung-Striebel smoother over the navigation time with the
    strapdown error model of DMETOO's smoother (:func:`reference.smoother.physical_dynamics`:
    -ψ × f in every turn and acceleration, the Schuler and Earth-rate couplings,
    body-axis gyro and accelerometer biases turned with the recorded attitude), its
    process noise from the sensor error budget (:class:`PhysicalPrior`), two running-mean
    states that integrate the level drift C_b^n ε / T, and the sampled errors' own error
    (the DME reference's slowly varying error, or nothing for the true error) as a
    first-order Gauss-Markov process per channel whose correlation time and sigma are
    estimated by maximum likelihood of the innovations.  The filter's running means at
    the end are the mean level drift rates given every sample, with their covariance.

    Parameters
    ----------
    nav : the navigator's track (:func:`nav_track_from_state`), velocities and attitude.
    t_s, err_n, err_e : array_like (n,)
        Sample times (s since navigation start) and north/east position errors, m
        (NaN samples dropped).
    sigma_n, sigma_e : array_like, optional
        Per-sample sigmas of the reference (DMETOO's, ``--weighted``): the reference
        error's sigma is then their median per channel (DMETOO's calibrated sigma, not
        estimated), and only its correlation time is estimated.
    prior : PhysicalPrior, optional
    reference_error : ((tau_n_s, tau_e_s), (sigma_n_m, sigma_e_m)), optional
        Fix the reference error's parameters instead of estimating them.

    Raises
    ------
    TiltDriftError
        Fewer than 3 usable samples in a channel, or no navigation rows.
    """
    import scipy.optimize

    prior = prior or PhysicalPrior()
    qc0, sig0, tau_gm, tau_th = prior.noise_and_sigmas()
    t = np.asarray(t_s, float)
    zn = np.asarray(err_n, float)
    ze = np.asarray(err_e, float)
    ok = np.isfinite(t) & (t >= 0.0) & np.isfinite(zn) & np.isfinite(ze)
    for arr in (sigma_n, sigma_e):
        if arr is not None:
            ok &= np.isfinite(np.asarray(arr, float)) & (np.asarray(arr, float) > 0)
    if np.count_nonzero(ok) < 3:
        raise TiltDriftError(f"physical model: too few samples: {np.count_nonzero(ok)} (need at least 3)")
    tn = np.asarray(nav.t_s, float)
    if np.count_nonzero(tn >= 0.0) < 2:
        raise TiltDriftError("physical model: the navigator's track has no navigation rows")
    order = np.argsort(t[ok], kind="stable")
    t, zn, ze = t[ok][order], zn[ok][order], ze[ok][order]
    rw_n = np.full(t.size, WHITE_SIGMA_M**2)
    rw_e = np.full(t.size, WHITE_SIGMA_M**2)
    fixed_sigma = None
    if sigma_n is not None and sigma_e is not None:
        fixed_sigma = np.log([np.median(np.asarray(sigma_n, float)[ok]), np.median(np.asarray(sigma_e, float)[ok])])
    grid, fm, _ = _physical_events(nav, t, radius_m, omega_ie_rad_s, tau_gm, tau_th)
    lo = np.log([REF_TAU_BOUNDS_S[0], REF_TAU_BOUNDS_S[0], REF_SIGMA_BOUNDS_M[0], REF_SIGMA_BOUNDS_M[0]])
    hi = np.log([REF_TAU_BOUNDS_S[1], REF_TAU_BOUNDS_S[1], REF_SIGMA_BOUNDS_M[1], REF_SIGMA_BOUNDS_M[1]])

    def nll(u):
        u = np.clip(u, lo, hi)
        out, _, _ = _physical_run(grid, fm, qc0, sig0, t, zn, ze, rw_n, rw_e, np.exp(u[:2]), np.exp(u[2:]))
        return -out[4]

    if reference_error is None and fixed_sigma is not None:
        best = scipy.optimize.minimize(lambda v: nll(np.concatenate([v, fixed_sigma])), np.log([1800.0, 1800.0]),
                                       method="Nelder-Mead", options={"xatol": 0.1, "fatol": 0.05, "maxfev": 40})
        u = np.concatenate([np.clip(best.x, lo[:2], hi[:2]), fixed_sigma])
    elif reference_error is None:
        s0 = np.log(np.clip([np.std(zn), np.std(ze)], 1.0, 1000.0))
        best = scipy.optimize.minimize(nll, np.concatenate([np.log([7200.0, 7200.0]), s0 - 1.0]),
                                       method="Nelder-Mead", options={"xatol": 0.1, "fatol": 0.05, "maxfev": 80})
        u = np.clip(best.x, lo, hi)
    else:
        u = np.log(np.concatenate([np.asarray(reference_error[0], float), np.asarray(reference_error[1], float)]))
    tau, sigma = np.exp(u[:2]), np.exp(u[2:])
    (xs, ps, _, _, _), t_ev, kind = _physical_run(grid, fm, qc0, sig0, t, zn, ze, rw_n, rw_e, tau, sigma, backward=True)
    # the running means at the end are the filter's (= the smoother's) last state
    mean = xs[-1, _MEAN:_MEAN + 2]
    mean_cov = ps[-1, _MEAN:_MEAN + 2, _MEAN:_MEAN + 2]
    grid_rows = kind == 0
    d_grid = xs[grid_rows][:, [_PHYS["dn_m"], _PHYS["de_m"]]]
    res = np.concatenate([zn - np.interp(t, grid, d_grid[:, 0]), ze - np.interp(t, grid, d_grid[:, 1])])
    lat = float(np.radians(np.mean(nav.lat_deg)))
    return PhysicalFit(mean, mean_cov, xs[0], ps[0], grid, d_grid, (float(tau[0]), float(tau[1])),
                       (float(sigma[0]), float(sigma[1])), int(t.size), float(np.sqrt(np.mean(res * res))), lat,
                       radius_m=radius_m)
