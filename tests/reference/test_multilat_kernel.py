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


def test_quickselect_partitions_as_numpy():
    # the in-place selection of the windows' deviations: the k-th value where np.partition puts it
    rng_ = np.random.default_rng(9)
    for c in (1, 2, 3, 7, 121, 500):
        for kind in ("normal", "ties", "sorted", "reversed"):
            v = {"normal": rng_.normal(size=c), "ties": rng_.integers(0, 4, c).astype(float),
                 "sorted": np.arange(c, dtype=float), "reversed": np.arange(c, 0, -1, dtype=float)}[kind]
            for kth in {0, c // 2, (c - 1) // 2, c - 1}:
                buf = np.concatenate([v, [np.inf]])       # a value past c that must stay put
                multilat._select(buf, c, kth)
                want = np.partition(v, kth)[kth]
                assert buf[kth] == want, (c, kind, kth)
                assert np.all(buf[:kth] <= want) and np.all(buf[kth + 1:c] >= want) and buf[c] == np.inf
                assert np.array_equal(np.sort(buf[:c]), np.sort(v))


def test_linear_start_as_numpy():
    # the compiled closed-form start (normal equations, elimination) against numpy's batched solve
    rng_ = np.random.default_rng(11)
    ne, m = 400, 6
    c_en = rng_.uniform(-1.5e5, 1.5e5, (ne, m, 2))
    xy = rng_.uniform(-3e4, 3e4, (ne, 2))
    rho = np.hypot(c_en[..., 0] - xy[:, None, 0], c_en[..., 1] - xy[:, None, 1])
    mask = rng_.random((ne, m)) < 0.6
    mask[:5] = False
    mask[:5, :2] = True                       # two ranges: no linear start
    mask[5:8] = False
    mask[5:8, :3] = True                      # exactly three
    c_en[8] = 0.0                             # every station at the origin: singular
    mask[8] = True
    rho = rho + rng_.normal(size=rho.shape) * 50.0
    rho2 = np.where(mask, rho**2, 0.0)
    ok, x, y = multilat._linear_start(c_en, rho, rho2, mask)
    ok_r, x_r, y_r = multilat._linear_start_reference(c_en, rho, rho2, mask)
    assert np.array_equal(ok, ok_r) and not ok[:5].any() and ok[5:8].all() and not ok[8]
    assert np.allclose(x[ok], x_r[ok], rtol=1e-9, atol=1e-6) and np.allclose(y[ok], y_r[ok], rtol=1e-9, atol=1e-6)
    three = mask.sum(axis=1) == 3             # three exact ranges: the true position
    exact = np.hypot(c_en[..., 0] - xy[:, None, 0], c_en[..., 1] - xy[:, None, 1])
    ok3, x3, y3 = multilat._linear_start(c_en, exact, np.where(mask, exact**2, 0.0), mask)
    assert np.allclose(x3[three & ok3], xy[three & ok3, 0], atol=1e-3)
