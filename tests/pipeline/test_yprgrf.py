"""yprgrf: six panels with the right labels, units and data, on a synthetic STATE."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline import yprgrf
from pipeline.commands import yprgrf as yprgrf_cmd
from tetradcore.errors import TetradError
from tetradcore.io import provenance, write_parquet
from tetradcore.units import FT_M

ALIGN_S = 120.0


def synthetic_state(duration_s=600.0, drop=()):
    t = np.concatenate([np.arange(-ALIGN_S, 0.0, 2.0), np.arange(0.0, duration_s, 1.0)])
    nav = t >= 0
    vn = np.where(nav, 30.0 * np.sin(2 * np.pi * t / 300.0), 0.0)
    ve = np.where(nav, 20.0 * np.cos(2 * np.pi * t / 200.0) - 20.0, 0.0)
    alt = np.where(nav, 300.0 + 0.5 * t, 5.0)
    heading = ((40.0 + 0.9 * np.clip(t, 0, None)) + 180.0) % 360.0 - 180.0   # wraps through +-180
    cols = {
        "t_s": t, "block": np.arange(t.size, dtype=np.int64), "nav": nav,
        "vn_mps": vn, "ve_mps": ve, "alt_m": alt, "heading_deg": heading,
        "pitch_deg": 2.0 * np.sin(t / 50.0), "roll_deg": 10.0 * np.sin(t / 30.0),
        "event": np.where(np.isin(t, [100.0, 400.0]), np.where(t == 100.0, 1, 4), 0).astype(np.int64),
    }
    for d in drop:
        cols.pop(d)
    units = {k: ("s" if k == "t_s" else "m/s" if k.endswith("_mps") else "m" if k.endswith("_m")
                 else "deg" if k.endswith("_deg") else "1") for k in cols}
    return cols, units


def write_flight(folder, drop=(), truth=True, fast=True):
    cols, units = synthetic_state(drop=drop)
    prov = provenance("test", [])
    write_parquet(folder / "state.parquet", cols, units, prov)
    if truth:
        t = np.arange(0.0, 600.0, 0.025)
        tr = {"t_s": t, "vn_mps": 30.0 * np.sin(2 * np.pi * t / 300.0) + 0.3, "ve_mps": np.zeros_like(t),
              "alt_m": 300.0 + 0.5 * t, "heading_deg": np.zeros_like(t), "pitch_deg": np.zeros_like(t),
              "roll_deg": np.zeros_like(t), "lat_deg": np.zeros_like(t), "lon_deg": np.zeros_like(t),
              "vu_mps": np.zeros_like(t)}
        write_parquet(folder / "truth.parquet", tr, {k: "1" for k in tr}, prov)
    if fast:
        tf = np.arange(200.0, 260.0, 0.025)
        write_parquet(folder / "fast.parquet", {"t_s": tf}, {"t_s": "s"}, prov)
    return cols


def _lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}


def test_six_panels_labels_units_and_data_ranges():
    cols, _ = synthetic_state()
    state = pd.DataFrame(cols)
    fig = yprgrf.plot_yprgrf(state, fast_window_s=(200.0, 260.0))
    axes = fig.axes[:6]
    assert [ax.get_ylabel() for ax in axes] == [
        "north velocity, ft/s", "east velocity, ft/s", "altitude, ft",
        "yaw (true heading), deg", "pitch, deg", "roll, deg"]
    assert axes[-1].get_xlabel() == "navigation time, min"
    # without truth the error panels say there is no reference
    assert [ax.get_ylabel() for ax in fig.axes[6:]] == [
        "north velocity error, ft/s", "east velocity error, ft/s", "altitude error, ft",
        "heading error, deg", "pitch error, deg", "roll error, deg"]
    assert all(not _lines(ax) and "no reference" in ax.texts[0].get_text() for ax in fig.axes[6:])
    expect = {0: cols["vn_mps"] / 0.3048, 1: cols["ve_mps"] / 0.3048, 2: cols["alt_m"] / FT_M,
              3: np.mod(cols["heading_deg"], 360.0), 4: cols["pitch_deg"], 5: cols["roll_deg"]}
    for i, ax in enumerate(axes):
        y = _lines(ax)["navigator"].get_ydata()
        assert np.nanmin(y) == pytest.approx(expect[i].min()) and np.nanmax(y) == pytest.approx(expect[i].max())
    assert np.nanmax(_lines(axes[0])["navigator"].get_ydata()) == pytest.approx(30.0 / 0.3048, rel=1e-3)
    # the heading (shown 0-360 deg) wraps through north: broken with NaN, no vertical segment
    yh = _lines(axes[3])["navigator"].get_ydata()
    assert np.isnan(yh).any()
    finite = np.isfinite(yh[:-1]) & np.isfinite(yh[1:])
    assert np.abs(np.diff(yh))[finite].max() < 10.0
    # alignment shaded from -120 s to 0 s, fast window shaded, two observer marks
    spans = [p for p in axes[0].patches]
    extents = sorted((round(p.get_x() * 60, 3), round((p.get_x() + p.get_width()) * 60, 3)) for p in spans)
    assert extents == [(-120.0, 0.0), (200.0, 260.0)]
    from matplotlib.collections import LineCollection

    marks = [seg[0, 0] * 60 for c in axes[0].collections if isinstance(c, LineCollection) for seg in c.get_segments()]
    assert sorted(marks) == pytest.approx([100.0, 400.0])
    texts = [t.get_text() for t in axes[0].texts]
    assert "MOFFETT-A" in texts and "CROWS-AP" in texts


def test_main_writes_png_with_truth_and_window(tmp_path):
    write_flight(tmp_path)
    assert yprgrf_cmd.main([str(tmp_path), "--start", "50", "--end", "500"]) == 0
    png = tmp_path / "plots" / "yprgrf.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same figure in memory: truth overlaid, window respected
    state = pd.read_parquet(tmp_path / "state.parquet")
    state = state[(state.t_s >= 50) & (state.t_s <= 500)]
    truth = pd.read_parquet(tmp_path / "truth.parquet")
    fig = yprgrf.plot_yprgrf(state, truth)
    lines = _lines(fig.axes[0])
    assert set(lines) == {"navigator", yprgrf.TRUTH_LABEL}
    x = lines["navigator"].get_xdata()
    assert np.nanmin(x) == 50.0 / 60 and np.nanmax(x) == 500.0 / 60              # minutes
    yt = lines[yprgrf.TRUTH_LABEL].get_ydata()
    assert np.nanmax(yt) == pytest.approx((30.0 + 0.3) / 0.3048, rel=1e-4)
    assert np.array_equal(lines[yprgrf.TRUTH_LABEL].get_xdata(), x)        # 40-Hz truth at the navigator's instants


def test_missing_column_costs_its_panel_only(tmp_path):
    write_flight(tmp_path, drop=("pitch_deg",), truth=False, fast=False)
    assert yprgrf_cmd.main([str(tmp_path)]) == 1                                  # degraded: reported
    state = pd.read_parquet(tmp_path / "state.parquet")
    fig = yprgrf.plot_yprgrf(state)
    pitch = fig.axes[4]
    assert not _lines(pitch)
    assert any("pitch_deg" in t.get_text() for t in pitch.texts)
    assert any("pitch_deg" in t.get_text() for t in fig.axes[6 + 4].texts)       # its error panel too
    for i in (0, 1, 2, 3, 5):
        assert "navigator" in _lines(fig.axes[i])


def test_errors_are_one_line(tmp_path):
    with pytest.raises(TetradError, match="no such flight folder"):
        yprgrf_cmd.main([str(tmp_path / "nope")])
    with pytest.raises(TetradError, match="state.parquet: no such file"):
        yprgrf_cmd.main([str(tmp_path)])
    write_flight(tmp_path, truth=False, fast=False)
    with pytest.raises(TetradError, match="no state data between 900"):
        yprgrf_cmd.main([str(tmp_path), "--start", "900", "--end", "1000"])


def test_error_panels_are_navigator_minus_truth_at_the_joined_times(tmp_path):
    """The synthetic truth is the navigator's vn + 0.3 m/s, heading 0, pitch and roll 0:
    the error panels must show -0.3 m/s in ft/s, the heading folded to +-180 and the
    navigator's pitch and roll, at STATE's times (in minutes) where truth covers them."""
    cols = write_flight(tmp_path)
    state = pd.read_parquet(tmp_path / "state.parquet")
    truth = pd.read_parquet(tmp_path / "truth.parquet")
    err = yprgrf.error_series(state, truth)
    t = cols["t_s"]
    covered = (t >= 0.0) & (t <= truth["t_s"].max())
    np.testing.assert_allclose(err["vn_mps"][covered], -0.3 / 0.3048, atol=1e-9)
    assert np.isnan(err["vn_mps"][~covered]).all()                   # alignment: no truth there
    np.testing.assert_allclose(err["heading_deg"][covered], cols["heading_deg"][covered], atol=1e-9)
    assert err["heading_deg"][covered].min() >= -180.0 and err["heading_deg"][covered].max() < 180.0
    np.testing.assert_allclose(err["pitch_deg"][covered], cols["pitch_deg"][covered], atol=1e-12)
    fig = yprgrf.plot_yprgrf(state, truth)
    for i, (_, col, _, _, _) in enumerate(yprgrf.PANELS):
        line = _lines(fig.axes[6 + i])[yprgrf.ERROR_LABEL]
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        ok = np.isfinite(y)
        idx = np.searchsorted(t / 60.0, x[ok])
        np.testing.assert_allclose(x[ok], t[idx] / 60.0)
        np.testing.assert_allclose(y[ok], err[col][idx], atol=1e-12)
    assert "rms" in fig.axes[6].get_title(loc="right")


def test_heading_error_wraps_to_plus_minus_180():
    assert yprgrf.wrap_180(np.array([359.0 - 1.0, 1.0 - 359.0, 180.0, -180.0, 90.0])).tolist() == [
        -2.0, 2.0, -180.0, -180.0, 90.0]
    state = pd.DataFrame({"t_s": np.arange(0.0, 10.0), "nav": True, "heading_deg": 359.5, "event": 0})
    truth = pd.DataFrame({"t_s": np.arange(0.0, 10.0, 0.025), "heading_deg": 0.5})
    np.testing.assert_allclose(yprgrf.error_series(state, truth)["heading_deg"], -1.0)


def test_title_names_the_flight_and_date(tmp_path):
    import json

    write_flight(tmp_path)
    (tmp_path / "header.json").write_text(json.dumps({"flight": "TRI-790814", "run": 1, "date": "1979-08-14"}))
    from pipeline.plotting import flight_title

    assert flight_title(tmp_path, "YPRGRF") == "TRI-790814 run 1, 1979-08-14: YPRGRF"
    assert flight_title(tmp_path / "missing", "x") == "missing: x"
    assert flight_title({"flight": "F"}, "x") == "F: x"


def test_velocity_error_against_the_dme_reference_is_the_residuals_derivative(tmp_path):
    """residuals.parquet (smoothed reference) with dn = 0.5 m/s * t and de = -0.2 m/s * t
    and a 10-s gap: the velocity error panels show +0.5 and -0.2 m/s in ft/s, NaN next to
    the gap; an epoch-fix reference (noisy positions) is not differentiated."""
    write_flight(tmp_path)
    t = np.concatenate([np.arange(0.0, 200.0), np.arange(210.0, 600.0)])
    res = {"t_s": t, "dn_m": 0.5 * t, "de_m": -0.2 * t, "sigma_n_m": np.full(t.size, 20.0),
           "sigma_e_m": np.full(t.size, 20.0)}
    units = {k: ("s" if k == "t_s" else "m") for k in res}
    write_parquet(tmp_path / "residuals.parquet", res, units, provenance("dmetoo", [], quality={"source": "smoothed"}))
    ref = yprgrf.reference_velocity_error(pd.read_parquet(tmp_path / "residuals.parquet"))
    gap = np.isin(t, [199.0, 210.0])
    assert np.isnan(ref["vn_mps"][gap]).all()
    np.testing.assert_allclose(ref["vn_mps"][~gap], 0.5 / 0.3048)
    np.testing.assert_allclose(ref["ve_mps"][~gap], -0.2 / 0.3048)
    r = yprgrf.run(tmp_path)
    assert r.reference_overlaid and r.truth_overlaid
    state = pd.read_parquet(tmp_path / "state.parquet")
    fig = yprgrf.plot_yprgrf(state, None, reference=pd.read_parquet(tmp_path / "residuals.parquet"))
    y = _lines(fig.axes[6])[yprgrf.REFERENCE_LABEL].get_ydata()
    assert np.nanmax(np.abs(np.asarray(y, float) - 0.5 / 0.3048)) < 1e-9
    assert "against the DME reference" in fig.axes[6].get_title(loc="right")
    assert not _lines(fig.axes[8]) and "no reference" in fig.axes[8].texts[0].get_text()   # altitude: none
    write_parquet(tmp_path / "residuals.parquet", res, units, provenance("dmetoo", [], quality={"source": "epoch"}))
    assert not yprgrf.run(tmp_path).reference_overlaid


@pytest.mark.parametrize("window", [(None, None), (50.0, 500.0)])
def test_run_draws_from_the_truth_read_by_row_groups_what_the_whole_table_gives(tmp_path, monkeypatch, window):
    """A truth table of two runs in row groups of an odd size (the stage reads only the
    rows bracketing STATE's instants): the drawn truth and errors are those of the whole
    table of the folder's run, and a corrupt row group is one line naming it."""
    import json

    from pipeline.plotting import truth_of_run
    from tetradcore.io import ParquetStream, open_parquet

    write_flight(tmp_path, truth=True, fast=False)
    one = pd.read_parquet(tmp_path / "truth.parquet")
    other = one.assign(vn_mps=one["vn_mps"] + 50.0, heading_deg=np.mod(one["t_s"] * 7.0, 360.0))
    both = pd.concat([other.assign(run=1), one.assign(heading_deg=np.mod(one["t_s"] * 3.0, 360.0), run=2)],
                     ignore_index=True)
    with ParquetStream(tmp_path / "truth.parquet", {c: "1" for c in both}, prov=provenance("test", [])) as out:
        for k in range(0, len(both), 7001):
            out.write(both.iloc[k:k + 7001].reset_index(drop=True))
        out.close()
    (tmp_path / "header.json").write_text(json.dumps({"flight": "T", "run": 2}))
    seen = {}
    real = yprgrf.plot_yprgrf
    monkeypatch.setattr(yprgrf, "plot_yprgrf", lambda state, truth, *a, **k: (
        seen.update(state=state, truth=truth), real(state, truth, *a, **k))[1])
    t0, t1 = window
    res = yprgrf.run(tmp_path, start_s=t0, end_s=t1)
    assert res.exit_code == 0 and res.truth_overlaid
    whole = truth_of_run(both, tmp_path)
    t = whole["t_s"].to_numpy()
    whole = whole[(t >= (t0 if t0 is not None else -np.inf)) & (t <= (t1 if t1 is not None else np.inf))]
    assert len(seen["truth"]) < len(whole) / 5
    got, want = yprgrf.error_series(seen["state"], seen["truth"]), yprgrf.error_series(seen["state"], whole)
    assert set(got) == set(want) == {"t_s", "vn_mps", "ve_mps", "alt_m", "heading_deg", "pitch_deg", "roll_deg"}
    for col in want:
        np.testing.assert_allclose(got[col], want[col], rtol=0, atol=1e-9)
    assert np.nanmax(np.abs(want["vn_mps"])) < 1.0 / 0.3048          # run 2's truth, not run 1's (+50 m/s)
    raw = bytearray((tmp_path / "truth.parquet").read_bytes())
    with open_parquet(tmp_path / "truth.parquet") as pf:              # the vn_mps pages of row group 2
        chunk = pf.metadata.row_group(1).column(pf.schema_arrow.get_field_index("vn_mps"))
    raw[chunk.data_page_offset + chunk.total_compressed_size // 2] ^= 0xFF
    (tmp_path / "truth.parquet").write_bytes(bytes(raw))
    with pytest.raises(TetradError, match=r"truth\.parquet: row group 2 of 7: corrupt parquet file"):
        yprgrf.run(tmp_path)


def test_a_state_file_that_is_not_parquet_is_one_line(tmp_path, capsys):
    (tmp_path / "state.parquet").write_text("not parquet\n")
    from pipeline.cli import main as cli_main

    assert cli_main(["yprgrf", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith("state.parquet: not a parquet file (ArrowInvalid: Parquet magic "
                                              "bytes not found in footer. Either the file is corrupted or this "
                                              "is not a parquet file.)")
