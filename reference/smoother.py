"""Smoothed reference trajectory: forward Kalman filter + Rauch-Tung-Striebel smoother.

Model
-----
The aircraft's horizontal position is written p(t) = nav(t) - d(t): the navigator's
position (STATE, interpolated to any instant) minus a correction d = (d_n, d_e).  The
navigator supplies the aircraft's short-term kinematics (its position change over
seconds is exact to centimetres); the DME ranges supply the absolute position.  The
correction d, that is the navigator's own error, follows a kinematic model:

    d' = w,   w' = a + white acceleration (``accel_psd_m2_s3``),
    a' = white jerk (``jerk_psd_m2_s5``), per axis,

a constant-acceleration model with jerk noise, the standard model of a smooth error
(the Schuler-type error of a navigator: accelerations of order g x tilt, 1e-3 m/s^2,
changing over the 84-min period) plus a little white acceleration for short-term
wander.  The defaults (1e-6 m^2/s^3, 1e-9 m^2/s^5) make the reported sigmas honest on
simulated flights (share of |error| < sigma 0.65-0.68 pooled over eight one-hour
flights); ``estimate_psd`` chooses both per axis by maximum likelihood of the
innovations instead.  The reference stays a DME reference: d is free to follow the
ranges on time scales of a few minutes.

State: d_n, d_e, w_n, w_e, a_n, a_e and one range bias per station heard (constant
over the flight, prior sigma = the error model's bias sigma).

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
covariance, the correction d (navigator minus reference), and the smoothed station
biases with their sigmas.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymap3d
from numba import njit

from reference import catalog, geodesy
from reference.multilat import HorizontalSigmas, NavTrack
from reference.readings import DEFAULT_ERRORS, RangeErrorModel, Readings
from tetradcore.units import ARCSEC_RAD

#: Earth radius for converting the landmarks' angular uncertainty to metres.
_R_M = geodesy.WGS84.semimajor_axis
#: kinematic states: d_n, d_e, w_n, w_e, a_n, a_e
N_KIN = 6


@dataclass(frozen=True)
class SmootherConfig:
    accel_psd_m2_s3: float = 1e-6     #: white acceleration driving w, per axis
    estimate_psd: bool = False          #: maximum-likelihood PSD per axis in the last pass
    psd_grid_m2_s3: tuple = (1e-7, 1e-6, 1e-5, 1e-4)
    jerk_grid_m2_s5: tuple = (2e-12, 2e-11, 2e-10, 2e-9, 2e-8)
    psd_sweeps: int = 1
    initial_sigma_m: float = 2000.0
    initial_sigma_mps: float = 3.0
    initial_sigma_mps2: float = 0.01
    jerk_psd_m2_s5: float = 1e-9       #: white jerk driving a, per axis (Schuler-type errors)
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


@njit(cache=True)
def _transition(dt, n, q):
    """Transition and process noise over dt: state d (0,1), w (2,3), a (4,5), biases.

    ``q[0:2]``: white-acceleration spectral density (north, east), m^2/s^3, driving w;
    ``q[2:4]``: white-jerk spectral density, m^2/s^5, driving a.
    """
    f = np.eye(n)
    qm = np.zeros((n, n))
    for i in range(2):
        f[i, i + 2] = dt
        f[i, i + 4] = 0.5 * dt * dt
        f[i + 2, i + 4] = dt
        qa, qj = q[i], q[i + 2]
        d2, d3, d4, d5 = dt * dt, dt**3, dt**4, dt**5
        qm[i, i] = qa * d3 / 3.0 + qj * d5 / 20.0
        qm[i, i + 2] = qm[i + 2, i] = qa * d2 / 2.0 + qj * d4 / 8.0
        qm[i + 2, i + 2] = qa * dt + qj * d3 / 3.0
        qm[i, i + 4] = qm[i + 4, i] = qj * d3 / 6.0
        qm[i + 2, i + 4] = qm[i + 4, i + 2] = qj * d2 / 2.0
        qm[i + 4, i + 4] = qj * dt
    return f, qm


@njit(cache=True)
def kalman_rts(t, hrow, y, rvar, x0, p0, q, gate, backward=True):
    """Forward filter with gating, then (if ``backward``) RTS smoother, over time-ordered events.

    Events with ``rvar <= 0`` are output instants (prediction only); ``q`` holds the
    acceleration spectral density of the north and east axes.  Returns smoothed states
    (n_ev, n), covariances (n_ev, n, n), the gated flags, the normalised innovations and
    the log-likelihood of the innovations of the ranges used.
    """
    n_ev = t.size
    n = x0.size
    xf = np.empty((n_ev, n))
    pf = np.empty((n_ev, n, n))
    xp = np.empty((n_ev, n))
    pp = np.empty((n_ev, n, n))
    gated = np.zeros(n_ev, np.bool_)
    innov = np.zeros(n_ev)
    x = x0.copy()
    p = p0.copy()
    t_prev = t[0]
    loglik = 0.0
    for k in range(n_ev):
        f, qm = _transition(t[k] - t_prev, n, q)
        t_prev = t[k]
        x = f @ x
        p = f @ p @ f.T + qm
        xp[k] = x
        pp[k] = p
        if rvar[k] > 0.0:
            h = hrow[k]
            ph = p @ h
            s = h @ ph + rvar[k]
            nu = y[k] - h @ x
            innov[k] = nu / np.sqrt(s)
            if nu * nu > gate * gate * s:
                gated[k] = True
            else:
                loglik -= 0.5 * (nu * nu / s + np.log(s))
                kg = ph / s
                x = x + kg * nu
                ikh = np.eye(n) - np.outer(kg, h)
                p = ikh @ p @ ikh.T + rvar[k] * np.outer(kg, kg)
        xf[k] = x
        pf[k] = p
    if not backward:
        return xf, pf, gated, innov, loglik
    xs = np.empty((n_ev, n))
    ps = np.empty((n_ev, n, n))
    xs[n_ev - 1] = xf[n_ev - 1]
    ps[n_ev - 1] = pf[n_ev - 1]
    for k in range(n_ev - 2, -1, -1):
        f, qm = _transition(t[k + 1] - t[k], n, q)
        ct = np.linalg.solve(pp[k + 1], f @ pf[k])     # C^T = Pp^-1 F Pf  (symmetric P)
        c = ct.T
        xs[k] = xf[k] + c @ (xs[k + 1] - xp[k + 1])
        ps[k] = pf[k] + c @ (ps[k + 1] - pp[k + 1]) @ ct
    return xs, ps, gated, innov, loglik


def kalman_step_reference(x, p, dt, h, y, r, q):
    """One prediction + scalar update in plain numpy (the reference for :func:`kalman_rts`)."""
    n = x.size
    f = np.eye(n)
    qm = np.zeros((n, n))
    for i in range(2):
        f[i, i + 2] = dt
        f[i, i + 4] = dt**2 / 2
        f[i + 2, i + 4] = dt
        # discretised white acceleration (on w) and white jerk (on a): integrals of F G G^T F^T
        qa, qj = q[i], q[i + 2]
        idx = [i, i + 2, i + 4]
        ga = np.array([[dt**3 / 3, dt**2 / 2, 0], [dt**2 / 2, dt, 0], [0, 0, 0]])
        gj = np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2], [dt**3 / 6, dt**2 / 2, dt]])
        qm[np.ix_(idx, idx)] = qa * ga + qj * gj
    x = f @ x
    p = f @ p @ f.T + qm
    s = h @ p @ h + r
    k = p @ h / s
    x = x + k * (y - h @ x)
    p = (np.eye(n) - np.outer(k, h)) @ p
    return x, p


def _ml_psd(args, q, cfg):
    """Maximum-likelihood process noise per axis on grids: jerk PSD, then acceleration PSD."""
    q = q.copy()
    for _sweep in range(cfg.psd_sweeps):
        for slot, grid in ((2, cfg.jerk_grid_m2_s5), (3, cfg.jerk_grid_m2_s5), (0, cfg.psd_grid_m2_s3), (1, cfg.psd_grid_m2_s3)):
            best, best_ll = q[slot], -np.inf
            for cand in grid:
                qq = q.copy()
                qq[slot] = cand
                ll = kalman_rts(*args, qq, cfg.gate_sigmas, False)[4]
                if ll > best_ll:
                    best, best_ll = cand, ll
            q[slot] = best
    return q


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
    n = N_KIN + m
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
    q = np.array([cfg.accel_psd_m2_s3] * 2 + [cfg.jerk_psd_m2_s5] * 2)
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
            hrow[np.arange(n_r), N_KIN + col[sel]] = 1.0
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
        x0 = np.zeros(n)
        x0[0], x0[1] = dn_lin[0], de_lin[0]
        p0 = np.diag(np.concatenate([[cfg.initial_sigma_m**2] * 2, [cfg.initial_sigma_mps**2] * 2,
                                     [cfg.initial_sigma_mps2**2] * 2, [err.bias_sigma_m**2] * m]))
        args = (ev_t[order], hrow[order], yv[order], rv[order], x0, p0)
        if _pass == cfg.passes - 1 and cfg.estimate_psd:
            q = _ml_psd(args, q, cfg)
        xs, ps, gated, innov, _ = kalman_rts(*args, q, cfg.gate_sigmas)
        inv = np.empty_like(order)
        inv[order] = np.arange(order.size)
        out_k = inv[n_r + n_l:]
        dn_lin, de_lin = xs[out_k, 0], xs[out_k, 1]
        # smoothed residual test of every range used in this pass
        rk = inv[:n_r]
        hs = hrow[:n_r]
        res = yv[:n_r] - np.einsum("ij,ij->i", hs, xs[rk])
        var = np.einsum("ij,ijk,ik->i", hs, ps[rk], hs) + rv[:n_r]
        if _pass < cfg.passes - 1:
            gated_total[sel[(res**2 > cfg.gate_sigmas**2 * var) | gated[rk]]] = True
        else:   # the last pass: what its forward filter did not use
            gated_total[sel[gated[rk]]] = True
    cov = ps[out_k][:, :2, :2]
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
    b_idx = N_KIN + np.arange(m)
    return SmoothResult(
        t_s=t_out, lat_deg=lat - dlat, lon_deg=lon - dlon, alt_m=h, dn_m=dn_lin, de_m=de_lin, cov_ne_m2=cov,
        n_ranges=n_rng, station=st_idx, bias_m=xs[0, b_idx], bias_sigma_m=np.sqrt(ps[0, b_idx, b_idx]),
        reading_used=used, reading_gated=gated_total & in_span, landmarks=list(landmarks),
        counts={"ranges_used": int(used.sum()), "ranges_gated": int((gated_total & in_span).sum()),
                "landmark_fixes": len(landmarks), "accel_psd_n_m2_s3": float(q[0]), "accel_psd_e_m2_s3": float(q[1]),
                "jerk_psd_n_m2_s5": float(q[2]), "jerk_psd_e_m2_s5": float(q[3])},
    )
