"""CPU1 alignment mode (20 Hz): level, then gyrocompassing with time-scheduled gains.

Frames: b0 is the body frame at the start of alignment (inertially fixed); L0 the
local-level frame at that instant whose x axis is the horizontal projection of the
body x axis (so C^{L0}_{b0} = T(roll, pitch) holds only the two level angles);
L(t) the Earth-fixed frame that coincided with L0 at t = 0.

Measurement.  CPU1 integrates the velocity increments in b0, ΔV^{b0}(t) = ∫ C^{b0}_b f dt
(the attitude C^{b0}_b starts at unity and is updated by the navigate-mode attitude
algorithm without the local-vertical rotation).  On a stationary aircraft
f^{L0}(τ) = −exp([Ω^{L0}×] τ)(0, 0, g), so the level velocity

    z(t) = [ T̂ ΔV^{b0}(t) + ∫₀ᵗ exp([Ω̂×] τ) dτ (0, 0, g) ]_{x,y}

is v0 (the velocity at t = 0, zero for a still aircraft) when the estimated vertical T̂ and the horizontal Earth-rate components
Ω̂ = (Ω̂x, Ω̂y, −Ω sin L) are right.  The gravity integral is evaluated in closed form
(``gravity_integral_h``), which is what the report's time-weighted accumulations
approximate.  Linearized: z_x = −g t ε_y + g t²/2 δΩ_y, z_y = g t ε_x − g t²/2 δΩ_x
(ε the tilt of T̂, δΩ the Earth-rate error): two identical problems.

Estimation.  Time-scheduled Kalman gains (``gain_schedule``), precomputed from the
covariance recursion of a three-state model per axis, z = v0 + g t a + g t²/2 b, with
white velocity noise σ_v (gusts, vibration, quantization) and small process noise.
v0 is the aircraft's velocity at the start of the accumulation: on skids with the
rotor turning it is a few mm/s of vibration, and left out it biases the heading by
tenths of a degree at two minutes.  After each update the estimates are corrected
(T̂ ← (I − [ε̂×]) T̂, Ω̂ ← Ω̂ − δΩ̂, v̂0 += ...) and z is recomputed from the whole
accumulation with the new values.

Heading.  The L0 x axis points at ψ0 = atan2(−Ω̂y, Ω̂x) (Earth rate is (Ω cos L, 0)
along north, east); the body heading is ψ0 plus the yaw of C^{L(t)}_b.

Navigate-mode initialization: C^{w}_b = E(t) · T̂ · C^{b0}_b(t) with the Earth-angle
rotation E(t) = exp(−[Ω̂×] t) = C^{L(t)}_{L0}; the navigation frame is w = L(t), so
the initial wander angle is ψ0.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navsim.cpu1.kernel import matmul3, orthonormalize, rotvec_to_mat
from tetradcore import earth


@njit(cache=True)
def gain_schedule(n_frames, dt_s, first_frame, g, sigma_v, sigma_tilt0, sigma_rate0,
                  q_tilt, q_rate, sigma_v0=0.02):
    """Time-scheduled Kalman gains (n_frames, 3) for the state (tilt, rate, v0).

    Per level axis z(t) = v0 + g t a + g t²/2 b: a tilt, b an Earth-rate error and v0
    the velocity of the (vibrating) aircraft at the start of the accumulation, which
    the accumulated specific force lacks.  Frame k ends at t = (k + 1) dt; gains are
    zero before ``first_frame``.  P0 = diag(σ_tilt0², σ_rate0², σ_v0²); Q =
    diag(q_tilt², q_rate², 0) dt; R = σ_v².
    """
    k_out = np.zeros((n_frames, 3))
    p = np.zeros((3, 3))
    p[0, 0] = sigma_tilt0 ** 2
    p[1, 1] = sigma_rate0 ** 2
    p[2, 2] = sigma_v0 ** 2
    r = sigma_v ** 2
    hv = np.zeros(3)
    ph = np.zeros(3)
    for k in range(first_frame, n_frames):
        t = (k + 1) * dt_s
        hv[0] = g * t
        hv[1] = 0.5 * g * t * t
        hv[2] = 1.0
        s = r
        for i in range(3):
            ph[i] = p[i, 0] * hv[0] + p[i, 1] * hv[1] + p[i, 2] * hv[2]
            s += hv[i] * ph[i]
        for i in range(3):
            k_out[k, i] = ph[i] / s
        # P <- (I − K H) P + Q   (Joseph-free form; P stays symmetric)
        for i in range(3):
            for j in range(3):
                p[i, j] -= ph[i] * ph[j] / s
        p[0, 0] += q_tilt ** 2 * dt_s
        p[1, 1] += q_rate ** 2 * dt_s
    return k_out


@njit(cache=True)
def gravity_integral_h(ox, oy, oz, t, g):
    """Horizontal part of ∫₀ᵗ exp([Ω×] τ) dτ · (0, 0, g), m/s (closed form)."""
    w2 = ox * ox + oy * oy + oz * oz
    w = math.sqrt(w2)
    wt = w * t
    if wt < 1e-3:
        a = t * t / 2.0 - w2 * t ** 4 / 24.0          # (1 − cos wt)/w² · ... per unit
        b = t ** 3 / 6.0 - w2 * t ** 5 / 120.0        # (t − sin wt / w)/w²
    else:
        a = (1.0 - math.cos(wt)) / w2
        b = (t - math.sin(wt) / w) / w2
    # [Ω×]ẑ = (Ωy, −Ωx, 0); [Ω×]²ẑ = Ω Ωz − ẑ w²
    return g * (a * oy + b * ox * oz), g * (-a * ox + b * oy * oz)


@njit(cache=True)
def level_matrix(dv0, dv1, dv2, out):
    """Coarse level: C^{L0}_{b0} (roll, pitch, zero yaw) from accumulated ΔV^{b0}."""
    roll = math.atan2(-dv1, -dv2)
    pitch = math.atan2(dv0, math.sqrt(dv1 * dv1 + dv2 * dv2))
    euler_to_mat(roll, pitch, 0.0, out)


@njit(cache=True)
def euler_to_mat(roll, pitch, yaw, out):
    """Body-to-level C^n_b for roll, pitch, yaw (z-y-x)."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    sy, cy = math.sin(yaw), math.cos(yaw)
    out[0, 0] = cp * cy
    out[0, 1] = sr * sp * cy - cr * sy
    out[0, 2] = cr * sp * cy + sr * sy
    out[1, 0] = cp * sy
    out[1, 1] = sr * sp * sy + cr * cy
    out[1, 2] = cr * sp * sy - sr * cy
    out[2, 0] = -sp
    out[2, 1] = sr * cp
    out[2, 2] = cr * cp


@njit(cache=True)
def level_velocity(t_hat, om, dv_b0, t, g, oz):
    """Level velocity measurement (z_x, z_y), m/s."""
    gx, gy = gravity_integral_h(om[0], om[1], oz, t, g)
    zx = t_hat[0, 0] * dv_b0[0] + t_hat[0, 1] * dv_b0[1] + t_hat[0, 2] * dv_b0[2] + gx
    zy = t_hat[1, 0] * dv_b0[0] + t_hat[1, 1] * dv_b0[1] + t_hat[1, 2] * dv_b0[2] + gy
    return zx, zy


@njit(cache=True)
def align_update(t_hat, om, v0, dv_b0, t, g, oz, ka, kb, kc, wk):
    """One Kalman correction of T̂ (3, 3), Ω̂ (om, 2) and the initial-velocity estimate
    v0 (2,) in place; returns the innovations (z_x − v0_x, z_y − v0_y).

    Gains (ka, kb, kc) for the model z = v0 + (g t, g t²/2)·(a, b):
    z_y: a = ε_x, b = −δΩ_x;  z_x: a = −ε_y, b = δΩ_y.
    """
    zx, zy = level_velocity(t_hat, om, dv_b0, t, g, oz)
    nx = zx - v0[0]
    ny = zy - v0[1]
    ex = ka * ny
    ey = -ka * nx
    om[0] += kb * ny
    om[1] -= kb * nx
    v0[0] += kc * nx
    v0[1] += kc * ny
    # T̂ <- (I − [ε×]) T̂ as an exact rotation by −ε
    r = wk[0]
    tmp = wk[1]
    rotvec_to_mat(-ex, -ey, 0.0, r)
    matmul3(r, t_hat, tmp)
    for i in range(3):          # element by element: callable from kernels compiled without NRT
        for j in range(3):
            t_hat[i, j] = tmp[i, j]
    orthonormalize(t_hat, tmp)
    return nx, ny


def align_update_reference(t_hat, om, v0, dv_b0, t, g, oz, ka, kb, kc):
    """Plain numpy/scipy reference of :func:`align_update` (returns new copies)."""
    from scipy.linalg import expm
    from scipy.spatial.transform import Rotation

    omega = np.array([om[0], om[1], oz])

    def skew(v):
        return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])

    # ∫₀ᵗ exp(Aτ) dτ is the upper-right block of exp([[A, I], [0, 0]] t) (Van Loan)
    big = np.zeros((6, 6))
    big[:3, :3] = skew(omega)
    big[:3, 3:] = np.eye(3)
    gint = (expm(big * t)[:3, 3:] @ [0.0, 0.0, g])[:2]
    nu = (np.asarray(t_hat) @ dv_b0)[:2] + gint - np.asarray(v0)
    eps = np.array([ka * nu[1], -ka * nu[0], 0.0])
    om2 = np.array([om[0] + kb * nu[1], om[1] - kb * nu[0]])
    v02 = np.asarray(v0) + kc * nu
    t2 = Rotation.from_rotvec(-eps).as_matrix() @ t_hat
    u, _, vt = np.linalg.svd(t2)
    return u @ vt, om2, v02, nu


def heading_from_rates(om_x, om_y):
    """Azimuth of the L0 x axis from the estimated horizontal Earth rate, rad."""
    return np.arctan2(-np.asarray(om_y), np.asarray(om_x))


def earth_rate_in_l0(lat_rad, psi0_rad):
    """True Earth rate in L0 for a frame x axis at azimuth ψ0 (for tests)."""
    w_n, _, w_d = earth.earth_rate_ned_rad_s(lat_rad)
    return np.array([w_n * np.cos(psi0_rad), -w_n * np.sin(psi0_rad), w_d])
