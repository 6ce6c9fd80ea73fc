"""reference.multilat: the compiled Gauss-Newton against its numpy reference, bit for bit."""

import numpy as np

from reference import catalog, geodesy, multilat


def _epochs(ne=400, seed=5):
    """Epochs around the Bay Area with ranges to five stations (some missing, one
    epoch without any), started a few hundred metres off."""
    rng_ = np.random.default_rng(seed)
    names = ("Moffett Field", "San Jose", "Woodside", "Oakland", "San Francisco")
    st = [catalog.station(n) for n in names]
    st_lat = np.array([s.lat_deg for s in st])
    st_lon = np.array([s.lon_deg for s in st])
    st_alt = np.array([s.alt_m for s in st])
    lat = 37.45 + 0.2 * rng_.random(ne)
    lon = -122.1 + 0.3 * rng_.random(ne)
    h = 300.0 + 800.0 * rng_.random(ne)
    dlat, _ = geodesy.offset_deg(lat, h, 500.0 * rng_.normal(size=ne), 0.0)
    geo = multilat._Geometry(lat + dlat, lon, h, st_lat, st_lon, st_alt)       # the epochs' frames, 500 m off
    ranges = np.stack([geodesy.slant_range_m(lat, lon, h, a, o, z) for a, o, z in zip(st_lat, st_lon, st_alt)], -1)
    ranges += 30.0 * rng_.normal(size=ranges.shape)
    mask = rng_.random(ranges.shape) > 0.2
    mask[0] = False                                    # no range: no step
    w = np.where(mask, 1.0 / 300.0**2, 0.0)
    x0 = 400.0 * rng_.normal(size=ne)
    y0 = 400.0 * rng_.normal(size=ne)
    return geo, np.where(mask, ranges, 0.0), w, h, x0, y0


def test_gauss_newton_kernel_is_bit_identical_to_numpy():
    geo, ranges, w, h, x0, y0 = _epochs()
    for iterations in (1, 3, 10):
        xr, yr = multilat._gauss_newton_reference(geo, ranges, w, h, x0, y0, iterations)
        x, y = x0.copy(), y0.copy()
        multilat._gauss_newton_kernel(geo.origin, geo.basis, geo.up, geo.h0, geo.r_curv, geo.st_ecef, ranges, w, h,
                                      x, y, iterations)
        assert np.array_equal(x, xr) and np.array_equal(y, yr)
    assert x[0] == x0[0] and y[0] == y0[0]              # no range: no step
    assert np.max(np.abs(x - x0)) > 10.0                  # the others moved


def test_gauss_newton_subset_geometry_as_the_whole():
    # the kernel on a subset of epochs (_SubGeometry) gives those epochs' figures
    geo, ranges, w, h, x0, y0 = _epochs()
    sub = np.arange(3, 400, 7)
    whole = multilat._gauss_newton(geo, ranges, w, h, x0, y0, 10)
    part = multilat._gauss_newton(multilat._SubGeometry(geo, sub), ranges[sub], w[sub], h[sub], x0[sub], y0[sub], 10)
    # every epoch steps until the largest step is below 1 mm: the subset may stop sooner
    for a, b in zip(whole[:2], part[:2]):
        assert np.allclose(a[sub], b, rtol=0, atol=2e-3)


def test_crossing_test_as_numpy():
    rng_ = np.random.default_rng(9)
    h = rng_.normal(size=(2000, 5, 2))
    h[:50, 1] = h[:50, 0] * 1.01                          # nearly parallel lines of position
    mask = rng_.random((2000, 5)) > 0.4
    mask[:50] = [True, True, False, False, False]
    got = multilat._crossing_ok(h, mask, 30.0, 150.0)
    assert np.array_equal(got, multilat._crossing_ok_reference(h, mask, 30.0, 150.0))
    assert not got[:50].any() and got[50:].mean() > 0.5


def test_running_window_medians_as_numpy():
    # sorted windows updated one value in, one out: the same medians as sorting each window
    rng_ = np.random.default_rng(4)
    for n, missing in ((3000, 0.1), (50, 0.5), (300, 0.0), (40, 1.0), (1, 0.0)):
        dn = np.cumsum(rng_.normal(size=n)) * 10.0
        de = rng_.normal(size=n) * 30.0
        dn[::17], de[::17] = 5.0, 3.0                     # ties
        gone = rng_.random(n) < missing
        dn[gone] = de[gone] = np.nan
        got = multilat._window_medians(dn, de, 60)
        want = multilat._window_medians_reference(dn, de, 60)
        for a, b in zip(got, want):
            assert np.array_equal(a, b, equal_nan=True), n
    assert got[0][0] == 1 and got[1][0] == dn[0]
