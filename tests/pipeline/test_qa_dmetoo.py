"""QA: DMETOO on a laboratory run (no DME, no marks) and with a bad --window.

Found by running lab-static through every stage: exit 1 with "residuals from 0 landmark
fixes only" and an empty plot with a legend and nothing else; and ``--method epoch
--window -4`` (or 0) gave exit 0 with 0 fixes of 3752 epochs and not a word.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import dmetoo
from pipeline.cli import main as cli_main
from tetradcore.io import provenance, read_parquet, write_parquet


def _lab_state(folder):
    t = np.concatenate([np.arange(-60.0, 0.0, 2.0), np.arange(0.0, 600.0, 1.0)])
    cols = {"t_s": t, "nav": t >= 0, "lat_deg": np.full(t.size, 37.4124), "lon_deg": np.full(t.size, -122.064),
            "alt_m": np.full(t.size, 4.0), "baro_alt_m": np.full(t.size, 4.0), "event": np.zeros(t.size, np.int64)}
    for k in range(3):
        cols[f"dme{k}_valid"] = np.zeros(t.size, bool)
        cols[f"dme{k}_range_m"] = np.zeros(t.size)
        cols[f"dme{k}_freq_code"] = np.zeros(t.size, np.int64)
        cols[f"dme{k}_freq_mhz"] = np.full(t.size, np.nan)
        cols[f"dme{k}_channel"] = np.zeros(t.size, np.int64)
        cols[f"dme{k}_tag_cs"] = np.zeros(t.size, np.int64)
        cols[f"dme{k}_t_s"] = np.full(t.size, np.nan)
    write_parquet(folder / "state.parquet", cols, {k: "1" for k in cols}, provenance("fltst", []))


def test_laboratory_run_says_there_is_no_reference(tmp_path, capsys):
    _lab_state(tmp_path)
    assert cli_main(["dmetoo", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"tetrad dmetoo: {tmp_path / 'state.parquet'}: no usable DME readings and no landmark fixes: "
                   "residuals.parquet is empty (a laboratory run? use 'tetrad gtonyk DIR --reference static')"]
    assert len(read_parquet(tmp_path / "residuals.parquet")) == 0
    r = dmetoo.run(tmp_path)
    code, q = r.exit_code, r.quality
    assert code == 1
    assert q["plot"]["notes"] == [[dmetoo.NO_DATA_TEXT], [dmetoo.NO_DATA_TEXT]]


@pytest.mark.parametrize("window", ["-4", "0", "nan", "inf"])
def test_window_must_be_a_positive_number(tmp_path, capsys, window):
    _lab_state(tmp_path)
    assert cli_main(["dmetoo", str(tmp_path), "--method", "epoch", "--window", window]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"tetrad dmetoo: --window {float(window):g}: must be a positive number of seconds"]


def test_llplot_marks_the_end_of_a_track_that_does_not_move(tmp_path):
    """lab-static: the truth (at rest) was a zero-length line, invisible on the plot."""
    from pipeline import llplot

    _lab_state(tmp_path)
    st = read_parquet(tmp_path / "state.parquet")
    drift = np.clip(st["t_s"].to_numpy(), 0, None) * 1e-6            # the navigator drifts north
    write_parquet(tmp_path / "state.parquet", {**{c: st[c].to_numpy() for c in st.columns},
                                               "lat_deg": st["lat_deg"].to_numpy() + drift},
                  {c: "1" for c in st.columns}, provenance("fltst", []))
    tt = np.arange(-60.0, 600.0, 0.5)
    write_parquet(tmp_path / "truth.parquet", {"t_s": tt, "lat_deg": np.full(tt.size, 37.4124),
                                               "lon_deg": np.full(tt.size, -122.064)},
                  {"t_s": "s", "lat_deg": "deg", "lon_deg": "deg"}, provenance("simulate", []))
    drawn = llplot.run(tmp_path).drawn
    assert set(drawn["ends"]) == {"navigator (STATE)", "truth"}
    xt, yt, mt = drawn["ends"]["truth"]
    xn, yn, _ = drawn["ends"]["navigator (STATE)"]
    assert mt == "x" and np.isfinite(xt) and np.isfinite(yt)
    assert yn - yt == pytest.approx(599e-6 * 60.0, rel=0.01)         # n.mi.: 1e-6 deg/s for 599 s


def test_llplot_labels_a_far_east_station_to_its_left_and_survives_a_bad_header(tmp_path):
    """triangle: 'Crows Landing DME 110.2' ran off the right edge of the plot; a header.json
    holding a JSON list was a traceback (AttributeError)."""
    import json

    from pipeline import llplot
    from reference import catalog

    _lab_state(tmp_path)
    crows = catalog.station("Crows Landing")
    (tmp_path / "header.json").write_text(json.dumps({"dme_channels": [{"channel": 1, "freq_code": crows.freq_code}]}))
    drawn = llplot.run(tmp_path).drawn
    texts = [t for t, _ in drawn["label_boxes"] + drawn["overview_label_boxes"]]
    crows = [t for t in texts if t.startswith("Crows Landing")]
    assert crows, texts                                   # the channel plan's station is labelled
    fig_w, fig_h = drawn["figure_px"]
    for text, box in drawn["label_boxes"] + drawn["overview_label_boxes"]:
        assert 0 <= box.x0 and box.x1 <= fig_w and 0 <= box.y0 and box.y1 <= fig_h, (text, box)   # on the page
    (tmp_path / "header.json").write_text("[1, 2]")
    again = llplot.run(tmp_path).drawn
    assert not [t for t, _ in again["label_boxes"] + again["overview_label_boxes"] if t.startswith("Crows Landing")]
