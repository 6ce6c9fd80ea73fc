"""One-row value spikes (docs/format.md section 7.6: a random bit error beyond bit repair in a record the
drive did not flag): fltst's ``q_value_suspect``, and GTONYK and YPRGRF leaving them out."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from navsim import simulate
from pipeline import gtonyk, suspects, yprgrf
from pipeline.commands import fltst
from pipeline.commands import gtonyk as gtonyk_cmd
from pipeline.suspects import row_suspects as suspect_rows
from tapeformat.reader import read_tape
from tests.support.fltst_tapes import RunSpec, write_run_tape
from tetradcore.io import read_provenance

#: (row, slow word, byte of the word (0 high, 1 low), bit mask, field named) of the hand
#: edits: none in bit 5 or 12 (bit repair would undo them)
EDITS = (
    (60, 7, 1, 0x04, "lat_deg"),         # LAT bit 18 of 32: 0.022 deg, 2.4 km
    (90, 13, 0, 0x04, "ve_mps"),         # VE bit 10: 128 ft/s
    (120, 17, 0, 0x20, "heading_deg"),   # HEADING bit 13: 45 deg
    (150, 19, 0, 0x04, "baro_alt_m"),    # BARO bit 10: 1024 ft
    (180, 24, 0, 0x20, "dcm"),           # C13 bit 29 of 32: +0.5, row 1 no longer unit length
)


def _flip(path: Path, edits):
    """Flip bits of slow words of the given rows in place (unflagged records stay unflagged)."""
    run = read_tape(str(path)).runs[0]
    b = bytearray(path.read_bytes())
    for row, word, byte, mask, _ in edits:
        b[int(run.rows.offset[row]) + 4 + 2 * word + byte] ^= mask
    path.write_bytes(b)


def test_clean_synthetic_tape_flags_no_row(tmp_path):
    write_run_tape(tmp_path / "tape.tap")
    assert fltst.main([str(tmp_path / "tape.tap"), "-o", str(tmp_path)]) == 0
    st = pd.read_parquet(tmp_path / "state.parquet")
    assert st["q_value_suspect"].dtype == bool and not st["q_value_suspect"].any()
    assert read_provenance(tmp_path / "state.parquet")["quality"]["value_suspect"] == 0


def test_corrupted_words_of_unflagged_records_flag_exactly_those_rows(tmp_path):
    _, (exp,) = write_run_tape(tmp_path / "tape.tap", (RunSpec(),))
    _flip(tmp_path / "tape.tap", EDITS)
    assert fltst.main([str(tmp_path / "tape.tap"), "-o", str(tmp_path)]) == 0     # nothing lost
    st = pd.read_parquet(tmp_path / "state.parquet")
    rows = [e[0] for e in EDITS]
    assert not st["q_bad_record"].iloc[rows].any() and (st["q_words_repaired"].iloc[rows] == 0).all()
    # the words really are corrupted (the rows are kept, as decoded)
    assert abs(st["lat_deg"].iloc[60] - exp["slow"]["lat"][60]) == pytest.approx(180 * 2.0**-13)
    assert abs(st["heading_deg"].iloc[120] - exp["slow"]["heading"][120]) == pytest.approx(45.0)
    assert len(st) == exp["t_s"].size
    assert np.flatnonzero(st["q_value_suspect"]).tolist() == rows
    rep = json.loads((tmp_path / "decode.json").read_text())["run"]["value_suspect"]
    assert rep["rows"] == len(EDITS)
    assert [(d["row"], d["fields"]) for d in rep["list"]] == [(e[0], [e[4]]) for e in EDITS]
    assert rep["list"][0]["t_s"] == float(exp["t_s"][60])
    assert read_provenance(tmp_path / "state.parquet")["quality"]["value_suspect"] == len(EDITS)
    assert "value-suspect navigation rows (one-row spikes, q_value_suspect) 5" in (tmp_path / "fltst.txt").read_text()
    # DMETOO's test is the same: a STATE without the column (an older file) gives the same rows

    nav = st[st["nav"]]
    old = suspect_rows(nav.drop(columns="q_value_suspect"))
    np.testing.assert_array_equal(old, nav["q_value_suspect"].to_numpy())


def test_value_suspects_reference_cases():
    """Closed cases: a spike that returns is flagged; a step that stays, a turning point
    within the physical bound and a motion the velocity explains are not."""
    t = np.arange(20.0)
    x = np.zeros(20)
    step = np.where(t >= 10, 500.0, 0.0)                       # baro: a 500-m step (stays): not a spike
    spike = x.copy()
    spike[7] = 150.0                                           # 150 m for one row and back
    turn = -4.0 * (t - 9.5) ** 2                               # parabola, 8 m/s^2: turning point, steps 4 m
    for b, want in ((step, []), (spike, [7]), (turn, [])):
        got = suspects.value_suspects({"t_s": t, "baro_alt_m": b})["baro_alt_m"]
        assert np.flatnonzero(got).tolist() == want
    # position: 60 m/s north, a row 200 m ahead of the track is flagged, nothing else
    lat = 37.0 + np.degrees(60.0 * t / 6.37e6)
    lat[12] += np.degrees(200.0 / 6.37e6)
    got = suspects.value_suspects({"t_s": t, "lat_deg": lat, "lon_deg": np.full(20, -122.0),
                                "vn_mps": np.full(20, 60.0), "ve_mps": np.zeros(20)})
    assert np.flatnonzero(got["lat_deg"]).tolist() == [12] and not got["lon_deg"].any()


from tests.support.synthflight import SHORT_PLAN  # noqa: E402  (test_fltst_sim's 10-minute flight)


@pytest.fixture(scope="module")
def short_pair(tmp_path_factory):
    """A simulated fault-free flight, and the same tape with one LAT word corrupted
    (bit 18 of 32, 2.4 km) in the unflagged record of t = 240 s, both through fltst."""

    base = tmp_path_factory.mktemp("suspect")
    plan = base / "plan.toml"
    plan.write_text(SHORT_PLAN)
    clean = base / "clean"
    simulate.simulate(plan, clean, seed=4, faults="none")
    assert fltst.main([str(clean / "tape.tap"), "-o", str(clean)]) == 0
    st = pd.read_parquet(clean / "state.parquet")
    row = int(np.flatnonzero(st["nav"].to_numpy() & (st["t_s"].to_numpy() == 240.0))[0])
    bad = base / "bad"
    bad.mkdir()
    shutil.copy(clean / "tape.tap", bad / "tape.tap")
    shutil.copy(clean / "truth.parquet", bad / "truth.parquet")
    _flip(bad / "tape.tap", [(row, 7, 1, 0x04, "lat_deg")])
    assert fltst.main([str(bad / "tape.tap"), "-o", str(bad)]) == 0
    return clean, bad, row


def test_fault_free_simulated_flight_flags_no_row(short_pair):
    clean, bad, row = short_pair
    st = pd.read_parquet(clean / "state.parquet")
    assert st["nav"].sum() > 500 and not st["q_value_suspect"].any()
    sb = pd.read_parquet(bad / "state.parquet")
    assert np.flatnonzero(sb["q_value_suspect"]).tolist() == [row]
    assert abs(sb["lat_deg"].iloc[row] - st["lat_deg"].iloc[row]) * 111e3 > 2000.0


def _gtonyk(folder):
    assert gtonyk_cmd.main([str(folder), "--reference", "truth"]) == 0
    return json.loads((folder / "tiltdrift-truth.json").read_text())


def test_gtonyk_ignores_the_suspect_row(short_pair, monkeypatch):
    clean, bad, row = short_pair
    a, b = _gtonyk(clean), _gtonyk(bad)
    assert "1 navigation row of STATE flagged q_value_suspect" in (bad / "gtonyk-truth.txt").read_text()
    assert "0 navigation rows of STATE flagged" in (clean / "gtonyk-truth.txt").read_text()
    for axis in ("north", "east"):
        d, s = a[axis]["drift_deg_per_hr"], a[axis]["drift_sigma_deg_per_hr"]
        assert abs(b[axis]["drift_deg_per_hr"] - d) < s, axis
    # the check can fail: with the row kept, the 2.4-km sample moves the fit by far more
    monkeypatch.setattr(gtonyk, "row_suspects", lambda nav: np.zeros(len(nav), bool))
    c = _gtonyk(bad)
    moved = [abs(c[k]["drift_deg_per_hr"] - a[k]["drift_deg_per_hr"]) / a[k]["drift_sigma_deg_per_hr"]
             for k in ("north", "east")]
    assert max(moved) > 3.0


def test_yprgrf_breaks_the_line_at_the_suspect_row(short_pair):
    import matplotlib

    matplotlib.use("Agg")

    clean, bad, row = short_pair
    st = pd.read_parquet(bad / "state.parquet")
    fig = yprgrf.plot_yprgrf(st)
    t_bad = float(st["t_s"].iloc[row]) / 60.0                  # the time axis is in minutes
    for ax in fig.axes[: len(yprgrf.PANELS)]:
        line = [ln for ln in ax.get_lines() if ln.get_label() == "navigator"][0]
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        assert np.isnan(y[x == t_bad]).all() and np.isfinite(y[(x > t_bad) & (x < t_bad + 5 / 60)]).all()
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_stacked_spike_test_is_each_series_alone():
    """The series tested together (one stack, their own bounds per row) give the masks each
    gives alone, and find the spikes planted in them."""
    from pipeline.suspects import SPIKE_TOLERANCES, _spike_mask, _spike_masks

    rng = np.random.default_rng(3)
    n = 300
    dt = rng.uniform(0.9, 1.1, n - 1)
    bounds = [SPIKE_TOLERANCES[k] for k in ("velocity", "attitude", "baro_alt_m")]
    series = np.cumsum(rng.normal(size=(3, n)), axis=1)
    series[:, [40, 41, 200]] += [[50.0], [-80.0], [400.0]]            # one-row (and a two-row) jumps
    series[1, 77] = np.nan
    steps = np.diff(series, axis=1)
    pp = rng.normal(size=(3, n - 1)) * 0.1
    pn = rng.normal(size=(3, n - 1)) * 0.1
    got = _spike_masks(steps, dt, pp, pn, *zip(*bounds))
    for i, (tol, acc, vmax) in enumerate(bounds):
        assert np.array_equal(got[i], _spike_mask(steps[i], dt, pp[i], pn[i], tol=tol, acc=acc, rate_max=vmax))
    assert got[:, 200].all() and not got[:, 150].any()
