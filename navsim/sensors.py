"""The ortho-skew sensor assembly: exact increments, sensor errors, counts.

Four laser gyros and four accelerometers (docs/format.md section 4 numbering: sensors 1-3 along
the Tetrad x, y, z axes, sensor 4 along (1, 1, 1)/√3).  For each 1/160-s interval the
true increments come from :func:`exact_increments` (quadrature of the analytic
trajectory); each sensor then reads, in its own units (rad or m/s),

    m = [u_true · Δ + ∫ b_true dt + noise] / (1 + sf_true)

where ``Δ`` is the angle increment (gyros) or the velocity increment at the
accelerometer's own position (reference-point increment plus the size effect
``(ω₁ − ω₀) × l + ∫ ω × (ω × l) dt``).  The quantiser keeps the sub-count remainder:
the cumulative count is ``floor(Σ m / weight + r₀)`` with a random initial remainder
``r₀ ∈ [0, 1)``, so the accumulated count never differs from the accumulated sensed
quantity by a count or more.

The calibration the navigator believes (:class:`tetradcore.assembly.calibration.Calibration`)
holds the *calibrated* values: true values minus calibration residuals.  With its
convention ``counts·w·(1 + sf) − bias·dt`` along ``axes`` the residual errors are what
remains.  True biases = calibrated bias + turn-on residual + in-run Gauss-Markov drift
+ thermal start-up transient (+ hardware faults).

Readout errors (:mod:`navsim.readout`): the dither-stripping residual, the counters'
latch-time jitter and the sampling skew are added as reading errors at the sample
instants (they move counts between intervals), before the output faults.

Default error budget: docs/navsim.md (units and sources).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numba import njit

from navsim.readout import ERA_PRESETS, draw_readout, era_of, reading_errors
from tetradcore.assembly.calibration import NOMINAL_AXES, Calibration
from tetradcore.units import (
    ACCEL_COUNT_FTPS,
    ARCSEC_RAD,
    DEG_PER_HR_RAD_PER_S,
    DEG_RAD,
    FT_M,
    G0_MPS2,
    GYRO_COUNT_ARCSEC,
    SAMPLE_HZ,
)

UG_MPS2 = 1e-6 * G0_MPS2                 #: m/s² per micro-g
PPM = 1e-6
#: Angle random walk: (rad/√s) per (deg/√hr).
DEG_PER_RTHR_RAD_PER_RTS = DEG_RAD / 60.0
#: White accelerometer noise: (m/s²/√Hz) per (µg/√Hz).
UG_PER_RTHZ = UG_MPS2
SENSOR_KINDS = ("gyro", "accel")
CHUNK_SAMPLES = 96_000                   #: sample intervals processed at a time (10 min at 160 Hz)
#: Blocks whose noise :class:`SensorStream` keeps when it moves ``rng`` past the noise
#: (drawn once, not twice; 6 MB each, freed as the blocks use them): 80 min, so the
#: default flight's noise is drawn once (0.05-0.09 s of CPU less), and the peak memory,
#: which comes later in a run, did not rise (bench/simulate.py --hours 1,4: 394 and 441
#: MB, against 402 and 470 with two blocks; the stock is bounded whatever the flight's length).
NOISE_STOCK_BLOCKS = 8

#: Accelerometer positions from the assembly's reference point, Tetrad frame, m.
DEFAULT_LEVER_ARMS_M = np.array([[0.045, -0.020, 0.015],
                                 [-0.020, 0.045, 0.015],
                                 [0.015, 0.020, 0.045],
                                 [-0.030, -0.030, -0.025]])


def exact_increments(traj, t_edges_s, quad_points: int = 4):
    """Exact body-frame increments over each interval of ``t_edges_s``.

    ``dtheta_b = ∫ ω_ib_b dt`` and ``dv_b = ∫ f_b dt`` (reference point), by
    Gauss-Lobatto quadrature (``quad_points`` nodes, exact to polynomial degree
    2·quad_points − 3) of the analytic trajectory, never the navigator's discretisation.

    Returns
    -------
    dtheta_b : (n, 3) rad
    dv_b : (n, 3) m/s
    """
    dth, dv, _, _ = traj.increments(t_edges_s, quad_points=quad_points)
    return dth, dv


# ---------------------------------------------------------------------------- faults
@dataclass
class SensorFault:
    """A hardware fault of one sensor, active from ``onset_s`` to ``end_s``.

    kind: ``bias`` (step of ``magnitude`` deg/hr for a gyro, ft/s² for an
    accelerometer), ``scale`` (scale-factor step, dimensionless), ``open`` (no
    output), ``hardover`` (``magnitude`` counts per 40-Hz frame), ``erratic`` (bias
    jumps at random times, ``rate_per_hr`` on average, to new levels of rms
    ``magnitude`` deg/hr or ft/s²).
    """

    kind: str
    sensor: str
    index: int
    onset_s: float
    magnitude: float = 0.0
    end_s: float = math.inf
    rate_per_hr: float = 20.0


def parse_fault(d: dict) -> SensorFault:
    """A :class:`SensorFault` from a plan table; ValueError with the problem."""
    if not isinstance(d, dict):
        raise ValueError("must be a table")
    allowed = {"kind", "sensor", "index", "onset_s", "magnitude", "end_s", "rate_per_hr"}
    extra = sorted(set(d) - allowed)
    if extra:
        raise ValueError(f"unknown key '{extra[0]}' (allowed: {', '.join(sorted(allowed))})")
    kind = d.get("kind")
    if kind not in ("bias", "scale", "open", "hardover", "erratic"):
        raise ValueError(f"kind must be bias, scale, open, hardover or erratic, got {kind!r}")
    sensor = d.get("sensor")
    if sensor not in SENSOR_KINDS:
        raise ValueError(f"sensor must be 'gyro' or 'accel', got {sensor!r}")
    idx = d.get("index")
    if idx not in (1, 2, 3, 4):
        raise ValueError(f"index must be 1-4, got {idx!r}")
    vals = {}
    for k in ("onset_s", "magnitude", "end_s", "rate_per_hr"):
        if k in d:
            v = d[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"'{k}' must be a number, got {v!r}")
            vals[k] = float(v)
    if "onset_s" not in vals:
        raise ValueError("missing 'onset_s'")
    if kind != "open" and "magnitude" not in vals:
        raise ValueError("missing 'magnitude'")
    if vals.get("end_s", math.inf) <= vals["onset_s"]:
        raise ValueError("'end_s' must be after 'onset_s'")
    if vals.get("rate_per_hr", 1.0) <= 0:
        raise ValueError("'rate_per_hr' must be positive")
    return SensorFault(kind, sensor, int(idx), **vals)


# --------------------------------------------------------------------- error budget
@dataclass
class SensorErrors:
    """Error budget of the sensor assembly (defaults: docs/navsim.md, from the report).

    Scalars apply to all four sensors of a kind; a (4,) array sets each.  Values named
    ``*_cal*`` describe the instrument's calibration (what the tape header carries);
    they are drawn once from ``instrument_seed`` so that the calibration is the same on
    every run, as for the real Tetrad.  Everything else is drawn per run from the
    generator given to :func:`simulate_sensors`.
    """

    # laser gyros
    gyro_bias_cal_deg_per_hr: Any = (-0.003, -0.0844, 0.1024, 0.0195)  #: compensation values (report table 18)
    gyro_bias_residual_deg_per_hr: Any = 0.03   #: 1σ turn-on bias minus compensation
    gyro_drift_deg_per_hr: Any = 0.004          #: 1σ in-run drift (Gauss-Markov)
    gyro_drift_tau_s: Any = 3600.0              #: its correlation time
    gyro_thermal_deg_per_hr: Any = 0.01         #: start-up transient at power-on (decays)
    gyro_thermal_tau_s: Any = 600.0             #: its time constant
    gyro_sf_cal_ppm: Any = 30.0                 #: rms of the calibrated scale-factor corrections
    gyro_sf_residual_ppm: Any = 5.0             #: 1σ true minus calibrated scale factor
    gyro_misalign_cal_arcsec: Any = 60.0        #: rms calibrated axis misalignment (per component)
    gyro_misalign_residual_arcsec: Any = 5.0    #: 1σ true minus calibrated axis (per component)
    gyro_arw_deg_per_rthr: Any = 0.004          #: angle random walk
    gyro_count_arcsec: float = GYRO_COUNT_ARCSEC
    # accelerometers
    accel_bias_cal_ug: Any = 300.0              #: rms of the calibrated biases
    accel_bias_residual_ug: Any = 30.0          #: 1σ turn-on bias minus compensation
    accel_drift_ug: Any = 10.0                  #: 1σ in-run drift (Gauss-Markov)
    accel_drift_tau_s: Any = 1800.0
    accel_thermal_ug: Any = 20.0                #: start-up transient at power-on
    accel_thermal_tau_s: Any = 600.0
    accel_sf_cal_ppm: Any = 200.0
    accel_sf_residual_ppm: Any = 50.0
    accel_misalign_cal_arcsec: Any = 60.0
    accel_misalign_residual_arcsec: Any = 10.0
    accel_noise_ug_per_rthz: Any = 30.0         #: white acceleration noise (velocity random walk)
    accel_count_ftps: float = ACCEL_COUNT_FTPS
    # readout (navsim.readout; docs/navsim.md "Parity residual"): reading errors that move
    # counts between samples; UH-1H 1978-80 values, era presets in navsim.readout.ERA_PRESETS
    gyro_dither_arcsec: Any = 60.0              #: mechanical dither amplitude (peak)
    gyro_dither_hz: Any = (378.5, 421.7, 383.1, 418.3)   #: dither frequencies (40-Hz aliases 18.5, 18.3, 16.9, 18.3 Hz)
    gyro_dither_strip_residual: Any = (0.004, 0.004, 0.004, 0.032)  #: fraction of the dither angle the stripping leaves
    gyro_readout_jitter_s: Any = 1e-6           #: σ of the counter latch instant against the frame clock
    gyro_sample_skew_s: Any = (0.0, 15e-6, 30e-6, 45e-6)  #: read delay after the frame clock (sequential reads)
    accel_readout_jitter_s: Any = 1e-6          #: σ of the accelerometer counter latch instant
    accel_sample_skew_s: Any = (150e-6, 450e-6, 100e-6, 500e-6)  #: read order + rebalance-loop group delay
    lever_arms_m: Any = field(default_factory=lambda: DEFAULT_LEVER_ARMS_M.copy())
    warmup_s: float = 0.0                       #: power-on to start of the run (thermal transient age)
    instrument_seed: int = 1977
    faults: list = field(default_factory=list)

    @classmethod
    def override_keys(cls) -> dict[str, bool]:
        """Names a plan's [sensor_errors] may set, with True if they must be ≥ 0."""
        out = {}
        for f in fields(cls):
            if f.name in ("faults", "lever_arms_m", "instrument_seed"):
                continue
            out[f.name] = not (f.name.endswith("bias_cal_deg_per_hr"))
        return out

    @classmethod
    def perfect(cls) -> "SensorErrors":
        """No errors at all except the count quantisation (and no size effect)."""
        kw = {f.name: 0.0 for f in fields(cls)
              if f.name not in ("faults", "lever_arms_m", "instrument_seed", "gyro_count_arcsec",
                                "accel_count_ftps", "warmup_s", "gyro_drift_tau_s",
                                "accel_drift_tau_s", "gyro_thermal_tau_s", "accel_thermal_tau_s")}
        return cls(lever_arms_m=np.zeros((4, 3)), **kw)

    def with_overrides(self, overrides: dict, faults=()) -> "SensorErrors":
        """A copy with plan overrides applied (names from :meth:`override_keys`)."""
        import dataclasses

        new = dataclasses.replace(self, **overrides)
        new.faults = list(self.faults) + list(faults)
        return new


def _v4(x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    return np.broadcast_to(a, (4,)).copy() if a.ndim == 0 or a.size == 1 else a.reshape(4)


def _small_rotations(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotate each unit axis by a small rotation vector (rows of ``angles``) exactly."""
    out = np.empty_like(axes)
    for i in range(axes.shape[0]):
        phi = angles[i]
        a = np.linalg.norm(phi)
        if a == 0:
            out[i] = axes[i]
            continue
        k = phi / a
        v = axes[i]
        out[i] = v * np.cos(a) + np.cross(k, v) * np.sin(a) + k * np.dot(k, v) * (1 - np.cos(a))
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _perp_angles(rng, axes, sigma_rad):
    """Random small rotations perpendicular to each axis (a rotation about the axis
    itself does not move it), 1σ ``sigma_rad`` per perpendicular component."""
    out = np.zeros((4, 3))
    for i in range(4):
        u = axes[i]
        e1 = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        g = rng.standard_normal(2) * sigma_rad[i]
        out[i] = g[0] * e1 + g[1] * e2
    return out


@dataclass
class SensorTruth:
    """One realisation of the sensor errors (SI units)."""

    gyro_bias_rad_s: np.ndarray          #: turn-on bias, true
    accel_bias_mps2: np.ndarray
    gyro_sf: np.ndarray                  #: true scale factors
    accel_sf: np.ndarray
    gyro_axes: np.ndarray                #: true input axes (4, 3)
    accel_axes: np.ndarray
    calibration: Calibration


def draw_truth(errors: SensorErrors, rng: np.random.Generator) -> SensorTruth:
    """Draw the instrument calibration (fixed seed) and this run's true errors."""
    inst = np.random.default_rng(errors.instrument_seed)
    g_sf_cal = inst.standard_normal(4) * _v4(errors.gyro_sf_cal_ppm) * PPM
    a_sf_cal = inst.standard_normal(4) * _v4(errors.accel_sf_cal_ppm) * PPM
    a_bias_cal = inst.standard_normal(4) * _v4(errors.accel_bias_cal_ug) * UG_MPS2
    g_axes_cal = _small_rotations(NOMINAL_AXES, _perp_angles(inst, NOMINAL_AXES,
                                  _v4(errors.gyro_misalign_cal_arcsec) * ARCSEC_RAD))
    a_axes_cal = _small_rotations(NOMINAL_AXES, _perp_angles(inst, NOMINAL_AXES,
                                  _v4(errors.accel_misalign_cal_arcsec) * ARCSEC_RAD))
    g_bias_cal = _v4(errors.gyro_bias_cal_deg_per_hr) * DEG_PER_HR_RAD_PER_S
    # this run's truth = calibration + residuals
    g_bias = g_bias_cal + rng.standard_normal(4) * _v4(errors.gyro_bias_residual_deg_per_hr) * DEG_PER_HR_RAD_PER_S
    a_bias = a_bias_cal + rng.standard_normal(4) * _v4(errors.accel_bias_residual_ug) * UG_MPS2
    g_sf = g_sf_cal + rng.standard_normal(4) * _v4(errors.gyro_sf_residual_ppm) * PPM
    a_sf = a_sf_cal + rng.standard_normal(4) * _v4(errors.accel_sf_residual_ppm) * PPM
    g_axes = _small_rotations(g_axes_cal, _perp_angles(rng, g_axes_cal,
                              _v4(errors.gyro_misalign_residual_arcsec) * ARCSEC_RAD))
    a_axes = _small_rotations(a_axes_cal, _perp_angles(rng, a_axes_cal,
                              _v4(errors.accel_misalign_residual_arcsec) * ARCSEC_RAD))
    cal = Calibration(gbias_deg_per_hr=g_bias_cal / DEG_PER_HR_RAD_PER_S,
                      abias_ftps2=a_bias_cal / FT_M, gsf=g_sf_cal, asf=a_sf_cal,
                      gaxes=g_axes_cal, aaxes=a_axes_cal,
                      gweight_arcsec=float(errors.gyro_count_arcsec),
                      aweight_ftps=float(errors.accel_count_ftps))
    return SensorTruth(g_bias, a_bias, g_sf, a_sf, g_axes, a_axes, cal)


# --------------------------------------------------------------------------- record
@dataclass
class SensorRecord:
    """Raw sensor output of a run.

    Attributes
    ----------
    t_s : (n+1,) sample instants, navigation time.
    counts : (n+1, 8) int64 cumulative counts, 0 at t_s[0]; gyros 1-4, accelerometers 1-4.
    calibration : what the navigator believes (tape header compensation words).
    true_errors : JSON-able description of the true errors (truth.parquet metadata).
    lever_arms_b_m : (4, 3) accelerometer positions from the reference point (size effect).
    sensed : (n, 8) the sensed increments before quantisation (rad, m/s), if kept.
    """

    t_s: np.ndarray
    counts: np.ndarray
    calibration: Calibration
    true_errors: dict
    lever_arms_b_m: np.ndarray
    sensed: np.ndarray | None = None


@njit(cache=True)
def _project(dth, dv, dww, w_edge, gax, aax, L, m):
    """Sensed increments along the true axes, with the accelerometer size effect
    ``(ω₁ − ω₀) × l + (∫ωωᵀ − tr(∫ωωᵀ) I) l`` for lever arm ``l``."""
    n = dth.shape[0]
    for k in range(n):
        for i in range(4):
            m[k, i] = gax[i, 0] * dth[k, 0] + gax[i, 1] * dth[k, 1] + gax[i, 2] * dth[k, 2]
        dwx = w_edge[k + 1, 0] - w_edge[k, 0]
        dwy = w_edge[k + 1, 1] - w_edge[k, 1]
        dwz = w_edge[k + 1, 2] - w_edge[k, 2]
        xx = dww[k, 0]
        xy = dww[k, 1]
        xz = dww[k, 2]
        yy = dww[k, 3]
        yz = dww[k, 4]
        zz = dww[k, 5]
        tr = xx + yy + zz
        for i in range(4):
            lx = L[i, 0]
            ly = L[i, 1]
            lz = L[i, 2]
            vx = dv[k, 0] + dwy * lz - dwz * ly + xx * lx + xy * ly + xz * lz - tr * lx
            vy = dv[k, 1] + dwz * lx - dwx * lz + xy * lx + yy * ly + yz * lz - tr * ly
            vz = dv[k, 2] + dwx * ly - dwy * lx + xz * lx + yz * ly + zz * lz - tr * lz
            m[k, 4 + i] = aax[i, 0] * vx + aax[i, 1] * vy + aax[i, 2] * vz


@njit(cache=True)
def _gm_recursion(w, phi, q, sigma):
    b = np.empty_like(w)
    b[0] = sigma * w[0]
    for j in range(1, w.size):
        b[j] = phi * b[j - 1] + q * w[j]
    return b


@njit(cache=True)
def _quantise_run(m, w, r0, acc, comp, out):
    """Quantiser with stored remainder, continuing from the running state.

    ``acc``, ``comp`` (per sensor): running total in counts and its Kahan compensation
    (updated in place); ``out[k]`` = floor(total after interval k + r0) − floor(r0).
    The sensors' recursions are independent: the loop runs over samples outside and
    sensors inside, so the eight chains advance together (the same operations per
    sensor, in the same order, as one sensor at a time).
    """
    n, ns = m.shape
    c0 = np.floor(r0)
    for k in range(n):
        for s in range(ns):
            y = m[k, s] / w[s] - comp[s]
            tot = acc[s] + y
            comp[s] = (tot - acc[s]) - y
            acc[s] = tot
            out[k, s] = np.int64(np.floor(tot + r0[s]) - c0[s])


def _quantise(m, w, r0, counts):
    """Cumulative counts with stored remainder: counts[k] = floor(Σ_{j<k} m_j / w + r0) − floor(r0).

    Compensated (Kahan) summation keeps the running total exact to well below a count.
    """
    counts[0] = 0
    _quantise_run(m, w, r0, np.zeros(m.shape[1]), np.zeros(m.shape[1]), counts[1:])


def _overlap(t0, t1, a, b):
    """Length of the overlap of each interval [t0, t1) with [a, b)."""
    return np.clip(np.minimum(t1, b) - np.maximum(t0, a), 0.0, None)


def _gauss_markov_grid(rng, sigma, tau, span_s):
    """Stationary first-order Gauss-Markov drifts sampled every second, (nj, n_sensors);
    the drift between samples is the linear interpolation (the process is defined so)."""
    nj = int(np.ceil(span_s)) + 2
    out = np.zeros((nj, sigma.size))
    for s in range(sigma.size):
        if sigma[s] > 0:
            phi = math.exp(-1.0 / tau[s])
            out[:, s] = _gm_recursion(rng.standard_normal(nj), phi, sigma[s] * math.sqrt(1.0 - phi * phi), sigma[s])
    return out


@njit(cache=True)
def _apply_errors(m, t, t0, bias, th_amp, th_tau, t_on, gm, noise, normals, sf):
    """Add biases, drift (``gm``: values every second from ``t0``, linearly
    interpolated; trapezoid over each interval), the exact integral of the thermal
    transient and white noise; divide by 1 + sf.

    The thermal exponential and the drift at an interval's end are those at the next
    interval's start (the same edge, the same expression): each is computed once per
    edge and carried to the next interval.  Sensors with the same time constant (the
    default budget: all eight) share one exponential per edge: the same argument, so
    the same value as computing it for each.
    """
    n, ns = m.shape
    have_noise = normals.shape[0] == n
    ex = np.empty(ns)
    g_a = np.empty(ns)
    ub = t[0] - t0
    jb = int(ub)
    fb = ub - jb
    for s in range(ns):
        if th_amp[s] != 0.0:
            ex[s] = np.exp(-(t[0] - t_on) / th_tau[s])
        g_a[s] = gm[jb, s] + fb * (gm[jb + 1, s] - gm[jb, s])
    for k in range(n):
        tb = t[k + 1]
        dt = tb - t[k]
        ub = tb - t0
        jb = int(ub)
        fb = ub - jb
        sq = np.sqrt(dt)
        tau_last = -1.0                  # time constants are > 0
        e_last = 0.0
        for s in range(ns):
            v = m[k, s] + bias[s] * dt
            if th_amp[s] != 0.0:
                if th_tau[s] != tau_last:
                    tau_last = th_tau[s]
                    e_last = np.exp(-(tb - t_on) / tau_last)
                e_b = e_last
                v += th_amp[s] * th_tau[s] * (ex[s] - e_b)
                ex[s] = e_b
            ga = g_a[s]
            gb = gm[jb, s] + fb * (gm[jb + 1, s] - gm[jb, s])
            g_a[s] = gb
            v += 0.5 * (ga + gb) * dt
            if have_noise:
                v += normals[k, s] * noise[s] * sq
            m[k, s] = v / (1.0 + sf[s])


def simulate_sensors(traj, errors: SensorErrors | None, rng: np.random.Generator,
                     t_start_s: float | None = None, t_end_s: float | None = None,
                     rate_hz: float = SAMPLE_HZ, keep_sensed: bool = False,
                     quad_points: int = 4) -> SensorRecord:
    """Cumulative counts of the eight sensors along a trajectory (the whole span at once).

    Parameters
    ----------
    traj : :class:`navsim.truth.trajectory.Trajectory`.
    errors : error budget (None: the default :class:`SensorErrors`).
    rng : seeded generator: same seed, same counts.
    t_start_s, t_end_s : span (default: the whole trajectory); samples at
        ``t_start_s + k / rate_hz``.
    rate_hz : sampling rate (160 Hz on the Tetrad).
    keep_sensed : keep the sensed increments before quantisation (``SensorRecord.sensed``).

    Returns
    -------
    SensorRecord

    Notes
    -----
    The same as reading a :class:`SensorStream` to its end; ``rng`` is left after every
    sample's noise draws.
    """
    stream = SensorStream(traj, errors, rng, t_start_s, t_end_s, rate_hz, quad_points, noise_copy=False, prefetch=True)
    counts = np.empty((stream.n + 1, 8), dtype=np.int64)
    counts[0] = 0
    sensed = np.empty((stream.n, 8)) if keep_sensed else None
    for c0 in range(0, stream.n, CHUNK_SAMPLES):
        c1 = min(stream.n, c0 + CHUNK_SAMPLES)
        block, m = stream._block(c0, c1)
        counts[c0 + 1:c1 + 1] = block
        if keep_sensed:
            sensed[c0:c1] = m
    return SensorRecord(stream.times(0, stream.n + 1), counts, stream.calibration, stream.true_errors, stream.lever_arms_b_m, sensed)


class SensorStream:
    """The eight sensors' counts along a trajectory, produced a stretch of samples at a time.

    Everything drawn once per run (the true errors, the quantisers' initial remainders,
    the Gauss-Markov drifts at 1 s, the erratic faults' jumps) is drawn here, in the
    order of the whole-span simulation; the white noise is drawn sample by sample from
    a copy of ``rng`` taken after those draws, and ``rng`` itself is advanced past all
    of it (``n × 8`` normals, drawn and dropped in blocks; the first
    :data:`NOISE_STOCK_BLOCKS` blocks' noise is kept instead and the copy starts after
    it), so that whatever draws from ``rng`` next (the barometric altitude) sees what it
    would after the whole-span simulation.  The carried state between stretches: the quantisers' running totals
    (Kahan sums), the readout model's last reading errors and specific-force history
    (:class:`navsim.readout.ReadoutState`) and the noise stream's position.

    The trajectory is evaluated in fixed blocks of :data:`CHUNK_SAMPLES` samples from
    the first sample (the quadrature's sine recurrences and the dither phase are
    re-anchored per block, which moves results in the last bits), whatever the lengths
    the caller asks for: the counts do not depend on how the span is cut.

    Parameters
    ----------
    traj, errors, rng, t_start_s, t_end_s, rate_hz, quad_points : as :func:`simulate_sensors`.
    noise_copy : draw the noise from a copy of ``rng`` and move ``rng`` past it at once
        (as above); False: from ``rng`` itself as the blocks are made (the caller draws
        nothing else from ``rng`` until the last block: :func:`simulate_sensors`), which
        saves drawing the noise twice.
    prefetch : compute the next block's exact increments (the trajectory kernel, most of
        a block's work) on the trajectory's worker threads while the caller uses the last
        block (:meth:`navsim.truth.trajectory.Trajectory.increments_start`; the first
        block's is started at once, beside the set-up's draws).  The kernel releases the
        GIL and allocates nothing on the workers (its outputs are made here), so the
        caller's own work (CPU1, the recorder) runs beside it and memory holds one more
        block's increments (12 MB); the counts are the same bit for bit.
    background : an executor (one worker thread) on which ``rng`` is moved past the noise
        (with ``noise_copy``; the kept blocks' noise drawn first), beside the first
        block; the caller then calls :meth:`release_rng` before it draws from ``rng``
        again.  None: done in the constructor.  The arrays are made here either way.

    Attributes
    ----------
    n : number of sample intervals of the span.
    t0_s : the first sample instant (:meth:`times` gives the others).
    calibration, true_errors, lever_arms_b_m : as :class:`SensorRecord`.
    """

    def __init__(self, traj, errors: SensorErrors | None, rng: np.random.Generator,
                 t_start_s: float | None = None, t_end_s: float | None = None,
                 rate_hz: float = SAMPLE_HZ, quad_points: int = 4, noise_copy: bool = True,
                 prefetch: bool = False, background=None):
        errors = SensorErrors() if errors is None else errors
        t0 = traj.t_start_s if t_start_s is None else float(t_start_s)
        t1 = traj.t_end_s if t_end_s is None else float(t_end_s)
        n = int(np.floor((t1 - t0) * rate_hz + 1e-6))
        if n < 1:
            raise ValueError("the span holds no sample interval")
        self.traj, self.n, self.quad_points, self.rate_hz, self.t0_s = traj, n, quad_points, rate_hz, t0
        self._prefetch = bool(prefetch)
        self._ahead = None                       # (c0, c1, edges, Pending) of the next block's increments
        self._last_started = False               # the last block's increments started (or made)
        if self._prefetch:
            self._start_ahead(0)
        t = np.concatenate([self.times(0, 1), self.times(n, n + 1)])   # the first and last sample instants
        self.readout = draw_readout(errors, rng)  # own streams, derived by name: draws nothing from rng
        truth = draw_truth(errors, rng)
        self.truth = truth
        r0 = rng.uniform(0.0, 1.0, 8)        # quantisers' sub-count remainders at t_s[0]
        self.r0 = r0
        self.L = L = np.asarray(errors.lever_arms_m, float).reshape(4, 3)

        # biases (turn-on + Gauss-Markov drift + thermal transient) and white noise
        g_th = _v4(errors.gyro_thermal_deg_per_hr) * DEG_PER_HR_RAD_PER_S
        a_th = _v4(errors.accel_thermal_ug) * UG_MPS2
        self.th_amp = np.concatenate([g_th, a_th])
        self.th_tau = np.maximum(np.concatenate([_v4(errors.gyro_thermal_tau_s),
                                                 _v4(errors.accel_thermal_tau_s)]), 1e-9)
        self.t_on = traj.t_start_s - float(errors.warmup_s)
        self.bias = np.concatenate([truth.gyro_bias_rad_s, truth.accel_bias_mps2])
        drift_sig = np.concatenate([_v4(errors.gyro_drift_deg_per_hr) * DEG_PER_HR_RAD_PER_S,
                                    _v4(errors.accel_drift_ug) * UG_MPS2])
        drift_tau = np.maximum(np.concatenate([_v4(errors.gyro_drift_tau_s), _v4(errors.accel_drift_tau_s)]), 1.0)
        # 1-s grid of the whole span: 64 bytes a second (5.5 MB for 24 h)
        self.gm = _gauss_markov_grid(rng, drift_sig, drift_tau, t[-1] - t[0])
        self.noise = np.concatenate([_v4(errors.gyro_arw_deg_per_rthr) * DEG_PER_RTHR_RAD_PER_RTS,
                                     _v4(errors.accel_noise_ug_per_rthz) * UG_PER_RTHZ])
        self.sf = np.concatenate([truth.gyro_sf, truth.accel_sf])
        self.w_si = np.concatenate([np.full(4, errors.gyro_count_arcsec * ARCSEC_RAD),
                                    np.full(4, errors.accel_count_ftps * FT_M)])

        # hardware faults: piecewise-constant additive biases (before the scale factor) and
        # output faults (after it); erratic jump times and levels drawn once here
        self.add, self.post, fault_log = [], [], []
        for f in errors.faults:
            s = (0 if f.sensor == "gyro" else 4) + f.index - 1
            unit = DEG_PER_HR_RAD_PER_S if f.sensor == "gyro" else FT_M
            entry = {"kind": f.kind, "sensor": f.sensor, "index": f.index, "onset_s": f.onset_s,
                     "end_s": None if math.isinf(f.end_s) else f.end_s, "magnitude": f.magnitude}
            if f.kind == "bias":
                self.add.append((s, f.onset_s, f.end_s, f.magnitude * unit))
            elif f.kind == "erratic":
                t_end = min(f.end_s, t[-1])
                njump = rng.poisson(max(t_end - f.onset_s, 0.0) / 3600.0 * f.rate_per_hr)
                tj = np.sort(rng.uniform(f.onset_s, t_end, njump))
                levels = rng.standard_normal(njump + 1) * f.magnitude * unit
                edges_j = np.concatenate([[f.onset_s], tj, [f.end_s]])
                self.add.extend((s, edges_j[k], edges_j[k + 1], levels[k]) for k in range(njump + 1))
                entry["jump_times_s"] = tj.tolist()
                entry["levels_si"] = levels.tolist()
            else:
                self.post.append((s, f))
            fault_log.append(entry)

        # the noise from a copy of rng; rng itself moves past every sample's draws.  The
        # first blocks' noise is drawn and kept (NOISE_STOCK_BLOCKS), the copy starts after
        # it, the rest is skipped (:func:`_draw_stock`, :func:`_skip_normals`, at the end of
        # the set-up or on ``background``: nothing else below draws from rng).  Drawing a
        # stream of normals in pieces gives the same numbers.
        self.has_noise = bool(np.any(self.noise > 0))
        self._noise_stock = []
        self._stock_job = self._rng_job = None
        move = None
        if noise_copy:
            if self.has_noise:
                self._noise_stock = [np.empty((min(n, c0 + CHUNK_SAMPLES) - c0, 8))
                                     for c0 in range(0, min(n, NOISE_STOCK_BLOCKS * CHUNK_SAMPLES), CHUNK_SAMPLES)]
            self._rng_noise = np.random.Generator(type(rng.bit_generator)())
            skip = (n - sum(b.shape[0] for b in self._noise_stock)) * 8 if self.has_noise else 0
            buf = np.empty(min(skip, CHUNK_SAMPLES * 8)) if skip > 0 else None
            move = (rng, self._noise_stock, self._rng_noise), (rng, skip, buf)
        else:
            self._rng_noise = rng
        self.acc, self.comp = np.zeros(8), np.zeros(8)
        self.calibration = truth.calibration
        self.lever_arms_b_m = L.copy()
        self.true_errors = _describe(errors, truth, r0, L, fault_log)
        self.true_errors["readout"] = {
            "gyro_dither_arcsec": _v4(errors.gyro_dither_arcsec).tolist(),
            "gyro_dither_hz": _v4(errors.gyro_dither_hz).tolist(),
            "gyro_dither_phase_rad": self.readout.gyro_dither_phase_rad.tolist(),
            "gyro_dither_strip_residual": _v4(errors.gyro_dither_strip_residual).tolist(),
            "gyro_readout_jitter_s": _v4(errors.gyro_readout_jitter_s).tolist(),
            "gyro_sample_skew_s": _v4(errors.gyro_sample_skew_s).tolist(),
            "accel_readout_jitter_s": _v4(errors.accel_readout_jitter_s).tolist(),
            "accel_sample_skew_s": _v4(errors.accel_sample_skew_s).tolist(),
        }
        self._done = 0                           # samples produced by _block
        self._pending = np.zeros((0, 8), np.int64)   # counts made but not yet taken
        self._taken = 0                          # samples handed out by take
        if move is not None:
            if background is None:
                _draw_stock(*move[0])
                _skip_normals(*move[1])
            else:                                # in this order, on the one worker
                self._stock_job = background.submit(_draw_stock, *move[0])
                self._rng_job = background.submit(_skip_normals, *move[1])

    def release_rng(self) -> None:
        """Wait until ``rng`` is past the noise (``background``: the caller may then draw
        from it again); at once otherwise."""
        self._wait_stock()
        if self._rng_job is not None:
            job, self._rng_job = self._rng_job, None
            job.result()

    def _wait_stock(self) -> None:
        """Wait until the kept noise is drawn and the noise copy starts after it."""
        if self._stock_job is not None:
            job, self._stock_job = self._stock_job, None
            job.result()

    def _start_ahead(self, c0: int) -> None:
        """Start the increments of the block from sample ``c0`` on the worker threads."""
        c1 = min(self.n, c0 + CHUNK_SAMPLES)
        te = self.times(c0, c1 + 1)
        self._ahead = (c0, c1, te, self.traj.increments_start(te, quad_points=self.quad_points))
        self._last_started = c1 >= self.n

    @property
    def increments_started(self) -> bool:
        """True once the last block's exact increments are started on the trajectory's
        worker threads (``prefetch``) or made: the workers have nothing more of this
        stream's to do after them, and work given to them now runs after them."""
        return self._last_started

    def times(self, a: int, b: int) -> np.ndarray:
        """Instants of samples a .. b-1 (``t0_s + k / rate_hz``, as for the whole span)."""
        return self.t0_s + np.arange(a, b) / self.rate_hz

    def _block(self, c0: int, c1: int):
        """Counts (c1-c0, 8) at samples c0+1 .. c1 and the sensed increments; blocks in order."""
        if c0 != self._done:
            raise ValueError(f"sensor blocks must come in order: asked for sample {c0}, next is {self._done}")
        truth = self.truth
        ahead, self._ahead = self._ahead, None
        if ahead is not None and ahead[:2] == (c0, c1):
            te = ahead[2]
            dth, dv, dww, w_edge = ahead[3].wait()
        else:
            if ahead is not None:                # a block of another length: not used
                ahead[3].wait()
            te = self.times(c0, c1 + 1)
            dth, dv, dww, w_edge = self.traj.increments(te, quad_points=self.quad_points)
            self._last_started = c1 >= self.n
        if self._prefetch and c1 < self.n:       # the next block's increments beside this one's work
            self._start_ahead(c1)
        ta, tb = te[:-1], te[1:]
        self._wait_stock()
        # projections on the true axes; accelerometers at their own positions (size effect)
        m = np.empty((c1 - c0, 8))
        _project(dth, dv, dww, w_edge, truth.gyro_axes, truth.accel_axes, self.L, m)
        for s, a0, a1, val in self.add:
            m[:, s] += val * _overlap(ta, tb, a0, a1)
        if not self.has_noise:
            normals = np.zeros((0, 8))
        elif self._noise_stock:
            normals = self._noise_stock.pop(0)
        else:
            normals = self._rng_noise.standard_normal((c1 - c0, 8))
        _apply_errors(m, te, self.t0_s, self.bias, self.th_amp, self.th_tau, self.t_on, self.gm, self.noise,
                      normals, self.sf)
        if self.readout.active:
            # reading errors at the sample instants: counts move between intervals (before
            # the output faults: an open sensor reads nothing at all)
            e = reading_errors(self.readout, te, w_edge, dv, truth.gyro_axes, truth.accel_axes)
            m += np.diff(e, axis=0)
        for s, f in self.post:
            frac = _overlap(ta, tb, f.onset_s, f.end_s) / (tb - ta)
            if f.kind == "scale":
                m[:, s] *= 1.0 + f.magnitude * frac
            elif f.kind == "open":
                m[:, s] *= 1.0 - frac
            elif f.kind == "hardover":
                m[:, s] = m[:, s] * (1.0 - frac) + frac * f.magnitude / 4.0 * self.w_si[s]
        out = np.empty((c1 - c0, 8), np.int64)
        _quantise_run(m, self.w_si, self.r0, self.acc, self.comp, out)
        self._done = c1
        return out, m

    def take(self, n_samples: int) -> np.ndarray:
        """The cumulative counts (k, 8) of the next ``k = min(n_samples, left)`` samples
        (the first call starts after sample 0, whose counts are 0)."""
        want = min(int(n_samples), self.n - self._taken)
        parts = [self._pending]
        have = self._pending.shape[0]
        while have < want:
            block = self._next_block()
            parts.append(block)
            have += block.shape[0]
        got = np.concatenate(parts) if len(parts) > 1 else parts[0]
        self._pending = got[want:]
        self._taken += want
        return got[:want]

    def _next_block(self) -> np.ndarray:
        """The counts of the next block."""
        c0 = self._done
        return self._block(c0, min(self.n, c0 + CHUNK_SAMPLES))[0]


def _draw_stock(rng: np.random.Generator, stock: list, rng_noise: np.random.Generator) -> None:
    """Fill the kept blocks' noise ``stock`` (arrays made by the caller: a worker thread
    allocates nothing) from ``rng`` and start ``rng_noise`` where ``rng`` then is."""
    for block in stock:
        rng.standard_normal(out=block)
    rng_noise.bit_generator.state = rng.bit_generator.state


def _skip_normals(rng: np.random.Generator, n: int, buf: np.ndarray | None = None) -> None:
    """Draw and drop ``n`` standard normals (in blocks of ``buf``, made here if None:
    bounded memory)."""
    if n <= 0:
        return
    if buf is None:
        buf = np.empty(min(n, CHUNK_SAMPLES * 8))
    while n > 0:
        k = min(n, buf.size)
        rng.standard_normal(out=buf[:k])
        n -= k


def _describe(errors, truth, r0, L, fault_log) -> dict:
    cal = truth.calibration

    def mis_arcsec(true_axes, cal_axes):
        return (np.arccos(np.clip(np.sum(true_axes * cal_axes, axis=1), -1, 1)) / ARCSEC_RAD).tolist()

    return {
        "gyro_bias_deg_per_hr": (truth.gyro_bias_rad_s / DEG_PER_HR_RAD_PER_S).tolist(),
        "gyro_bias_residual_deg_per_hr": (truth.gyro_bias_rad_s / DEG_PER_HR_RAD_PER_S - cal.gbias_deg_per_hr).tolist(),
        "accel_bias_ftps2": (truth.accel_bias_mps2 / FT_M).tolist(),
        "accel_bias_residual_ug": ((truth.accel_bias_mps2 - cal.abias_ftps2 * FT_M) / UG_MPS2).tolist(),
        "gyro_sf": truth.gyro_sf.tolist(),
        "gyro_sf_residual_ppm": ((truth.gyro_sf - cal.gsf) / PPM).tolist(),
        "accel_sf": truth.accel_sf.tolist(),
        "accel_sf_residual_ppm": ((truth.accel_sf - cal.asf) / PPM).tolist(),
        "gyro_axes": truth.gyro_axes.tolist(),
        "accel_axes": truth.accel_axes.tolist(),
        "gyro_misalign_residual_arcsec": mis_arcsec(truth.gyro_axes, cal.gaxes),
        "accel_misalign_residual_arcsec": mis_arcsec(truth.accel_axes, cal.aaxes),
        "gyro_arw_deg_per_rthr": _v4(errors.gyro_arw_deg_per_rthr).tolist(),
        "gyro_drift_deg_per_hr": _v4(errors.gyro_drift_deg_per_hr).tolist(),
        "gyro_drift_tau_s": _v4(errors.gyro_drift_tau_s).tolist(),
        "gyro_thermal_deg_per_hr": _v4(errors.gyro_thermal_deg_per_hr).tolist(),
        "gyro_thermal_tau_s": _v4(errors.gyro_thermal_tau_s).tolist(),
        "accel_noise_ug_per_rthz": _v4(errors.accel_noise_ug_per_rthz).tolist(),
        "accel_drift_ug": _v4(errors.accel_drift_ug).tolist(),
        "accel_thermal_ug": _v4(errors.accel_thermal_ug).tolist(),
        "gyro_count_arcsec": float(errors.gyro_count_arcsec),
        "accel_count_ftps": float(errors.accel_count_ftps),
        "initial_remainder_counts": r0.tolist(),
        "lever_arms_m": L.tolist(),
        "warmup_s": float(errors.warmup_s),
        "faults": fault_log,
    }


def errors_for_plan(plan) -> SensorErrors:
    """The budget of the plan's era (aircraft and date, :func:`navsim.readout.era_of`),
    then the plan's [sensor_errors] overrides and faults."""
    era = ERA_PRESETS[era_of(plan.aircraft, plan.date)]
    return SensorErrors().with_overrides({**era, **dict(plan.sensor_errors)}, plan.sensor_faults)
