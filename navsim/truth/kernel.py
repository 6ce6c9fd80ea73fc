"""Numba kernels of the analytic truth trajectory (private to navsim.truth.trajectory).

The trajectory is stored as

* ``coef (nch, nseg, 6)``: piecewise quintic polynomials on a uniform knot grid
  ``t0 + k·dt`` in the power basis of the local time ``x = t − t_k`` (ascending
  powers); channels 0-5 are latitude (rad), longitude (rad), height (m), roll, pitch,
  heading (rad); channels 6.. are envelopes (dimensionless) of the perturbation terms;
* perturbation terms ``k``: ``E_k(t) (a_kc sin ω_k t + b_kc cos ω_k t)`` added to
  channel ``c`` (0-5), ``E_k`` the envelope channel ``env[k]`` (−1: none, E = 1);
* an optional coning factor ``C_nb = C_euler(roll, pitch, heading) · C_cone(t)``,
  ``C_cone = R_x(Ωt) R_y(α) R_x(−Ωt)`` (classical coning, half-angle α, rate Ω).

Everything downstream (velocity, acceleration, body rates, specific force) is the
closed-form derivative of these functions, consistent with the WGS-84 model of
:mod:`tetradcore.earth`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tetradcore.earth import E2, OMEGA_IE_RAD_S, gravity_mps2, radii_m

N_BASE = 6


@njit(cache=True, inline="always")
def _poly(c, x):
    """Value and two derivatives of c0 + c1 x + ... + c5 x^5."""
    v = ((((c[5] * x + c[4]) * x + c[3]) * x + c[2]) * x + c[1]) * x + c[0]
    d1 = (((5.0 * c[5] * x + 4.0 * c[4]) * x + 3.0 * c[3]) * x + 2.0 * c[2]) * x + c[1]
    d2 = ((20.0 * c[5] * x + 12.0 * c[4]) * x + 6.0 * c[3]) * x + 2.0 * c[2]
    return v, d1, d2


@njit(cache=True, inline="always")
def eval_point(t, sn, cs, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
               ch, w_b, f_b, mat_nb, pos, v_n, full):
    """Evaluate the trajectory at one time.

    ``sn``, ``cs``: sin and cos of ``om * t`` for every term (given by the caller so
    that sequential callers can use recurrences).  ``ch (nch, 3)``: scratch array,
    returns channel values and derivatives after perturbations.  Outputs written to
    ``w_b`` (ω_ib in body, rad/s), ``f_b`` (specific force in body, m/s²),
    ``mat_nb (3,3)``, ``pos`` (lat, lon, h), ``v_n`` (NED velocity, m/s).

    ``full`` (a constant of the caller, so the compiler drops what it does not use):
    False computes only ``pos``, ``v_n`` and ``mat_nb`` (what truth.parquet holds,
    :func:`_truth_core`), with the same operations as True for them, so the same
    values; ``w_b`` and ``f_b`` are then left alone.  It leaves out the second
    derivatives of the position channels, the attitude rates, the radii's derivatives,
    gravity, the transport and Coriolis rates and the coning rate.
    """
    nch = coef.shape[0]
    nseg = coef.shape[1]
    seg = int(np.floor((t - t0) / dt))
    if seg < 0:
        seg = 0
    elif seg > nseg - 1:
        seg = nseg - 1
    x = t - (t0 + seg * dt)
    for c in range(nch):
        cc = coef[c, seg]
        if c >= 3 and c < N_BASE:
            # attitude channels: value and rate only
            ch[c, 0] = ((((cc[5] * x + cc[4]) * x + cc[3]) * x + cc[2]) * x + cc[1]) * x + cc[0]
            if full:
                ch[c, 1] = (((5.0 * cc[5] * x + 4.0 * cc[4]) * x + 3.0 * cc[3]) * x + 2.0 * cc[2]) * x + cc[1]
        else:
            v, d1, d2 = _poly(cc, x)
            ch[c, 0] = v
            ch[c, 1] = d1
            ch[c, 2] = d2
    # perturbation terms (the envelopes themselves are left unperturbed)
    for k in range(om.shape[0]):
        e = tenv[k]
        if e >= 0:
            E = ch[N_BASE + e, 0]
            E1 = ch[N_BASE + e, 1]
            E2_ = ch[N_BASE + e, 2]
            if E == 0.0 and E1 == 0.0 and E2_ == 0.0:
                continue
        else:
            E = 1.0
            E1 = 0.0
            E2_ = 0.0
        w = om[k]
        s = sn[k]
        co = cs[k]
        for c in range(3):
            a = ta[k, c]
            b = tb[k, c]
            S = a * s + b * co
            S1 = w * (a * co - b * s)
            ch[c, 0] += E * S
            ch[c, 1] += E1 * S + E * S1
            if full:
                ch[c, 2] += E2_ * S + 2.0 * E1 * S1 - E * w * w * S
        for c in range(3, N_BASE):
            a = ta[k, c]
            b = tb[k, c]
            S = a * s + b * co
            if full:
                S1 = w * (a * co - b * s)
            ch[c, 0] += E * S
            if full:
                ch[c, 1] += E1 * S + E * S1

    lat = ch[0, 0]
    lat1 = ch[0, 1]
    lat2 = ch[0, 2]
    lon1 = ch[1, 1]
    lon2 = ch[1, 2]
    h = ch[2, 0]
    h1 = ch[2, 1]
    h2 = ch[2, 2]
    pos[0] = lat
    pos[1] = ch[1, 0]
    pos[2] = h

    sl = np.sin(lat)
    cl = np.cos(lat)
    rm, rn = radii_m(lat)
    if full:
        w2 = 1.0 - E2 * sl * sl
        drm = 3.0 * rm * E2 * sl * cl / w2       # dM/dlat
        drn = rn * E2 * sl * cl / w2             # dN/dlat
    vn = (rm + h) * lat1
    ve = (rn + h) * cl * lon1
    vd = -h1
    if full:
        an = (drm * lat1 + h1) * lat1 + (rm + h) * lat2
        ae = (drn * lat1 + h1) * cl * lon1 - (rn + h) * sl * lat1 * lon1 + (rn + h) * cl * lon2
        ad = -h2
    v_n[0] = vn
    v_n[1] = ve
    v_n[2] = vd
    if full:
        # ω_ie + ω_en and 2ω_ie + ω_en in NED
        wie_n = OMEGA_IE_RAD_S * cl
        wie_d = -OMEGA_IE_RAD_S * sl
        wen_n = lon1 * cl
        wen_e = -lat1
        wen_d = -lon1 * sl
        win_n = wie_n + wen_n
        win_e = wen_e
        win_d = wie_d + wen_d
        cn = 2.0 * wie_n + wen_n
        ce = wen_e
        cd = 2.0 * wie_d + wen_d
        g = gravity_mps2(lat, h)
        fn = an + (ce * vd - cd * ve)
        fe = ae + (cd * vn - cn * vd)
        fd = ad + (cn * ve - ce * vn) - g

    # attitude: 3-2-1 Euler angles (roll r, pitch p, heading y)
    r = ch[3, 0]
    p = ch[4, 0]
    y = ch[5, 0]
    r1 = ch[3, 1]
    p1 = ch[4, 1]
    y1 = ch[5, 1]
    sr = np.sin(r)
    cr = np.cos(r)
    sp = np.sin(p)
    cp = np.cos(p)
    sy = np.sin(y)
    cy = np.cos(y)
    c00 = cp * cy
    c01 = sr * sp * cy - cr * sy
    c02 = cr * sp * cy + sr * sy
    c10 = cp * sy
    c11 = sr * sp * sy + cr * cy
    c12 = cr * sp * sy - sr * cy
    c20 = -sp
    c21 = sr * cp
    c22 = cr * cp
    if full:
        wx = r1 - y1 * sp
        wy = p1 * cr + y1 * cp * sr
        wz = -p1 * sr + y1 * cp * cr
    if cone_a != 0.0:
        # C_cone = Rx(Ωt) Ry(α) Rx(−Ωt);  ω_cone = Ω (cos α − 1, −sin α sin Ωt, sin α cos Ωt)
        sa = np.sin(cone_a)
        ca = np.cos(cone_a)
        so = np.sin(cone_w * t)
        co_ = np.cos(cone_w * t)
        # Rx(Ωt) Ry(α) Rx(−Ωt), written out
        k00 = ca
        k01 = -sa * so
        k02 = sa * co_
        k10 = sa * so
        k11 = co_ * co_ + so * so * ca
        k12 = co_ * so * (1.0 - ca)
        k20 = -sa * co_
        k21 = co_ * so * (1.0 - ca)
        k22 = so * so + co_ * co_ * ca
        if full:
            # ω = Kᵀ ω_euler + ω_cone
            ox = k00 * wx + k10 * wy + k20 * wz + cone_w * (ca - 1.0)
            oy = k01 * wx + k11 * wy + k21 * wz - cone_w * sa * so
            oz = k02 * wx + k12 * wy + k22 * wz + cone_w * sa * co_
            wx = ox
            wy = oy
            wz = oz
        d00 = c00 * k00 + c01 * k10 + c02 * k20
        d01 = c00 * k01 + c01 * k11 + c02 * k21
        d02 = c00 * k02 + c01 * k12 + c02 * k22
        d10 = c10 * k00 + c11 * k10 + c12 * k20
        d11 = c10 * k01 + c11 * k11 + c12 * k21
        d12 = c10 * k02 + c11 * k12 + c12 * k22
        d20 = c20 * k00 + c21 * k10 + c22 * k20
        d21 = c20 * k01 + c21 * k11 + c22 * k21
        d22 = c20 * k02 + c21 * k12 + c22 * k22
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = d00, d01, d02, d10, d11, d12, d20, d21, d22
    mat_nb[0, 0] = c00
    mat_nb[0, 1] = c01
    mat_nb[0, 2] = c02
    mat_nb[1, 0] = c10
    mat_nb[1, 1] = c11
    mat_nb[1, 2] = c12
    mat_nb[2, 0] = c20
    mat_nb[2, 1] = c21
    mat_nb[2, 2] = c22
    if full:
        # body = C_bn (·) = C_nbᵀ (·)
        w_b[0] = wx + c00 * win_n + c10 * win_e + c20 * win_d
        w_b[1] = wy + c01 * win_n + c11 * win_e + c21 * win_d
        w_b[2] = wz + c02 * win_n + c12 * win_e + c22 * win_d
        f_b[0] = c00 * fn + c10 * fe + c20 * fd
        f_b[1] = c01 * fn + c11 * fe + c21 * fd
        f_b[2] = c02 * fn + c12 * fe + c22 * fd


def sample_span(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
                pos, v_n, mat_nb, w_b, f_b):
    """Evaluate the trajectory at the times ``t[i0:i1]`` (direct sin/cos).

    A Python function that allocates the scratch arrays of the compiled loop
    :func:`_sample_core` (called from Python only, as :func:`increments_span`'s).
    The sine and cosine of a term whose envelope is zero with its two derivatives at
    ``t`` are not computed: :func:`eval_point` skips such a term (the same envelope
    values, from the same polynomial evaluation), so they would not be used.
    """
    _sample_core(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat_nb, w_b, f_b,
                 *sample_scratch(om, coef))


def sample_scratch(om, coef) -> tuple:
    """The scratch arrays of one call of :func:`_sample_core` (sn, cs, ch, live)."""
    K = om.shape[0]
    return np.zeros(K), np.zeros(K), np.empty((coef.shape[0], 3)), np.ones(coef.shape[0] - N_BASE, np.bool_)


@njit(cache=True, inline="always")
def _sample_loop(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat_nb, w_b, f_b,
                 sn, cs, ch, live, full):
    """The loop of :func:`_sample_core` (``full``) and :func:`_truth_core` (not ``full``:
    ``w_b``, ``f_b`` are then one row each, never written; :func:`eval_point`).

    The sine and cosine of a term come from one argument ``om[k] * t[i]`` (the compiler
    makes the pair one ``sincos`` call, which gives the bits of ``sin`` and ``cos``)."""
    K = om.shape[0]
    nenv = coef.shape[0] - N_BASE
    nseg = coef.shape[1]
    for i in range(i0, i1):
        ti = t[i]
        if nenv > 0:
            seg = int(np.floor((ti - t0) / dt))
            if seg < 0:
                seg = 0
            elif seg > nseg - 1:
                seg = nseg - 1
            x = ti - (t0 + seg * dt)
            for e in range(nenv):
                v, d1, d2 = _poly(coef[N_BASE + e, seg], x)
                live[e] = not (v == 0.0 and d1 == 0.0 and d2 == 0.0)
        for k in range(K):
            if tenv[k] < 0 or live[tenv[k]]:
                arg = om[k] * ti
                sn[k] = np.sin(arg)
                cs[k] = np.cos(arg)
        row = i if full else 0
        eval_point(ti, sn, cs, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
                   ch, w_b[row], f_b[row], mat_nb[i], pos[i], v_n[i], full)


@njit(cache=True, nogil=True, _nrt=False)
def _sample_core(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat_nb, w_b, f_b,
                 sn, cs, ch, live):
    """The loop of :func:`sample_span` on the scratch arrays it is given, compiled without
    reference counting (the rows ``w_b[i]`` ... handed to :func:`eval_point` are views)."""
    _sample_loop(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat_nb, w_b, f_b,
                 sn, cs, ch, live, True)


def truth_scratch(om, coef) -> tuple:
    """The scratch arrays of one call of :func:`_truth_core` (sn, cs, ch, live, w_f)."""
    return (*sample_scratch(om, coef), np.empty((2, 3)))


@njit(cache=True, nogil=True, _nrt=False)
def _truth_core(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat_nb,
                sn, cs, ch, live, w_f):
    """:func:`_sample_core` for ``pos``, ``v_n`` and ``mat_nb`` only (what truth.parquet
    holds, :meth:`navsim.truth.trajectory.Trajectory.truth_rows_start`): the same values bit for bit, without the rates, the
    specific force and the second derivatives (:func:`eval_point` with ``full`` False;
    ``w_f`` a (2, 3) scratch in place of their rows)."""
    _sample_loop(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat_nb,
                 w_f[0:1], w_f[1:2], sn, cs, ch, live, False)


#: Intervals between exact re-evaluations of the perturbation terms' sin/cos in
#: :func:`increments_span` (uniform edges; rotations in between).
ANCHOR_INTERVALS = 64


def increments_span(i0, i1, edges, uniform, xq, wq, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
                    dth, dv, dww, w_edge):
    """Lobatto quadrature of ω_ib_b, f_b and ω ωᵀ over the intervals ``i0 .. i1-1`` of ``edges``.

    ``xq`` (m,) Lobatto nodes on [0, 1] with ``xq[0] = 0``, ``xq[-1] = 1``, ``wq``
    their weights (sum 1).  The interval end points are shared between neighbours.
    When ``uniform`` the sin/cos of the perturbation terms advance by rotations
    (re-computed exactly every :data:`ANCHOR_INTERVALS` intervals from the first edge;
    ``i0`` must then be a multiple of it); otherwise they are computed directly.
    Outputs: ``dth``, ``dv (n,3)``, ``dww (n,6)`` (xx, xy, xz, yy, yz, zz) and
    ``w_edge (n+1,3)`` (ω_ib_b at the edges; row ``i0`` written only when ``i0 = 0``).

    A span starting later (``i0 > 0``) first rebuilds what the pass from the first edge
    carries into interval ``i0``: the sin/cos at edge ``i0`` as the rotations left them
    (exact at edge ``i0 − 64``, then rotated over 64 intervals by the end-node rotation)
    and the rate and specific force evaluated there with them.

    A Python function: it allocates the scratch arrays and calls the compiled loop
    :func:`_increments_core`, which is only ever called from Python, so only ever
    compiled on its own.  Its arithmetic is compiled with fast-math reassociation, and a
    compiled caller that inlined it (a ``prange`` loop, or a compiled wrapper) can round
    differently; from Python every section (:func:`navsim.truth.trajectory.run_sections`)
    runs the one compiled version.
    """
    _increments_core(i0, i1, edges, uniform, xq, wq, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
                     dth, dv, dww, w_edge, *increments_scratch(xq, om, coef))


def increments_scratch(xq, om, coef) -> tuple:
    """The scratch arrays of one call of :func:`_increments_core` (sn, cs, s0, c0, rs, rc,
    ch, w, f, mat, pos, vn, wl, fl)."""
    m, K = xq.shape[0], om.shape[0]
    return (np.empty(K), np.empty(K), np.empty(K), np.empty(K), np.empty((m, K)), np.empty((m, K)),
            np.empty((coef.shape[0], 3)), np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3),
            np.empty(3), np.empty(3))


@njit(cache=True, nogil=True, _nrt=False, fastmath={"contract", "nsz", "arcp", "reassoc", "nnan", "ninf"})
def _increments_core(i0, i1, edges, uniform, xq, wq, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
                     dth, dv, dww, w_edge, sn, cs, s0, c0, rs, rc, ch, w, f, mat, pos, vn, wl, fl):
    """The loop of :func:`increments_span`, on scratch arrays it is given: compiled
    without reference counting (``_nrt=False``: it allocates nothing), which would
    otherwise put an atomic increment and decrement of every array handed to the
    inlined :func:`eval_point` into each evaluation (a fifth of the time).  Releases
    the GIL; call it from Python only (see :func:`increments_span`)."""
    n = edges.shape[0] - 1
    m = xq.shape[0]
    K = om.shape[0]
    if n <= 0:
        return
    h0 = (edges[n] - edges[0]) / n
    if uniform:
        for j in range(m):
            for k in range(K):
                rs[j, k] = np.sin(om[k] * xq[j] * h0)
                rc[j, k] = np.cos(om[k] * xq[j] * h0)
    # left edge of the first interval
    if i0 == 0 or not uniform:
        for k in range(K):
            sn[k] = np.sin(om[k] * edges[i0])
            cs[k] = np.cos(om[k] * edges[i0])
    else:
        ib = i0 - ANCHOR_INTERVALS
        for k in range(K):
            s0[k] = np.sin(om[k] * edges[ib])
            c0[k] = np.cos(om[k] * edges[ib])
        for i in range(ANCHOR_INTERVALS):
            for k in range(K):
                sn[k] = s0[k] * rc[m - 1, k] + c0[k] * rs[m - 1, k]
                cs[k] = c0[k] * rc[m - 1, k] - s0[k] * rs[m - 1, k]
            for k in range(K):
                s0[k] = sn[k]
                c0[k] = cs[k]
    eval_point(edges[i0], sn, cs, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
               ch, wl, fl, mat, pos, vn, True)
    if i0 == 0:
        for c in range(3):
            w_edge[0, c] = wl[c]
    for i in range(i0, i1):
        ta_ = edges[i]
        # the actual width (edges are rounded times); the rotations use the nominal one
        h = edges[i + 1] - ta_
        if uniform and i % ANCHOR_INTERVALS == 0:
            for k in range(K):
                s0[k] = np.sin(om[k] * ta_)
                c0[k] = np.cos(om[k] * ta_)
        sth0 = wq[0] * wl[0]
        sth1 = wq[0] * wl[1]
        sth2 = wq[0] * wl[2]
        sv0 = wq[0] * fl[0]
        sv1 = wq[0] * fl[1]
        sv2 = wq[0] * fl[2]
        q0 = wq[0] * wl[0] * wl[0]
        q1 = wq[0] * wl[0] * wl[1]
        q2 = wq[0] * wl[0] * wl[2]
        q3 = wq[0] * wl[1] * wl[1]
        q4 = wq[0] * wl[1] * wl[2]
        q5 = wq[0] * wl[2] * wl[2]
        for j in range(1, m):
            tj = ta_ + xq[j] * h
            if j == m - 1:
                tj = edges[i + 1]
            if uniform:
                for k in range(K):
                    sn[k] = s0[k] * rc[j, k] + c0[k] * rs[j, k]
                    cs[k] = c0[k] * rc[j, k] - s0[k] * rs[j, k]
            else:
                for k in range(K):
                    sn[k] = np.sin(om[k] * tj)
                    cs[k] = np.cos(om[k] * tj)
            eval_point(tj, sn, cs, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w,
                       ch, w, f, mat, pos, vn, True)
            wj = wq[j]
            sth0 += wj * w[0]
            sth1 += wj * w[1]
            sth2 += wj * w[2]
            sv0 += wj * f[0]
            sv1 += wj * f[1]
            sv2 += wj * f[2]
            q0 += wj * w[0] * w[0]
            q1 += wj * w[0] * w[1]
            q2 += wj * w[0] * w[2]
            q3 += wj * w[1] * w[1]
            q4 += wj * w[1] * w[2]
            q5 += wj * w[2] * w[2]
        if uniform:
            for k in range(K):
                s0[k] = sn[k]
                c0[k] = cs[k]
        dth[i, 0] = sth0 * h
        dth[i, 1] = sth1 * h
        dth[i, 2] = sth2 * h
        dv[i, 0] = sv0 * h
        dv[i, 1] = sv1 * h
        dv[i, 2] = sv2 * h
        dww[i, 0] = q0 * h
        dww[i, 1] = q1 * h
        dww[i, 2] = q2 * h
        dww[i, 3] = q3 * h
        dww[i, 4] = q4 * h
        dww[i, 5] = q5 * h
        for c in range(3):
            wl[c] = w[c]
            fl[c] = f[c]
            w_edge[i + 1, c] = w[c]


def lobatto(m: int):
    """Gauss-Lobatto nodes and weights on [0, 1] with ``m`` points (exact to degree 2m−3)."""
    if m < 3:
        raise ValueError("Lobatto quadrature needs at least 3 points")
    from numpy.polynomial import legendre as L

    c = np.zeros(m)
    c[-1] = 1.0                                  # P_{m-1}
    interior = np.sort(np.real(L.legroots(L.legder(c))))
    x = np.concatenate([[-1.0], interior, [1.0]])
    pm = L.legval(x, c)
    w = 2.0 / (m * (m - 1) * pm**2)
    return (x + 1.0) / 2.0, w / 2.0
