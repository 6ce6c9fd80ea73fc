"""Epoch fixes: DME multilateration at each slow-block time, vectorised over epochs.

At each epoch t_e (a navigation block of STATE):

1. **Ranges**: for every station, its newest reading in (t_e - window_s, t_e].  Each is
   moved to the epoch with the navigator's own short-term change of position: the
   range is corrected by rho(nav(t_e)) - rho(nav(t_r)), the change of the computed
   range from the navigator's position between the reading time t_r and t_e.  The
   navigator's error changes by centimetres over a few seconds (Schuler dynamics), so
   the correction adds nothing measurable to the range error.
2. **Start** (closed form, in the local east-north-up plane at the navigator position
   with the aircraft at baro altitude): for three or more ranges the linearised least
   squares in (x, y, x^2 + y^2); for two ranges the two-circle intersection, the
   ambiguity resolved by the previous fix (the latest accepted fix within
   ``prior_max_age_s``, carried to the epoch with the navigator's change of position),
   else by the navigator position.
3. **Weighted Gauss-Newton** on the WGS-84 ellipsoid: horizontal position unknown,
   altitude = baro altitude, ranges weighted by the total 1-sigma range error (bias,
   noise, quantisation: station biases are not estimated epoch by epoch).
4. **Screening**: geometry (some pair of lines of position must cross between 30 and
   150 deg); false locks by residual tests, in three steps:

   a. every epoch: a chi-square test of the residuals (total range sigma); with four or
      more ranges, leave-one-out: the range whose removal makes the rest consistent,
      and which the fit of the others predicts more than 5 sigma (of the prediction)
      and more than 0.5 n.mi. off, is rejected (twice at most); inconsistent epochs of
      two or three ranges are set aside;
   b. every reading against a robust reference: the running median (+-60 s) of the
      navigator-minus-fix of step a, carried to the reading's time by the navigator; the
      residuals of each station, less their median (the station bias), beyond 5 sigma
      and 0.5 n.mi. are false locks.  This verdict overrides step a for every reading
      it can judge (a reference within the window, three readings of the station);
   c. all epochs again without the false locks: two- and three-range epochs tested
      against the reference (an inconsistent three-range epoch must blame exactly one
      range; a gross range of a two-range epoch is rejected); the ambiguity of two
      ranges resolved by the reference (the previous fixes' median), a three-range
      Gauss-Newton restarted from it; a fix farther from the reference than 5 sigma and
      0.5 n.mi. restarted from it, and set aside if it stays far.

   A reading is thus rejected or used consistently at every epoch it falls into.
5. **Outputs**: position, 2x2 horizontal covariance (north, east), HDOP (unit-weight
   sqrt(trace((H^T H)^-1)) of the horizontal line-of-sight components), number of
   ranges, status.

The Gauss-Newton works in each epoch's tangent plane, the point lowered onto the baro
height with the Earth's curvature to second order (centimetres at 10 km); ranges are
ECEF distances and the final latitude and longitude come from pymap3d.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymap3d

from reference import catalog, geodesy
from reference.readings import DEFAULT_ERRORS, RangeErrorModel, Readings
from tetradcore.jit import LazyKernels
from tetradcore.units import NMI_M

#: The epoch solver's numba kernels, compiled on first use (tetradcore.jit): importing this
#: module imports no numba; Python code here calls a kernel as ``_LAZY.kernel(name)``.
_LAZY = LazyKernels(globals())
njit = _LAZY.njit

# epoch status codes
OK = 0
TOO_FEW = 1          #: fewer than two ranges
GEOMETRY = 2         #: no pair of lines of position crossing between 30 and 150 deg
INCONSISTENT = 3     #: residual test failed and no single range could be blamed
NO_CONVERGENCE = 4
STATUS_TEXT = {OK: "ok", TOO_FEW: "fewer than 2 ranges", GEOMETRY: "poor crossing angles",
               INCONSISTENT: "inconsistent ranges", NO_CONVERGENCE: "no convergence"}


@dataclass(frozen=True)
class EpochConfig:
    window_s: float = 4.0          #: ranges received in the last window_s seconds
    min_cross_deg: float = 30.0
    max_cross_deg: float = 150.0
    p_false_alarm: float = 1e-4    #: chi-square test level
    outlier_sigmas: float = 5.0    #: leave-one-out / prior residual threshold
    gross_floor_m: float = 0.5 * NMI_M   #: and a range is only called a false lock beyond this error
    median_half_width_s: float = 60.0    #: running median of the fixes used as the screening reference
    median_min_fixes: int = 10
    median_floor_sigma_m: float = 100.0  #: added uncertainty of that reference (biases)
    prior_max_age_s: float = 60.0
    prior_drift_mps: float = 2.0   #: allowance for the change of navigator error per second
    iterations: int = 5
    errors: RangeErrorModel = DEFAULT_ERRORS


@dataclass
class NavTrack:
    """The navigator's track from STATE (navigation blocks), interpolated linearly."""

    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    baro_alt_m: np.ndarray
    vn_mps: np.ndarray | None = None
    ve_mps: np.ndarray | None = None
    #: the rest of the navigator's state, for the smoother's navigator-error model
    vu_mps: np.ndarray | None = None
    roll_deg: np.ndarray | None = None
    pitch_deg: np.ndarray | None = None
    heading_deg: np.ndarray | None = None

    def at(self, t):
        t = np.asarray(t, float)
        return (np.interp(t, self.t_s, self.lat_deg), np.interp(t, self.t_s, self.lon_deg),
                np.interp(t, self.t_s, self.baro_alt_m))

    def speed_at(self, t):
        if self.vn_mps is None:
            return np.zeros(np.shape(t))
        return np.hypot(np.interp(t, self.t_s, self.vn_mps), np.interp(t, self.t_s, self.ve_mps))


class HorizontalSigmas:
    """Mixin: 1-sigma north and east from a ``cov_ne_m2 (n, 2, 2)`` attribute."""

    @property
    def sigma_n_m(self):
        return np.sqrt(self.cov_ne_m2[:, 0, 0])

    @property
    def sigma_e_m(self):
        return np.sqrt(self.cov_ne_m2[:, 1, 1])


@dataclass
class EpochFixes(HorizontalSigmas):
    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    cov_ne_m2: np.ndarray          #: (n, 2, 2) north/east covariance
    hdop: np.ndarray
    n_ranges: np.ndarray
    status: np.ndarray             #: OK or a reason code
    dn_m: np.ndarray               #: navigator minus fix, north
    de_m: np.ndarray
    reading_used: np.ndarray       #: per reading: used in an accepted fix
    reading_rejected: np.ndarray   #: per reading: rejected as a false lock
    counts: dict = field(default_factory=dict)

    @property
    def ok(self):
        return self.status == OK



def _chi2_limit(p_false_alarm, dof):
    """Chi-square test limit for integer degrees of freedom (array), from a small table."""
    table = _CHI2_CACHE.get(p_false_alarm)
    if table is None:
        # chi2.isf from scipy.special (scipy.stats costs 2 s of imports), imported here: its
        # 0.5-1.5 s of imports are not paid by a process that fixes no epoch (gtonyk, llplot)
        from scipy.special import chdtri

        table = _CHI2_CACHE[p_false_alarm] = chdtri(np.arange(1, 64), p_false_alarm)
    return table[np.clip(np.asarray(dof, np.int64), 1, 63) - 1]


_CHI2_CACHE: dict = {}


def _station_arrays(idx):
    st = catalog.stations()
    lat = np.array([st[i].lat_deg for i in idx])
    lon = np.array([st[i].lon_deg for i in idx])
    alt = np.array([st[i].alt_m for i in idx])
    return lat, lon, alt


def _solve2(a, b):
    """Batched solve of 2x2 systems a (n,2,2) x = b (n,2), and the inverse."""
    det = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    det = np.where(np.abs(det) > 1e-300, det, np.nan)
    inv = np.empty_like(a)
    inv[:, 0, 0] = a[:, 1, 1] / det
    inv[:, 1, 1] = a[:, 0, 0] / det
    inv[:, 0, 1] = -a[:, 0, 1] / det
    inv[:, 1, 0] = -a[:, 1, 0] / det
    return np.einsum("nij,nj->ni", inv, b), inv


class _Geometry:
    """Per-epoch local frames and station positions, shared by all solves."""

    def __init__(self, lat0, lon0, h0, st_lat, st_lon, st_alt):
        self.lat0, self.lon0, self.h0 = lat0, lon0, h0
        self.st_ecef = geodesy.to_ecef(st_lat, st_lon, st_alt)                     # (m, 3)
        e, n, u = geodesy.to_enu(st_lat[None, :], st_lon[None, :], st_alt[None, :],
                                 lat0[:, None], lon0[:, None], h0[:, None])
        self.st_enu = np.stack([e, n, u], axis=-1)                                  # (ne, m, 3)
        # ENU basis vectors in ECEF at each origin (rows: east, north), via pymap3d
        ex, ey, ez = pymap3d.enu2uvw(1.0, 0.0, 0.0, lat0, lon0)
        nx, ny, nz = pymap3d.enu2uvw(0.0, 1.0, 0.0, lat0, lon0)
        ux, uy, uz = pymap3d.enu2uvw(0.0, 0.0, 1.0, lat0, lon0)
        self.basis = np.stack([np.stack([ex, ey, ez], -1), np.stack([nx, ny, nz], -1)], axis=1)  # (ne,2,3)
        self.up = np.stack([ux, uy, uz], -1)
        self.origin = geodesy.to_ecef(lat0, lon0, h0)
        self.r_curv = geodesy.gaussian_radius_m(lat0) + h0

    def point(self, x, y, baro):
        """ECEF of the point (x east, y north) of the tangent plane, lowered onto the
        height ``baro`` (the Earth's curvature to second order: cm at 10 km)."""
        dz = baro - self.h0 - (x * x + y * y) / (2.0 * self.r_curv)
        return (self.origin + x[:, None] * self.basis[:, 0, :] + y[:, None] * self.basis[:, 1, :]
                + dz[:, None] * self.up), dz

    def predict(self, x, y, baro, latlon=False):
        """Ranges (ne, m), horizontal LOS components H (ne, m, 2: east, north), and lat, lon
        (pymap3d) when ``latlon``."""
        p, dz = self.point(x, y, baro)
        dx = p[:, 0:1] - self.st_ecef[None, :, 0]
        dy = p[:, 1:2] - self.st_ecef[None, :, 1]
        dw = p[:, 2:3] - self.st_ecef[None, :, 2]
        r = np.sqrt(dx * dx + dy * dy + dw * dw)
        b = self.basis
        h = np.empty(r.shape + (2,))
        h[..., 0] = (dx * b[:, 0:1, 0] + dy * b[:, 0:1, 1] + dw * b[:, 0:1, 2]) / r
        h[..., 1] = (dx * b[:, 1:2, 0] + dy * b[:, 1:2, 1] + dw * b[:, 1:2, 2]) / r
        if not latlon:
            return r, h, None, None
        lat, lon, _ = geodesy.from_enu(x, y, dz, self.lat0, self.lon0, self.h0)
        return r, h, lat, lon


def _normal(w, h, v=None):
    """Weighted normal matrix sum_m w h h^T (n, 2, 2) and, with v, sum_m w h v (n, 2)."""
    he, hn = h[..., 0], h[..., 1]
    we, wn = w * he, w * hn
    a = np.empty((w.shape[0], 2, 2))
    a[:, 0, 0] = np.sum(we * he, axis=1)
    a[:, 1, 1] = np.sum(wn * hn, axis=1)
    a[:, 0, 1] = a[:, 1, 0] = np.sum(we * hn, axis=1)
    if v is None:
        return a
    return a, np.stack([np.sum(we * v, axis=1), np.sum(wn * v, axis=1)], axis=-1)


def _gauss_newton_reference(geo, rng, w, baro, x, y, iterations):
    """The iterations of :func:`_gauss_newton` in numpy over all epochs at once (the
    reference :func:`_gauss_newton_kernel` is compared with): (x, y) after them."""
    for _ in range(iterations):
        r, h, _, _ = geo.predict(x, y, baro)
        v = np.where(w > 0, rng - r, 0.0)
        a, b = _normal(w, h, v)
        dx, _ = _solve2(a + 1e-18 * np.eye(2), b)
        dx = np.where(np.isfinite(dx), dx, 0.0)
        x, y = x + dx[:, 0], y + dx[:, 1]
        if np.nanmax(np.abs(dx), initial=0.0) < 1e-3:
            break
    return x, y


@njit(cache=True)
def _gauss_newton_kernel(origin, basis, up, h0, r_curv, st_ecef, rng, w, baro, x, y, iterations):
    """Weighted Gauss-Newton iterations of every epoch, in place on (x, y).

    Per epoch e, about (x, y) in its tangent plane: the point lowered onto the baro
    height (:meth:`_Geometry.point`), the ECEF range r_j to each station and the
    horizontal line-of-sight components h_j (east, north); the normal equations
    Σ w h hᵀ dx = Σ w h (ρ − r) (the 2 x 2 system regularised by 1e-18, singular:
    no step) and x ← x + dx.  As :func:`_gauss_newton_reference`, all epochs take a
    step until the largest step of the iteration is below 1 mm.
    """
    ne, m = rng.shape
    for _ in range(iterations):
        worst = 0.0
        for e in range(ne):
            dz = baro[e] - h0[e] - (x[e] * x[e] + y[e] * y[e]) / (2.0 * r_curv[e])
            px = origin[e, 0] + x[e] * basis[e, 0, 0] + y[e] * basis[e, 1, 0] + dz * up[e, 0]
            py = origin[e, 1] + x[e] * basis[e, 0, 1] + y[e] * basis[e, 1, 1] + dz * up[e, 1]
            pz = origin[e, 2] + x[e] * basis[e, 0, 2] + y[e] * basis[e, 1, 2] + dz * up[e, 2]
            a00 = a11 = a01 = b0 = b1 = 0.0
            for j in range(m):
                dx = px - st_ecef[j, 0]
                dy = py - st_ecef[j, 1]
                dw = pz - st_ecef[j, 2]
                r = np.sqrt(dx * dx + dy * dy + dw * dw)
                he = (dx * basis[e, 0, 0] + dy * basis[e, 0, 1] + dw * basis[e, 0, 2]) / r
                hn = (dx * basis[e, 1, 0] + dy * basis[e, 1, 1] + dw * basis[e, 1, 2]) / r
                v = rng[e, j] - r if w[e, j] > 0 else 0.0
                we = w[e, j] * he
                wn = w[e, j] * hn
                a00 += we * he
                a11 += wn * hn
                a01 += we * hn
                b0 += we * v
                b1 += wn * v
            a00 += 1e-18
            a11 += 1e-18
            det = a00 * a11 - a01 * a01
            if not np.abs(det) > 1e-300:
                det = np.nan
            sx = a11 / det * b0 + -a01 / det * b1
            sy = -a01 / det * b0 + a00 / det * b1
            sx = sx if np.isfinite(sx) else 0.0
            sy = sy if np.isfinite(sy) else 0.0
            x[e] += sx
            y[e] += sy
            worst = max(worst, abs(sx), abs(sy))
        if worst < 1e-3:
            break


def _gauss_newton(geo, rng, w, baro, x, y, iterations, latlon=True):
    """Weighted Gauss-Newton from (x, y) (:func:`_gauss_newton_kernel`), then the
    final ranges, lines of sight, residuals and (``latlon``) latitude, longitude."""
    x = np.array(x, float)
    y = np.array(y, float)
    _LAZY.kernel("_gauss_newton_kernel")(geo.origin, geo.basis, geo.up, geo.h0, geo.r_curv, geo.st_ecef,
                         np.ascontiguousarray(rng, float), np.ascontiguousarray(w, float),
                         np.asarray(baro, float), x, y, iterations)
    r, h, lat, lon = geo.predict(x, y, baro, latlon=latlon)
    v = np.where(w > 0, rng - r, 0.0)
    return x, y, v, h, lat, lon


def _closed_form(geo, rng, mask, prior_xy):
    """Closed-form start (x, y) per epoch, see the module docstring."""
    ne, m = rng.shape
    c = geo.st_enu
    rho2 = np.where(mask, rng**2 - c[..., 2] ** 2, 0.0)
    n = mask.sum(axis=1)
    x = np.zeros(ne)
    y = np.zeros(ne)
    # three or more: linear in (x, y, w = x^2 + y^2): -2 x cx - 2 y cy + w = rho^2 - cx^2 - cy^2
    many = n >= 3
    if many.any():
        ok, sx, sy = _LAZY.kernel("_linear_start")(np.ascontiguousarray(c[..., :2]), rng, rho2, mask)
        x = np.where(ok, sx, x)
        y = np.where(ok, sy, y)
    two = n == 2
    if two.any():
        order = np.argsort(~mask, axis=1, kind="stable")[:, :2]
        i0, i1 = order[:, 0], order[:, 1]
        ar = np.arange(ne)
        c0, c1 = c[ar, i0, :2], c[ar, i1, :2]
        r0 = np.sqrt(np.maximum(rho2[ar, i0], 0.0))
        r1 = np.sqrt(np.maximum(rho2[ar, i1], 0.0))
        dvec = c1 - c0
        d = np.maximum(np.hypot(dvec[:, 0], dvec[:, 1]), 1e-6)
        u = dvec / d[:, None]
        along = (r0**2 - r1**2 + d**2) / (2.0 * d)
        hh = np.sqrt(np.maximum(r0**2 - along**2, 0.0))
        perp = np.stack([-u[:, 1], u[:, 0]], axis=-1)
        base = c0 + along[:, None] * u
        p1 = base + hh[:, None] * perp
        p2 = base - hh[:, None] * perp
        d1 = np.sum((p1 - prior_xy) ** 2, axis=1)
        d2 = np.sum((p2 - prior_xy) ** 2, axis=1)
        pick = np.where((d1 <= d2)[:, None], p1, p2)
        x = np.where(two, pick[:, 0], x)
        y = np.where(two, pick[:, 1], y)
    bad = ~np.isfinite(x) | ~np.isfinite(y)
    x = np.where(bad, prior_xy[:, 0], x)
    y = np.where(bad, prior_xy[:, 1], y)
    return x, y


def _linear_start_reference(c_en, rng, rho2, mask):
    """:func:`_linear_start` in numpy (batched normal equations, ``np.linalg.solve``)."""
    ne, m = rng.shape
    a = np.stack([-2.0 * c_en[..., 0], -2.0 * c_en[..., 1], np.ones((ne, m))], axis=-1)
    b = rho2 - c_en[..., 0] ** 2 - c_en[..., 1] ** 2
    wt = np.where(mask, 1.0 / np.maximum(rng, 1.0) ** 2, 0.0)
    ata = np.einsum("nm,nmi,nmj->nij", wt, a, a)
    atb = np.einsum("nm,nmi,nm->ni", wt, a, b)
    many = mask.sum(axis=1) >= 3
    with np.errstate(all="ignore"):
        ok = many & (np.abs(np.linalg.det(np.where(many[:, None, None], ata, np.eye(3)))) > 0)
        sol = np.linalg.solve(np.where(ok[:, None, None], ata, np.eye(3)), np.where(ok[:, None], atb, 0.0)[..., None])[..., 0]
    return ok, sol[:, 0], sol[:, 1]


@njit(cache=True)
def _linear_start(c_en, rng, rho2, mask):
    """The closed-form start of the epochs of three or more ranges: (ok, x, y) per epoch.

    Weighted linear least squares in (x, y, w = x² + y²), one row per range j,
    -2 x c_x - 2 y c_y + w = ρ_j² - c_x² - c_y² (ρ_j² the range squared less the station's
    height above the plane, ``rho2``; weight 1 / range²); the 3 x 3 normal equations solved
    by Gaussian elimination with partial pivoting.  ``ok`` is false for fewer than three
    ranges or a singular (or not finite) system.  :func:`_linear_start_reference` is the
    same in numpy (equal to rounding: a test).
    """
    ne, m = rng.shape
    ok = np.zeros(ne, np.bool_)
    sx = np.zeros(ne)
    sy = np.zeros(ne)
    g = np.empty((3, 4))
    for e in range(ne):
        cnt = 0
        for j in range(m):
            cnt += mask[e, j]
        if cnt < 3:
            continue
        g[:] = 0.0
        for j in range(m):
            if not mask[e, j]:
                continue
            rr = max(rng[e, j], 1.0)
            wt = 1.0 / (rr * rr)
            a0, a1 = -2.0 * c_en[e, j, 0], -2.0 * c_en[e, j, 1]
            bj = rho2[e, j] - c_en[e, j, 0] ** 2 - c_en[e, j, 1] ** 2
            g[0, 0] += wt * a0 * a0
            g[0, 1] += wt * a0 * a1
            g[0, 2] += wt * a0
            g[1, 1] += wt * a1 * a1
            g[1, 2] += wt * a1
            g[2, 2] += wt
            g[0, 3] += wt * a0 * bj
            g[1, 3] += wt * a1 * bj
            g[2, 3] += wt * bj
        g[1, 0], g[2, 0], g[2, 1] = g[0, 1], g[0, 2], g[1, 2]
        good = True
        for col in range(3):                     # elimination with partial pivoting
            piv = col
            for r in range(col + 1, 3):
                if abs(g[r, col]) > abs(g[piv, col]):
                    piv = r
            if not (abs(g[piv, col]) > 0.0 and np.isfinite(g[piv, col])):
                good = False
                break
            if piv != col:
                for q in range(4):
                    g[col, q], g[piv, q] = g[piv, q], g[col, q]
            for r in range(col + 1, 3):
                f = g[r, col] / g[col, col]
                for q in range(col, 4):
                    g[r, q] -= f * g[col, q]
        if not good:
            continue
        z = g[2, 3] / g[2, 2]
        yv = (g[1, 3] - g[1, 2] * z) / g[1, 1]
        xv = (g[0, 3] - g[0, 1] * yv - g[0, 2] * z) / g[0, 0]
        ok[e] = True
        sx[e] = xv
        sy[e] = yv
    return ok, sx, sy


def _crossing_ok_reference(h, mask, lo_deg, hi_deg):
    """:func:`_crossing_ok` in numpy, all pairs of all epochs at once."""
    az = np.degrees(np.arctan2(h[..., 0], h[..., 1]))                  # (ne, m)
    diff = np.abs(az[:, :, None] - az[:, None, :]) % 180.0
    pair = mask[:, :, None] & mask[:, None, :]
    good = pair & (diff >= lo_deg) & (diff <= hi_deg)
    return good.any(axis=(1, 2))


def _crossing_ok(h, mask, lo_deg, hi_deg):
    """Per epoch: some pair of the used lines of position crosses at an angle within
    [lo_deg, hi_deg] (modulo 180 deg); ``h`` (ne, m, 2) the lines of sight (east, north)."""
    az = np.degrees(np.arctan2(h[..., 0], h[..., 1]))                  # (ne, m)
    return _LAZY.kernel("_crossing_kernel")(az, np.ascontiguousarray(mask), float(lo_deg), float(hi_deg))


@njit(cache=True)
def _crossing_kernel(az, mask, lo_deg, hi_deg):
    ne, m = az.shape
    out = np.zeros(ne, np.bool_)
    for e in range(ne):
        for i in range(m):
            if not mask[e, i]:
                continue
            for j in range(m):
                if mask[e, j]:
                    d = np.abs(az[e, i] - az[e, j]) % 180.0
                    if lo_deg <= d <= hi_deg:
                        out[e] = True
                        break
            if out[e]:
                break
    return out


def _gather(readings: Readings, exclude, t_e, window_s, st_idx):
    """(ne, m) newest reading index per station within the window (-1: none)."""
    ne, m = t_e.size, st_idx.size
    ridx = np.full((ne, m), -1, dtype=np.int64)
    for j, s in enumerate(st_idx):
        sel = np.flatnonzero((readings.station == s) & ~exclude)
        if sel.size == 0:
            continue
        tj = readings.t_s[sel]
        k = np.searchsorted(tj, t_e, side="right") - 1
        okk = (k >= 0)
        kk = np.maximum(k, 0)
        okk &= (t_e - tj[kk]) < window_s
        ridx[:, j] = np.where(okk, sel[kk], -1)
    return ridx


def _prior(t_e, accepted, dn, de, sig_h, max_age_s, drift_mps):
    """Previous accepted fix per epoch: (has, dn, de, sigma_m)."""
    idx = np.flatnonzero(accepted)
    if idx.size == 0:
        z = np.zeros(t_e.size)
        return np.zeros(t_e.size, bool), z, z, z
    pos = np.searchsorted(t_e[idx], t_e, side="left") - 1
    has = pos >= 0
    k = idx[np.maximum(pos, 0)]
    age = t_e - t_e[k]
    has &= age <= max_age_s
    return has, dn[k], de[k], sig_h[k] + drift_mps * age


def _nanmedian_rows(a, cnt):
    """Median of the finite values of each row (NaN sorts last), NaN for an empty row."""
    srt = np.sort(a, axis=1)
    rows = np.arange(a.shape[0])
    lo = srt[rows, np.maximum((cnt - 1) // 2, 0)]
    hi = srt[rows, np.maximum(cnt // 2, 0)]
    return np.where(cnt > 0, 0.5 * (lo + hi), np.nan)


def _window_medians_reference(dn, de, half):
    """:func:`_window_medians` in numpy: sliding windows of the NaN-padded series, sorted."""
    pad = lambda a: np.pad(a, half, constant_values=np.nan)  # noqa: E731
    wn = np.lib.stride_tricks.sliding_window_view(pad(dn), 2 * half + 1)
    we = np.lib.stride_tricks.sliding_window_view(pad(de), 2 * half + 1)
    cnt = np.sum(np.isfinite(wn), axis=1)
    mn, me = _nanmedian_rows(wn, cnt), _nanmedian_rows(we, cnt)
    return cnt, mn, me, _nanmedian_rows(np.abs(wn - mn[:, None]) + np.abs(we - me[:, None]), cnt)


@njit(cache=True)
def _sorted_remove(buf, c, v):
    """Remove one ``v`` from the sorted ``buf[:c]``; returns c - 1."""
    k = np.searchsorted(buf[:c], v)
    for q in range(k, c - 1):
        buf[q] = buf[q + 1]
    return c - 1


@njit(cache=True)
def _sorted_insert(buf, c, v):
    """Insert ``v`` into the sorted ``buf[:c]``; returns c + 1."""
    k = np.searchsorted(buf[:c], v)
    for q in range(c, k, -1):
        buf[q] = buf[q - 1]
    buf[k] = v
    return c + 1


@njit(cache=True)
def _window_medians(dn, de, half):
    """Per epoch i, over the epochs i - half .. i + half: the number of finite north
    values, the medians of north and east, and the median of |north − its median| +
    |east − its median| (north and east are finite together: one fix).

    The medians of the same values as :func:`_window_medians_reference` (the mean of
    the two middle ones of an even count), from sorted windows updated by one value in
    and one out per epoch, and a partition per epoch for the deviations: O(half) per
    epoch instead of a sort.
    """
    ne = dn.size
    cnt = np.zeros(ne, np.int64)
    mn = np.full(ne, np.nan)
    me = np.full(ne, np.nan)
    mad = np.full(ne, np.nan)
    bn = np.empty(2 * half + 2)                   # a window, and the value in before the value out
    be = np.empty(2 * half + 2)
    dev = np.empty(2 * half + 1)
    c = 0
    for j in range(min(half, ne)):                # the first window's values but its last
        if np.isfinite(dn[j]):
            c = _sorted_insert(bn, c, dn[j])
            _sorted_insert(be, c - 1, de[j])
    for i in range(ne):
        j_in, j_out = i + half, i - half - 1
        if j_in < ne and np.isfinite(dn[j_in]):
            c = _sorted_insert(bn, c, dn[j_in])
            _sorted_insert(be, c - 1, de[j_in])
        if j_out >= 0 and np.isfinite(dn[j_out]):
            c = _sorted_remove(bn, c, dn[j_out])
            _sorted_remove(be, c + 1, de[j_out])
        cnt[i] = c
        if c == 0:
            continue
        lo, hi = (c - 1) // 2, c // 2
        mn[i] = 0.5 * (bn[lo] + bn[hi])
        me[i] = 0.5 * (be[lo] + be[hi])
        k = 0
        for j in range(max(i - half, 0), min(i + half + 1, ne)):
            if np.isfinite(dn[j]):
                dev[k] = np.abs(dn[j] - mn[i]) + np.abs(de[j] - me[i])
                k += 1
        _select(dev, c, hi)
        top = dev[hi]
        low = top
        if lo != hi:                              # the largest of those below the middle
            low = dev[0]
            for q in range(1, hi):
                low = max(low, dev[q])
        mad[i] = 0.5 * (low + top)
    return cnt, mn, me, mad


@njit(cache=True)
def _select(buf, c, kth):
    """Partition ``buf[:c]`` in place about its ``kth`` smallest value (Hoare's quickselect,
    median-of-three pivot): afterwards ``buf[kth]`` is that value, nothing before it is
    larger and nothing after it smaller (as ``np.partition``, without its copy)."""
    lo, hi = 0, c - 1
    while hi > lo:
        mid = (lo + hi) // 2                      # median of three to buf[mid]
        if buf[mid] < buf[lo]:
            buf[mid], buf[lo] = buf[lo], buf[mid]
        if buf[hi] < buf[lo]:
            buf[hi], buf[lo] = buf[lo], buf[hi]
        if buf[hi] < buf[mid]:
            buf[hi], buf[mid] = buf[mid], buf[hi]
        pivot = buf[mid]
        i, j = lo, hi
        while i <= j:
            while buf[i] < pivot:
                i += 1
            while buf[j] > pivot:
                j -= 1
            if i <= j:
                buf[i], buf[j] = buf[j], buf[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            return


def _running_median(t_e, res, cfg):
    """Running median of navigator-minus-fix over +-median_half_width_s: (has, dn, de, sigma)."""
    ne = t_e.size
    half = int(round(cfg.median_half_width_s))
    ok = res.status == OK
    if ne == 0 or not ok.any():
        z = np.zeros(ne)
        return np.zeros(ne, bool), z, z, z
    # on the epoch grid (1 s in navigation); windows padded with NaN
    dn = np.where(ok, res.dn_m, np.nan)
    de = np.where(ok, res.de_m, np.nan)
    cnt, mn, me, mad = _LAZY.kernel("_window_medians")(dn, de, half)
    has = cnt >= cfg.median_min_fixes
    sig = 1.4826 * mad / np.sqrt(np.maximum(cnt, 1)) * 1.25 + cfg.median_floor_sigma_m
    return has, np.where(has, mn, 0.0), np.where(has, me, 0.0), np.where(has, sig, np.inf)


def _screen(nav, readings, t_e, prior, cfg):
    """(gross, judged): readings gross against the running-median reference, and the
    readings it could judge (a reference within the window, three readings of the station)."""
    has, pdn, pde, psig = prior
    n = len(readings)
    judged = np.zeros(n, bool)
    if n == 0 or not has.any():
        return np.zeros(n, bool), judged
    t = readings.t_s
    k = np.clip(np.round(np.interp(t, t_e, np.arange(t_e.size))).astype(np.int64), 0, t_e.size - 1)
    usable = has[k]
    lat, lon, h = nav.at(t)
    dlat, dlon = geodesy.offset_deg(lat, h, np.interp(t, t_e, pdn), np.interp(t, t_e, pde))
    st_lat, st_lon, st_alt = _station_arrays(readings.station)
    rho = geodesy.slant_range_m(lat - dlat, lon - dlon, h, st_lat, st_lon, st_alt)
    res = readings.range_m - rho
    out = np.zeros(n, bool)
    sig = cfg.errors.total_sigma_m
    for s in np.unique(readings.station):
        sel = (readings.station == s) & usable
        if sel.sum() < 3:
            continue
        r = res[sel] - np.median(res[sel])
        lim = np.maximum(cfg.outlier_sigmas * np.hypot(sig, psig[k[sel]]), cfg.gross_floor_m)
        out[np.flatnonzero(sel)[np.abs(r) > lim]] = True
        judged[sel] = True
    return out, judged


def epoch_fixes(nav: NavTrack, readings: Readings, t_e=None, config: EpochConfig | None = None) -> EpochFixes:
    """Epoch fixes at times ``t_e`` (default: the navigator's block times)."""
    cfg = config or EpochConfig()
    t_e = np.asarray(nav.t_s if t_e is None else t_e, float)
    n_read = len(readings)
    flagged = np.zeros(n_read, bool)
    res = None
    # 1. the redundant epochs (leave-one-out); three-range and two-range epochs are
    #    only set aside when inconsistent
    setup = _epoch_setup(nav, readings, t_e)
    res, new_flags = _solve_epochs(nav, readings, t_e, cfg, flagged, prior_checks=False, setup=setup)
    flagged |= new_flags
    # 2. every reading against the running median of those fixes (the navigator's error
    #    changes by metres in a minute; biases are removed per station)
    #    A reading the reference can judge is rejected or cleared by it (leave-one-out
    #    flags of step 1 included); the others keep the verdict of step 1.
    prior = _running_median(t_e, res, cfg)
    gross, judged = _screen(nav, readings, t_e, prior, cfg)
    flagged = np.where(judged, gross, flagged)
    protect = judged & ~gross
    # 3. all epochs, the two- and three-range ones tested against that reference
    for _pass in range(2):
        res, new_flags = _solve_epochs(nav, readings, t_e, cfg, flagged, True, prior, protect, setup)
        if not new_flags.any():
            break
        flagged |= new_flags
    if new_flags.any():
        res, _ = _solve_epochs(nav, readings, t_e, cfg, flagged, True, prior, protect, setup)
    res.reading_rejected = flagged
    res.counts.update({
        "epochs": int(t_e.size), "fixes": int(res.ok.sum()),
        "rejected_false_lock": int(flagged.sum()),
        **{f"epochs_{STATUS_TEXT[s].replace(' ', '_')}": int((res.status == s).sum()) for s in STATUS_TEXT if s != OK},
    })
    return res


@dataclass
class _EpochSetup:
    """What every solve of the same epochs and readings shares (it does not depend on
    the readings excluded): the stations heard, the navigator at the epochs, the
    epochs' geometry, and the navigator's computed ranges at the readings and epochs."""

    st_idx: np.ndarray
    lat0: np.ndarray
    lon0: np.ndarray
    h0: np.ndarray
    geo: _Geometry | None = None
    rho_r: np.ndarray | None = None
    rho_e: np.ndarray | None = None


def _epoch_setup(nav, readings, t_e) -> _EpochSetup:
    st_idx = np.unique(readings.station) if len(readings) else np.zeros(0, np.int64)
    lat0, lon0, h0 = nav.at(t_e)
    setup = _EpochSetup(st_idx, lat0, lon0, h0)
    if st_idx.size == 0 or t_e.size == 0:
        return setup
    setup.geo = geo = _Geometry(lat0, lon0, h0, *_station_arrays(st_idx))
    # to move each range to its epoch with the navigator's change of position
    r_lat, r_lon, r_h = nav.at(readings.t_s)
    nav_r = geodesy.to_ecef(r_lat, r_lon, r_h)
    col = np.searchsorted(st_idx, readings.station)
    setup.rho_r = np.linalg.norm(nav_r - geo.st_ecef[col], axis=-1)                           # per reading
    nav_e = geodesy.to_ecef(lat0, lon0, h0)
    setup.rho_e = np.linalg.norm(nav_e[:, None, :] - geo.st_ecef[None, :, :], axis=-1)        # (ne, m)
    return setup


def _solve_epochs(nav, readings, t_e, cfg, exclude, prior_checks=True, prior=None, protect=None, setup=None):
    ne = t_e.size
    err = cfg.errors
    sig = err.total_sigma_m
    setup = setup or _epoch_setup(nav, readings, t_e)
    st_idx, lat0, lon0, h0 = setup.st_idx, setup.lat0, setup.lon0, setup.h0
    m = st_idx.size
    if m == 0 or ne == 0:
        nanv = np.full(ne, np.nan)
        return EpochFixes(t_e, nanv, nanv.copy(), h0, np.full((ne, 2, 2), np.nan), nanv.copy(), np.zeros(ne, np.int64),
                          np.full(ne, TOO_FEW), nanv.copy(), nanv.copy(), np.zeros(len(readings), bool),
                          np.zeros(len(readings), bool)), np.zeros(len(readings), bool)
    geo, rho_r, rho_e = setup.geo, setup.rho_r, setup.rho_e
    ridx = _gather(readings, exclude, t_e, cfg.window_s, st_idx)
    mask = ridx >= 0
    safe = np.maximum(ridx, 0)
    rng = np.where(mask, readings.range_m[safe] + rho_e - rho_r[safe], 0.0)
    n = mask.sum(axis=1)
    w = np.where(mask, 1.0 / sig**2, 0.0)
    status = np.full(ne, OK)
    status[n < 2] = TOO_FEW
    new_flags = np.zeros(len(readings), bool)

    x0, y0 = _closed_form(geo, rng, mask, np.zeros((ne, 2)))
    x, y, v, h, lat, lon = _gauss_newton(geo, rng, w, h0, x0, y0, cfg.iterations)

    def chi_fail(v_, wt):
        dof = (wt > 0).sum(axis=1) - 2
        thr = np.where(dof > 0, _chi2_limit(cfg.p_false_alarm, dof), np.inf)
        return np.sum(wt * v_**2, axis=1) > thr

    # leave-one-out, at most twice
    for _round in range(2):
        cnt = (w > 0).sum(axis=1)
        fail = chi_fail(v, w) & (cnt >= 4) & (status == OK)
        if not fail.any():
            break
        sub = np.flatnonzero(fail)
        best_chi = np.full(sub.size, np.inf)
        best_j = np.full(sub.size, -1)
        geo_sub = _SubGeometry(geo, sub)
        for j in range(m):
            wj = w[sub].copy()
            has_j = wj[:, j] > 0
            wj[:, j] = 0.0
            # restart from the closed form of the other ranges: a gross range can have
            # pulled the all-range solution far away
            xs0, ys0 = _closed_form(geo_sub, rng[sub], wj > 0, np.stack([x[sub], y[sub]], axis=-1))
            xs, ys, vs, hs, _, _ = _gauss_newton(geo_sub, rng[sub], wj, h0[sub], xs0, ys0, cfg.iterations, False)
            r_j, h_j, _, _ = geo_sub.predict(xs, ys, h0[sub])
            w_out = np.abs(rng[sub, j] - r_j[:, j])
            # variance of the predicted residual: range error + position error of the fit without j
            _, cov_j = _solve2(_normal(wj, hs), np.zeros((sub.size, 2)))
            hj = h_j[:, j, :]
            var_out = sig**2 + np.einsum("ni,nij,nj->n", hj, cov_j, hj)
            chi_j = np.sum(wj * vs**2, axis=1)
            dof = (wj > 0).sum(axis=1) - 2
            passes = chi_j <= _chi2_limit(cfg.p_false_alarm, dof)
            gross = (w_out**2 > cfg.outlier_sigmas**2 * np.where(np.isfinite(var_out), var_out, np.inf)) & (
                w_out > cfg.gross_floor_m)
            if protect is not None:       # consistent with the running-median reference
                has_j &= ~protect[np.maximum(ridx[sub, j], 0)]
            better = has_j & passes & gross & (chi_j < best_chi)
            best_chi = np.where(better, chi_j, best_chi)
            best_j = np.where(better, j, best_j)
        found = best_j >= 0
        e_idx = sub[found]
        jj = best_j[found]
        new_flags[ridx[e_idx, jj]] = True
        w[e_idx, jj] = 0.0
        status[sub[~found]] = INCONSISTENT
        if e_idx.size:
            gs = _SubGeometry(geo, e_idx)
            out = _gauss_newton(gs, rng[e_idx], w[e_idx], h0[e_idx], x[e_idx], y[e_idx], cfg.iterations)
            x[e_idx], y[e_idx], v[e_idx], h[e_idx], lat[e_idx], lon[e_idx] = out
    # three ranges failing the residual test, and two ranges: test against the previous fix
    # (three ranges from nearly collinear stations have two consistent solutions: the
    # Gauss-Newton is restarted from the previous fix of four or more ranges when there is one)
    cnt = (w > 0).sum(axis=1)
    a_mat = _normal(w, h)
    _, cov_en = _solve2(a_mat, np.zeros((ne, 2)))
    sig_h = np.sqrt(np.abs(cov_en[:, 0, 0] + cov_en[:, 1, 1]))
    dn0, de0 = geodesy.ne_offset_m(lat0, lon0, lat, lon, h0)
    if prior is not None:
        has, pdn, pde, psig = prior
    else:
        has, pdn, pde, psig = _prior(t_e, (status == OK) & (cnt >= 4), dn0, de0, sig_h, cfg.prior_max_age_s,
                                     cfg.prior_drift_mps)
    r3 = np.flatnonzero((cnt == 3) & (status == OK) & has)
    if r3.size:
        gs = _SubGeometry(geo, r3)
        out = _gauss_newton(gs, rng[r3], w[r3], h0[r3], -pde[r3], -pdn[r3], cfg.iterations)
        x[r3], y[r3], v[r3], h[r3], lat[r3], lon[r3] = out
        dn0[r3], de0[r3] = geodesy.ne_offset_m(lat0[r3], lon0[r3], lat[r3], lon[r3], h0[r3])
    fail3 = chi_fail(v, w) & (cnt == 3) & (status == OK)
    if prior is None:
        # previous fix: of four or more ranges when there is one within prior_max_age_s,
        # else of three consistent ranges (a gross range can hide in three ranges)
        has3, pdn3, pde3, psig3 = _prior(t_e, (status == OK) & (cnt == 3) & ~fail3, dn0, de0, sig_h,
                                         cfg.prior_max_age_s, cfg.prior_drift_mps)
        pdn, pde, psig = np.where(has, pdn, pdn3), np.where(has, pde, pde3), np.where(has, psig, psig3)
        has = has | has3
    check = (fail3 | (cnt == 2)) & (status == OK)
    if check.any():
        sub = np.flatnonzero(check)
        geo_sub = _SubGeometry(geo, sub)
        # prior position (east, north in the epoch's frame): navigator minus previous error
        px, py = np.where(has[sub], -pde[sub], 0.0), np.where(has[sub], -pdn[sub], 0.0)
        r_p, _, _, _ = geo_sub.predict(px, py, h0[sub])
        gate = cfg.outlier_sigmas * np.sqrt(sig**2 + psig[sub] ** 2)
        dev = np.where(w[sub] > 0, np.abs(rng[sub] - r_p), 0.0)
        bad = (dev > np.maximum(gate, cfg.gross_floor_m)[:, None]) & has[sub][:, None]
        nb = bad.sum(axis=1)
        # three ranges: blame exactly one; two ranges: any gross one is rejected
        blame = np.where((cnt[sub] == 3)[:, None], bad & (nb == 1)[:, None], bad)
        if protect is not None:
            blame &= ~protect[np.maximum(ridx[sub], 0)]
        if not prior_checks:      # this pass only sets such epochs aside
            blame = np.zeros_like(blame)
            nb = np.where(fail3[sub] | (nb > 0), -1, 0)
        ei, jj = np.nonzero(blame)
        new_flags[ridx[sub[ei], jj]] = True
        w[sub[ei], jj] = 0.0
        unresolved = (fail3[sub] & (nb != 1)) | ((cnt[sub] == 2) & (nb != 0))
        status[sub[unresolved]] = INCONSISTENT
        # refit the two-range epochs from the closed form with the prior resolving the ambiguity
        re = sub[~unresolved]
        if re.size:
            m2 = w[re] > 0
            prior_xy = np.stack([px[~unresolved], py[~unresolved]], axis=-1)
            gsub = _SubGeometry(geo, re)
            xs0, ys0 = _closed_form(gsub, rng[re], m2, prior_xy)
            xs, ys, vs, hs, las, los_ = _gauss_newton(gsub, rng[re], w[re], h0[re], xs0, ys0, cfg.iterations)
            x[re], y[re], v[re], h[re], lat[re], lon[re] = xs, ys, vs, hs, las, los_
            # a fix far from the previous one (wrong intersection, or a range error the
            # test could not see) is set aside
            _, cov2 = _solve2(_normal(w[re], hs), np.zeros((re.size, 2)))
            s2 = np.sqrt(np.abs(cov2[:, 0, 0] + cov2[:, 1, 1]))
            off = np.hypot(xs - prior_xy[:, 0], ys - prior_xy[:, 1])
            far = has[re] & (off > np.maximum(cfg.outlier_sigmas * np.hypot(s2, psig[re]), cfg.gross_floor_m))
            status[re[far]] = INCONSISTENT
    cnt = (w > 0).sum(axis=1)
    status[(cnt < 2) & (status == OK)] = TOO_FEW
    if prior is not None:
        # a fix far from the reference (a second solution of poor geometry): restart from
        # the reference, and set the epoch aside if it stays far
        for restart in (True, False):
            dnf, def_ = geodesy.ne_offset_m(lat0, lon0, lat, lon, h0)
            _, cov_f = _solve2(_normal(w, h), np.zeros((ne, 2)))
            s_f = np.sqrt(np.abs(cov_f[:, 0, 0] + cov_f[:, 1, 1]))
            off = np.hypot(dnf - pdn, def_ - pde)
            far = has & (status == OK) & ~(off <= np.maximum(cfg.outlier_sigmas * np.hypot(s_f, psig), cfg.gross_floor_m))
            if not far.any():
                break
            fi = np.flatnonzero(far)
            if restart:
                gs = _SubGeometry(geo, fi)
                out = _gauss_newton(gs, rng[fi], w[fi], h0[fi], -pde[fi], -pdn[fi], cfg.iterations)
                x[fi], y[fi], v[fi], h[fi], lat[fi], lon[fi] = out
            else:
                status[fi] = INCONSISTENT
    used_mask = w > 0
    geom_ok = _crossing_ok(h, used_mask, cfg.min_cross_deg, cfg.max_cross_deg)
    status[(status == OK) & ~geom_ok] = GEOMETRY
    a_mat = _normal(w, h)
    _, cov_en = _solve2(a_mat, np.zeros((ne, 2)))
    a_unit = _normal(used_mask.astype(float), h)
    _, inv_unit = _solve2(a_unit, np.zeros((ne, 2)))
    hdop = np.sqrt(np.abs(inv_unit[:, 0, 0] + inv_unit[:, 1, 1]))
    conv = np.isfinite(lat) & np.isfinite(hdop) & (np.abs(x) < 5e4) & (np.abs(y) < 5e4)
    status[(status == OK) & ~conv] = NO_CONVERGENCE
    ok = status == OK
    cov_ne = np.empty_like(cov_en)
    cov_ne[:, 0, 0] = cov_en[:, 1, 1]
    cov_ne[:, 1, 1] = cov_en[:, 0, 0]
    cov_ne[:, 0, 1] = cov_ne[:, 1, 0] = cov_en[:, 0, 1]
    dn, de = geodesy.ne_offset_m(lat0, lon0, lat, lon, h0)
    nanif = lambda a: np.where(ok, a, np.nan)  # noqa: E731
    used = np.zeros(len(readings), bool)
    used[ridx[used_mask & ok[:, None]]] = True
    res = EpochFixes(
        t_s=t_e, lat_deg=nanif(lat), lon_deg=nanif(lon), alt_m=h0, cov_ne_m2=np.where(ok[:, None, None], cov_ne, np.nan),
        hdop=nanif(hdop), n_ranges=np.where(ok, cnt, 0), status=status, dn_m=nanif(dn), de_m=nanif(de),
        reading_used=used, reading_rejected=new_flags,
    )
    return res, new_flags & ~exclude


class _SubGeometry(_Geometry):
    """The geometry of a subset of epochs."""

    def __init__(self, geo: _Geometry, sub):  # noqa: D107 - no super().__init__: a view
        self.lat0, self.lon0, self.h0 = geo.lat0[sub], geo.lon0[sub], geo.h0[sub]
        self.st_ecef = geo.st_ecef
        self.st_enu = geo.st_enu[sub]
        self.basis = geo.basis[sub]
        self.up, self.origin, self.r_curv = geo.up[sub], geo.origin[sub], geo.r_curv[sub]


# The @njit kernels above become numba dispatchers on first use (tetradcore.jit).
_LAZY.seal()
compile_kernels = _LAZY.compile
__getattr__ = _LAZY.getattr
__dir__ = _LAZY.dir
