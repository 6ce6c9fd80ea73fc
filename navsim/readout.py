"""Readout errors of the sensor assembly: what makes the parity residual more than quantisation.

The quantiser of :mod:`navsim.sensors` reads every sensor exactly at the 160-Hz sample
instants.  The Tetrad's did not.  This module adds, per sensor ``i`` and sample
instant ``t_k``, a *reading error* ``e_i(t_k)`` (rad or m/s) to the accumulated sensed
quantity before it is quantised, so the increment of interval ``k`` gains
``e_i(t_{k+1}) − e_i(t_k)``.  Every source below is of that form: it moves counts from
one interval to the next and never creates or destroys them, so it leaves the
navigation (the accumulated angles and velocities) untouched beyond a bounded error of
a few counts, and it telescopes in CPU1's 10-frame parity window sums, which see only
``e(end) − e(start)``.

Sources (parameters are :class:`navsim.sensors.SensorErrors` fields; values per aircraft
and year in :data:`ERA_PRESETS`; derivations in the function docstrings):

* readout-time jitter (:func:`jitter_error`): counter ``i`` is latched at
  ``t_k + τ_{i,k}``, τ independent from sample to sample, uniform with standard deviation
  ``sigma_t_s``.  A gyro counter counts body rate *and* dither, while the dither is
  stripped with the pickoff sampled on the frame clock, so the error is
  ``(u_i·ω(t_k) + ḋ_i(t_k)) τ_{i,k}``.  Frame to frame independent: sign-alternating.
* imperfect dither stripping (:func:`dither_residual`): a fraction ``ε`` of the
  mechanical dither angle ``d_i(t) = A sin(2π f_i t + φ_i)`` survives the stripping.
  Sampled at 40 Hz it aliases to ``f_i mod 40 Hz``; dither frequencies near an odd
  multiple of 20 Hz make it alternate in sign from frame to frame (lag-1 correlation of
  its frame increments ``cos(2π f_a / 40 Hz)``).  Bounded by ``2εA`` in any window sum.
* sampling skew (:func:`skew_error`): sensor ``i`` is read ``δ_i`` after the frame clock
  (sequential counter reads, an accelerometer's rebalance-loop delay):
  ``e_i = u_i·x(t_k) δ_i`` with x the body rate or the specific force.  Under the
  10.5-Hz 2/rev vibration this is a 10.5-Hz line in the residual; a delay common to all
  four sensors of a kind cancels in the parity (vᵀA = 0).
* pulse-rebalance / counter quantisation: already in :func:`navsim.sensors._quantise_run`
  (floor of the running total with the stored remainder); listed in the budget only.

Random streams.  The jitter draws and the dither phases come from generators derived from
the run's sensor generator *without drawing from it*: ``SeedSequence(entropy,
spawn_key + (crc32(name),))`` of its seed sequence (:func:`component_rng`), so adding or
changing these sources leaves every earlier draw (biases, drifts, noise, remainders,
faults) bit-identical.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np
from numba import njit

from tapeformat.era import ACCEL_PARITY_RECORD_SCALE, era_of  # noqa: F401  (the era's recording scale, re-exported)
from tetradcore.assembly.calibration import NOMINAL_AXES
from tetradcore.assembly.redundancy import parity_vector
from tetradcore.units import ARCSEC_RAD

#: Frame rate of CPU1 (parity residuals), Hz.
FRAME_HZ = 40.0
#: The compiled kernel evaluates the dither phase exactly every this many edges and
#: advances it by exact rotations in between.
ANCHOR_EDGES = 1024

#: Sensor readout parameters by era (aircraft and year).  Gyros: the Tetrad's gyros and
#: their electronics did not change between 1977 and 1980 (the gyro parity extrema of
#: Table 4 and Table 8 agree), so both eras share them.  Accelerometers: the skew
#: (sequential read plus rebalance-loop group-delay mismatch) is the same instrument;
#: what the aircraft changes is the 2/rev linear vibration it acts on (plans:
#: ``[vibration] linear_g``, UH-1B default 0.2 g against 0.08 g).  The 1977 recording
#: scale of the accelerometer parity words is :data:`tapeformat.era.ACCEL_PARITY_RECORD_SCALE`.
ERA_PRESETS = {
    "1978-80": {},                       # the SensorErrors defaults are the UH-1H years
    "1977": {},
}

ERAS = tuple(ERA_PRESETS)


def component_rng(rng: np.random.Generator, name: str) -> np.random.Generator:
    """A generator for one error component, derived from ``rng``'s seed sequence by name.

    Draws nothing from ``rng`` (its state is unchanged), and the same ``rng`` seed and
    ``name`` always give the same stream; different names give independent streams.
    A generator built without a seed sequence (``Generator(PCG64(...))`` from a raw
    state) falls back to its bit generator's state as entropy.
    """
    ss = getattr(rng.bit_generator, "seed_seq", None)
    key = zlib.crc32(name.encode())
    if isinstance(ss, np.random.SeedSequence):
        child = np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (key,),
                                       pool_size=ss.pool_size)
    else:                                # pragma: no cover - generators from raw states
        st = rng.bit_generator.state["state"]
        child = np.random.SeedSequence([int(st["state"]) & 0xFFFFFFFF, key])
    return np.random.default_rng(child)


# ------------------------------------------------------------------- the sources
def jitter_error(rate_si: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
    """Reading error of a counter latched ``tau_s`` late: ``rate · τ`` (first order).

    Derivation.  The count read at ``t_k + τ_k`` holds ``θ(t_k + τ_k) = θ(t_k) + θ̇ τ_k +
    O(θ̈ τ²)``; with independent τ_k of variance σ² under a steady rate Ω the frame
    increment error ``Ω (τ_{k+1} − τ_k)`` has variance ``2 Ω² σ²`` and lag-1
    autocovariance ``−Ω² σ²``: correlation −½.  (The second-order term is below
    1e-9 count for the µs jitters of the budget.)
    """
    return np.asarray(rate_si) * np.asarray(tau_s)


def skew_error(signal_si: np.ndarray, delta_s) -> np.ndarray:
    """Reading error of a sensor read ``delta_s`` after the frame clock: ``x(t) δ``.

    Derivation.  Under ``x(t) = x₀ sin 2πft`` the error of one sensor is
    ``x₀ δ sin 2πft``; its change over an interval ``h`` (frame residual contribution,
    weight w in the parity) is ``2 w x₀ δ sin(πfh) cos(2πf(t + h/2))``: a sinusoid of
    amplitude ``2 w δ x₀ |sin(π f h)|``.  Over CPU1's 10-frame window (h = 0.25 s) at
    10.5 Hz the factor |sin(πfh)| is 0.924.
    """
    return np.asarray(signal_si) * np.asarray(delta_s)


def dither_angle(t_s: np.ndarray, amplitude_rad, freq_hz, phase_rad) -> tuple[np.ndarray, np.ndarray]:
    """Dither angle ``A sin(2πft + φ)`` and rate ``2πfA cos(2πft + φ)`` at ``t_s`` (n, 4)."""
    arg = 2.0 * np.pi * np.asarray(freq_hz)[None, :] * np.asarray(t_s)[:, None] + np.asarray(phase_rad)[None, :]
    a = np.asarray(amplitude_rad)[None, :]
    return a * np.sin(arg), a * 2.0 * np.pi * np.asarray(freq_hz)[None, :] * np.cos(arg)


def dither_residual(angle_rad: np.ndarray, strip_residual) -> np.ndarray:
    """What the stripping leaves of the dither angle: ``ε d(t)``.

    Derivation.  Sampled every frame (T = 1/40 s) ``ε A sin(2π f kT + φ)`` is a sinusoid
    at the alias ``f_a = f mod 40 Hz``; its frame increments have amplitude
    ``2 ε A |sin(π f T)|`` and lag-1 correlation ``cos(2π f_a T)`` (−0.92 at
    f_a = 18.5 Hz).  The 10-frame window sum of one gyro of parity weight w is bounded
    by ``2 |w| ε A |sin(10 π f T)|``.
    """
    return np.asarray(angle_rad) * np.asarray(strip_residual)


def edge_values(mean_si: np.ndarray, history: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Values at the n+1 edges of a signal known by its means over n intervals (n, 3).

    Causal: the value at edge k (end of interval k−1) is ``(11 m_{k−1} − 7 m_{k−2} +
    2 m_{k−3}) / 6``, exact for quadratic signals (the same end-of-interval estimate CPU1
    uses for the gyro rates); at 10.5 Hz sampled at 160 Hz its error is a phase and
    amplitude change of a few per cent of the skew error.  ``history`` holds the means
    of the three intervals before this chunk (oldest first; None at the start of a run:
    the first mean repeated), so chunked and whole runs give the same values.

    Returns
    -------
    values : (n+1, 3); history : (3, 3) for the next chunk.
    """
    m = np.asarray(mean_si, float)
    hist = np.repeat(m[:1], 3, axis=0) if history is None else np.asarray(history, float)
    ext = np.concatenate([hist, m])                      # ext[j + 3] = m_j
    # edge k uses m_{k-1}, m_{k-2}, m_{k-3} = ext[k+2], ext[k+1], ext[k]
    out = (11.0 * ext[2:] - 7.0 * ext[1:-1] + 2.0 * ext[:-2]) / 6.0
    return out, ext[-3:].copy()


def gyro_parity_bound_counts(errors, window_frames: int = 1, parity=None) -> dict:
    """Worst cases (counts) of the gyro parity residual summed over ``window_frames`` frames.

    Each term telescopes to ``e(end) − e(start)``, so its bound is twice the largest
    reading error, weighted by |v_i| (parity vector ``parity``, default ortho-skew):

    * ``quantisation``: Σ|v_i| (each count within one of the running total) = 1 + √3;
    * ``dither``: Σ 2|v_i| ε_i A_i |sin(π f_i W T)| / w (:func:`dither_residual`), W
      the window, T = 1/40 s;
    * ``jitter_dither``: Σ 2|v_i| √3 σ_i 2π f_i A_i / w (uniform latch errors, ±√3σ);
    * the body-rate terms (jitter and skew times the aircraft's rate) are motion
      dependent and left to the caller (below 0.3 count at 20 deg/s).
    """

    v = np.abs(parity_vector(NOMINAL_AXES) if parity is None else np.asarray(parity, float))
    w = float(errors.gyro_count_arcsec) * ARCSEC_RAD
    amp = _v4(errors.gyro_dither_arcsec) * ARCSEC_RAD
    f = _v4(errors.gyro_dither_hz)
    eps = _v4(errors.gyro_dither_strip_residual)
    sig = _v4(errors.gyro_readout_jitter_s)
    return {
        "quantisation": float(v.sum()),
        "dither": float(np.sum(2 * v * eps * amp * np.abs(np.sin(np.pi * f * window_frames / FRAME_HZ))) / w),
        "jitter_dither": float(np.sum(2 * v * np.sqrt(3.0) * sig * 2 * np.pi * f * amp) / w),
    }


@dataclass
class ReadoutState:
    """Per-run draws and carried values of the readout model."""

    gyro_dither_amp_rad: np.ndarray
    gyro_dither_hz: np.ndarray
    gyro_dither_phase_rad: np.ndarray
    gyro_strip: np.ndarray
    gyro_jitter_s: np.ndarray
    gyro_skew_s: np.ndarray
    accel_jitter_s: np.ndarray
    accel_skew_s: np.ndarray
    rng_jitter: np.random.Generator
    e_last_si: np.ndarray | None = None        #: reading errors (8,) at the last edge done
    f_history_mps2: np.ndarray | None = None     #: specific-force means of the last 3 intervals

    @property
    def active(self) -> bool:
        return bool(np.any(self.gyro_dither_amp_rad * self.gyro_strip) or np.any(self.gyro_jitter_s)
                    or np.any(self.gyro_skew_s) or np.any(self.accel_jitter_s) or np.any(self.accel_skew_s))


def _v4(x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    return np.broadcast_to(a, (4,)).copy() if a.ndim == 0 or a.size == 1 else a.reshape(4)


def draw_readout(errors, rng: np.random.Generator) -> ReadoutState:
    """Dither phases (stream ``readout.dither``) and the jitter stream (``readout.jitter``)."""
    phases = component_rng(rng, "readout.dither").uniform(0.0, 2.0 * np.pi, 4)
    return ReadoutState(
        gyro_dither_amp_rad=_v4(errors.gyro_dither_arcsec) * ARCSEC_RAD,
        gyro_dither_hz=_v4(errors.gyro_dither_hz),
        gyro_dither_phase_rad=phases,
        gyro_strip=_v4(errors.gyro_dither_strip_residual),
        gyro_jitter_s=_v4(errors.gyro_readout_jitter_s),
        gyro_skew_s=_v4(errors.gyro_sample_skew_s),
        accel_jitter_s=_v4(errors.accel_readout_jitter_s),
        accel_skew_s=_v4(errors.accel_sample_skew_s),
        rng_jitter=component_rng(rng, "readout.jitter"))


def uniform_jitter(rng: np.random.Generator, n: int, sigma_s: np.ndarray) -> np.ndarray:
    """(n, len(sigma)) latch-time errors, uniform on ±√3 σ (a latch anywhere within a
    clock period of the readout logic), standard deviation σ."""
    return rng.uniform(-1.0, 1.0, (n, sigma_s.size)) * (np.sqrt(3.0) * sigma_s)[None, :]


@njit(cache=True)
def _errors_kernel(t, w_edge, dv, hist, gax, aax, amp, freq, phase, strip, skew_g, skew_a, u_tau, tau_scale,
                   tau_row0, out):
    """One pass over the edges of a chunk: the sum of :func:`dither_residual`,
    :func:`skew_error` and :func:`jitter_error` for the gyros, :func:`skew_error` and
    :func:`jitter_error` on the causal edge estimate of the specific force
    (:func:`edge_values`, ``hist`` updated in place) for the accelerometers.

    ``u_tau`` (m, 8) uniform [0, 1) draws for edges ``tau_row0 ..`` (m = 0: no jitter),
    made latch-time errors here as :func:`uniform_jitter` makes them:
    ``(−1 + 2u) · tau_scale`` (``tau_scale = √3 σ``; the same operations as
    ``Generator.uniform(−1, 1)`` times the scale, without the two temporary arrays)."""
    n1 = t.shape[0]
    m_tau = u_tau.shape[0]
    h_mean = (t[n1 - 1] - t[0]) / max(n1 - 1, 1)     # uniform edges: the rounding of t averages out
    sn = np.empty(4)
    cs = np.empty(4)
    cd = np.empty(4)
    sd = np.empty(4)
    for k in range(n1):
        # dither phase: exact every ANCHOR edges, advanced by exact rotations between
        # (uniform edges; rounding stays below 1e-13 of the amplitude)
        if k % ANCHOR_EDGES == 0:
            for i in range(4):
                arg = 2.0 * math.pi * freq[i] * t[k] + phase[i]
                sn[i] = math.sin(arg)
                cs[i] = math.cos(arg)
                step = 2.0 * math.pi * freq[i] * h_mean
                cd[i] = math.cos(step)
                sd[i] = math.sin(step)
        else:
            for i in range(4):
                s_new = sn[i] * cd[i] + cs[i] * sd[i]
                cs[i] = cs[i] * cd[i] - sn[i] * sd[i]
                sn[i] = s_new
        # specific force at edge k from the means of intervals k-1, k-2, k-3 (hist: oldest first)
        f0 = (11.0 * hist[2, 0] - 7.0 * hist[1, 0] + 2.0 * hist[0, 0]) / 6.0
        f1 = (11.0 * hist[2, 1] - 7.0 * hist[1, 1] + 2.0 * hist[0, 1]) / 6.0
        f2 = (11.0 * hist[2, 2] - 7.0 * hist[1, 2] + 2.0 * hist[0, 2]) / 6.0
        j = k - tau_row0
        jit = m_tau > 0 and 0 <= j < m_tau
        for i in range(4):
            r = gax[i, 0] * w_edge[k, 0] + gax[i, 1] * w_edge[k, 1] + gax[i, 2] * w_edge[k, 2]
            v = strip[i] * amp[i] * sn[i] + r * skew_g[i]
            if jit:
                v += (r + amp[i] * 2.0 * math.pi * freq[i] * cs[i]) * ((-1.0 + 2.0 * u_tau[j, i]) * tau_scale[i])
            out[k, i] = v
            fa = aax[i, 0] * f0 + aax[i, 1] * f1 + aax[i, 2] * f2
            va = fa * skew_a[i]
            if jit:
                va += fa * ((-1.0 + 2.0 * u_tau[j, 4 + i]) * tau_scale[4 + i])
            out[k, 4 + i] = va
        if k < n1 - 1:
            h = t[k + 1] - t[k]
            for a in range(3):
                hist[0, a] = hist[1, a]
                hist[1, a] = hist[2, a]
                hist[2, a] = dv[k, a] / h


def reading_errors_reference(state: ReadoutState, t_edges_s, w_edge, dv_b, gyro_axes, accel_axes) -> np.ndarray:
    """Pure-numpy reference of :func:`reading_errors` (same draws, same carried state),
    built from the source functions above; for the tests of the compiled kernel."""
    n1 = t_edges_s.size
    first = state.e_last_si is None
    e = np.zeros((n1, 8))
    rate_g = w_edge @ gyro_axes.T
    ang, dith_rate = dither_angle(t_edges_s, state.gyro_dither_amp_rad, state.gyro_dither_hz,
                                  state.gyro_dither_phase_rad)
    e[:, :4] = dither_residual(ang, state.gyro_strip) + skew_error(rate_g, state.gyro_skew_s[None, :])
    h = np.diff(t_edges_s)[:, None]
    f, state.f_history_mps2 = edge_values(dv_b / h, state.f_history_mps2)
    fa = f @ accel_axes.T
    e[:, 4:] = skew_error(fa, state.accel_skew_s[None, :])
    sig = np.concatenate([state.gyro_jitter_s, state.accel_jitter_s])
    if np.any(sig):
        tau = uniform_jitter(state.rng_jitter, n1 if first else n1 - 1, sig)
        if not first:
            tau = np.concatenate([np.zeros((1, 8)), tau])
        e[:, :4] += jitter_error(rate_g + dith_rate, tau[:, :4])
        e[:, 4:] += jitter_error(fa, tau[:, 4:])
    if not first:
        e[0] = state.e_last_si
    state.e_last_si = e[-1].copy()
    return e


def reading_errors(state: ReadoutState, t_edges_s: np.ndarray, w_edge: np.ndarray, dv_b: np.ndarray,
                   gyro_axes: np.ndarray, accel_axes: np.ndarray) -> np.ndarray:
    """Reading errors (n+1, 8) at the edges of one chunk, SI (gyro rad, accelerometer m/s).

    ``w_edge``: body rate at the edges (exact, from the trajectory); the specific force at
    the edges is the causal estimate from the interval means ``dv_b / h``
    (:func:`edge_values`).  The first edge reuses the errors carried from the previous
    chunk (``state.e_last_si``), so the increments telescope exactly across chunks; the
    jitter stream is drawn one row per edge in edge order, so chunking does not change it.
    Compiled (:func:`_errors_kernel`); :func:`reading_errors_reference` is the numpy
    reference it is tested against.
    """
    t = np.ascontiguousarray(t_edges_s, dtype=float)
    n1 = t.size
    first = state.e_last_si is None
    dv = np.ascontiguousarray(dv_b, dtype=float)
    h0 = t[1] - t[0]
    if state.f_history_mps2 is None:
        state.f_history_mps2 = np.repeat(dv[:1] / h0, 3, axis=0)
    hist = np.ascontiguousarray(state.f_history_mps2, dtype=float).copy()
    sig = np.concatenate([state.gyro_jitter_s, state.accel_jitter_s])
    if np.any(sig):
        u_tau = state.rng_jitter.random((n1 if first else n1 - 1, sig.size))   # the draws of uniform_jitter
    else:
        u_tau = np.zeros((0, 8))
    e = np.empty((n1, 8))
    _errors_kernel(t, np.ascontiguousarray(w_edge, dtype=float), dv, hist,
                   np.ascontiguousarray(gyro_axes, dtype=float), np.ascontiguousarray(accel_axes, dtype=float),
                   state.gyro_dither_amp_rad, state.gyro_dither_hz, state.gyro_dither_phase_rad,
                   state.gyro_strip, state.gyro_skew_s, state.accel_skew_s, u_tau, np.sqrt(3.0) * sig,
                   0 if first else 1, e)
    state.f_history_mps2 = hist
    if not first:
        e[0] = state.e_last_si
    state.e_last_si = e[-1].copy()
    return e
