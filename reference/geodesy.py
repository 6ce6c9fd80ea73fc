"""Geodesy of the position-reference system: a thin layer over :mod:`pymap3d`.

Everything here is WGS-84 and vectorised (numpy arrays broadcast).  Angles in degrees
at this interface (the catalogs and STATE hold degrees), lengths in metres.

- :func:`to_ecef`, :func:`from_ecef`: geodetic <-> Earth-centred Earth-fixed;
- :func:`to_enu`, :func:`from_enu`: geodetic <-> local east-north-up about an origin;
- :func:`geodesic`: geodesic distance and forward azimuth on the ellipsoid (Vincenty);
- :func:`slant_range_m`: straight-line (radio) range between two points;
- :func:`offset_radii_m`: radii for small north/east offsets, (M + h, (N + h) cos lat) (metres <-> degrees of
  small offsets, e.g. north/east position errors);
- :func:`radio_horizon_m`: line-of-sight distance over a 4/3-Earth (standard refraction).

No conversion formula is written out here except the 4/3-Earth horizon, which pymap3d
does not provide.

Examples
--------
>>> round(float(slant_range_m(37.0, -122.0, 0.0, 37.0, -122.0, 1000.0)), 6)
1000.0
"""

from __future__ import annotations

import numpy as np
import pymap3d
import pymap3d.vincenty
from pymap3d import rcurve

#: The ellipsoid of every computation here.
WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
#: Effective-Earth factor of standard atmospheric refraction for radio line of sight.
RADIO_K = 4.0 / 3.0


def to_ecef(lat_deg, lon_deg, alt_m):
    """ECEF coordinates (x, y, z) in metres, stacked on a last axis of length 3."""
    x, y, z = pymap3d.geodetic2ecef(np.asarray(lat_deg, float), np.asarray(lon_deg, float), np.asarray(alt_m, float), WGS84)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def from_ecef(xyz_m):
    """Geodetic (lat_deg, lon_deg, alt_m) of ECEF points (last axis of length 3)."""
    xyz = np.asarray(xyz_m, float)
    return pymap3d.ecef2geodetic(xyz[..., 0], xyz[..., 1], xyz[..., 2], WGS84)


def to_enu(lat_deg, lon_deg, alt_m, lat0_deg, lon0_deg, alt0_m):
    """Local east, north, up (m) of points relative to an origin (all broadcast)."""
    return pymap3d.geodetic2enu(
        np.asarray(lat_deg, float), np.asarray(lon_deg, float), np.asarray(alt_m, float),
        np.asarray(lat0_deg, float), np.asarray(lon0_deg, float), np.asarray(alt0_m, float), WGS84,
    )


def from_enu(e_m, n_m, u_m, lat0_deg, lon0_deg, alt0_m):
    """Geodetic (lat_deg, lon_deg, alt_m) of local east/north/up offsets from an origin."""
    return pymap3d.enu2geodetic(
        np.asarray(e_m, float), np.asarray(n_m, float), np.asarray(u_m, float),
        np.asarray(lat0_deg, float), np.asarray(lon0_deg, float), np.asarray(alt0_m, float), WGS84,
    )


def geodesic(lat1_deg, lon1_deg, lat2_deg, lon2_deg):
    """Geodesic distance (m) and forward azimuth (deg, 0..360 from north) from 1 to 2.

    Coincident pairs are set apart before calling pymap3d's vectorised Vincenty (whose
    shared iteration otherwise stops early for every pair when one pair coincides) and
    get distance 0, azimuth 0.
    """
    lat1, lon1, lat2, lon2 = np.broadcast_arrays(*(np.asarray(a, float) for a in (lat1_deg, lon1_deg, lat2_deg, lon2_deg)))
    same = (np.abs(lat1 - lat2) < 1e-12) & (np.abs(((lon1 - lon2) + 180.0) % 360.0 - 180.0) < 1e-12)
    lat2 = np.where(same, lat1 + np.where(lat1 > 0, -1e-3, 1e-3), lat2)
    dist, az = pymap3d.vincenty.vdist(lat1, lon1, lat2, lon2, WGS84)
    return np.where(same, 0.0, np.asarray(dist, float)), np.where(same, 0.0, np.asarray(az, float))


def slant_range_m(lat1_deg, lon1_deg, alt1_m, lat2_deg, lon2_deg, alt2_m):
    """Straight-line distance (m) between two geodetic points (ECEF chord)."""
    d = to_ecef(lat1_deg, lon1_deg, alt1_m) - to_ecef(lat2_deg, lon2_deg, alt2_m)
    return np.sqrt(np.sum(d * d, axis=-1))


def offset_radii_m(lat_deg, alt_m=0.0):
    """Radii for small offsets at a point: (meridian + h, (transverse + h)·cos lat), m.

    North offset dn_m corresponds to ``dn_m / r_north`` radians of latitude, east offset
    de_m to ``de_m / r_east`` radians of longitude.
    """
    lat = np.asarray(lat_deg, float)
    h = np.asarray(alt_m, float)
    r_north = rcurve.meridian(lat, WGS84, deg=True) + h
    r_east = (rcurve.transverse(lat, WGS84, deg=True) + h) * np.cos(np.radians(lat))
    return r_north, r_east


def gaussian_radius_m(lat_deg):
    """Gaussian mean radius of curvature sqrt(M N) at a latitude (m): the radius of the
    sphere that best fits the ellipsoid there (for the height of a tangent-plane point)."""
    lat = np.asarray(lat_deg, float)
    return np.sqrt(rcurve.meridian(lat, WGS84, deg=True) * rcurve.transverse(lat, WGS84, deg=True))


def radio_horizon_m(alt1_m, alt2_m, k: float = RADIO_K):
    """Radio line-of-sight ground distance (m) between two heights over a smooth Earth.

    ``sqrt(2 k R h1) + sqrt(2 k R h2)`` with the effective radius k·R (R = WGS-84 mean
    radius, k = 4/3 for standard refraction); negative heights count as 0.
    """
    r_eff = k * (2.0 * WGS84.semimajor_axis + WGS84.semiminor_axis) / 3.0
    h1 = np.maximum(np.asarray(alt1_m, float), 0.0)
    h2 = np.maximum(np.asarray(alt2_m, float), 0.0)
    return np.sqrt(2.0 * r_eff * h1) + np.sqrt(2.0 * r_eff * h2)


def offset_deg(lat_deg, alt_m, dn_m, de_m):
    """(dlat_deg, dlon_deg) of small north/east offsets (m) at a point."""
    r_n, r_e = offset_radii_m(lat_deg, alt_m)
    return np.degrees(np.asarray(dn_m, float) / r_n), np.degrees(np.asarray(de_m, float) / r_e)


def ne_offset_m(lat_deg, lon_deg, lat0_deg, lon0_deg, alt_m=0.0):
    """(dn_m, de_m) of point minus reference point for small differences (e.g. errors)."""
    r_n, r_e = offset_radii_m(lat0_deg, alt_m)
    dlon = (np.asarray(lon_deg, float) - np.asarray(lon0_deg, float) + 180.0) % 360.0 - 180.0
    return np.radians(np.asarray(lat_deg, float) - np.asarray(lat0_deg, float)) * r_n, np.radians(dlon) * r_e
