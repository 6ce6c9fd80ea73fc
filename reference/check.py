"""Check of the DME catalog: the report's Table 1 ranges and bearings against coordinates.

Table 1 gives, for each station, its coordinates (to 0.01 deg) and its range and
bearing "with respect to the TACAN coordinates at Crows Landing", but not the TACAN's
own position.  We derive that position, and the bearing reference, by weighted least
squares over all fourteen stations: the unknowns are the TACAN latitude and longitude
and a constant bearing offset (the tabulated bearings turn out to be measured from a
north about 10 deg east of true north, as a TACAN's magnetic north would be); the
residuals are tabulated minus computed range, and tabulated minus computed bearing
times range (a cross-range distance).  Both are weighted by the rounding error of the
tabulated coordinates (0.005 deg uniform, about 300 m 1 sigma).  The fitted position
is the one in ``reference/data/sites.csv``.

Run ``python -m reference.check`` for the station-by-station report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from reference import catalog, geodesy
from tetradcore.units import FT_M, NMI_M

#: 1-sigma position error of a coordinate rounded to 0.01 deg (uniform +-0.005 deg), m.
ROUNDING_SIGMA_M = 0.01 / np.sqrt(12.0) * 111_000.0


@dataclass(frozen=True)
class TacanFit:
    """Least-squares TACAN position and bearing reference from Table 1."""

    lat_deg: float
    lon_deg: float
    bearing_offset_deg: float   #: computed true azimuth minus tabulated bearing
    sigma_m: float              #: 1-sigma position uncertainty (horizontal, per axis, rms)
    rms_range_m: float          #: rms of tabulated minus computed range
    rms_cross_m: float          #: rms of the bearing residual times range


def _computed(lat0, lon0, stations):
    lat = np.array([s.lat_deg for s in stations])
    lon = np.array([s.lon_deg for s in stations])
    return geodesy.geodesic(np.full(lat.size, lat0), np.full(lat.size, lon0), lat, lon)


def _wrap180(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def fit_tacan(stations=None) -> TacanFit:
    """Fit the Crows Landing TACAN position and the bearing offset to Table 1."""
    st = tuple(stations or catalog.stations())
    rng_m = np.array([s.table_range_nmi for s in st]) * NMI_M
    brg = np.array([s.table_bearing_deg for s in st])
    site = catalog.site("Crows Landing TACAN")

    def resid(p):
        d, az = _computed(p[0], p[1], st)
        cross = np.radians(_wrap180(az - p[2] - brg)) * rng_m
        return np.concatenate([(d - rng_m), cross]) / ROUNDING_SIGMA_M

    sol = least_squares(resid, [site.lat_deg, site.lon_deg, 0.0], x_scale=[1e-3, 1e-3, 0.1])
    r = sol.fun * ROUNDING_SIGMA_M
    n = len(st)
    dof = max(2 * n - 3, 1)
    s2 = float(np.sum(sol.fun**2) / dof)
    cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
    r_n, r_e = geodesy.offset_radii_m(sol.x[0])
    sig = float(np.sqrt(0.5 * (cov[0, 0] * np.radians(1) ** 2 * r_n**2 + cov[1, 1] * np.radians(1) ** 2 * r_e**2)))
    return TacanFit(float(sol.x[0]), float(sol.x[1]), float(sol.x[2]), sig,
                    float(np.sqrt(np.mean(r[:n] ** 2))), float(np.sqrt(np.mean(r[n:] ** 2))))


def station_table(lat0_deg: float, lon0_deg: float, bearing_offset_deg: float, stations=None) -> list[dict]:
    """Per station: tabulated and computed range (n.mi.) and bearing (deg), differences,
    and the 4/3-Earth line-of-sight acquisition altitude at the TACAN (ft) against the
    tabulated one."""
    st = tuple(stations or catalog.stations())
    d, az = _computed(lat0_deg, lon0_deg, st)
    rows = []
    for s, dist, a in zip(st, d, az):
        brg = float(_wrap180(a - bearing_offset_deg))
        # aircraft height h for which horizon(h, station) = distance; heights above sea level
        # (negative: in view from the ground); inverse of geodesy.radio_horizon_m
        unit = float(geodesy.radio_horizon_m(1.0, 0.0))
        root = dist / unit - np.sqrt(max(s.alt_m, 0.0))
        acq_m = np.sign(root) * root**2
        rows.append({
            "name": s.name,
            "table_range_nmi": s.table_range_nmi,
            "range_nmi": float(dist / NMI_M),
            "d_range_nmi": float(s.table_range_nmi - dist / NMI_M),
            "table_bearing_deg": s.table_bearing_deg,
            "bearing_deg": brg,
            "d_bearing_deg": float(_wrap180(s.table_bearing_deg - brg)),
            "cross_m": float(np.radians(_wrap180(s.table_bearing_deg - brg)) * dist),
            "table_acq_ft": s.acquisition_alt_m / FT_M,
            "acq_ft": float(acq_m / FT_M),
        })
    return rows


def report() -> str:
    """The station-by-station comparison as text."""
    fit = fit_tacan()
    site = catalog.site("Crows Landing TACAN")
    lines = [
        "Table 1 check: tabulated range/bearing from the Crows Landing TACAN vs coordinates (WGS-84 geodesic)",
        f"TACAN position fitted to all 14 stations: {fit.lat_deg:.5f} N {fit.lon_deg:.5f} E "
        f"(+-{fit.sigma_m:.0f} m 1 sigma); catalog (sites.csv): {site.lat_deg:.5f} {site.lon_deg:.5f}",
        f"bearing reference: tabulated bearing = true azimuth - {fit.bearing_offset_deg:.2f} deg "
        "(a magnetic-type north, east of true)",
        f"rms range difference {fit.rms_range_m:.0f} m, rms cross-range {fit.rms_cross_m:.0f} m; "
        f"expected from 0.01-deg rounding of the coordinates: about {ROUNDING_SIGMA_M:.0f} m",
        "",
        f"{'station':<14} {'tab nmi':>8} {'calc nmi':>8} {'d nmi':>6} {'tab deg':>8} {'calc deg':>8} {'d deg':>6} "
        f"{'tab acq ft':>10} {'4/3 acq ft':>10}",
    ]
    for r in station_table(fit.lat_deg, fit.lon_deg, fit.bearing_offset_deg):
        lines.append(
            f"{r['name']:<14} {r['table_range_nmi']:8.2f} {r['range_nmi']:8.2f} {r['d_range_nmi']:6.2f} "
            f"{r['table_bearing_deg']:8.2f} {r['bearing_deg']:8.2f} {r['d_bearing_deg']:6.2f} "
            f"{r['table_acq_ft']:10.1f} {r['acq_ft']:10.1f}"
        )
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(report())
