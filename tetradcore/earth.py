"""The Earth model: WGS-84 ellipsoid, rotation and normal gravity.

The one module that holds these numbers (DESIGN: one source of truth).  Every function
is written with numpy operations only, so it accepts scalars or arrays, and the
scalar-friendly ones are also compiled with numba (``*_nb`` aliases are the same
functions, njit-compiled, callable from ``@njit`` code of the navigator).

The kernels are compiled on first use (:mod:`tetradcore.jit`): ``earth.radii_m`` or
``from tetradcore.earth import radii_m`` gives the numba dispatcher, but importing this
module does not import numba, so a stage that needs only the constants or the numpy
functions does not pay for it.  :func:`plain` gives a kernel's plain-Python function.

Conventions
-----------
Latitude ``lat_rad`` geodetic, longitude ``lon_rad`` east positive, altitude ``alt_m``
above the ellipsoid.  Navigation frame NED (north, east, down).  ECEF: x through
(0 N, 0 E), z along the spin axis.

The truth world of the simulator *is* this model: gravity is exactly
:func:`gravity_ned` (normal gravity, Somigliana's formula with the second-order
free-air correction, along the ellipsoid normal), so an error-free accelerometer
at rest reads exactly ``-gravity_ned`` rotated into the body frame.

Examples
--------
>>> import numpy as np
>>> round(float(gravity_mps2(0.0, 0.0)), 10)
9.7803253359
>>> rm, rn = radii_m(np.deg2rad(45.0))
>>> round(float(rn - rm), 3) > 0
True
"""

from __future__ import annotations

import numpy as np

from tetradcore.jit import LazyKernels

_LAZY = LazyKernels(globals(), aliases={"radii_m_nb": "radii_m", "gravity_mps2_nb": "gravity_mps2",
                                        "earth_rate_ned_nb": "earth_rate_ned_rad_s",
                                        "transport_rate_ned_nb": "transport_rate_ned_rad_s"})
njit = _LAZY.njit

# --- WGS-84 defining and derived constants (NIMA TR8350.2) --------------------------------
A_M = 6378137.0                         #: semi-major axis, m
F = 1.0 / 298.257223563                 #: flattening
B_M = A_M * (1.0 - F)                   #: semi-minor axis, m
E2 = F * (2.0 - F)                      #: first eccentricity squared
EP2 = E2 / (1.0 - E2)                   #: second eccentricity squared
OMEGA_IE_RAD_S = 7.292115e-5            #: Earth rotation rate, rad/s
GM_M3_S2 = 3.986004418e14               #: geocentric gravitational constant, m^3/s^2
GAMMA_E_MPS2 = 9.7803253359             #: normal gravity at the equator, m/s^2
GAMMA_P_MPS2 = 9.8321849378             #: normal gravity at the poles, m/s^2
SOMIGLIANA_K = 0.00193185265241        #: Somigliana constant k = bγp/(aγe) − 1 (TR8350.2)
M_GRAV = OMEGA_IE_RAD_S**2 * A_M**2 * B_M / GM_M3_S2            #: m = ω²a²b/GM

#: Mean radius R1 = (2a + b)/3, m: for error models (Schuler loop, docs/format.md section 10).
MEAN_RADIUS_M = (2.0 * A_M + B_M) / 3.0
#: Nominal gravity used with MEAN_RADIUS_M for the Schuler frequency, m/s^2.
MEAN_GRAVITY_MPS2 = 9.80


@njit(cache=True)
def radii_m(lat_rad):
    """Meridian and transverse (prime-vertical) radii of curvature.

    Parameters
    ----------
    lat_rad : float or ndarray
        Geodetic latitude, rad.

    Returns
    -------
    rm_m, rn_m : float or ndarray
        Meridian radius M = a(1-e²)/(1-e² sin²φ)^1.5 and transverse radius
        N = a/√(1-e² sin²φ), m.
    """
    s = np.sin(lat_rad)
    w2 = 1.0 - E2 * s * s
    rn = A_M / np.sqrt(w2)
    rm = rn * (1.0 - E2) / w2
    return rm, rn


@njit(cache=True)
def meridian_radius_m(lat_rad):
    """Meridian radius of curvature M, m."""
    return radii_m(lat_rad)[0]


@njit(cache=True)
def transverse_radius_m(lat_rad):
    """Transverse (prime-vertical) radius of curvature N, m."""
    return radii_m(lat_rad)[1]


@njit(cache=True)
def gravity_mps2(lat_rad, alt_m):
    """Magnitude of WGS-84 normal gravity at geodetic latitude and height.

    Somigliana's closed formula on the ellipsoid, then the second-order free-air
    correction γ_h = γ (1 − 2/a (1 + f + m − 2f sin²φ) h + 3 h²/a²).
    Includes the centrifugal acceleration of the Earth's rotation (it is *gravity*,
    not gravitation).

    Parameters
    ----------
    lat_rad : float or ndarray
        Geodetic latitude, rad.
    alt_m : float or ndarray
        Height above the ellipsoid, m.

    Returns
    -------
    float or ndarray
        Normal gravity, m/s^2, directed along the ellipsoid normal, down.
    """
    s2 = np.sin(lat_rad) ** 2
    g0 = GAMMA_E_MPS2 * (1.0 + SOMIGLIANA_K * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A_M * (1.0 + F + M_GRAV - 2.0 * F * s2) * alt_m
                 + 3.0 * alt_m * alt_m / (A_M * A_M))


@njit(cache=True)
def dgravity_dalt_per_s2(lat_rad, alt_m):
    """Derivative of :func:`gravity_mps2` with respect to height, 1/s^2 (negative)."""
    s2 = np.sin(lat_rad) ** 2
    g0 = GAMMA_E_MPS2 * (1.0 + SOMIGLIANA_K * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (-2.0 / A_M * (1.0 + F + M_GRAV - 2.0 * F * s2) + 6.0 * alt_m / (A_M * A_M))


def gravity_ned(lat_rad, alt_m):
    """Normal gravity vector in NED, m/s^2, shape (..., 3): (0, 0, γ(φ, h)).

    The simulator's world uses exactly this vector (normal gravity along the normal;
    the deflection of the normal-gravity vector with height, ~1e-6 rad below 5000 ft,
    is part of the model's definition, i.e. neglected consistently everywhere).
    """
    g = np.asarray(_LAZY.kernel("gravity_mps2")(np.asarray(lat_rad, float), np.asarray(alt_m, float)))
    out = np.zeros(g.shape + (3,))
    out[..., 2] = g
    return out


@njit(cache=True)
def earth_rate_ned_rad_s(lat_rad):
    """Earth rate in NED, rad/s: returns (Ω cos φ, 0, −Ω sin φ) as three values."""
    return (OMEGA_IE_RAD_S * np.cos(lat_rad), 0.0 * lat_rad, -OMEGA_IE_RAD_S * np.sin(lat_rad))


@njit(cache=True)
def transport_rate_ned_rad_s(lat_rad, alt_m, vn_mps, ve_mps):
    """Transport rate ω_en in NED, rad/s, as three values.

    ρ = (v_E/(N+h), −v_N/(M+h), −v_E tan φ/(N+h)).
    """
    rm, rn = radii_m(lat_rad)
    return (ve_mps / (rn + alt_m), -vn_mps / (rm + alt_m),
            -ve_mps * np.tan(lat_rad) / (rn + alt_m))


def earth_rate_ned(lat_rad):
    """Earth rate ω_ie in NED as an array (..., 3), rad/s."""
    lat = np.asarray(lat_rad, float)
    return np.stack(np.broadcast_arrays(*_LAZY.kernel("earth_rate_ned_rad_s")(lat)), axis=-1)


def transport_rate_ned(lat_rad, alt_m, vn_mps, ve_mps):
    """Transport rate ω_en in NED as an array (..., 3), rad/s."""
    args = [np.asarray(x, float) for x in (lat_rad, alt_m, vn_mps, ve_mps)]
    return np.stack(np.broadcast_arrays(*_LAZY.kernel("transport_rate_ned_rad_s")(*args)), axis=-1)


def schuler_rad_s(radius_m: float = MEAN_RADIUS_M, g_mps2: float = MEAN_GRAVITY_MPS2) -> float:
    """Schuler angular frequency √(g/R), rad/s (period about 84.4 min)."""
    return float(np.sqrt(g_mps2 / radius_m))


def schuler_period_s(radius_m: float = MEAN_RADIUS_M, g_mps2: float = MEAN_GRAVITY_MPS2) -> float:
    """Schuler period 2π√(R/g), s."""
    return 2.0 * np.pi / schuler_rad_s(radius_m, g_mps2)


def geodetic_to_ecef(lat_rad, lon_rad, alt_m):
    """Geodetic to ECEF, m: array (..., 3)."""
    lat, lon, h = (np.asarray(x, float) for x in (lat_rad, lon_rad, alt_m))
    _, rn = _LAZY.kernel("radii_m")(lat)
    cl = np.cos(lat)
    x = (rn + h) * cl * np.cos(lon)
    y = (rn + h) * cl * np.sin(lon)
    z = (rn * (1.0 - E2) + h) * np.sin(lat)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(r_e_m):
    """ECEF (..., 3), m, to geodetic (lat_rad, lon_rad, alt_m).

    Bowring's starting value and three Newton-like refinements: exact to well below
    1e-9 m for heights within ±100 km.
    """
    r = np.asarray(r_e_m, float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    # Bowring initial estimate
    th = np.arctan2(z * A_M, p * B_M)
    lat = np.arctan2(z + EP2 * B_M * np.sin(th) ** 3, p - E2 * A_M * np.cos(th) ** 3)
    for _ in range(3):
        _, rn = _LAZY.kernel("radii_m")(lat)
        h = np.where(np.abs(np.cos(lat)) > 1e-9, p / np.cos(lat) - rn, np.abs(z) - B_M)
        lat = np.arctan2(z, p * (1.0 - E2 * rn / (rn + h)))
    _, rn = _LAZY.kernel("radii_m")(lat)
    s, c = np.sin(lat), np.cos(lat)
    h = p * c + z * s - A_M * np.sqrt(1.0 - E2 * s * s)
    return lat, lon, h


def mat_en(lat_rad, lon_rad):
    """Rotation NED -> ECEF, shape (..., 3, 3): columns are the N, E, D unit vectors."""
    lat, lon = np.broadcast_arrays(np.asarray(lat_rad, float), np.asarray(lon_rad, float))
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    m = np.empty(lat.shape + (3, 3))
    m[..., 0, 0] = -sl * co
    m[..., 1, 0] = -sl * so
    m[..., 2, 0] = cl
    m[..., 0, 1] = -so
    m[..., 1, 1] = co
    m[..., 2, 1] = 0.0
    m[..., 0, 2] = -cl * co
    m[..., 1, 2] = -cl * so
    m[..., 2, 2] = -sl
    return m


def ned_displacement_m(lat0_rad, lon0_rad, alt0_m, lat_rad, lon_rad, alt_m):
    """NED vector (..., 3) from a reference point to other points, m (via ECEF)."""
    d_e = geodetic_to_ecef(lat_rad, lon_rad, alt_m) - geodetic_to_ecef(lat0_rad, lon0_rad, alt0_m)
    return np.einsum("...ji,...j->...i", mat_en(lat0_rad, lon0_rad), d_e)


# The kernels above (and their aliases radii_m_nb, gravity_mps2_nb, earth_rate_ned_nb and
# transport_rate_ned_nb, for use inside @njit code) become numba dispatchers on first use.
_LAZY.seal()
compile_kernels = _LAZY.compile
__getattr__ = _LAZY.getattr
__dir__ = _LAZY.dir


def plain(name: str):
    """The plain-Python (numpy) function of kernel ``name``: the same arithmetic without
    numba (for a few scalar calls, where loading the JIT is not worth it)."""
    return _LAZY.plain[name]
