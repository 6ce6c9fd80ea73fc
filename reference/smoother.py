"""Smoothed reference trajectory: forward Kalman filter + fixed-interval smoother.

The smoother is the Rauch-Tung-Striebel one in :func:`kalman_rts` (every event held) and
the modified Bryson-Frazier one, equal in exact arithmetic and without the RTS gain's
solve, in :func:`kalman_rts_lean` (bounded memory; what :func:`smooth` runs).

Model
-----
The aircraft's horizontal position is written p(t) = nav(t) - d(t): the navigator's
position (STATE, interpolated to any instant) minus a correction d = (d_n, d_e), the
navigator's own position error.  The navigator supplies the aircraft's short-term
kinematics; the DME ranges supply the absolute position.  The filter's state holds
the navigator's error and what drives it (``SmootherConfig.model``):

``"physical"`` (default): the strapdown navigator's error equations (phi-angle form,
north-east-down), with the navigator's recorded velocity and attitude as inputs:

    d'  = δv
    δv' = -φ × f + C_b^n δa - (2 ω_ie + ω_en) × δv      (horizontal rows; δv_D = 0, baro)
    φ'  = -ω_in × φ + δω_in - C_b^n ε
    ε'  = white (gyro bias wander),  δa' = white (accelerometer bias wander)

with φ = (φ_N, φ_E, ψ) the attitude error (level tilts and azimuth error), ε and δa
the gyro and accelerometer biases in body axes, f the specific force in the
navigation frame (from the recorded velocities' differences plus gravity), C_b^n from
the recorded roll, pitch and heading, ω_in = ω_ie + ω_en and δω_in the Earth-rate
and transport-rate errors of the position and velocity errors.  The term -ψ × f makes
the velocity error jump in every turn (δv ≈ ψ × Δv), the tilts give the Schuler
oscillation, the body-fixed biases turn with the aircraft.  Every noise and prior
is the sensor assembly's error budget (:class:`NavigatorErrorModel`, docs/navsim.md):
velocity random walk on δv, angle random walk on φ, the residual biases as the
priors of ε and δa.  The accelerometer biases' drift and start-up transient are a random
walk of PSD Σ 2σ²/τ (``SmootherConfig.accel_model="components"`` models them as the gyro
components below instead: tried, it changes nothing in the drift, docs/gtonyk.md).  The gyro error (``SmootherConfig.gyro_model``) is, per body axis,
``"components"`` (default): the sum of a constant residual bias ε_b (prior: the residual
bias), an in-run first-order Gauss-Markov drift ε_g (ε_g' = -ε_g/τ_d + white, stationary
σ_d) and the start-up transient ε_h (ε_h' = -ε_h/τ_h, no noise, prior σ_h exp(-age/τ_h)
at navigation start with age = the alignment's duration, power-on at the start of
alignment), which is how the sensor assembly draws it (navsim.sensors); or
``"random-walk"``, the earlier form: one random walk per axis of PSD 2σ_d²/τ_d + 2σ_h²/τ_h
from the prior of all three.  The random walk is not the budget: its transient term
lets ε wander by 0.035 deg/hr in an hour in any direction, where the transient decays
by a known law from at most σ_h; the mean level drift's sigma (below) came out 3-4 times
wider with it than with the components, wider than the true drifts' spread (docs/gtonyk.md).

The physical model's state also carries the running integral of the level drift,

    J' = (C_b^n ε)_(N,E),    J = 0 at the start of navigation, no process noise,

two states (ε = ε_b + ε_g + ε_h with the components) that feed nothing back, so every
other estimate is the same with or without them. J(T)/T over the navigation time T (from
the navigator's first to its last time, ``nav.t_s``: STATE's navigation rows) is the
mean level drift the navigator felt (:func:`level_drift`): the body-axis gyro errors
turned to north and east by the recorded attitude and averaged with equal weight in
time, with the sign of the classical tilt-drift model (docs/gtonyk.md). Derivation of
the sign: in north-east-down the velocity-error rows give δv_E' = f_D φ_N = -g φ_N and
δv_N' = -f_D φ_E = g φ_E, so the classical tilts (dv_E/dt = +g θ_N, dv_N/dt = -g θ_E)
are θ = -φ; the attitude rows give φ_(N,E)' = ... - (C_b^n ε)_(N,E), so θ_(N,E)' = ... +
(C_b^n ε)_(N,E): the classical drift ω_N, ω_E (a north drift grows an east error) is
+(C_b^n ε)_(N,E), the integrand of J. Its mean and covariance come out of the smoother's
own covariance at the last navigation instant (where smoothed and filtered estimates
coincide), cross-terms with the biases, attitude and station biases included: no second
fit of the smoothed residuals.

``"kinematic"``: the earlier model of a smooth error, per axis

    d' = w,   w' = a + white acceleration (``accel_psd_m2_s3``),
    a' = white jerk (``jerk_psd_m2_s5``),

kept for comparison (docs/dmetoo.md); ``estimate_psd`` chooses both per axis by
maximum likelihood of the innovations.  It is overconfident on simulated flights,
whose navigator error jumps at every turn.

State: the model's states and one range bias per station heard (constant over the
flight, prior sigma = the range error model's bias sigma).  Transition and process
noise over each interval are series in F dt to fourth order (exact for the kinematic
model; Van Loan's integral), F taken at the interval's midpoint.

Measurements, each at its own time: every DME range (slant range from p(t) at baro
altitude to the station antenna, plus that station's bias, with the random part of
the error model, plus the baro altitude error projected on the line of sight); and
the landmark fixes at the observer marks (STATE ``event``: the mark lies in the
second before the block; taken at mid-second with the aircraft's motion over +-0.29 s
added to the landmark's own uncertainty: surveyed benchmarks 4 arcsec, reservoirs
0.005 deg).  The range model is linearised about the previous pass's trajectory (first
pass: the epoch fixes), three passes.  Outlier gating: a range whose innovation
exceeds ``gate_sigmas`` standard deviations is not used; after each pass a range whose
smoothed residual exceeds the gate is dropped from the next.

Output at the navigator's block times (1 Hz in navigation): position, north/east
covariance, the correction d (navigator minus reference), the smoothed station
biases with their sigmas and (physical model) the navigator's azimuth error.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pymap3d

from reference import catalog, geodesy
from reference.multilat import HorizontalSigmas, NavTrack
from reference.readings import DEFAULT_ERRORS, RangeErrorModel, Readings
from tetradcore.earth import MEAN_GRAVITY_MPS2, MEAN_RADIUS_M, OMEGA_IE_RAD_S
from tetradcore.jit import LazyKernels
from tetradcore.units import ARCSEC_RAD, DEG_PER_HR_RAD_PER_S, DEG_RAD, G0_MPS2

#: The filter's numba kernels, compiled on first use (tetradcore.jit): importing this module
#: imports no numba; Python code here calls a kernel as ``_LAZY.kernel(name)``.
_LAZY = LazyKernels(globals())
njit = _LAZY.njit

#: Earth radius for converting the landmarks' angular uncertainty to metres.
_R_M = geodesy.WGS84.semimajor_axis
#: Micro-g in m/s^2.
_UG_MPS2 = 1e-6 * G0_MPS2

#: States of the physical model (before the station biases): position error d, velocity
#: error dv, attitude error (tilts, azimuth), gyro biases and accelerometer biases (body axes).
PHYSICAL_STATES = ("dn_m", "de_m", "dvn_mps", "dve_mps", "phi_n_rad", "phi_e_rad", "psi_rad",
                   "gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s", "accel_x_mps2", "accel_y_mps2", "accel_z_mps2")
#: States of the kinematic model: d_n, d_e, w_n, w_e, a_n, a_e.
KINEMATIC_STATES = ("dn_m", "de_m", "wn_mps", "we_mps", "an_mps2", "ae_mps2")
#: The gyro error's in-run drift (first-order Gauss-Markov) and start-up transient
#: (exponential decay), body axes: the smoother's ``gyro_model="components"``.
GYRO_COMPONENT_STATES = ("gyro_gm_x_rad_s", "gyro_gm_y_rad_s", "gyro_gm_z_rad_s",
                         "gyro_th_x_rad_s", "gyro_th_y_rad_s", "gyro_th_z_rad_s")
#: The accelerometer error's in-run drift and start-up transient, body axes: the smoother's
#: ``accel_model="components"``.
ACCEL_COMPONENT_STATES = ("accel_gm_x_mps2", "accel_gm_y_mps2", "accel_gm_z_mps2",
                          "accel_th_x_mps2", "accel_th_y_mps2", "accel_th_z_mps2")
#: The physical model's running integral of the level drift (rad), the last two model states.
DRIFT_INTEGRAL_STATES = ("jn_rad", "je_rad")
GYRO_MODELS = ("components", "random-walk")
#: Prior sigma of J at the first event, rad.  J starts at zero; this is only what keeps the
#: predicted covariance regular when the first events share an instant (the smoother's
#: backward gain solves with it): 1e-9 rad over an hour is 6e-8 deg/hr, below any
#: printed digit.
DRIFT_INTEGRAL_PRIOR_RAD = 1e-9
MODELS = ("physical", "kinematic")
_PHI, _GYRO, _ACC = 4, 7, 10     # first index of the attitude, gyro-bias and accelerometer-bias blocks


@dataclass(frozen=True)
class NavigatorErrorModel:
    """The navigator's sensor error budget as the physical model uses it (1 sigma).

    The defaults are the sensor assembly's error budget (docs/navsim.md, the defaults of
    ``navsim.sensors.SensorErrors``; a test keeps the two equal): residual biases after
    the header's calibration, their Gauss-Markov drift and start-up transient, and the
    white noises.  The initial attitude errors are broad priors (the alignment's are
    far smaller); the data determine them.
    """

    gyro_bias_deg_per_hr: float = 0.03          #: residual gyro bias (constant over a flight)
    gyro_drift_deg_per_hr: float = 0.004        #: Gauss-Markov drift ...
    gyro_drift_tau_s: float = 3600.0            #: ... and its correlation time
    gyro_thermal_deg_per_hr: float = 0.01       #: start-up transient ...
    gyro_thermal_tau_s: float = 600.0           #: ... and its time constant
    gyro_arw_deg_per_rthr: float = 0.004        #: angle random walk
    accel_bias_ug: float = 30.0
    accel_drift_ug: float = 10.0
    accel_drift_tau_s: float = 1800.0
    accel_thermal_ug: float = 20.0
    accel_thermal_tau_s: float = 600.0
    accel_noise_ug_per_rthz: float = 30.0       #: velocity random walk
    tilt_sigma_rad: float = 1e-3                #: prior of the initial level tilts
    azimuth_sigma_rad: float = 1e-2             #: prior of the initial azimuth error

    def gyro_prior_rad_s(self) -> float:
        """Prior sigma of a body-axis gyro bias: residual, drift and transient together."""
        return float(np.sqrt(self.gyro_bias_deg_per_hr**2 + self.gyro_drift_deg_per_hr**2
                             + self.gyro_thermal_deg_per_hr**2)) * DEG_PER_HR_RAD_PER_S

    def accel_prior_mps2(self) -> float:
        return float(np.sqrt(self.accel_bias_ug**2 + self.accel_drift_ug**2 + self.accel_thermal_ug**2)) * _UG_MPS2

    def gyro_wander_psd(self) -> float:
        """PSD of the gyro-bias random walk, (rad/s)^2/s: Σ 2σ²/τ of drift and transient."""
        return 2.0 * ((self.gyro_drift_deg_per_hr * DEG_PER_HR_RAD_PER_S) ** 2 / self.gyro_drift_tau_s
                      + (self.gyro_thermal_deg_per_hr * DEG_PER_HR_RAD_PER_S) ** 2 / self.gyro_thermal_tau_s)

    def accel_wander_psd(self) -> float:
        return 2.0 * ((self.accel_drift_ug * _UG_MPS2) ** 2 / self.accel_drift_tau_s
                      + (self.accel_thermal_ug * _UG_MPS2) ** 2 / self.accel_thermal_tau_s)

    def arw_psd(self) -> float:
        """Angle random walk as a PSD, rad^2/s."""
        return (self.gyro_arw_deg_per_rthr * DEG_RAD / 60.0) ** 2

    def vrw_psd(self) -> float:
        """Velocity random walk as a PSD, m^2/s^3."""
        return (self.accel_noise_ug_per_rthz * _UG_MPS2) ** 2


@dataclass(frozen=True)
class SmootherConfig:
    model: str = "physical"            #: navigator-error model: "physical" or "kinematic" (module docstring)
    navigator: NavigatorErrorModel = NavigatorErrorModel()   #: physical model's error budget
    #: physical model's gyro error: "components" (constant bias + Gauss-Markov drift + start-up
    #: transient, as the sensor assembly's budget has them) or "random-walk" (one random walk
    #: per axis of PSD Σ 2σ²/τ, the earlier form); module docstring
    gyro_model: str = "components"
    #: physical model's accelerometer error: "random-walk" (one random walk per axis of PSD
    #: Σ 2σ²/τ) or "components" (constant bias + Gauss-Markov drift + start-up transient)
    accel_model: str = "random-walk"
    #: age of the gyros' start-up transient at navigation start, s (power-on at the start of
    #: alignment: the alignment's duration; DMETOO takes it from STATE's first row)
    alignment_s: float = 300.0
    accel_psd_m2_s3: float = 1e-6     #: kinematic model: white acceleration driving w, per axis
    estimate_psd: bool = False          #: kinematic model: maximum-likelihood PSD per axis in the last pass
    psd_grid_m2_s3: tuple = (1e-7, 1e-6, 1e-5, 1e-4)
    jerk_grid_m2_s5: tuple = (2e-12, 2e-11, 2e-10, 2e-9, 2e-8)
    psd_sweeps: int = 1
    initial_sigma_m: float = 2000.0
    initial_sigma_mps: float = 3.0
    initial_sigma_mps2: float = 0.01
    jerk_psd_m2_s5: float = 1e-9       #: kinematic model: white jerk driving a, per axis
    gate_sigmas: float = 5.0
    passes: int = 3
    benchmark_sigma_m: float = 4.0 * ARCSEC_RAD * _R_M     #: report: +-4 arcsec 1 sigma
    reservoir_sigma_m: float = np.radians(0.005) * _R_M   #: catalog: about 0.005 deg
    mark_time_sigma_s: float = 1.0 / np.sqrt(12.0)        #: mark somewhere in the second before the block
    window_s: float = 4.0                                 #: for n_ranges in the output
    errors: RangeErrorModel = DEFAULT_ERRORS


@dataclass
class LandmarkFix:
    t_s: float
    number: int
    dn_m: float      #: navigator minus landmark, north
    de_m: float
    sigma_m: float


@dataclass
class SmoothResult(HorizontalSigmas):
    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    dn_m: np.ndarray                 #: navigator minus reference, north
    de_m: np.ndarray
    cov_ne_m2: np.ndarray            #: (n, 2, 2)
    n_ranges: np.ndarray
    station: np.ndarray              #: catalog indices of the stations with a bias state
    bias_m: np.ndarray
    bias_sigma_m: np.ndarray
    reading_used: np.ndarray         #: per reading
    reading_gated: np.ndarray        #: per reading: rejected by the outlier gate
    landmarks: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    #: physical model: smoothed azimuth error of the navigator (rad) and its sigma, at t_s
    azimuth_rad: np.ndarray | None = None
    azimuth_sigma_rad: np.ndarray | None = None
    #: physical model: smoothed gyro error in body axes (n, 3), rad/s (with ``gyro_model="components"``
    #: the sum of bias, drift and transient), and its covariance (n, 3, 3)
    gyro_bias_rad_s: np.ndarray | None = None
    gyro_bias_cov: np.ndarray | None = None
    #: physical model: the mean level drift over the navigation time (north, east), rad/s,
    #: J(T)/T, its covariance (2, 2) and the span (first, last navigator time), s
    level_drift_rad_s: np.ndarray | None = None
    level_drift_cov: np.ndarray | None = None
    level_drift_span_s: tuple | None = None


def landmark_fixes(nav: NavTrack, event_t_s, event_num, config: SmootherConfig | None = None) -> list[LandmarkFix]:
    """Navigator-minus-landmark fixes at the observer marks (blocks with EVENT != 0)."""
    cfg = config or SmootherConfig()
    out = []
    for tb, num in zip(np.asarray(event_t_s, float), np.asarray(event_num, int)):
        t = tb - 0.5
        if num <= 0 or t < nav.t_s[0] or t > nav.t_s[-1]:
            continue
        try:
            lm = catalog.landmark(int(num))
        except KeyError:
            continue
        lat, lon, _ = nav.at(t)
        dn, de = geodesy.ne_offset_m(lat, lon, lm.lat_deg, lm.lon_deg)
        sig = cfg.benchmark_sigma_m if lm.surveyed else cfg.reservoir_sigma_m
        sig = float(np.hypot(sig, nav.speed_at(t) * cfg.mark_time_sigma_s))
        out.append(LandmarkFix(float(t), int(num), float(dn), float(de), sig))
    return out


# ------------------------------------------------------------------------ model matrices

def body_to_ned(roll_rad, pitch_rad, heading_rad) -> np.ndarray:
    """Direction cosines C_b^n (..., 3, 3) from roll, pitch and true heading (z-y-x Euler)."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    ch, sh = np.cos(heading_rad), np.sin(heading_rad)
    return np.stack([np.stack([cp * ch, -cr * sh + sr * sp * ch, sr * sh + cr * sp * ch], -1),
                     np.stack([cp * sh, cr * ch + sr * sp * sh, -sr * ch + cr * sp * sh], -1),
                     np.stack([-sp, sr * cp, cr * cp], -1)], -2)


def navigator_inputs(nav: NavTrack, t_s) -> dict:
    """What the physical model needs from the navigator at times ``t_s``.

    Returns a dict of arrays: ``lat_rad``, ``vn_mps``, ``ve_mps``, ``f_ned_mps2`` (n, 3),
    the specific force in the navigation frame (the recorded velocities' time
    derivative minus gravity; Coriolis and transport terms, below 1e-2 m/s^2, left out),
    and ``c_bn`` (n, 3, 3) from the recorded attitude.  Without recorded velocities
    the aircraft is taken at rest; without attitude, level and heading north.
    """
    t = np.asarray(t_s, float)
    lat, _, _ = nav.at(t)
    zero = np.zeros(t.size)
    f = np.zeros((t.size, 3))
    f[:, 2] = -MEAN_GRAVITY_MPS2
    vn = ve = zero
    if nav.vn_mps is not None and nav.ve_mps is not None and nav.t_s.size > 1:
        vn = np.interp(t, nav.t_s, nav.vn_mps)
        ve = np.interp(t, nav.t_s, nav.ve_mps)
        comps = [nav.vn_mps, nav.ve_mps] + ([nav.vu_mps] if nav.vu_mps is not None else [])
        for i, v in enumerate(comps):
            acc = np.gradient(np.asarray(v, float), nav.t_s)
            f[:, i] = np.interp(t, nav.t_s, acc) if i < 2 else -np.interp(t, nav.t_s, acc) - MEAN_GRAVITY_MPS2
    if nav.heading_deg is not None:
        roll = np.interp(t, nav.t_s, np.radians(nav.roll_deg)) if nav.roll_deg is not None else zero
        pitch = np.interp(t, nav.t_s, np.radians(nav.pitch_deg)) if nav.pitch_deg is not None else zero
        heading = np.interp(t, nav.t_s, np.unwrap(np.radians(nav.heading_deg)))
        c = body_to_ned(roll, pitch, heading)
    else:
        c = np.broadcast_to(np.eye(3), (t.size, 3, 3)).copy()
    return {"lat_rad": np.radians(lat), "vn_mps": vn, "ve_mps": ve, "f_ned_mps2": f, "c_bn": c}


def physical_dynamics(inputs: dict, radius_m: float = MEAN_RADIUS_M, omega_ie_rad_s: float = OMEGA_IE_RAD_S):
    """Dynamics matrices F (n, 13, 13) of the physical model (:data:`PHYSICAL_STATES`).

    ``inputs``: :func:`navigator_inputs` at the instants F is wanted.  Phi-angle error
    equations in north-east-down (module docstring); the vertical velocity error is
    held at zero (baro-damped vertical channel).
    """
    lat = inputs["lat_rad"]
    vn, ve = inputs["vn_mps"], inputs["ve_mps"]
    f = inputs["f_ned_mps2"]
    c = inputs["c_bn"]
    n = lat.size
    r = radius_m
    sl, cl, tl = np.sin(lat), np.cos(lat), np.tan(lat)
    w_n = omega_ie_rad_s * cl + ve / r          # ω_in, north-east-down
    w_e = -vn / r
    w_d = -omega_ie_rad_s * sl - ve * tl / r
    wc_d = -2.0 * omega_ie_rad_s * sl - ve * tl / r   # (2 ω_ie + ω_en), down component
    fm = np.zeros((n, 13, 13))
    fm[:, 0, 2] = 1.0
    fm[:, 1, 3] = 1.0
    # δv' = -φ × f + C δa - (2ω_ie + ω_en) × δv (δv_D = 0)
    fm[:, 2, 5] = -f[:, 2]
    fm[:, 2, 6] = f[:, 1]
    fm[:, 3, 4] = f[:, 2]
    fm[:, 3, 6] = -f[:, 0]
    fm[:, 2, 3] = wc_d
    fm[:, 3, 2] = -wc_d
    fm[:, 2, _ACC:_ACC + 3] = c[:, 0, :]
    fm[:, 3, _ACC:_ACC + 3] = c[:, 1, :]
    # φ' = -ω_in × φ + δω_in - C ε
    p = _PHI
    fm[:, p, p + 1] = w_d
    fm[:, p, p + 2] = -w_e
    fm[:, p + 1, p] = -w_d
    fm[:, p + 1, p + 2] = w_n
    fm[:, p + 2, p] = w_e
    fm[:, p + 2, p + 1] = -w_n
    fm[:, p, 3] = 1.0 / r
    fm[:, p + 1, 2] = -1.0 / r
    fm[:, p + 2, 3] = -tl / r
    fm[:, p, 0] = -omega_ie_rad_s * sl / r
    fm[:, p + 2, 0] = -omega_ie_rad_s * cl / r
    fm[:, p:p + 3, _GYRO:_GYRO + 3] = -c
    return fm


def physical_states(cfg: SmootherConfig) -> tuple:
    """Names of the physical model block's states for ``cfg.gyro_model`` (module docstring)."""
    if cfg.gyro_model not in GYRO_MODELS:
        raise ValueError(f"unknown gyro model {cfg.gyro_model!r} (known: {', '.join(GYRO_MODELS)})")
    if cfg.accel_model not in GYRO_MODELS:
        raise ValueError(f"unknown accelerometer model {cfg.accel_model!r} (known: {', '.join(GYRO_MODELS)})")
    extra = GYRO_COMPONENT_STATES if cfg.gyro_model == "components" else ()
    extra += ACCEL_COMPONENT_STATES if cfg.accel_model == "components" else ()
    return PHYSICAL_STATES + extra + DRIFT_INTEGRAL_STATES


def _gyro_blocks(names) -> list[int]:
    """First indices of the gyro-error blocks (bias, and drift and transient if present)."""
    return [_GYRO] + [names.index(f"gyro_{k}_x_rad_s") for k in ("gm", "th") if f"gyro_{k}_x_rad_s" in names]


def physical_block(inputs: dict, cfg: SmootherConfig, radius_m: float = MEAN_RADIUS_M,
                   omega_ie_rad_s: float = OMEGA_IE_RAD_S) -> np.ndarray:
    """Dynamics F (n, nk, nk) of the smoother's physical model block (:func:`physical_states`).

    :func:`physical_dynamics` (13 states, ε = the gyro-bias states), then, with
    ``gyro_model="components"``, the drift ε_g and transient ε_h: they turn the attitude
    as ε_b does (φ' gets -C_b^n on their columns) and decay with -1/τ_d, -1/τ_h; and J:
    J' = (C_b^n (ε_b + ε_g + ε_h))_(N,E), the first two rows of C_b^n on every gyro block
    (the negative of what the tilts take, module docstring).  Nothing depends on J.
    """
    names = physical_states(cfg)
    nk = len(names)
    c = inputs["c_bn"]
    fm = np.zeros((c.shape[0], nk, nk))
    fm[:, :13, :13] = physical_dynamics(inputs, radius_m, omega_ie_rad_s)
    m = cfg.navigator
    if cfg.gyro_model == "components":
        for key, tau in (("gm", m.gyro_drift_tau_s), ("th", m.gyro_thermal_tau_s)):
            blk = names.index(f"gyro_{key}_x_rad_s")
            fm[:, _PHI:_PHI + 3, blk:blk + 3] = -c
            fm[:, np.arange(blk, blk + 3), np.arange(blk, blk + 3)] = -1.0 / tau
    if cfg.accel_model == "components":     # they enter the velocity error as δa does
        for key, tau in (("gm", m.accel_drift_tau_s), ("th", m.accel_thermal_tau_s)):
            blk = names.index(f"accel_{key}_x_mps2")
            fm[:, 2:4, blk:blk + 3] = c[:, :2, :]
            fm[:, np.arange(blk, blk + 3), np.arange(blk, blk + 3)] = -1.0 / tau
    j = nk - 2
    for blk in _gyro_blocks(names):
        fm[:, j:j + 2, blk:blk + 3] = c[:, :2, :]
    return fm


def physical_block_nonzeros(nav: NavTrack, t_s, cfg: SmootherConfig, chunk: int | None = None):
    """:func:`physical_block` at ``t_s`` as its non-zeros (:func:`dynamics_nonzeros`), built
    ``chunk`` instants at a time: memory a sixth of the dense F's, and no (n, nk, nk) array.

    The pattern (rows, columns) is F's structure, read from F at generic inputs (random
    latitude, velocities, specific force and attitude: no entry cancels); each chunk's F
    is :func:`physical_block` of :func:`navigator_inputs` at those instants, the same
    numbers as for all instants at once (every input is taken instant by instant).

    Returns
    -------
    rc : (nz, 2) int, rows and columns in row-major order.
    vals : (t_s.size, nz) the entries at every instant.
    """
    t = np.asarray(t_s, float)
    rng = np.random.default_rng(0)
    probe = {"lat_rad": rng.uniform(0.2, 1.2, 1), "vn_mps": rng.normal(size=1), "ve_mps": rng.normal(size=1),
             "f_ned_mps2": rng.normal(size=(1, 3)), "c_bn": body_to_ned(*rng.uniform(0.1, 1.0, (3, 1)))}
    rc, _ = _LAZY.kernel("dynamics_nonzeros")(physical_block(probe, cfg))
    vals = np.empty((t.size, rc.shape[0]))
    step = max(int(chunk or F_CHUNK), 1)
    for a in range(0, t.size, step):
        fk = physical_block(navigator_inputs(nav, t[a:a + step]), cfg)
        vals[a:a + step] = fk[:, rc[:, 0], rc[:, 1]]
        if np.count_nonzero(fk) != np.count_nonzero(vals[a:a + step]):      # a structural entry missed
            raise RuntimeError("physical_block_nonzeros: F has a non-zero outside its structure")
    return rc, vals


def physical_block_noise(cfg: SmootherConfig) -> tuple[np.ndarray, np.ndarray]:
    """(process-noise PSDs, prior sigmas) of the physical model block's states.

    :func:`model_noise`'s 13, then (components) the constant bias's prior is the residual
    bias alone and it has no noise; the drift has its stationary σ_d and PSD 2σ_d²/τ_d; the
    transient its amplitude at navigation start σ_h exp(-alignment/τ_h), no noise; J
    starts at zero (:data:`DRIFT_INTEGRAL_PRIOR_RAD`), no noise.
    """
    names = physical_states(cfg)
    qc13, sig13 = model_noise(replace(cfg, model="physical"))
    qc = np.zeros(len(names))
    sig = np.zeros(len(names))
    qc[:13], sig[:13] = qc13, sig13
    m = cfg.navigator
    if cfg.gyro_model == "components":
        d = DEG_PER_HR_RAD_PER_S
        qc[_GYRO:_GYRO + 3] = 0.0
        sig[_GYRO:_GYRO + 3] = m.gyro_bias_deg_per_hr * d
        g, h = names.index("gyro_gm_x_rad_s"), names.index("gyro_th_x_rad_s")
        sig[g:g + 3] = m.gyro_drift_deg_per_hr * d
        qc[g:g + 3] = 2.0 * (m.gyro_drift_deg_per_hr * d) ** 2 / m.gyro_drift_tau_s
        sig[h:h + 3] = m.gyro_thermal_deg_per_hr * d * np.exp(-cfg.alignment_s / m.gyro_thermal_tau_s)
    if cfg.accel_model == "components":
        g, h = names.index("accel_gm_x_mps2"), names.index("accel_th_x_mps2")
        qc[_ACC:_ACC + 3] = 0.0
        sig[_ACC:_ACC + 3] = m.accel_bias_ug * _UG_MPS2
        sig[g:g + 3] = m.accel_drift_ug * _UG_MPS2
        qc[g:g + 3] = 2.0 * (m.accel_drift_ug * _UG_MPS2) ** 2 / m.accel_drift_tau_s
        sig[h:h + 3] = m.accel_thermal_ug * _UG_MPS2 * np.exp(-cfg.alignment_s / m.accel_thermal_tau_s)
    sig[-2:] = DRIFT_INTEGRAL_PRIOR_RAD
    return qc, sig


def level_drift(t_first_s: float, t_last_s: float, j_rad, j_cov):
    """Mean level drift J(T)/T over [t_first, t_last] and its covariance, from J and cov(J).

    Parameters
    ----------
    t_first_s, t_last_s : the span J integrated over (the navigator's first and last time).
    j_rad : (2,) smoothed J (north, east) at t_last, rad.
    j_cov : (2, 2) its covariance, rad².

    Returns
    -------
    drift_rad_s : (2,) ndarray
    cov : (2, 2) ndarray, (rad/s)²
    """
    span = float(t_last_s) - float(t_first_s)
    if not span > 0:
        raise ValueError(f"level drift over an empty span [{t_first_s}, {t_last_s}] s")
    return np.asarray(j_rad, float) / span, np.asarray(j_cov, float) / span**2


def kinematic_dynamics(n: int) -> np.ndarray:
    """Dynamics matrices F (n, 6, 6) of the kinematic model (:data:`KINEMATIC_STATES`)."""
    fm = np.zeros((n, 6, 6))
    for i in range(2):
        fm[:, i, i + 2] = 1.0
        fm[:, i + 2, i + 4] = 1.0
    return fm


def model_noise(cfg: SmootherConfig) -> tuple[np.ndarray, np.ndarray]:
    """(process-noise PSDs per model state, prior sigmas per model state) of ``cfg.model``."""
    if cfg.model == "kinematic":
        qc = np.array([0.0, 0.0, cfg.accel_psd_m2_s3, cfg.accel_psd_m2_s3, cfg.jerk_psd_m2_s5, cfg.jerk_psd_m2_s5])
        sig = np.array([cfg.initial_sigma_m] * 2 + [cfg.initial_sigma_mps] * 2 + [cfg.initial_sigma_mps2] * 2)
        return qc, sig
    if cfg.model != "physical":
        raise ValueError(f"unknown smoother model {cfg.model!r} (known: {', '.join(MODELS)})")
    m = cfg.navigator
    qc = np.array([0.0, 0.0, m.vrw_psd(), m.vrw_psd()] + [m.arw_psd()] * 3 + [m.gyro_wander_psd()] * 3
                  + [m.accel_wander_psd()] * 3)
    sig = np.array([cfg.initial_sigma_m] * 2 + [cfg.initial_sigma_mps] * 2 + [m.tilt_sigma_rad] * 2
                   + [m.azimuth_sigma_rad] + [m.gyro_prior_rad_s()] * 3 + [m.accel_prior_mps2()] * 3)
    return qc, sig


# ------------------------------------------------------------------------ filter kernel

@njit(cache=True)
def dynamics_nonzeros(fk):
    """F (n_ev, nk, nk) as its structural non-zeros: ``rc`` (nz, 2) int, the (row, column)
    of every entry non-zero at some event, in row-major order, and ``vals`` (n_ev, nz).

    The form :func:`kalman_rts_lean` takes the dynamics in (a sixth of the dense array's
    memory for the physical block) and :func:`_discretise_nz` works on.
    """
    n_ev, nk = fk.shape[0], fk.shape[1]
    rc = np.empty((nk * nk, 2), np.int64)
    nz = 0
    for i in range(nk):
        for k in range(nk):
            for e in range(n_ev):
                if fk[e, i, k] != 0.0:
                    rc[nz, 0] = i
                    rc[nz, 1] = k
                    nz += 1
                    break
    vals = np.empty((n_ev, nz))
    for e in range(n_ev):
        for j in range(nz):
            vals[e, j] = fk[e, rc[j, 0], rc[j, 1]]
    return rc[:nz].copy(), vals


@njit(cache=True)
def _discretise(fk, qc, dt):
    """Transition Φ and process noise Q of the model block over dt, F (nk, nk) constant:
    :func:`_discretise_nz` on F's non-zeros."""
    rc, vals = dynamics_nonzeros(fk.reshape((1,) + fk.shape))
    return _discretise_nz(rc, vals[0], qc, dt)


@njit(cache=True)
def _discretise_nz(rc, fv, qc, dt):
    """Transition Φ and process noise Q of the model block over dt, F constant, given as
    its non-zeros (``rc`` rows and columns in row-major order, ``fv`` values; nk = qc.size):
    :func:`_discretise_spans` with the spans of :func:`series_spans`."""
    tspan, mspan = series_spans(rc, qc)
    return _discretise_spans(rc, fv, qc, dt, tspan, mspan)


@njit(cache=True)
def series_spans(rc, qc):
    """Where the rows of :func:`_discretise_spans`'s series can be non-zero, from F's pattern
    ``rc`` and the noises ``qc`` (which are zero).

    Returns
    -------
    tspan : int (nk, 2): the rows [lo, hi) of column k of F + F² + F³ (the terms the series
        multiplies by F again) that can be non-zero; empty for a state that drives nothing
        (J, the physical block's last two states).
    mspan : int (nk, 2): the columns [lo, hi) of row k of M_1 .. M_3 (Van Loan's terms) that
        can be non-zero; empty for a state without noise that no noise reaches (the constant
        gyro bias, the transient).
    """
    nk = qc.size
    f = np.zeros((nk, nk), np.bool_)
    for e in range(rc.shape[0]):
        f[rc[e, 0], rc[e, 1]] = True
    pw = f.copy()
    acc = f.copy()
    mj = np.zeros((nk, nk), np.bool_)
    for i in range(nk):
        mj[i, i] = qc[i] != 0.0
    macc = np.zeros((nk, nk), np.bool_)
    for j in range(3):
        nxt = np.zeros((nk, nk), np.bool_)
        fmj = np.zeros((nk, nk), np.bool_)
        for i in range(nk):
            for k in range(nk):
                if f[i, k]:
                    for c in range(nk):
                        if pw[k, c]:
                            nxt[i, c] = True
                        if mj[k, c]:
                            fmj[i, c] = True
        if j < 2:
            pw = nxt
            acc |= pw
        mj = fmj | fmj.T
        macc |= mj
    tspan = np.zeros((nk, 2), np.int64)
    mspan = np.zeros((nk, 2), np.int64)
    for k in range(nk):
        for span, pat, by_col in ((tspan, acc, True), (mspan, macc, False)):
            lo, hi = nk, 0
            for i in range(nk):
                if (pat[i, k] if by_col else pat[k, i]):
                    lo = min(lo, i)
                    hi = i + 1
            span[k, 0] = lo if hi else 0
            span[k, 1] = hi
    return tspan, mspan


@njit(cache=True)
def _discretise_spans(rc, fv, qc, dt, tspan, mspan):
    """Transition Φ and process noise Q of the model block over dt, F constant, given as
    its non-zeros (``rc`` rows and columns in row-major order, ``fv`` values; nk = qc.size).

    Series to fourth order in F dt: Φ = Σ (F dt)^j / j!, and Van Loan's integral
    Q = ∫ e^{Fs} diag(qc) e^{Fᵀs} ds = Σ M_j dt^(j+1)/(j+1)!, M_0 = diag(qc),
    M_j = F M_(j-1) + M_(j-1) Fᵀ (exact for the nilpotent kinematic model).

    F is sparse (the physical block has about 80 non-zeros of 441): both products run over
    its non-zero entries only, term_j = term_(j-1) (F dt) / j column by column and F M_(j-1)
    row by row, about a sixth of the dense products' work.  The sums are the dense ones
    less their zero terms, in the order of k (:func:`_discretise_dense`, the dense series,
    agrees to rounding: a test).  A listed entry that is zero adds exact zeros.  The
    products run only over the rows that can be non-zero (``tspan``, ``mspan``,
    :func:`series_spans`): what they leave out are exact zeros, so the figures are those of
    the full products bit for bit (a test), at about half the work.
    """
    nk = qc.size
    nz = rc.shape[0]
    phit = np.eye(nk)                # Φᵀ and termᵀ: the column products become contiguous rows
    termt = np.zeros((nk, nk))
    nxt = np.empty((nk, nk))
    mj = np.zeros((nk, nk))
    fm = np.zeros((nk, nk))
    q = np.zeros((nk, nk))
    # the first terms from F directly (term_0 = I, M_0 = diag(qc): each sum has one term)
    for e in range(nz):
        k, c = rc[e, 0], rc[e, 1]
        termt[c, k] = fv[e] * dt
        fm[k, c] = fv[e] * qc[c]
    for i in range(nk):
        phit[i, i] += termt[i, i]
        q[i, i] = qc[i] * dt
        for c in range(i + 1, nk):
            phit[c, i] += termt[c, i]
            phit[i, c] += termt[i, c]
    fac = dt * dt / 2.0
    _van_loan_term(fm, mj, q, fac)
    for j in range(2, 5):
        nxt[:] = 0.0                 # (term (F dt))ᵀ: row c gathers termᵀ[k, :] F[k, c] dt
        for e in range(nz):
            k, c = rc[e, 0], rc[e, 1]
            v = fv[e] * dt
            for i in range(tspan[k, 0], tspan[k, 1]):
                nxt[c, i] += termt[k, i] * v
        for c in range(nk):
            for i in range(nk):
                termt[c, i] = nxt[c, i] / j
                phit[c, i] += termt[c, i]
        fm[:] = 0.0                  # M_j = F M + M Fᵀ = F M + (F M)ᵀ, M symmetric: one triangle
        for e in range(nz):
            i, k = rc[e, 0], rc[e, 1]
            v = fv[e]
            for c in range(mspan[k, 0], mspan[k, 1]):
                fm[i, c] += v * mj[k, c]
        fac = fac * dt / (j + 1)
        _van_loan_term(fm, mj, q, fac)
    return np.ascontiguousarray(phit.T), q


@njit(cache=True)
def _van_loan_term(fm, mj, q, fac):
    """One term of :func:`_discretise_nz`'s Van Loan series, in place: M_j = F M_(j-1) +
    (F M_(j-1))ᵀ from ``fm`` = F M_(j-1) (symmetric, both triangles written to ``mj``), and
    Q += M_j ``fac`` (``fac`` = dt^(j+1)/(j+1)!), Q kept symmetric."""
    nk = fm.shape[0]
    for i in range(nk):
        for c in range(i, nk):
            v = fm[i, c] + fm[c, i]
            mj[i, c] = v
            mj[c, i] = v
            q[i, c] += v * fac
            q[c, i] = q[i, c]


def _discretise_dense(fk, qc, dt):
    """The series of :func:`_discretise` with dense products, plain numpy: its reference."""
    nk = fk.shape[0]
    phi = np.eye(nk)
    term = np.eye(nk)
    mj = np.diag(qc)
    q = mj * dt
    fac = dt
    for j in range(1, 5):
        term = term @ (fk * dt) / j
        phi = phi + term
        fm = fk @ mj
        mj = fm + fm.T
        fac = fac * dt / (j + 1)
        q = q + mj * fac
    return phi, q


@njit(cache=True)
def transition_pattern(rc, nk):
    """The structural non-zeros of the transition Φ of :func:`_discretise_nz`, from F's.

    Φ = Σ_(j≤4) (F dt)^j / j! has the pattern of I + F + F² + F³ + F⁴ (boolean products
    of F's pattern ``rc``): an entry outside it is a sum of products each with a
    structural zero, an exact zero at every dt, so the products of :func:`_predict` and
    :func:`_bf_step` leave it out and are exact.  The physical block's Φ has 159 such
    entries of 441 (its bias rows are diagonal: constants and decays).

    Returns
    -------
    prow, pcol, ppos : int (nk + 1), (nnz), (nnz): Φ by rows (CSR): row i's columns,
        ascending, are ``pcol[prow[i]:prow[i + 1]]``; Φ's values are kept in this order
        (:func:`transition_values`), so ``ppos`` is 0, 1, ... (the form :func:`_congruence`
        takes a matrix's rows in).
    tptr, trow, tpos : int (nk + 1), (nnz), (nnz): the same entries by columns (Φᵀ by
        rows): column j's rows ``trow[tptr[j]:tptr[j + 1]]``, ascending, and their
        positions in the row-ordered values.
    """
    f = np.zeros((nk, nk), np.bool_)
    for e in range(rc.shape[0]):
        f[rc[e, 0], rc[e, 1]] = True
    reach = np.zeros((nk, nk), np.bool_)
    for i in range(nk):
        reach[i, i] = True
    for _ in range(4):                      # reach ← reach ∨ reach·F: the pattern of Σ_(j≤4) F^j
        nxt = reach.copy()
        for i in range(nk):
            for k in range(nk):
                if reach[i, k]:
                    for c in range(nk):
                        if f[k, c]:
                            nxt[i, c] = True
        reach = nxt
    nnz = 0
    for i in range(nk):
        for c in range(nk):
            if reach[i, c]:
                nnz += 1
    prow = np.zeros(nk + 1, np.int64)
    pcol = np.empty(nnz, np.int64)
    where = np.full((nk, nk), -1, np.int64)
    e = 0
    for i in range(nk):
        for c in range(nk):
            if reach[i, c]:
                pcol[e] = c
                where[i, c] = e
                e += 1
        prow[i + 1] = e
    tptr = np.zeros(nk + 1, np.int64)
    trow = np.empty(nnz, np.int64)
    tpos = np.empty(nnz, np.int64)
    e = 0
    for c in range(nk):
        for i in range(nk):
            if reach[i, c]:
                trow[e] = i
                tpos[e] = where[i, c]
                e += 1
        tptr[c + 1] = e
    return prow, pcol, np.arange(nnz), tptr, trow, tpos


@njit(cache=True)
def transition_values(phi, prow, pcol, out):
    """Φ (nk, nk) dense → its values on the pattern of :func:`transition_pattern`, into ``out``."""
    for i in range(prow.size - 1):
        for e in range(prow[i], prow[i + 1]):
            out[e] = phi[i, pcol[e]]


@njit(cache=True)
def _congruence(mat, vec, ptr, idx, pos, vals, qm, work):
    """In place: vec₁ ← A vec₁ and M ← G M Gᵀ (+ Q on the model block) with G = blockdiag(A, I),
    M symmetric (n × n), A (nk × nk) sparse, given by rows: row i's columns ``idx[ptr[i]:ptr[i + 1]]``
    and values ``vals[pos[...]]``.  The prediction (A = Φ, ``qm`` = Q: x₁ ← Φ x₁, P ← F P Fᵀ + Q
    with F = blockdiag(Φ, I), the station biases constant) and the Bryson-Frazier smoother's
    step back through it (A = Φᵀ, no Q: λ ← Fᵀ λ, Λ ← Fᵀ Λ F) are both this.

    With W = A [M₁₁ M₁₂] (nk × n, the model rows of G M): M₁₂ ← W₂ (M₂₁ its transpose, M₂₂
    unchanged), and M₁₁ ← W₁ Aᵀ = (A W₁ᵀ)ᵀ.  Both products are taken as sums of A's
    entries times rows (of M, then of W₁ᵀ), contiguous and vectorisable: about 7,600
    multiplications for the physical block with six stations, against 21,000 for the dense
    products.  M₁₁ is written from one triangle, mirrored (exactly symmetric).

    Parameters
    ----------
    qm : (nk, nk) added to M₁₁, or (0, 0) for none.
    work : scratch arrays (W (nk, n), W₁ᵀ (nk, nk), A W₁ᵀ (nk, nk), the new vec₁ (nk,)),
        :func:`_work_arrays`.
    """
    nk = ptr.size - 1
    n = vec.size
    w, wt, z, xt = work
    for i in range(nk):
        s = 0.0
        wi = w[i]
        wi[:] = 0.0
        for e in range(ptr[i], ptr[i + 1]):
            k = idx[e]
            v = vals[pos[e]]
            s += v * vec[k]
            mk = mat[k]
            for c in range(n):
                wi[c] += v * mk[c]
        xt[i] = s
    for i in range(nk):
        vec[i] = xt[i]
        for k in range(nk):
            wt[k, i] = w[i, k]
    for j in range(nk):                 # z = A W₁ᵀ, row j: Σ A[j, k] (W₁ᵀ)[k, :]; z[j, i] = (W₁ Aᵀ)[i, j]
        zj = z[j]
        zj[:] = 0.0
        for e in range(ptr[j], ptr[j + 1]):
            v = vals[pos[e]]
            wk = wt[idx[e]]
            for c in range(nk):
                zj[c] += v * wk[c]
    add_q = qm.shape[0] > 0
    for j in range(nk):
        for i in range(j + 1):
            v = z[j, i]
            if add_q:
                v = v + qm[i, j]
            mat[i, j] = v
            mat[j, i] = v
    for i in range(nk):
        for c in range(nk, n):
            v = w[i, c]
            mat[i, c] = v
            mat[c, i] = v


@njit(cache=True)
def _work_arrays(nk, n):
    """The scratch arrays of :func:`_congruence`, :func:`_predict` and :func:`_bf_step`."""
    return np.empty((nk, n)), np.empty((nk, nk)), np.empty((nk, nk)), np.empty(nk)


@njit(cache=True)
def _predict(x, p, phv, pat, qm, work):
    """Prediction in place, using the structure F = blockdiag(Φ, I) (the station biases
    are constant) and Φ's pattern ``pat`` (:func:`transition_pattern`; values ``phv``):
    x₁ ← Φ x₁, P ← F P Fᵀ + Q (:func:`_congruence`, with its ``work`` array)."""
    _congruence(p, x, pat[0], pat[1], pat[2], phv, qm, work)


@njit(cache=True)
def _h_nonzeros(h, idx):
    """The indices of ``h``'s non-zeros, into ``idx``; returns their number (a range has 3)."""
    nh = 0
    for c in range(h.size):
        if h[c] != 0.0:
            idx[nh] = c
            nh += 1
    return nh


@njit(cache=True)
def _sym_times_sparse(p, h, hidx, out):
    """``out`` = P h for a symmetric P and an h with few non-zeros: Σ h_c P[c, :] over the
    non-zeros, found into ``hidx``; returns (their number, hᵀ P h)."""
    nh = _h_nonzeros(h, hidx)
    out[:] = 0.0
    for e in range(nh):
        c = hidx[e]
        hc = h[c]
        pc = p[c]
        for r in range(out.size):
            out[r] += hc * pc[r]
    hph = 0.0
    for e in range(nh):
        hph += h[hidx[e]] * out[hidx[e]]
    return nh, hph


@njit(cache=True)
def _sym_quadratic(a, v, out):
    """``out`` = A v for a symmetric A (Σ v_j A[j, :], row by row); returns vᵀ A v."""
    out[:] = 0.0
    for j in range(v.size):
        vj = v[j]
        aj = a[j]
        for i in range(out.size):
            out[i] += vj * aj[i]
    vav = 0.0
    for i in range(v.size):
        vav += v[i] * out[i]
    return vav


#: What :func:`_filter_events` keeps of every event: nothing, what the RTS smoother needs
#: (transition, predicted and filtered (x, P)), or what the Bryson-Frazier smoother needs
#: (transition, filtered (x, P), gain and innovation terms).
STORE_NONE, STORE_RTS, STORE_BF = 0, 1, 2
#: Where :func:`_filter_events` takes every event's transition and process noise from: the
#: series (:func:`_discretise_nz`), the series with Q kept (``qs[k - a]``, Φ goes to ``phs``
#: with any store), or what an earlier call kept there (the same events, the same F and qc).
TRANS_SERIES, TRANS_KEEP, TRANS_REUSE = 0, 1, 2


@njit(cache=True)
def _filter_events(t, rc, fv, qc, hrow, y, rvar, gate, a, b, x, p, t_prev, loglik, gated, innov,
                   pat, trans, phs, qs, store, xp, pp, xf, pf, kg, nus):
    """Forward filter with gating over the events ``a .. b-1``, from (x, p) at ``t_prev``.

    The dynamics: ``rc``, ``fv`` as :func:`dynamics_nonzeros` returns them; ``pat``
    Φ's pattern (:func:`transition_pattern`).  ``trans`` (:data:`TRANS_SERIES`, ...):
    where the transition and process noise come from; with ``TRANS_KEEP`` row ``k - a`` of
    ``qs`` gets Q, with ``TRANS_REUSE`` Φ and Q are read from ``phs`` and ``qs``.

    ``x`` and ``p`` are updated in place; the flags and normalised innovations of the
    events are written to ``gated[k]`` and ``innov[k]``.  ``store`` (:data:`STORE_RTS`,
    :data:`STORE_BF`) writes row ``k - a`` of: the transition's values ``phs`` (on Φ's
    pattern), the filtered ``xf``, ``pf`` and either the predicted ``xp``, ``pp`` (RTS) or,
    at the measurements used, the gain ``kg`` = P h / s and ``nus`` = (ν / s, 1 / s)
    (Bryson-Frazier; 0 at the other events).  Arrays a mode does not write may be empty.  Returns (t of
    the last event, ``loglik`` plus the log-likelihood of the innovations used), the running
    sum carried on unchanged, so that a pass cut into pieces adds in the same order as one
    pass.

    The scalar update P ← P − (P h)(P h)ᵀ / s is the Joseph form (I − k h) P (I − k h)ᵀ
    + r k kᵀ with the optimal gain k = P h / s, expanded (the two are equal term by term),
    in O(n²) and exactly symmetric.  h is sparse (a range: the two line-of-sight
    components and its station's bias), so P h, hᵀ x and hᵀ P h run over its non-zeros.
    """
    prow, pcol = pat[0], pat[1]
    n = x.size
    nk = qc.size
    tspan, mspan = series_spans(rc, qc)
    work = _work_arrays(nk, n)
    ph = np.empty(n)
    hidx = np.empty(n, np.int64)
    phn = np.empty(pcol.size)
    for k in range(a, b):
        if trans == TRANS_REUSE:
            phv = phs[k - a]
            qm = qs[k - a]
        else:
            phv = phn
            phi, qm = _discretise_spans(rc, fv[k], qc, t[k] - t_prev, tspan, mspan)
            transition_values(phi, prow, pcol, phv)
            if trans == TRANS_KEEP:
                qs[k - a] = qm
            if store != STORE_NONE or trans == TRANS_KEEP:
                phs[k - a] = phv
        _predict(x, p, phv, pat, qm, work)
        t_prev = t[k]
        if store == STORE_RTS:
            xp[k - a] = x
            pp[k - a] = p
        if store == STORE_BF:
            kg[k - a] = 0.0
            nus[k - a] = 0.0
        if rvar[k] > 0.0:
            h = hrow[k]
            nh, hph = _sym_times_sparse(p, h, hidx, ph)      # P h, hᵀ P h
            hx = 0.0
            for e in range(nh):
                hx += h[hidx[e]] * x[hidx[e]]
            s = hph + rvar[k]
            nu = y[k] - hx
            innov[k] = nu / np.sqrt(s)
            if nu * nu > gate * gate * s:
                gated[k] = True
            else:
                gated[k] = False
                loglik -= 0.5 * (nu * nu / s + np.log(s))
                g = nu / s
                for r in range(n):
                    x[r] += ph[r] * g
                for r in range(n):       # (ph_r ph_c) / s = (ph_c ph_r) / s: P stays exactly symmetric
                    pr = p[r]
                    phr = ph[r]
                    for c in range(n):
                        pr[c] -= phr * ph[c] / s
                if store == STORE_BF:
                    for r in range(n):
                        kg[k - a, r] = ph[r] / s
                    nus[k - a, 0] = nu / s
                    nus[k - a, 1] = 1.0 / s
        if store != STORE_NONE:
            xf[k - a] = x
            pf[k - a] = p
    return t_prev, loglik


@njit(cache=True)
def _bf_step(lam, lmat, phv, pat, h, kgain, nu_s, inv_s, work):
    """One step back of the modified Bryson-Frazier smoother, in place: the adjoint
    (λ, Λ) of an event's filtered estimate to that of the previous event's.

    The smoothed estimate of event k is x_s = x_f − P_f λ_k, P_s = P_f − P_f Λ_k P_f
    (x_f, P_f filtered; λ = 0, Λ = 0 at the last event).  Back through event k's scalar
    update (gain K = P_p h / s, innovation ν; skipped, ``inv_s = 0``, where none was used),
    with A = I − K hᵀ:

        λ ← Aᵀ λ − h ν / s = λ − h (Kᵀ λ + ν / s),
        Λ ← Aᵀ Λ A + h hᵀ / s = Λ − h uᵀ − u hᵀ + (Kᵀ u + 1 / s) h hᵀ,   u = Λ K,

    which changes only the rows and columns of h's non-zeros (three for a range), then back
    through its prediction F = blockdiag(Φ, I) (the station biases are constant): λ ← Fᵀ λ,
    Λ ← Fᵀ Λ F, that is Λ₁₁ ← Φᵀ Λ₁₁ Φ, Λ₁₂ ← Φᵀ Λ₁₂ (Λ₂₁ its transpose), Λ₂₂ unchanged
    (:func:`_congruence` with A = Φᵀ, Φ's values ``phv`` on its pattern ``pat``,
    :func:`transition_pattern`; ``work`` its scratch arrays, :func:`_work_arrays`).  No inverse
    of the predicted covariance (the RTS gain's solve), and no n × n product but the model
    block's.  Equal to the RTS smoother (:func:`_rts_step`) in exact arithmetic (Bierman,
    Factorization Methods, 1977); :func:`bf_step_reference` is this step in plain numpy with
    the dense Φ.
    """
    n = lam.size
    if inv_s > 0.0:
        u = work[0][0]                   # u = Λ K (Λ symmetric); work is free until the prediction
        c = _sym_quadratic(lmat, kgain, u)
        kl = 0.0
        for i in range(n):
            kl += kgain[i] * lam[i]
        c += inv_s
        kl += nu_s
        for i in range(n):
            lam[i] -= h[i] * kl
        # Λ[i, j] += c h_i h_j − (h_i u_j + u_i h_j), symmetric in (i, j) as written: only the rows
        # and columns of h's non-zeros change; each such pair once, both halves written
        for i in range(n):
            hi = h[i]
            if hi == 0.0:
                continue
            ui = u[i]
            for j in range(n):
                hj = h[j]
                if hj != 0.0 and j < i:
                    continue             # done as row j
                v = lmat[i, j] + (c * (hi * hj) - (hi * u[j] + ui * hj))
                lmat[i, j] = v
                lmat[j, i] = v
    _congruence(lmat, lam, pat[3], pat[4], pat[5], phv, np.empty((0, 0)), work)


def bf_step_reference(lam, lmat, phi, h, kgain, nu_s, inv_s):
    """:func:`_bf_step` in plain numpy with the full transition (its reference): returns
    the new (λ, Λ)."""
    n, nk = lam.size, phi.shape[0]
    f = np.eye(n)
    f[:nk, :nk] = phi
    if inv_s > 0.0:
        a = np.eye(n) - np.outer(kgain, h)
        lam = a.T @ lam - h * nu_s
        lmat = a.T @ lmat @ a + np.outer(h, h) * inv_s
    return f.T @ lam, f.T @ lmat @ f


@njit(cache=True)
def _rts_step(xf, pf, phi1, xp1, pp1, xs1, ps1, fpf):
    """One step back of the Rauch-Tung-Striebel smoother: the smoothed (x, P) of an event
    from its filtered (xf, pf), the next event's transition Φ (model block), predicted
    (xp1, pp1) and smoothed (xs1, ps1).

    Gain C = P_f Fᵀ P_p⁻¹ with F = blockdiag(Φ, I) (the station biases are constant):
    Cᵀ = P_p⁻¹ F P_f solved, not inverted (P symmetric); x_s = x_f + C (x_s1 − x_p1),
    P_s = P_f + C (P_s1 − P_p1) Cᵀ.  ``fpf``: an (n, n) work array.
    """
    nk = phi1.shape[0]
    fpf[:nk] = phi1 @ np.ascontiguousarray(pf[:nk])   # F P_f
    fpf[nk:] = pf[nk:]
    ct = np.linalg.solve(pp1, fpf)
    c = ct.T
    return xf + c @ (xs1 - xp1), pf + c @ (ps1 - pp1) @ ct


@njit(cache=True)
def kalman_rts(t, fk, qc, hrow, y, rvar, x0, p0, gate, backward=True):
    """Forward filter with gating, then (if ``backward``) RTS smoother, over time-ordered events.

    ``fk[k]``: the model block's dynamics matrix over the interval ending at event k;
    ``qc``: its white-noise PSDs (the station biases, after the model block, are
    constant).  Events with ``rvar <= 0`` are output instants (prediction only).
    Returns smoothed states (n_ev, n), covariances (n_ev, n, n), the gated flags, the
    normalised innovations and the log-likelihood of the innovations of the ranges used
    (without ``backward``: the filtered states and covariances).

    Every event's (x, P), filtered and predicted, is held: memory O(n_ev n²).  For long
    flights :func:`kalman_rts_lean` gives the same figures in O(K n²).
    """
    n_ev = t.size
    n = x0.size
    nk = fk.shape[1]
    rc, fv = dynamics_nonzeros(fk)
    pat = transition_pattern(rc, nk)
    prow, pcol = pat[0], pat[1]
    xf = np.empty((n_ev, n))
    pf = np.empty((n_ev, n, n))
    xp = np.empty((n_ev, n))
    pp = np.empty((n_ev, n, n))
    phs = np.empty((n_ev, pcol.size))
    gated = np.zeros(n_ev, np.bool_)
    innov = np.zeros(n_ev)
    x = x0.copy()
    p = p0.copy()
    t0 = t[0] if n_ev else 0.0
    _, loglik = _filter_events(t, rc, fv, qc, hrow, y, rvar, gate, 0, n_ev, x, p, t0, 0.0, gated, innov,
                               pat, TRANS_SERIES, phs, np.empty((0, nk, nk)), STORE_RTS, xp, pp, xf, pf,
                               np.empty((0, n)), np.empty((0, 2)))
    if not backward:
        return xf, pf, gated, innov, loglik
    xs = np.empty((n_ev, n))
    ps = np.empty((n_ev, n, n))
    xs[n_ev - 1] = xf[n_ev - 1]
    ps[n_ev - 1] = pf[n_ev - 1]
    fpf = np.empty((n, n))
    phi1 = np.empty((nk, nk))
    for k in range(n_ev - 2, -1, -1):
        phi1[:] = 0.0
        for i in range(nk):
            for e in range(prow[i], prow[i + 1]):
                phi1[i, pcol[e]] = phs[k + 1, e]
        xk, pk = _rts_step(xf[k], pf[k], phi1, xp[k + 1], pp[k + 1], xs[k + 1], ps[k + 1], fpf)
        xs[k] = xk
        ps[k] = pk
    return xs, ps, gated, innov, loglik


#: Most events per segment of :func:`kalman_rts_lean` (its memory: about K (nnz_Φ + n² + 3 n)
#: doubles, 80 MB with the default model and 6 stations, and K nk² more, 36 MB, where the
#: transitions are kept across passes (:func:`smooth`, a flight of one segment); a one-hour
#: flight's 9,000 events in one segment, filtered once).
RTS_SEGMENT = 10240
#: Instants per chunk of :func:`physical_block_nonzeros` (the dense F of a chunk is built at once).
F_CHUNK = 4096


@njit(cache=True)
def lean_segment_length(n_ev, segment):
    """The events per segment :func:`kalman_rts_lean` uses: ``n_ev`` cut into equal segments
    (within one event) of at most ``segment``."""
    kk = max(segment, 1)
    n_seg = (n_ev + kk - 1) // kk
    if n_seg:
        kk = (n_ev + n_seg - 1) // n_seg      # equal segments: the last, not filtered forward, as long as the others
    return kk, n_seg


@njit(cache=True)
def kalman_rts_lean(t, rc, fv, qc, hrow, y, rvar, x0, p0, gate, keep, cov_states, segment=RTS_SEGMENT, kept=None,
                    reuse=False):
    """:func:`kalman_rts`'s filter and smoother in memory bounded by the segment length
    (:func:`_lean_smoother`, which see).  ``kept``: None (every transition computed where it
    is needed, nothing kept), or the arrays ``(pat, phs, qs)`` that hold them, filled by this
    call or, with ``reuse``, by an earlier one on the same events (:func:`_transitions`)."""
    if kept is None:
        nk = qc.size
        pat = transition_pattern(rc, nk)
        kk, _ = lean_segment_length(t.size, segment)
        phs = np.empty((kk, pat[1].size))
        qs = np.empty((0, nk, nk))
        return _lean_smoother(t, rc, fv, qc, hrow, y, rvar, x0, p0, gate, keep, cov_states, segment, pat, phs, qs,
                              False)
    return _lean_smoother(t, rc, fv, qc, hrow, y, rvar, x0, p0, gate, keep, cov_states, segment, kept[0], kept[1],
                          kept[2], reuse)


@njit(cache=True)
def _lean_smoother(t, rc, fv, qc, hrow, y, rvar, x0, p0, gate, keep, cov_states, segment, pat, phs, qs, reuse):
    """:func:`kalman_rts`'s filter and smoother in memory bounded by the segment length.

    Checkpointed smoother: the forward pass keeps only (x, P) at the start of every
    ``segment`` events; the backward pass takes the segments last to first, runs the
    filter over each again from its checkpoint (the same operations on the same
    numbers, so the same filtered figures bit for bit), holding that segment's
    transitions, filtered (x, P), gains and innovations, and smooths it with the
    modified Bryson-Frazier recursion (:func:`_bf_step`), carrying the adjoint (λ, Λ)
    across the segment boundary.  The smoothed estimates are the RTS smoother's
    (:func:`kalman_rts`; equal to rounding, a test compares) without its gain's solve
    against the predicted covariance; the smoothed covariance is formed only where it is
    returned (on ``cov_states`` at the kept events, hᵀ P_s h at the measurements, all of
    it at the first event).  Memory O(K n²) plus what is returned; the price is a second
    forward pass, but for the last segment, whose checkpoint is all the backward pass
    needs (its log-likelihood is added there, in the same order).  The segments are of
    equal length (within one event, :func:`lean_segment_length`), at most K.

    Parameters
    ----------
    t, qc, hrow, y, rvar, x0, p0, gate : as :func:`kalman_rts`.
    rc, fv : the dynamics F as its non-zeros (:func:`dynamics_nonzeros` of kalman_rts's ``fk``):
        (nz, 2) rows and columns, (n_ev, nz) values, a sixth of the dense F's memory.
    keep : bool (n_ev,): the events whose smoothed covariance is wanted ...
    cov_states : int (m,): ... on these states (rows and columns).
    segment : most events per segment (K).
    pat : Φ's pattern, :func:`transition_pattern` of ``rc``.
    phs : (K', nnz) the segment's transitions on that pattern (K' = the segment length,
        :func:`lean_segment_length`), written here.
    qs : (K', nk, nk) or empty: the process noises, written here when the flight is one
        segment (then ``phs`` and ``qs`` hold every event's transition and noise) ...
    reuse : ... or, with ``reuse``, read from them: kept by an earlier call on the same
        events with the same ``fv`` and ``qc`` (:func:`smooth`'s later passes), which
        then skips the series (:func:`_discretise_nz`), the same numbers.

    Returns
    -------
    xs : (n_ev, n) smoothed states.
    hph : (n_ev,) hᵀ P_s h, the smoothed variance of h x at each measurement event
        (``rvar > 0``; 0 elsewhere): a measurement's smoothed residual variance less r.
    pk : (number of kept events, m, m) the smoothed covariance on ``cov_states`` at the
        kept events, in event order.
    p_first : (n, n) the smoothed covariance at the first event.
    gated, innov, loglik : as :func:`kalman_rts`.
    """
    n_ev = t.size
    n = x0.size
    nk = qc.size
    kk, n_seg = lean_segment_length(n_ev, segment)
    trans = TRANS_SERIES
    if n_seg == 1 and qs.shape[0] >= kk:
        trans = TRANS_REUSE if reuse else TRANS_KEEP
    cx = np.empty((n_seg, n))
    cp = np.empty((n_seg, n, n))
    ctp = np.empty(n_seg)
    gated = np.zeros(n_ev, np.bool_)
    innov = np.zeros(n_ev)
    x = x0.copy()
    p = p0.copy()
    t_prev = t[0] if n_ev else 0.0
    loglik = 0.0
    no2 = np.empty((0, n))
    no3 = np.empty((0, n, n))
    nonu = np.empty((0, 2))
    for s in range(n_seg):
        a = s * kk
        cx[s] = x
        cp[s] = p
        ctp[s] = t_prev
        if s == n_seg - 1:
            break
        t_prev, loglik = _filter_events(t, rc, fv, qc, hrow, y, rvar, gate, a, min(a + kk, n_ev), x, p, t_prev, loglik,
                                        gated, innov, pat, TRANS_SERIES, phs, qs, STORE_NONE, no2, no3, no2, no3,
                                        no2, nonu)
    # backward, a segment at a time
    m = cov_states.size
    slot = np.cumsum(keep) - 1
    n_keep = int(slot[-1] + 1) if n_ev else 0
    xs = np.empty((n_ev, n))
    hph = np.zeros(n_ev)
    pk = np.empty((n_keep, m, m))
    p_first = np.empty((n, n))
    xf = np.empty((kk, n))
    pf = np.empty((kk, n, n))
    kg = np.empty((kk, n))
    nus = np.empty((kk, 2))
    lam = np.zeros(n)                # the adjoint of the filtered estimate, zero at the last event
    lmat = np.zeros((n, n))
    rl = np.empty((m, n))
    cols = np.empty((n, m))
    rlr = np.empty((m, m))
    g = np.empty(n)
    lg = np.empty(n)
    hidx = np.empty(n, np.int64)
    work = _work_arrays(nk, n)
    for s in range(n_seg - 1, -1, -1):
        a = s * kk
        b = min(a + kk, n_ev)
        x = cx[s].copy()
        p = cp[s].copy()
        _, ll = _filter_events(t, rc, fv, qc, hrow, y, rvar, gate, a, b, x, p, ctp[s], loglik, gated, innov,
                               pat, trans, phs, qs, STORE_BF, no2, no3, xf, pf, kg, nus)
        if s == n_seg - 1:
            loglik = ll
        # P_f is exactly symmetric: its products with vectors are taken as sums of its rows
        for k in range(b - 1, a - 1, -1):
            i = k - a
            pfi = pf[i]
            xk = xs[k]
            xk[:] = xf[i]                    # x_s = x_f − P_f λ
            for c in range(n):
                lc = lam[c]
                pc = pfi[c]
                for r in range(n):
                    xk[r] -= lc * pc[r]
            if rvar[k] > 0.0:                # hᵀ P_s h = hᵀ g − gᵀ Λ g, g = P_f h (h sparse)
                h = hrow[k]
                _, hg = _sym_times_sparse(pfi, h, hidx, g)
                hph[k] = hg - _sym_quadratic(lmat, g, lg)
            if keep[k]:                      # P_s on cov_states: P_f − R Λ Rᵀ, R = P_f's rows
                for r in range(m):           # R Λ, row by row: Σ_j R[r, j] Λ[j, :]
                    rr = rl[r]
                    rr[:] = 0.0
                    pr = pfi[cov_states[r]]
                    for j in range(n):
                        v = pr[j]
                        lj = lmat[j]
                        for c in range(n):
                            rr[c] += v * lj[c]
                for j in range(n):           # Rᵀ, by rows
                    pj = pfi[j]
                    for c in range(m):
                        cols[j, c] = pj[cov_states[c]]
                for r in range(m):           # (R Λ) Rᵀ, row by row: Σ_j (R Λ)[r, j] Rᵀ[j, :]
                    zr = rlr[r]
                    zr[:] = 0.0
                    rr = rl[r]
                    for j in range(n):
                        v = rr[j]
                        cj = cols[j]
                        for c in range(m):
                            zr[c] += v * cj[c]
                sl = slot[k]
                for r in range(m):           # one triangle, mirrored
                    pr = pfi[cov_states[r]]
                    for c in range(r, m):
                        v = pr[cov_states[c]] - rlr[r, c]
                        pk[sl, r, c] = v
                        pk[sl, c, r] = v
            if k == 0:
                p_first[:] = pfi - pfi @ (lmat @ pfi)
            _bf_step(lam, lmat, phs[i], pat, hrow[k], kg[i], nus[i, 0], nus[i, 1], work)
    return xs, hph, pk, p_first, gated, innov, loglik


def kalman_step_reference(x, p, dt, fk, qc, h, y, r):
    """One prediction + scalar update in plain numpy (the reference for :func:`kalman_rts`).

    The transition and process noise of the model block come from the matrix
    exponential (Van Loan's method), not from the kernel's series.
    """
    import scipy.linalg

    n = x.size
    nk = fk.shape[0]
    a = np.zeros((2 * nk, 2 * nk))
    a[:nk, :nk] = -fk * dt
    a[:nk, nk:] = np.diag(qc) * dt
    a[nk:, nk:] = fk.T * dt
    b = scipy.linalg.expm(a)
    phi = b[nk:, nk:].T
    f = np.eye(n)
    f[:nk, :nk] = phi
    qm = np.zeros((n, n))
    qm[:nk, :nk] = phi @ b[:nk, nk:]
    x = f @ x
    p = f @ p @ f.T + qm
    s = h @ p @ h + r
    k = p @ h / s
    x = x + k * (y - h @ x)
    p = (np.eye(n) - np.outer(k, h)) @ p
    return x, p


def _ml_psd(args, qc, cfg):
    """Kinematic model: maximum-likelihood process noise per axis on grids (jerk, then acceleration)."""
    qc = qc.copy()
    t, fk = args[0], args[1]
    rest = args[2:]
    for _sweep in range(cfg.psd_sweeps):
        for slot, grid in ((4, cfg.jerk_grid_m2_s5), (5, cfg.jerk_grid_m2_s5), (2, cfg.psd_grid_m2_s3),
                           (3, cfg.psd_grid_m2_s3)):
            best, best_ll = qc[slot], -np.inf
            for cand in grid:
                qq = qc.copy()
                qq[slot] = cand
                ll = _LAZY.kernel("kalman_rts")(t, fk, qq, *rest, cfg.gate_sigmas, False)[4]
                if ll > best_ll:
                    best, best_ll = cand, ll
            qc[slot] = best
    return qc


def _linearise(nav: NavTrack, rd: Readings, st_ecef, col, dn_lin, de_lin, err: RangeErrorModel):
    """Range model of each reading about p_lin = nav - d_lin: (y, H[:, :2], R)."""
    lat, lon, h = nav.at(rd.t_s)
    dlat, dlon = geodesy.offset_deg(lat, h, dn_lin, de_lin)
    plat, plon = lat - dlat, lon - dlon
    p = geodesy.to_ecef(plat, plon, h)
    d = p - st_ecef[col]
    rho = np.sqrt(np.sum(d * d, axis=-1))
    los = d / rho[:, None]
    u_e, u_n, u_u = pymap3d.ecef2enuv(los[:, 0], los[:, 1], los[:, 2], plat, plon)
    # r = rho_lin - u . (d - d_lin) + b  =>  y = r - rho_lin - u . d_lin = -u . d + b
    y = rd.range_m - rho - (u_n * dn_lin + u_e * de_lin)
    r = err.noise_sigma_m**2 + err.resolution_m**2 / 12.0 + (u_u * err.baro_sigma_m) ** 2
    return y, np.stack([-u_n, -u_e], axis=-1), r


def _transitions(kept, t_ev, rc, fv, qc):
    """The arrays :func:`kalman_rts_lean` keeps the transitions in, and whether they already
    hold this pass's.

    ``kept``: the previous pass's ``(pat, phs, qs, t_ev, fv, qc)`` (or None).  The transitions
    and noises are kept whole (Φ on its pattern and Q, every event: 4.8 kB per event with the
    physical block, 44 MB for a one-hour flight) when the flight is one segment
    (:data:`RTS_SEGMENT`), and reused when the events, F and the noise PSDs are the previous
    pass's: the passes differ in the linearisation, which changes neither, unless a range is
    dropped (the smoothed-residual gate) or the PSDs are re-estimated.  Longer flights compute
    them in every segment as before (memory bounded by the segment).

    Returns ((pat, phs, qs, t_ev, fv, qc), reuse).
    """
    n_ev, nk = t_ev.size, qc.size
    if kept is not None and kept[3].shape[0] == n_ev and np.array_equal(kept[3], t_ev) \
            and np.array_equal(kept[4], fv) and np.array_equal(kept[5], qc):
        return kept, True
    pat = _LAZY.kernel("transition_pattern")(rc, nk)
    kk, n_seg = _LAZY.kernel("lean_segment_length")(n_ev, RTS_SEGMENT)
    qs = np.empty((kk if n_seg == 1 else 0, nk, nk))
    return (pat, np.empty((kk, pat[1].size)), qs, t_ev, fv, qc.copy()), False


def smooth(nav: NavTrack, readings: Readings, landmarks: list[LandmarkFix], lin_t_s, lin_dn_m, lin_de_m,
           exclude=None, config: SmootherConfig | None = None) -> SmoothResult:
    """The smoothed reference at the navigator's times (see the module docstring).

    ``lin_*``: a first guess of navigator-minus-reference (the epoch fixes), used to
    linearise the first pass; ``exclude``: readings not to use (epoch false locks).
    """
    cfg = config or SmootherConfig()
    err = cfg.errors
    t_out = nav.t_s
    n_read = len(readings)
    excl = np.zeros(n_read, bool) if exclude is None else np.asarray(exclude, bool).copy()
    in_span = (readings.t_s >= t_out[0]) & (readings.t_s <= t_out[-1])
    st_idx = np.unique(readings.station[in_span & ~excl]) if n_read else np.zeros(0, np.int64)
    m = st_idx.size
    physical = cfg.model == "physical"
    qc, prior_sigma = physical_block_noise(cfg) if physical else model_noise(cfg)
    nk = qc.size
    n = nk + m
    stations = catalog.stations()
    st_ecef = geodesy.to_ecef([stations[i].lat_deg for i in st_idx], [stations[i].lon_deg for i in st_idx],
                              [stations[i].alt_m for i in st_idx]).reshape(-1, 3)
    col = np.searchsorted(st_idx, readings.station) if m else np.zeros(n_read, np.int64)
    col = np.minimum(col, max(m - 1, 0))
    ok_lin = np.isfinite(lin_dn_m) & np.isfinite(lin_de_m)
    if ok_lin.any():
        dn_lin = np.interp(t_out, np.asarray(lin_t_s)[ok_lin], np.asarray(lin_dn_m)[ok_lin])
        de_lin = np.interp(t_out, np.asarray(lin_t_s)[ok_lin], np.asarray(lin_de_m)[ok_lin])
    else:
        dn_lin = np.zeros(t_out.size)
        de_lin = np.zeros(t_out.size)
    gated_total = np.zeros(n_read, bool)
    use = in_span & ~excl & np.isin(readings.station, st_idx)
    lm_t = np.array([f.t_s for f in landmarks], float)
    # the smoothed covariance kept at the output instants: d (north, east), and (physical) ψ, every
    # gyro-error block and the drift integral J
    cov_extra = []
    if cfg.model == "physical":
        names = physical_states(cfg)
        cov_extra = ([PHYSICAL_STATES.index("psi_rad")] + [b + i for b in _gyro_blocks(names) for i in range(3)]
                     + [len(names) - 2, len(names) - 1])
    cov_states = np.array([0, 1] + cov_extra, np.int64)
    f_prev = None
    trans = None
    n_pass = max(cfg.passes, 1)
    for _pass in range(max(cfg.passes, 1)):
        sel = np.flatnonzero(use & ~gated_total)
        rsub = readings.subset(sel)
        y_r, h_r, r_r = _linearise(nav, rsub, st_ecef, col[sel], np.interp(rsub.t_s, t_out, dn_lin),
                                   np.interp(rsub.t_s, t_out, de_lin), err)
        n_r, n_l, n_o = sel.size, 2 * len(landmarks), t_out.size
        ev_t = np.concatenate([rsub.t_s, np.repeat(lm_t, 2), t_out])
        ev_kind = np.concatenate([np.zeros(n_r, int), np.ones(n_l, int), np.full(n_o, 2)])
        hrow = np.zeros((ev_t.size, n))
        hrow[:n_r, :2] = h_r
        if m:
            hrow[np.arange(n_r), nk + col[sel]] = 1.0
        yv = np.zeros(ev_t.size)
        rv = np.zeros(ev_t.size)
        yv[:n_r], rv[:n_r] = y_r, r_r
        for i, f in enumerate(landmarks):
            for a, val in ((0, f.dn_m), (1, f.de_m)):
                k = n_r + 2 * i + a
                hrow[k, a] = 1.0
                yv[k] = val
                rv[k] = f.sigma_m**2
        order = np.lexsort((ev_kind, ev_t))
        t_ev = ev_t[order]
        t_mid = np.concatenate([t_ev[:1], 0.5 * (t_ev[1:] + t_ev[:-1])])
        fk = None
        if physical and f_prev is not None and np.array_equal(t_mid, f_prev[0]):
            f_rc, f_nz = f_prev[1], f_prev[2]           # the same events as the previous pass: the same F
        elif physical:      # F at every event as its non-zeros, built a chunk at a time
            f_rc, f_nz = physical_block_nonzeros(nav, t_mid, cfg)
            f_prev = (t_mid, f_rc, f_nz)
        else:
            fk = kinematic_dynamics(t_ev.size)
            f_rc, f_nz = _LAZY.kernel("dynamics_nonzeros")(fk)
        x0 = np.zeros(n)
        x0[0], x0[1] = dn_lin[0], de_lin[0]
        p0 = np.diag(np.concatenate([prior_sigma**2, [err.bias_sigma_m**2] * m]))
        args = (t_ev, fk, hrow[order], yv[order], rv[order], x0, p0)
        if _pass == cfg.passes - 1 and cfg.estimate_psd and cfg.model == "kinematic":
            qc = _ml_psd(args, qc, cfg)
        inv = np.empty_like(order)
        inv[order] = np.arange(order.size)
        out_k = inv[n_r + n_l:]
        keep = np.zeros(order.size, np.bool_)
        if _pass == n_pass - 1:       # the outputs' covariance: the last pass's only
            keep[out_k] = True
        trans, reuse = _transitions(trans, t_ev, f_rc, f_nz, qc)
        xs, hph, pk, p_first, gated, innov, _ = _LAZY.kernel("kalman_rts_lean")(
            t_ev, f_rc, f_nz, qc, *args[2:], cfg.gate_sigmas, keep, cov_states, RTS_SEGMENT, trans[:3], reuse)
        dn_lin, de_lin = xs[out_k, 0], xs[out_k, 1]
        # smoothed residual test of every range used in this pass
        rk = inv[:n_r]
        hs = hrow[:n_r]
        res = yv[:n_r] - np.einsum("ij,ij->i", hs, xs[rk])
        var = hph[rk] + rv[:n_r]
        if _pass < cfg.passes - 1:
            gated_total[sel[(res**2 > cfg.gate_sigmas**2 * var) | gated[rk]]] = True
        else:   # the last pass: what its forward filter did not use
            gated_total[sel[gated[rk]]] = True
    ps = pk[np.cumsum(keep)[out_k] - 1]         # the output instants' covariance on cov_states
    cov = ps[:, :2, :2]
    lat, lon, h = nav.at(t_out)
    dlat, dlon = geodesy.offset_deg(lat, h, dn_lin, de_lin)
    used = use & ~gated_total
    # number of stations used within the window before each output
    n_rng = np.zeros(t_out.size, np.int64)
    for j in range(m):
        tj = readings.t_s[used & (readings.station == st_idx[j])]
        if tj.size:
            k = np.searchsorted(tj, t_out, side="right") - 1
            n_rng += ((k >= 0) & (t_out - tj[np.maximum(k, 0)] < cfg.window_s)).astype(np.int64)
    b_idx = nk + np.arange(m)
    counts = {"ranges_used": int(used.sum()), "ranges_gated": int((gated_total & in_span).sum()),
              "landmark_fixes": len(landmarks), "model": cfg.model}
    azimuth = azimuth_sigma = gyro = gyro_cov = drift = drift_cov = span = None
    if cfg.model == "kinematic":
        counts.update({"accel_psd_n_m2_s3": float(qc[2]), "accel_psd_e_m2_s3": float(qc[3]),
                       "jerk_psd_n_m2_s5": float(qc[4]), "jerk_psd_e_m2_s5": float(qc[5])})
    else:
        j = PHYSICAL_STATES.index("psi_rad")
        azimuth, azimuth_sigma = xs[out_k, j], np.sqrt(ps[:, 2, 2])
        # the total body-axis gyro error: the sum of its components (one block for the random walk);
        # ps holds cov_states: d_n, d_e, ψ, the gyro blocks (3 each), J_N, J_E
        blocks = _gyro_blocks(names)
        sel = np.zeros((3, nk + m))
        sel_k = np.zeros((3, len(cov_states)))
        for i, blk in enumerate(blocks):
            sel[:, blk:blk + 3] = np.eye(3)
            sel_k[:, 3 + 3 * i:6 + 3 * i] = np.eye(3)
        gyro = xs[out_k] @ sel.T
        gyro_cov = np.einsum("ij,njk,lk->nil", sel_k, ps, sel_k)
        jj = slice(nk - 2, nk)
        last = out_k[-1]          # the last output instant, the last event: smoothed = filtered
        span = (float(t_out[0]), float(t_out[-1]))
        if span[1] > span[0]:
            drift, drift_cov = level_drift(*span, xs[last, jj], ps[-1, -2:, -2:])
    return SmoothResult(
        t_s=t_out, lat_deg=lat - dlat, lon_deg=lon - dlon, alt_m=h, dn_m=dn_lin, de_m=de_lin, cov_ne_m2=cov,
        n_ranges=n_rng, station=st_idx, bias_m=xs[0, b_idx], bias_sigma_m=np.sqrt(p_first[b_idx, b_idx]),
        reading_used=used, reading_gated=gated_total & in_span, landmarks=list(landmarks), counts=counts,
        azimuth_rad=azimuth, azimuth_sigma_rad=azimuth_sigma, gyro_bias_rad_s=gyro, gyro_bias_cov=gyro_cov,
        level_drift_rad_s=drift, level_drift_cov=drift_cov, level_drift_span_s=span,
    )


# The @njit kernels above become numba dispatchers on first use (tetradcore.jit).
_LAZY.seal()
compile_kernels = _LAZY.compile
__getattr__ = _LAZY.getattr
__dir__ = _LAZY.dir
