"""QA: FLTST's performance line for laboratory runs, and the alignment heading's format.

Found by running the lab plans: every column "Final ..." was "—" (no observer marks on a
motion table), although the table's position is surveyed and it does not move, so the
final errors of a static or motion-table run are the end-of-navigation position against
the header's initial position and the recorded velocity.  The alignment heading of a run
aligned at north printed as "-0.0".
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline import quicklook, tables
from tapeformat.layout import fastdesc_word
from tetradcore.earth import radii_m
from tetradcore.units import FTPS_MPS, KNOT_MPS, NMI_M

LAT0, LON0, ALT0 = 37.412409, -122.063985, 3.96


def _state(dn_m, de_m, vn_mps, ve_mps, heading_align_deg=-0.02, marks=()):
    t = np.concatenate([np.arange(-300.0, 0.0, 2.0), np.arange(0.0, 1801.0, 1.0)])
    nav = t >= 0
    frac = np.clip(t / 1800.0, 0.0, 1.0) ** 2
    rm, rn = (float(r) for r in radii_m(np.deg2rad(LAT0)))
    lat = LAT0 + np.rad2deg(frac * dn_m / (rm + ALT0))
    lon = LON0 + np.rad2deg(frac * de_m / ((rn + ALT0) * np.cos(np.deg2rad(LAT0))))
    ev = np.zeros(t.size, np.int64)
    for tm, n in marks:
        ev[np.searchsorted(t, tm)] = n
    return pd.DataFrame({
        "t_s": t, "nav": nav, "tetrad": True, "lat_deg": lat, "lon_deg": lon, "alt_m": ALT0,
        "vn_mps": np.where(nav, vn_mps * frac, 0.0), "ve_mps": np.where(nav, ve_mps * frac, 0.0),
        "heading_deg": np.where(nav, 10.0, heading_align_deg), "event": ev,
    })


HEADER_LAB = {"date": "1977-12-06", "mode0": 2, "aircraft": "LAB",
              "lat0_deg": LAT0, "lon0_deg": LON0, "alt0_m": ALT0}


def test_lab_run_final_errors_against_the_table_position():
    state = _state(dn_m=611.0, de_m=-518.0, vn_mps=0.61, ve_mps=-0.686)
    p = tables.performance(state, HEADER_LAB, fast_recorded_s=1199.0)
    assert p.final_reference == "table" and p.final_landmark is None and p.final_t_s == 1800.0
    assert p.dn_err_nmi == pytest.approx(611.0 / NMI_M, abs=1e-6)
    assert p.de_err_nmi == pytest.approx(-518.0 / NMI_M, abs=1e-6)
    assert p.rss_err_nmi == pytest.approx(np.hypot(611.0, 518.0) / NMI_M, abs=1e-6)
    assert p.vn_err_ftps == pytest.approx(0.61 / FTPS_MPS)
    assert p.v_err_knots == pytest.approx(np.hypot(0.61, 0.686) / KNOT_MPS)
    text = tables.performance_table(p)
    assert "final = end of navigation at t = 1800 s, laboratory run: against the table's surveyed position" in text
    assert "Final RSS pos err, n.mi.           0.43" in text          # hypot(611, 518) m = 0.432 n.mi.
    assert "Align hdg, deg                      0.0" in text          # -0.02 deg: not "-0.0"


def test_lab_final_uses_the_last_complete_navigation_row():
    state = _state(dn_m=100.0, de_m=0.0, vn_mps=0.0, ve_mps=0.0)
    state.loc[state.index[-3:], "lat_deg"] = np.nan               # the last blocks lost their position
    p = tables.performance(state, HEADER_LAB, fast_recorded_s=0.0)
    assert p.final_t_s == 1797.0
    assert p.dn_err_nmi == pytest.approx(100.0 * (1797.0 / 1800.0) ** 2 / NMI_M, abs=1e-6)


def test_flight_without_marks_still_has_no_final_errors():
    state = _state(dn_m=100.0, de_m=0.0, vn_mps=0.0, ve_mps=0.0)
    p = tables.performance(state, dict(HEADER_LAB, aircraft="UH-1H"), fast_recorded_s=0.0)
    assert p.final_reference == "none" and np.isnan(p.dn_err_nmi)
    assert "(no observer mark over a surveyed benchmark: final errors not available)" in tables.performance_table(p)
    # a lab header without its position: nothing to compare with
    p = tables.performance(state, {k: v for k, v in HEADER_LAB.items() if k != "lat0_deg"}, fast_recorded_s=0.0)
    assert p.final_reference == "none"


def test_flight_final_is_still_the_last_benchmark_mark():
    state = _state(dn_m=100.0, de_m=0.0, vn_mps=0.0, ve_mps=0.0, marks=[(900.0, 1)])
    p = tables.performance(state, dict(HEADER_LAB, aircraft="UH-1H"), fast_recorded_s=0.0)
    assert p.final_reference == "mark" and p.final_landmark == 1 and p.final_t_s == 900.0


@pytest.mark.parametrize("h, text", [(-0.02, "0.0"), (359.96, "0.0"), (359.94, "359.9"), (60.04, "60.0"),
                                     (-90.0, "270.0"), (float("nan"), "—")])
def test_alignment_heading_printed_0_to_360(h, text):
    state = _state(0.0, 0.0, 0.0, 0.0, heading_align_deg=h)
    p = tables.performance(state, HEADER_LAB, fast_recorded_s=0.0)
    line = next(ln for ln in tables.performance_table(p).splitlines() if "Align hdg" in ln)
    assert line.split()[-1] == text


def test_a_schedule_without_fast_data_says_so():
    """The triangle's recorder schedule ends the raw sums after 20 min (N=0, D=40); FLTST
    printed "(1 frames/s): " and quicklook "N=0 D=40: " with nothing after."""

    hj = {"schedule": [{"index": 0, "start_s": 0, "n": 2, "d": 4, "variables": ["gsum1", "gsum2"]},
                       {"index": 1, "start_s": 1200, "n": 0, "d": 40, "variables": []}]}
    lines = tables.header_summary(hj, {}).splitlines()
    assert "  fast schedule 0: from 0 s, N=2 D=4 (10 frames/s): gsum1 gsum2" in lines
    assert "  fast schedule 1: from 1200 s, N=0: no fast data" in lines
    h = {"flight": "F", "date": 19790814, "aircraft": "UH-1H", "run": 1, "version": 1, "mode0": 2,
         "lat0": 37.4, "lon0": -122.0, "alt0": 13, "dmechan": [0] * 6, "nsched": 2,
         "sched_fastdesc": [fastdesc_word(2, 4), fastdesc_word(0, 40)], "sched_start_s": [0, 1200],
         "sched_addr": [[0o101, 0o102] + [0] * 14, [0] * 16], "gbias": [0.0] * 4, "abias": [0.0] * 4,
         "gsf": [0.0] * 4, "asf": [0.0] * 4, "gweight": 1.57, "aweight": 0.01, "failsel": 0}
    ql = [ln for ln in quicklook._header_lines(h) if "schedule" in ln]
    assert ql == ["  schedule 0: from 0 s, N=2 D=4: gsum1 gsum2", "  schedule 1: from 1200 s, N=0 D=40: no fast data"]


def test_rejection_reasons_are_listed_plainly():
    text = tables.header_summary(None, {"records_rejected": 3, "rejected_by_reason": {
        "noise record": 2, "drive error flag, content inconsistent with neighbours": 1}})
    assert ("rejected 3 (drive error flag, content inconsistent with neighbours: 1; noise record: 2)"
            in text)                                       # was a Python dict: ({'noise record': 2, ...})
    assert "rejected 0\n" in tables.header_summary(None, {"records_rejected": 0, "rejected_by_reason": {}}) + "\n"


def test_history_heading_0_to_360():
    state = _state(0.0, 0.0, 0.0, 0.0, heading_align_deg=-0.02)
    state["utc"] = pd.Timestamp("1977-12-06 19:05:00", tz="UTC") + pd.to_timedelta(state["t_s"], "s")
    for c in ("baro_alt_m", "roll_deg", "pitch_deg"):
        state[c] = 0.0
    rows = [ln.split() for ln in tables.history_table(state, 100.0).splitlines()[2:]]
    hdg = {float(r[0]): r[8] for r in rows}
    assert hdg[-200.0] == "359.98" and hdg[0.0] == "10.00"


def test_tables_of_a_dict_of_arrays_equal_those_of_the_frame():
    """FLTST passes its rows as a dict of numpy arrays (no pandas); the performance line,
    the marks and the history (UTC as datetime64 there, tz-aware Timestamps in the frame)
    read the same from either."""
    state = _state(300.0, -200.0, 0.1, 0.2, marks=((900.0, 4), (1800.0, 1)))
    utc = np.datetime64("1977-12-06T12:00:00", "ms") + (state["t_s"].to_numpy() * 1000).astype("timedelta64[ms]")
    utc[5] = np.datetime64("NaT")
    frame = state.assign(utc=pd.DatetimeIndex(utc).tz_localize("UTC"))
    cols = {c: frame[c].to_numpy() for c in state.columns} | {"utc": utc}
    assert tables.performance(cols, HEADER_LAB, 10.0) == tables.performance(frame, HEADER_LAB, 10.0)
    assert tables.marks_table(cols) == tables.marks_table(frame)
    text = tables.history_table(cols, 60.0)
    assert text == tables.history_table(frame, 60.0) and "12:00:00.00" in text
    assert tables.utc_text(utc[5]) == "—" and tables.utc_text(np.datetime64("1977-12-06T01:02:03.456")) == "01:02:03.45"
