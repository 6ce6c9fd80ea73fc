"""Reference catalogs: the report's Table 1 and Table 2 and the tape specification numbering."""

import pytest

from reference import catalog


def test_fourteen_stations_with_unique_frequencies():
    st = catalog.stations()
    assert len(st) == 14
    codes = [s.freq_code for s in st]
    assert len(set(codes)) == 14
    assert catalog.station_by_freq(117.6).name == "Moffett Field"
    assert catalog.station_by_code(catalog.freq_to_code(110.2)).name == "Crows Landing"
    assert catalog.station_by_code(1) is None
    assert catalog.code_to_freq(catalog.freq_to_code(116.8)) == 116.8


def test_landmarks_follow_icd_numbering_and_survey():
    lms = catalog.landmarks()
    assert [lm.number for lm in lms] == list(range(1, 15))
    a = catalog.landmark(1)
    assert a.short == "MOFFETT-A"
    # 37°24'57" N 122°03'17" W, 13.31 ft (docs/format.md section 8)
    assert a.lat_deg == pytest.approx(37 + 24 / 60 + 57 / 3600, abs=1e-12)
    assert a.lon_deg == pytest.approx(-(122 + 3 / 60 + 17 / 3600), abs=1e-12)
    assert a.alt_m == pytest.approx(13.31 * 0.3048)
    assert catalog.landmark("crows landing ttr").number == 11
    assert catalog.landmark("CALAVERAS").kind == "reservoir"
    assert not catalog.landmark(14).surveyed and catalog.landmark(7).surveyed


def test_unknown_names_list_the_known_ones():
    with pytest.raises(KeyError, match="unknown landmark 'Nowhere'.*MOFFETT-A"):
        catalog.landmark("Nowhere")
    with pytest.raises(KeyError, match="unknown DME station 'Reno'"):
        catalog.station("Reno")
