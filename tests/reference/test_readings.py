"""reference.readings: each DME reading once from STATE, time tags, rejections."""

import numpy as np
import pytest

from reference.readings import extract_readings, resolve_tags
from tests.support.dmeflight import UTC_NAV0_S, build_flight
from tetradcore.io import read_parquet
from tetradcore.units import NMI_M


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return build_flight(tmp_path_factory.mktemp("rd"), duration_s=600.0, seed=2, false_lock_prob=0.0)


def test_tag_resolution_across_the_u16_wrap():
    # block at 655.40 s of day (tag wraps at 655.36 s): a reading 0.50 s older has tag 65536 + 65540 - 50 ...
    block_sod = 65540 / 100.0
    tag = (65540 - 50) % 65536
    t, age = resolve_tags([tag], [100.0], [block_sod])
    assert age[0] == pytest.approx(0.50) and t[0] == pytest.approx(99.50)
    t, age = resolve_tags([65530], [10.0], [0.04])      # wrapped: 0.04 s of day, tag from before the wrap
    assert age[0] == pytest.approx(0.10)
    # across midnight: a reading at 23:59:59.50 (tag of 8 639 950 cs), block at 00:00:01.00
    tag = 8_639_950 % 65536
    t, age = resolve_tags([tag], [500.0], [1.0])
    assert age[0] == pytest.approx(1.50) and t[0] == pytest.approx(498.5)


def test_each_reading_once_with_time_station_and_range(flight):
    state = read_parquet(flight.dir / "state.parquet")
    rd = extract_readings(state)
    sim = flight.readings
    assert rd.counts["slots"] > 2 * len(rd)               # each reading appears in several blocks
    assert rd.counts["unknown_freq"] == 0 and rd.counts["impossible_range"] == 0
    # every simulated reading that reached a block is kept once, with its tag time and range
    t_tag = np.floor((sim.t_s + UTC_NAV0_S) * 100 + 1e-6) / 100 - UTC_NAV0_S
    recorded = sim.t_s <= state["t_s"].max()
    assert len(rd) == pytest.approx(recorded.sum(), abs=3)   # > 3 readings inside one block are lost
    k = np.searchsorted(t_tag, rd.t_s - 1e-6)
    assert np.allclose(t_tag[k], rd.t_s, atol=1e-6)
    assert np.allclose(sim.range_nmi[k] * NMI_M, rd.range_m)
    assert np.array_equal(sim.channel[k], rd.channel)
    names = [flight.channels[c - 1].name for c in rd.channel]
    from reference import catalog
    assert names == [catalog.stations()[i].name for i in rd.station]


def test_unknown_frequency_and_impossible_ranges_are_rejected_and_counted(flight):
    state = read_parquet(flight.dir / "state.parquet")
    base = extract_readings(state)
    st = state.copy()
    # corrupt the reading of row 100 in all its copies: find it by tag/channel
    tag, ch = st.loc[100, "dme0_tag_cs"], st.loc[100, "dme0_channel"]
    tag2, ch2 = st.loc[200, "dme0_tag_cs"], st.loc[200, "dme0_channel"]
    for k in range(3):
        m1 = (st[f"dme{k}_tag_cs"] == tag) & (st[f"dme{k}_channel"] == ch)
        st.loc[m1, f"dme{k}_freq_code"] = 3            # 108.15 MHz: no station
        m2 = (st[f"dme{k}_tag_cs"] == tag2) & (st[f"dme{k}_channel"] == ch2)
        st.loc[m2, f"dme{k}_range_m"] = 400.0 * NMI_M   # far beyond any radio horizon
    rd = extract_readings(st)
    assert rd.counts["unknown_freq"] == 1 and rd.counts["impossible_range"] == 1
    assert len(rd) == len(base) - 2
