"""CPU1 navigate mode: one 40-Hz strapdown step in a wander-azimuth frame.

Frames and signs (docs/cpu1.md):

* body b: x forward, y right, z down (= Tetrad frame);
* wander-azimuth navigation frame w: locally level, z down along the geodetic
  normal, x at the wander angle α east of true north (x_w = cos α N + sin α E), with
  no vertical transport rate relative to the Earth (ρ_z = 0), so α drifts with
  longitude and nothing is singular at a pole;
* Earth frame e: ECEF.  Position is the direction-cosine matrix C^e_w; latitude,
  longitude and α are read from it.

One step, frame interval T = 4 h (four 160-Hz sub-samples):

1. φ = Θ + coning (four-sample algorithm), Δv_b = V + ½Θ×V + sculling
   (``navsim.cpu1.kernel.frame_increments``);
2. Earth rate Ω^w = Ω·(third row of C^e_w), transport rate ρ^w from the velocity and
   the WGS-84 radii (tetradcore.earth);
3. velocity: Δv_w = C^w_b Δv_b − ½ζ×(C^w_b Δv_b) + g T − (2Ω^w + ρ^w)×v_mid T with
   normal gravity g along z_w, ζ = ω_iw T the navigation-frame rotation;
4. third-order baro-inertial vertical channel (gains k1, k2, k3);
5. attitude C^w_b ← R(ζ)ᵀ C^w_b R(φ), position C^e_w ← C^e_w R(ρ_mid T), both with
   exact rotation matrices.

``nav_step`` is the njit recursion; ``nav_step_reference`` is an independent plain
numpy/scipy version of the same step (the test compares them to 1e-12).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navsim.cpu1 import kernel as kn
from navsim.cpu1.kernel import frame_increments, matmul3, rotvec_to_mat
from tetradcore import earth

OMEGA = earth.OMEGA_IE_RAD_S


def vertical_gains(tau_s: float, lat_rad: float = 0.65, alt_m: float = 0.0):
    """Gains (k1 1/s, k2 1/s², k3 1/s³) of the third-order baro-inertial loop.

    Places the three poles of the altitude-error dynamics at −1/τ, including the
    unstable gravity-gradient term 2g/R (−∂g/∂h) that the loop must overcome:
    s³ + k1 s² + (k2 − 2g/R) s + k3 = (s + 1/τ)³.
    """
    p = 1.0 / tau_s
    gg = -float(earth.dgravity_dalt_per_s2(lat_rad, alt_m))
    return 3.0 * p, 3.0 * p * p + gg, p ** 3


@njit(cache=True)
def wander_position(c_ew):
    """(lat_rad, lon_rad, wander_rad) from the navigation-to-Earth cosines C^e_w."""
    lat = math.asin(max(-1.0, min(1.0, -c_ew[2, 2])))
    lon = math.atan2(-c_ew[1, 2], -c_ew[0, 2])
    wander = math.atan2(-c_ew[2, 1], c_ew[2, 0])
    return lat, lon, wander


@njit(cache=True)
def mat_ew_init(lat, lon, wander, out):
    """C^e_w = C^e_n(lat, lon) R_z(α), written into ``out``."""
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    sa, ca = math.sin(wander), math.cos(wander)
    n0, n1, n2 = -sl * co, -sl * so, cl
    e0, e1, e2 = -so, co, 0.0
    out[0, 0] = ca * n0 + sa * e0
    out[1, 0] = ca * n1 + sa * e1
    out[2, 0] = ca * n2 + sa * e2
    out[0, 1] = -sa * n0 + ca * e0
    out[1, 1] = -sa * n1 + ca * e1
    out[2, 1] = -sa * n2 + ca * e2
    out[0, 2] = -cl * co
    out[1, 2] = -cl * so
    out[2, 2] = -sl


@njit(cache=True)
def _transport(c_ew, vx, vy, h):
    """ρ^w (x, y) for ground velocity (vx, vy) in w at height h (ρ_z = 0)."""
    cl = math.sqrt(c_ew[2, 0] ** 2 + c_ew[2, 1] ** 2)
    ca = c_ew[2, 0] / cl
    sa = -c_ew[2, 1] / cl
    lat = math.asin(max(-1.0, min(1.0, -c_ew[2, 2])))
    rm, rn = earth.radii_m(lat)
    vn = ca * vx - sa * vy
    ve = sa * vx + ca * vy
    rho_n = ve / (rn + h)
    rho_e = -vn / (rm + h)
    return ca * rho_n + sa * rho_e, -sa * rho_n + ca * rho_e, lat


@njit(cache=True)
def nav_step(c_wb, c_ew, vel, vc, dth, dv, dt, baro_h, baro_on, k1, k2, k3, coning,
             wk, wv):
    """Advance the navigation state by one frame, in place.

    Parameters
    ----------
    c_wb : (3, 3) body-to-wander direction cosines C^w_b.
    c_ew : (3, 3) wander-to-Earth direction cosines C^e_w.
    vel : (3,) ground velocity in w, m/s (z down).
    vc : (2,) vertical channel: altitude m, acceleration correction m/s².
    dth, dv : (4, 3) compensated orthogonal sub-sample increments (rad, m/s).
    dt : frame interval T, s.
    baro_h : barometric altitude at the end of the frame, m.
    baro_on : bool, baro-inertial stabilization.
    k1, k2, k3 : vertical-loop gains.
    coning : bool, coning and sculling correction.
    wk : (4, 3, 3) and wv : (4, 3) scratch arrays.
    """
    phi = wv[0]
    dvb = wv[1]
    frame_increments(dth, dv, coning, phi, dvb)
    h = vc[0]
    vx, vy, vz = vel[0], vel[1], vel[2]
    # Earth rate and transport rate at the start
    wx, wy, wz = OMEGA * c_ew[2, 0], OMEGA * c_ew[2, 1], OMEGA * c_ew[2, 2]
    rx, ry, lat = _transport(c_ew, vx, vy, h)
    zx, zy, zz = (wx + rx) * dt, (wy + ry) * dt, wz * dt
    # specific-force velocity increment in w, referred to mid-frame nav axes
    sx = c_wb[0, 0] * dvb[0] + c_wb[0, 1] * dvb[1] + c_wb[0, 2] * dvb[2]
    sy = c_wb[1, 0] * dvb[0] + c_wb[1, 1] * dvb[1] + c_wb[1, 2] * dvb[2]
    sz = c_wb[2, 0] * dvb[0] + c_wb[2, 1] * dvb[1] + c_wb[2, 2] * dvb[2]
    sx, sy, sz = (sx - 0.5 * (zy * sz - zz * sy), sy - 0.5 * (zz * sx - zx * sz),
                  sz - 0.5 * (zx * sy - zy * sx))
    g = earth.gravity_mps2(lat, h - 0.5 * vz * dt)
    # Coriolis with a predicted mid-frame velocity
    mx = vx + 0.5 * sx
    my = vy + 0.5 * sy
    mz = vz + 0.5 * (sz + g * dt)
    cx, cy, cz = 2.0 * wx + rx, 2.0 * wy + ry, 2.0 * wz
    ax = sx - (cy * mz - cz * my) * dt
    ay = sy - (cz * mx - cx * mz) * dt
    az = sz + g * dt - (cx * my - cy * mx) * dt
    # vertical channel (third order, baro-inertial)
    e = h - baro_h if baro_on else 0.0
    vel[0] = vx + ax
    vel[1] = vy + ay
    vel[2] = vz + az + (k2 * e + vc[1]) * dt
    vc[1] += k3 * e * dt
    vc[0] = h - (0.5 * (vz + vel[2]) + k1 * e) * dt
    # transport rate at mid-frame; Earth rate at mid-frame
    rmx, rmy, _ = _transport(c_ew, 0.5 * (vx + vel[0]), 0.5 * (vy + vel[1]),
                             0.5 * (h + vc[0]))
    px, py = rmx * dt, rmy * dt
    # Ω^w at mid-frame: rotate by -½ ρT (w turns by ρT relative to e)
    wmx = wx - 0.5 * (py * wz)
    wmy = wy - 0.5 * (-px * wz)
    wmz = wz - 0.5 * (px * wy - py * wx)
    # attitude: C^w_b <- R(ζ)ᵀ C^w_b R(φ)
    rb = wk[0]
    rn = wk[1]
    tmp = wk[2]
    rotvec_to_mat(phi[0], phi[1], phi[2], rb)
    rotvec_to_mat(-(wmx + rmx) * dt, -(wmy + rmy) * dt, -wmz * dt, rn)
    matmul3(c_wb, rb, tmp)
    matmul3(rn, tmp, c_wb)
    # position: C^e_w <- C^e_w R(ρ T)
    rotvec_to_mat(px, py, 0.0, rb)
    matmul3(c_ew, rb, tmp)
    for i in range(3):          # element by element: callable from kernels compiled without NRT
        for j in range(3):
            c_ew[i, j] = tmp[i, j]


def nav_step_reference(c_wb, c_ew, vel, vc, dth, dv, dt, baro_h, baro_on, k1, k2, k3,
                       coning=True):
    """Plain numpy/scipy reference of :func:`nav_step`; returns new copies.

    Written independently (matrix exponentials by scipy, ``np.cross``, explicit
    frame conversions through NED) to check the compiled recursion.
    """
    from scipy.spatial.transform import Rotation

    dth = np.asarray(dth, float)
    dv = np.asarray(dv, float)
    theta = dth.sum(0)
    vsum = dv.sum(0)
    phi = theta.copy()
    dvb = vsum + 0.5 * np.cross(theta, vsum)
    if coning:
        k = {(0, 1): kn.K12, (0, 2): kn.K13, (0, 3): kn.K14, (1, 2): kn.K23,
             (1, 3): kn.K24, (2, 3): kn.K34}
        for (i, j), kij in k.items():
            phi += kij * np.cross(dth[i], dth[j])
            dvb += kij * (np.cross(dth[i], dv[j]) + np.cross(dv[i], dth[j]))
    h = vc[0]

    def lat_wander(c):
        lat = np.arcsin(-c[2, 2])
        wander = np.arctan2(-c[2, 1], c[2, 0])
        return lat, wander

    def rho_w(c, v, hh):
        lat, wander = lat_wander(c)
        rm, rn = earth.radii_m(lat)
        rot = np.array([[np.cos(wander), -np.sin(wander)], [np.sin(wander), np.cos(wander)]])
        vne = rot @ v[:2]
        rho_ne = np.array([vne[1] / (rn + hh), -vne[0] / (rm + hh)])
        return np.array([*(rot.T @ rho_ne), 0.0])

    omega_w = OMEGA * c_ew.T @ np.array([0.0, 0.0, 1.0])
    lat, _ = lat_wander(c_ew)
    rho = rho_w(c_ew, vel, h)
    zeta = (omega_w + rho) * dt
    s = c_wb @ dvb
    s = s - 0.5 * np.cross(zeta, s)
    g = earth.gravity_mps2(lat, h - 0.5 * vel[2] * dt)
    gv = np.array([0.0, 0.0, g * dt])
    vmid = vel + 0.5 * (s + gv)
    acc = s + gv - np.cross(2 * omega_w + rho, vmid) * dt
    e = h - baro_h if baro_on else 0.0
    vel2 = vel + acc
    vel2[2] += (k2 * e + vc[1]) * dt
    vc2 = np.array([h - (0.5 * (vel[2] + vel2[2]) + k1 * e) * dt, vc[1] + k3 * e * dt])
    rho_mid = rho_w(c_ew, 0.5 * (vel + vel2), 0.5 * (h + vc2[0]))
    omega_mid = omega_w - 0.5 * np.cross(rho_mid * dt, omega_w)
    rot = Rotation.from_rotvec
    c_wb2 = rot((omega_mid + rho_mid) * dt).as_matrix().T @ c_wb @ rot(phi).as_matrix()
    c_ew2 = c_ew @ rot(rho_mid * dt).as_matrix()
    return c_wb2, c_ew2, vel2, vc2
