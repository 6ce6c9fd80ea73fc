"""Small njit primitives shared by CPU1's alignment and navigation recursions.

Scalar code on preallocated arrays (no allocation in the per-frame path): 3-vector
cross products, 3x3 products, the exact rotation matrix of a rotation vector
(Rodrigues), the four-sample coning and sculling corrections, orthonormalization.
Every function here is njit-compiled; ``f.py_func`` is the plain-Python original.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Coefficients of the four-sample coning/sculling algorithm: the correction is
#: sum_{i<j} k_ij θ_i × θ_j over the four sub-sample rotation increments θ_1..θ_4.
#: For classical coning only the sums by separation matter: K1 = k12+k23+k34 = 214/105,
#: K2 = k13+k24 = 92/105, K3 = k14 = 54/105 (Ignagni 1996), the unique values that
#: cancel the x³, x⁵, x⁷ terms (x = Ωh) of the coning error; the residual drift is
#: α²Ω(Ωh)^8 · 4!/(2^5 · 9!!).  The split within K1 and K2 is taken symmetric.
K12 = 214.0 / 315.0
K23 = 214.0 / 315.0
K34 = 214.0 / 315.0
K13 = 46.0 / 105.0
K24 = 46.0 / 105.0
K14 = 54.0 / 105.0
#: Algorithm order N (sub-samples per attitude update).
CONING_ORDER = 4


@njit(cache=True)
def rotvec_to_mat(p0, p1, p2, out):
    """Exact rotation matrix exp([p×]) of a rotation vector, written into ``out`` (3, 3).

    For a body rotation vector φ over an interval, ``out`` is C^{b(k)}_{b(k+1)}.
    """
    n2 = p0 * p0 + p1 * p1 + p2 * p2
    if n2 < 1e-8:
        # Taylor series, error below 1e-26 at |p| = 1e-4
        a = 1.0 - n2 / 6.0 + n2 * n2 / 120.0
        b = 0.5 - n2 / 24.0 + n2 * n2 / 720.0
    else:
        n = math.sqrt(n2)
        a = math.sin(n) / n
        b = (1.0 - math.cos(n)) / n2
    out[0, 0] = 1.0 - b * (p1 * p1 + p2 * p2)
    out[1, 1] = 1.0 - b * (p0 * p0 + p2 * p2)
    out[2, 2] = 1.0 - b * (p0 * p0 + p1 * p1)
    out[0, 1] = -a * p2 + b * p0 * p1
    out[1, 0] = a * p2 + b * p0 * p1
    out[0, 2] = a * p1 + b * p0 * p2
    out[2, 0] = -a * p1 + b * p0 * p2
    out[1, 2] = -a * p0 + b * p1 * p2
    out[2, 1] = a * p0 + b * p1 * p2


@njit(cache=True)
def matmul3(a, b, out):
    """out = a @ b for 3x3 arrays (out must not alias a or b)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True)
def orthonormalize(c, tmp):
    """One step of c <- c - ½(c cᵀ - I) c, in place (tmp: a 3x3 work array).

    Removes first-order non-orthogonality and non-normality (quadratic convergence).
    """
    for i in range(3):
        for j in range(3):
            tmp[i, j] = c[i, 0] * c[j, 0] + c[i, 1] * c[j, 1] + c[i, 2] * c[j, 2]
        tmp[i, i] -= 1.0
    for j in range(3):
        c0 = c[0, j]
        c1 = c[1, j]
        c2 = c[2, j]
        for i in range(3):
            c[i, j] -= 0.5 * (tmp[i, 0] * c0 + tmp[i, 1] * c1 + tmp[i, 2] * c2)


@njit(cache=True)
def cross_acc(a, i, b, j, k, out):
    """out += k · (a[i] × b[j]) for rows of (n, 3) arrays."""
    out[0] += k * (a[i, 1] * b[j, 2] - a[i, 2] * b[j, 1])
    out[1] += k * (a[i, 2] * b[j, 0] - a[i, 0] * b[j, 2])
    out[2] += k * (a[i, 0] * b[j, 1] - a[i, 1] * b[j, 0])


@njit(cache=True)
def frame_increments(dth, dv, coning, phi, dvb):
    """Attitude rotation vector and rotation-compensated velocity increment of a frame.

    Parameters
    ----------
    dth, dv : (4, 3) sub-sample rotation (rad) and velocity (m/s) increments, body.
    coning : bool, apply the coning and sculling corrections (else the single-sample
        algorithm: φ = Σθ, Δv = ΣΔv + ½ Θ×V).
    phi, dvb : (3,) outputs: φ (body rotation vector of the frame) and the velocity
        increment referred to the body frame at the start of the frame.
    """
    for a in range(3):
        phi[a] = dth[0, a] + dth[1, a] + dth[2, a] + dth[3, a]
        dvb[a] = dv[0, a] + dv[1, a] + dv[2, a] + dv[3, a]
    # rotation compensation ½ Θ × V
    t0, t1, t2 = phi[0], phi[1], phi[2]
    v0, v1, v2 = dvb[0], dvb[1], dvb[2]
    dvb[0] += 0.5 * (t1 * v2 - t2 * v1)
    dvb[1] += 0.5 * (t2 * v0 - t0 * v2)
    dvb[2] += 0.5 * (t0 * v1 - t1 * v0)
    if coning:
        cross_acc(dth, 0, dth, 1, K12, phi)
        cross_acc(dth, 0, dth, 2, K13, phi)
        cross_acc(dth, 0, dth, 3, K14, phi)
        cross_acc(dth, 1, dth, 2, K23, phi)
        cross_acc(dth, 1, dth, 3, K24, phi)
        cross_acc(dth, 2, dth, 3, K34, phi)
        # sculling: sum k_ij (θ_i × v_j + v_i × θ_j)
        cross_acc(dth, 0, dv, 1, K12, dvb)
        cross_acc(dv, 0, dth, 1, K12, dvb)
        cross_acc(dth, 0, dv, 2, K13, dvb)
        cross_acc(dv, 0, dth, 2, K13, dvb)
        cross_acc(dth, 0, dv, 3, K14, dvb)
        cross_acc(dv, 0, dth, 3, K14, dvb)
        cross_acc(dth, 1, dv, 2, K23, dvb)
        cross_acc(dv, 1, dth, 2, K23, dvb)
        cross_acc(dth, 1, dv, 3, K24, dvb)
        cross_acc(dv, 1, dth, 3, K24, dvb)
        cross_acc(dth, 2, dv, 3, K34, dvb)
        cross_acc(dv, 2, dth, 3, K34, dvb)


@njit(cache=True)
def attitude_sequence(dth_sub, coning):
    """Body attitude C^{b0}_{b(k)} after each frame from sub-sample rotation increments.

    Parameters
    ----------
    dth_sub : (n, 4, 3) rotation increments, four sub-samples per frame, rad.
    coning : bool, apply the four-sample coning correction.

    Returns
    -------
    (n + 1, 3, 3) direction cosines, identity first (no orthogonalization).
    """
    n = dth_sub.shape[0]
    out = np.empty((n + 1, 3, 3))
    c = np.eye(3)
    r = np.empty((3, 3))
    tmp = np.empty((3, 3))
    phi = np.empty(3)
    dvb = np.empty(3)
    zero = np.zeros((4, 3))
    out[0] = c
    for k in range(n):
        frame_increments(dth_sub[k], zero, coning, phi, dvb)
        rotvec_to_mat(phi[0], phi[1], phi[2], r)
        matmul3(c, r, tmp)
        c[:, :] = tmp
        out[k + 1] = c
    return out
