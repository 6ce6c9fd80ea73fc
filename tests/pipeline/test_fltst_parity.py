"""fltst.txt's parity lines: the run's parity-sum extrema with the unit the tape records
them in, told by the header (a 1977 tape records the accelerometer words ten times finer)."""

from __future__ import annotations

import re

import pandas as pd
import pytest

from pipeline import fltst
from tests.support.fltst_tapes import RunSpec, write_run_tape


@pytest.mark.parametrize("date,accel_unit", [
    (19770815, "units of 0.001 ft/s (1977 era: recorded 10 per accelerometer count of 0.01 ft/s)"),
    (19790315, "counts of 0.01 ft/s (1978-80 era)"),
])
def test_parity_lines_name_the_recorded_unit_of_the_era(tmp_path, date, accel_unit):
    write_run_tape(tmp_path / "t.tap", (RunSpec(n_align=5, n_nav=40, date=date, marks={}),))
    res = fltst.run(tmp_path / "t.tap", tmp_path / "out")
    text = (tmp_path / "out" / "fltst.txt").read_text()
    state = pd.read_parquet(tmp_path / "out" / "state.parquet")
    nav = state[state["nav"]]
    lines = text.split("PARITY-SUM EXTREMA")[1].splitlines()
    gyro, accel = lines[1], lines[2]
    assert gyro.endswith("counts of 1.57 arcsec") and accel.endswith(accel_unit)
    for line, hi, lo in ((gyro, "gpmax_counts", "gpmin_counts"), (accel, "apmax_counts", "apmin_counts")):
        a, b = (float(x) for x in re.findall(r"-?\d+\.\d+", line)[:2])
        assert a == pytest.approx(nav[hi].max(), abs=0.005) and b == pytest.approx(nav[lo].min(), abs=0.005)
    assert res.exit_code == 0


def test_parity_units_without_a_header():
    assert fltst.parity_units({"run": 1, "header": None}) == (
        "counts (no header: count weight unknown)", "recorded units (no header: era unknown)")
    assert fltst.parity_units({"aircraft": "UH-1B", "date": "1979-01-02",
                               "calibration": {"gweight_arcsec": 1.57, "aweight_ftps": 0.01}})[1].startswith(
        "units of 0.001 ft/s (1977 era")                     # the UH-1B flew only in 1977
