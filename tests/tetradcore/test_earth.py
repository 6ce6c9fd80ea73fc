"""Earth model: closed-form values, round trips, agreement with pymap3d, numba use."""

import numpy as np
import pymap3d
import pytest
from numba import njit

from tetradcore import earth


def test_wgs84_somigliana_constants():
    k = earth.B_M * earth.GAMMA_P_MPS2 / (earth.A_M * earth.GAMMA_E_MPS2) - 1.0
    assert abs(earth.SOMIGLIANA_K - k) < 1e-10
    assert abs(earth.E2 - 0.00669437999014) < 1e-13
    assert abs(earth.M_GRAV - 0.00344978650684) < 1e-12


def test_normal_gravity_equator_pole_and_height():
    assert abs(earth.gravity_mps2(0.0, 0.0) - earth.GAMMA_E_MPS2) < 1e-12
    assert abs(earth.gravity_mps2(np.pi / 2, 0.0) - earth.GAMMA_P_MPS2) < 1e-9
    # free-air gradient about -3.086e-6 /s^2
    lat = np.deg2rad(37.4)
    dg = earth.gravity_mps2(lat, 1000.0) - earth.gravity_mps2(lat, 0.0)
    assert abs(dg / 1000.0 + 3.086e-6) < 0.01e-6
    h = 1234.5
    num = (earth.gravity_mps2(lat, h + 0.01) - earth.gravity_mps2(lat, h - 0.01)) / 0.02
    assert abs(earth.dgravity_dalt_per_s2(lat, h) - num) < 1e-12


def test_radii():
    rm, rn = earth.radii_m(0.0)
    assert abs(rn - earth.A_M) < 1e-9
    assert abs(rm - earth.A_M * (1 - earth.E2)) < 1e-9
    rm, rn = earth.radii_m(np.pi / 2)
    assert abs(rm - rn) < 1e-6 and abs(rn - earth.A_M**2 / earth.B_M) < 1e-6
    lat = np.linspace(-1.5, 1.5, 7)
    rm, rn = earth.radii_m(lat)
    assert rm.shape == (7,) and np.all(rn >= rm)


def test_ecef_round_trip_and_pymap3d():
    rng = np.random.default_rng(1)
    lat = rng.uniform(-1.5, 1.5, 200)
    lon = rng.uniform(-np.pi, np.pi, 200)
    h = rng.uniform(-500, 20000, 200)
    r = earth.geodetic_to_ecef(lat, lon, h)
    x, y, z = pymap3d.geodetic2ecef(lat, lon, h, deg=False)
    assert np.max(np.abs(r - np.stack([x, y, z], -1))) < 1e-6
    lat2, lon2, h2 = earth.ecef_to_geodetic(r)
    assert np.max(np.abs(lat2 - lat)) < 1e-14
    assert np.max(np.abs(np.angle(np.exp(1j * (lon2 - lon))))) < 1e-14
    assert np.max(np.abs(h2 - h)) < 1e-8


def test_mat_en_and_rates():
    lat, lon = np.deg2rad(37.4), np.deg2rad(-122.05)
    m = earth.mat_en(lat, lon)
    assert np.allclose(m.T @ m, np.eye(3), atol=1e-15)
    # Earth rate: the NED earth rate is the ECEF spin axis expressed in NED
    w_n = earth.earth_rate_ned(lat)
    assert np.allclose(m @ w_n, [0, 0, earth.OMEGA_IE_RAD_S], atol=1e-20)
    rho = earth.transport_rate_ned(lat, 100.0, 50.0, 0.0)
    rm, _ = earth.radii_m(lat)
    assert abs(rho[1] + 50.0 / (rm + 100.0)) < 1e-20 and rho[0] == 0.0
    # local displacement
    d = earth.ned_displacement_m(lat, lon, 0.0, lat + 1e-5, lon, 0.0)
    assert abs(d[0] - 1e-5 * rm) < 1e-4 and abs(d[1]) < 1e-9


def test_schuler():
    assert abs(earth.schuler_period_s() / 60.0 - 84.4) < 0.2


def test_njit_callable():
    @njit
    def f(lat, h):
        rm, rn = earth.radii_m_nb(lat)
        wn, we, wd = earth.earth_rate_ned_nb(lat)
        return earth.gravity_mps2_nb(lat, h) + rm * 0 + wn * 0

    lat = np.deg2rad(37.4)
    assert f(lat, 10.0) == earth.gravity_mps2(lat, 10.0)


def test_kernels_are_compiled_on_first_use_and_equal_their_plain_functions():
    """Importing the module does not import numba; a kernel's name gives its dispatcher
    (aliases the same one), the same figures as its plain function; kernels that call
    one another compile together."""
    import subprocess
    import sys

    code = "import sys, tetradcore.earth as e; print('numba' in sys.modules, e.MEAN_RADIUS_M > 0)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout.split()
    assert out == ["False", "True"]
    lat = np.linspace(-1.2, 1.2, 7)
    assert earth.radii_m_nb is earth.radii_m and hasattr(earth.radii_m, "py_func")
    assert np.array_equal(np.asarray(earth.radii_m(lat)), np.asarray(earth.plain("radii_m")(lat)))
    assert float(earth.meridian_radius_m(0.3)) == float(earth.plain("radii_m")(0.3)[0])
    assert "gravity_mps2" in dir(earth)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        earth.nothing  # noqa: B018
