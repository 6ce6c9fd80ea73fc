"""The CPU1 frame loop (njit): alignment frames at 20 Hz, then navigation at 40 Hz.

Called by :func:`navsim.cpu1.run_cpu1`, which prepares every array; see that module
and docs/cpu1.md for the meaning of each step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tetradcore import earth
from navsim.cpu1.kernel import frame_increments, matmul3, orthonormalize, rotvec_to_mat
from navsim.cpu1.align import align_update, level_matrix
from navsim.cpu1.navigate import mat_ew_init, nav_step, wander_position

# float output columns
F_LAT, F_LON, F_ALT, F_BARO, F_VN, F_VE, F_VU = 0, 1, 2, 3, 4, 5, 6
F_ROLL, F_PITCH, F_HDG, F_WANDER = 7, 8, 9, 10
F_P, F_Q, F_R, F_FX, F_FY, F_FZ = 11, 12, 13, 14, 15, 16
F_GPAR, F_APAR, F_GPAR10, F_APAR10, F_HDGEST, F_GS, F_TRACK, F_GSUM, F_ASUM = (
    17, 18, 19, 20, 21, 22, 23, 24, 25)
NF = 26
# int output columns
I_MODE, I_GDET, I_ADET, I_EXG, I_EXA, I_SAMPLE = 0, 1, 2, 3, 4, 5
NI = 6


@njit(cache=True)
def _frame_subsamples(counts, i0, nsamp, h, scale, bias, fcol, fkind, fmag, fonset,
                      quant, qsign, sub, msum):
    """Compensated increments of one frame, grouped into four sub-samples.

    counts rows i0 .. i0+nsamp (nsamp = 4 or 8); failure applied to column fcol for
    sample intervals starting at or after sample index fonset; sub (4, 8) and msum (8,)
    are written (SI units).
    """
    per = nsamp // 4
    for c in range(8):
        msum[c] = 0.0
        for j in range(4):
            sub[j, c] = 0.0
    for j in range(nsamp):
        i = i0 + j
        for c in range(8):
            dc = counts[i + 1, c] - counts[i, c]
            if c == fcol and i >= fonset:
                if fkind == 1:
                    dc += fmag * h / scale[c]
                elif fkind == 2:
                    dc *= 1.0 + fmag
                elif fkind == 3:
                    dc = 0.0
                elif fkind == 4:
                    dc = fmag / 4.0
            m = dc * scale[c] - bias[c] * h
            if quant:
                if dc > 0.0:
                    s = 1.0
                elif dc < 0.0:
                    s = -1.0
                else:
                    s = qsign[c]
                m += 0.5 * (s - qsign[c]) * scale[c]
                qsign[c] = s
            sub[j // per, c] += m
            msum[c] += m


@njit(cache=True)
def _orthogonal(sub, msum, mg, ma, eg, ea, size_on, lever, aaxes, h, w_prev, dth, dv):
    """Orthogonal sub-sample increments (dth, dv (4, 3)) from compensated ones, with
    the accelerometer size effect removed from ``sub`` and ``msum`` (in place)."""
    for j in range(4):
        for a in range(3):
            dth[j, a] = (mg[eg, a, 0] * sub[j, 0] + mg[eg, a, 1] * sub[j, 1]
                         + mg[eg, a, 2] * sub[j, 2] + mg[eg, a, 3] * sub[j, 3])
    if size_on:
        # u_i · [(ω(t_j) − ω(t_{j−1})) × r_i + ω_j × (ω_j × r_i) h] with ω_j the mean rate
        # of sub-sample j and ω(t_j) the rate at its end, extrapolated from the last three
        # means (11ω_j − 7ω_{j−1} + 2ω_{j−2})/6 (exact for a quadratic ω(t)); the plain
        # difference ω_j − ω_{j−1} lags ω̇ by h/2, an error that coning motion rectifies.
        # w_prev rows: ω_{j−1}, ω_{j−2}, ω(t_{j−1})
        for j in range(4):
            w0 = dth[j, 0] / h
            w1 = dth[j, 1] / h
            w2 = dth[j, 2] / h
            x0 = (11.0 * w0 - 7.0 * w_prev[0, 0] + 2.0 * w_prev[1, 0]) / 6.0
            x1 = (11.0 * w1 - 7.0 * w_prev[0, 1] + 2.0 * w_prev[1, 1]) / 6.0
            x2 = (11.0 * w2 - 7.0 * w_prev[0, 2] + 2.0 * w_prev[1, 2]) / 6.0
            d0, d1, d2 = x0 - w_prev[2, 0], x1 - w_prev[2, 1], x2 - w_prev[2, 2]
            for i in range(4):
                r0, r1, r2 = lever[i, 0], lever[i, 1], lever[i, 2]
                c0 = w1 * r2 - w2 * r1
                c1 = w2 * r0 - w0 * r2
                c2 = w0 * r1 - w1 * r0
                e0 = (w1 * c2 - w2 * c1) * h + (d1 * r2 - d2 * r1)
                e1 = (w2 * c0 - w0 * c2) * h + (d2 * r0 - d0 * r2)
                e2 = (w0 * c1 - w1 * c0) * h + (d0 * r1 - d1 * r0)
                corr = aaxes[i, 0] * e0 + aaxes[i, 1] * e1 + aaxes[i, 2] * e2
                sub[j, 4 + i] -= corr
                msum[4 + i] -= corr
            for a in range(3):
                w_prev[1, a] = w_prev[0, a]
            w_prev[0, 0], w_prev[0, 1], w_prev[0, 2] = w0, w1, w2
            w_prev[2, 0], w_prev[2, 1], w_prev[2, 2] = x0, x1, x2
    for j in range(4):
        for a in range(3):
            dv[j, a] = (ma[ea, a, 0] * sub[j, 4] + ma[ea, a, 1] * sub[j, 5]
                        + ma[ea, a, 2] * sub[j, 6] + ma[ea, a, 3] * sub[j, 7])


@njit(cache=True)
def run_frames(counts, n_af, n_nf, h, scale, bias, quant,
               mg, ma, vg, va, wg, wa, aaxes, lever, size_on,
               tetrad, exg0, exa0, fcol, fkind, fmag, fonset, kg, ka,
               gains, level_frames, lat0, lon0, alt0, c_nb0, vel_ned0,
               baro, baro_on, k1, k2, k3, coning, ortho_every,
               of, oi, mat_lb):
    """Run all frames; fills of (n, NF), oi (n, NI), mat_lb (n, 3, 3)."""
    sub = np.zeros((4, 8))
    msum = np.zeros(8)
    qsign = np.zeros(8)
    dth = np.zeros((4, 3))
    dv = np.zeros((4, 3))
    phi = np.zeros(3)
    dvb = np.zeros(3)
    wk = np.zeros((4, 3, 3))
    wv = np.zeros((4, 3))
    tmp = np.zeros((3, 3))
    tmp2 = np.zeros((3, 3))
    rg10 = np.zeros(10)
    ra10 = np.zeros(10)
    w_prev = np.zeros((3, 3))
    s_g = 0.0
    s_a = 0.0
    gdet = 0
    adet = 0
    exg = exg0
    exa = exa0
    fsensor_g = fcol >= 0 and fcol < 4
    fsensor_a = fcol >= 4
    # alignment state
    c_b0b = np.eye(3)
    dv_b0 = np.zeros(3)
    t_hat = np.eye(3)
    om = np.zeros(2)
    v0 = np.zeros(2)
    g_align = earth.gravity_mps2(lat0, alt0)
    oz = -earth.OMEGA_IE_RAD_S * math.sin(lat0)
    # navigation state
    c_wb = np.zeros((3, 3))
    c_ew = np.zeros((3, 3))
    vel = np.zeros(3)
    vc = np.zeros(2)
    c_nb = np.zeros((3, 3))
    n_tot = n_af + n_nf
    i0 = 0
    psi0 = 0.0
    mframe = np.zeros(8)
    thf = np.zeros(3)
    vf = np.zeros(3)
    for k in range(n_tot):
        nav = k >= n_af
        nsamp = 4 if nav else 8
        dt = 4 * h                     # interval of one four-sample group
        dt_frame = nsamp * h
        if k == n_af:
            # navigate-mode initialization
            if n_af > 0:
                t_al = n_af * 8 * h
                rotvec_to_mat(-om[0] * t_al, -om[1] * t_al, -oz * t_al, tmp)
                matmul3(tmp, t_hat, tmp2)
                matmul3(tmp2, c_b0b, c_wb)
                psi0 = math.atan2(-om[1], om[0])
                mat_ew_init(lat0, lon0, psi0, c_ew)
                vel[:] = 0.0
            else:
                c_wb[:, :] = c_nb0
                mat_ew_init(lat0, lon0, 0.0, c_ew)
                vel[:] = vel_ned0
            vc[0] = alt0
            vc[1] = 0.0
        # sensor processing in groups of four samples (one group per 40-Hz frame,
        # two per 20-Hz alignment frame): the attitude and velocity algorithms always
        # see four 160-Hz sub-samples
        eg = exg if exg > 0 else (0 if tetrad else 4)
        ea = exa if exa > 0 else (0 if tetrad else 4)
        for c in range(8):
            mframe[c] = 0.0
        for a in range(3):
            thf[a] = 0.0
            vf[a] = 0.0
        for grp in range(nsamp // 4):
            _frame_subsamples(counts, i0 + 4 * grp, 4, h, scale, bias, fcol, fkind, fmag,
                              fonset, quant, qsign, sub, msum)
            _orthogonal(sub, msum, mg, ma, eg, ea, size_on, lever, aaxes, h, w_prev, dth, dv)
            for c in range(8):
                mframe[c] += msum[c]
            for j in range(4):
                for a in range(3):
                    thf[a] += dth[j, a]
                    vf[a] += dv[j, a]
            if not nav:
                frame_increments(dth, dv, coning, phi, dvb)
                for a in range(3):
                    dv_b0[a] += (c_b0b[a, 0] * dvb[0] + c_b0b[a, 1] * dvb[1]
                                 + c_b0b[a, 2] * dvb[2])
                rotvec_to_mat(phi[0], phi[1], phi[2], tmp)
                matmul3(c_b0b, tmp, tmp2)
                c_b0b[:, :] = tmp2
            else:
                nav_step(c_wb, c_ew, vel, vc, dth, dv, dt, baro[i0 + 4], baro_on,
                         k1, k2, k3, coning, wk, wv)
        i_end = i0 + nsamp
        # parity residuals (counts) and voting
        rg = (vg[0] * mframe[0] + vg[1] * mframe[1] + vg[2] * mframe[2] + vg[3] * mframe[3]) / wg
        ra = (va[0] * mframe[4] + va[1] * mframe[5] + va[2] * mframe[6] + va[3] * mframe[7]) / wa
        rg10[k % 10] = rg
        ra10[k % 10] = ra
        s_g += rg
        s_a += ra
        t_run = i_end * h
        if gdet == 0 and s_g * s_g > kg[0] + kg[1] * t_run + kg[2] * t_run * t_run:
            gdet = 1
            if fsensor_g:
                exg = fcol + 1
        if adet == 0 and s_a * s_a > ka[0] + ka[1] * t_run + ka[2] * t_run * t_run:
            adet = 1
            if fsensor_a:
                exa = fcol - 3
        # outputs common to both modes
        of[k, F_GPAR] = rg
        of[k, F_APAR] = ra
        of[k, F_GPAR10] = rg10.sum()
        of[k, F_APAR10] = ra10.sum()
        of[k, F_GSUM] = s_g
        of[k, F_ASUM] = s_a
        of[k, F_P] = thf[0] / dt_frame
        of[k, F_Q] = thf[1] / dt_frame
        of[k, F_R] = thf[2] / dt_frame
        of[k, F_FX] = vf[0] / dt_frame
        of[k, F_FY] = vf[1] / dt_frame
        of[k, F_FZ] = vf[2] / dt_frame
        of[k, F_BARO] = baro[i_end]
        mode = 0
        if nav:
            mode |= 1
        if tetrad:
            mode |= 2
        mode |= gdet << 2
        mode |= adet << 3
        mode |= exg << 4
        mode |= exa << 7
        if fsensor_g and i_end > fonset:
            mode |= 1 << 10
        if fsensor_a and i_end > fonset:
            mode |= 1 << 11
        if baro_on and nav:
            mode |= 1 << 12
        oi[k, I_MODE] = mode
        oi[k, I_GDET] = gdet
        oi[k, I_ADET] = adet
        oi[k, I_EXG] = exg
        oi[k, I_EXA] = exa
        oi[k, I_SAMPLE] = i_end
        if not nav:
            # ---- alignment: estimation at 20 Hz
            if (k + 1) % ortho_every == 0:
                orthonormalize(c_b0b, tmp)
            t_al = (k + 1) * dt_frame
            zx = 0.0
            zy = 0.0
            if k + 1 == level_frames:
                level_matrix(dv_b0[0], dv_b0[1], dv_b0[2], t_hat)
            if k + 1 > level_frames:
                zx, zy = align_update(t_hat, om, v0, dv_b0, t_al, g_align, oz,
                                      gains[k, 0], gains[k, 1], gains[k, 2], wk)
            # attitude relative to L(t) = E(t) T̂ C^{b0}_b
            rotvec_to_mat(-om[0] * t_al, -om[1] * t_al, -oz * t_al, tmp)
            matmul3(tmp, t_hat, tmp2)
            matmul3(tmp2, c_b0b, c_nb)
            psi = math.atan2(-om[1], om[0])
            yaw_l = math.atan2(c_nb[1, 0], c_nb[0, 0])
            cp, sp = math.cos(psi), math.sin(psi)
            of[k, F_LAT] = lat0
            of[k, F_LON] = lon0
            of[k, F_ALT] = alt0
            of[k, F_VN] = cp * zx - sp * zy
            of[k, F_VE] = sp * zx + cp * zy
            of[k, F_VU] = 0.0
            of[k, F_WANDER] = psi
            if k + 1 > level_frames:
                he = psi + yaw_l
                he = math.atan2(math.sin(he), math.cos(he))
                of[k, F_HDGEST] = he
            else:
                of[k, F_HDGEST] = np.nan
            of[k, F_HDG] = of[k, F_HDGEST]
            # level-to-body in true-north level axes: rotate L(t) by ψ0
            for a in range(3):
                x_ = c_nb[0, a]
                y_ = c_nb[1, a]
                c_nb[0, a] = cp * x_ - sp * y_
                c_nb[1, a] = sp * x_ + cp * y_
        else:
            # ---- navigation
            if (k - n_af + 1) % ortho_every == 0:
                orthonormalize(c_wb, tmp)
                orthonormalize(c_ew, tmp)
            lat, lon, wander = wander_position(c_ew)
            ca, sa = math.cos(wander), math.sin(wander)
            vn = ca * vel[0] - sa * vel[1]
            ve = sa * vel[0] + ca * vel[1]
            for a in range(3):
                c_nb[0, a] = ca * c_wb[0, a] - sa * c_wb[1, a]
                c_nb[1, a] = sa * c_wb[0, a] + ca * c_wb[1, a]
                c_nb[2, a] = c_wb[2, a]
            of[k, F_LAT] = lat
            of[k, F_LON] = lon
            of[k, F_ALT] = vc[0]
            of[k, F_VN] = vn
            of[k, F_VE] = ve
            of[k, F_VU] = -vel[2]
            of[k, F_WANDER] = wander
            of[k, F_HDG] = math.atan2(c_nb[1, 0], c_nb[0, 0])
            of[k, F_HDGEST] = np.nan
        of[k, F_ROLL] = math.atan2(c_nb[2, 1], c_nb[2, 2])
        of[k, F_PITCH] = -math.asin(max(-1.0, min(1.0, c_nb[2, 0])))
        of[k, F_GS] = math.sqrt(of[k, F_VN] ** 2 + of[k, F_VE] ** 2)
        of[k, F_TRACK] = math.atan2(of[k, F_VE], of[k, F_VN])
        for a in range(3):
            for b in range(3):
                mat_lb[k, a, b] = c_nb[b, a]
        i0 = i_end
