"""reference.geodesy (pymap3d layer) and reference.check (Table 1 vs coordinates)."""

import numpy as np
import pytest

from reference import catalog, check, geodesy
from tetradcore.units import NMI_M


def test_slant_range_vertical_and_enu_round_trip():
    assert geodesy.slant_range_m(37.4, -122.0, 10.0, 37.4, -122.0, 1010.0) == pytest.approx(1000.0, abs=1e-6)
    e, n, u = geodesy.to_enu(37.5, -121.9, 900.0, 37.4, -122.0, 0.0)
    lat, lon, h = geodesy.from_enu(e, n, u, 37.4, -122.0, 0.0)
    assert (lat, lon, h) == pytest.approx((37.5, -121.9, 900.0), abs=1e-9)
    # straight-line range equals the ENU vector length
    assert geodesy.slant_range_m(37.5, -121.9, 900.0, 37.4, -122.0, 0.0) == pytest.approx(np.sqrt(e**2 + n**2 + u**2), rel=1e-12)


def test_geodesic_one_minute_of_latitude_is_about_one_nautical_mile():
    d, az = geodesy.geodesic(37.0, -122.0, 37.0 + 1 / 60, -122.0)
    assert az == pytest.approx(0.0, abs=1e-6)
    # meridian arc of 1' at 37 deg: M(37 deg) * pi/10800 = 1851.4 m
    assert d == pytest.approx(geodesy.offset_radii_m(37.0 + 1 / 120)[0] * np.pi / 10800, rel=1e-6)
    assert abs(d - NMI_M) < 5.0


def test_radio_horizon_closed_form_and_small_offsets():
    r = 4 / 3 * (2 * geodesy.WGS84.semimajor_axis + geodesy.WGS84.semiminor_axis) / 3
    assert geodesy.radio_horizon_m(100.0, 0.0) == pytest.approx(np.sqrt(2 * r * 100.0))
    assert geodesy.radio_horizon_m(-5.0, 0.0) == 0.0
    dlat, dlon = geodesy.offset_deg(37.4, 500.0, 1000.0, -2000.0)
    dn, de = geodesy.ne_offset_m(37.4 + dlat, -122.0 + dlon, 37.4, -122.0, 500.0)
    assert (dn, de) == pytest.approx((1000.0, -2000.0), abs=0.5)   # second-order terms only


def test_tacan_fit_explains_table1_to_the_coordinate_rounding():
    fit = check.fit_tacan()
    site = catalog.site("Crows Landing TACAN")
    assert (fit.lat_deg, fit.lon_deg) == pytest.approx((site.lat_deg, site.lon_deg), abs=2e-5)
    # the tabulated bearings are from a north about 10 deg east of true (magnetic-type)
    assert 9.0 < fit.bearing_offset_deg < 11.0
    assert fit.rms_range_m < 1.5 * check.ROUNDING_SIGMA_M and fit.rms_cross_m < 1.5 * check.ROUNDING_SIGMA_M
    rows = check.station_table(fit.lat_deg, fit.lon_deg, fit.bearing_offset_deg)
    assert len(rows) == 14
    far = [r for r in rows if r["table_range_nmi"] > 5]
    assert max(abs(r["d_range_nmi"]) for r in rows) < 0.35
    assert max(abs(r["d_bearing_deg"]) for r in far) < 1.0
    text = check.report()
    assert "Moffett Field" in text and "TACAN position fitted" in text
