"""tetrad llplot: tracks, labels, projection, zoom, overview and scale bar."""

import json

import numpy as np
import pytest

from pipeline import llplot
from pipeline.cli import main as cli_main
from pipeline.commands import dmetoo as dmetoo_cmd
from reference import catalog, geodesy
from tests.support.dmeflight import build_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    fl = build_flight(tmp_path_factory.mktemp("ll"), duration_s=1200.0, seed=41)
    assert dmetoo_cmd.main([str(fl.dir)]) == 0
    return fl


@pytest.fixture(scope="module")
def drawn(flight):
    assert cli_main(["llplot", str(flight.dir)]) == 0
    assert (flight.dir / "plots" / "llplot.png").stat().st_size > 10_000
    return llplot.run(flight.dir).drawn


def test_projection_is_equidistant_about_the_centre():
    x, y = llplot.project([37.5, 37.4], [-121.9, -122.0], 37.4, -122.0)
    d, az = geodesy.geodesic(37.4, -122.0, 37.5, -121.9)
    assert np.hypot(x[0], y[0]) * 1852 == pytest.approx(float(d), rel=1e-9)
    assert (x[1], y[1]) == (0.0, 0.0)
    # equal scale: 0.1 deg of longitude is cos(lat) times 0.1 deg of latitude on the plot
    xe, _ = llplot.project([37.4], [-121.9], 37.4, -122.0)
    _, yn = llplot.project([37.5], [-122.0], 37.4, -122.0)
    assert xe[0] / yn[0] == pytest.approx(np.cos(np.radians(37.4)), rel=0.01)


def test_llplot_draws_tracks_landmarks_stations_and_scale(flight, drawn):
    assert drawn["tracks"] == ["navigator (STATE)", "DME reference", "truth"]
    assert drawn["xlabel"] == "east, n.mi." and drawn["ylabel"] == "north, n.mi."
    for lab in ("landmark 1", "landmark 12", "landmark 13", "landmark 14", "Moffett Field"):
        assert lab in drawn["labels"]
    for ch in flight.channels:
        assert ch.name in drawn["labels"]
    assert drawn["scale_bar_nmi"] in (0.5, 1, 2, 5, 10, 20, 25, 50, 100)
    # the navigator and truth tracks differ by the navigator error (< 1 n.mi. here), DME ~ truth
    x, _ = drawn["navigator (STATE)"]
    xt, _ = drawn["truth"]
    assert np.ptp(x) == pytest.approx(np.ptp(xt), abs=1.0)
    # the three tracks are told apart by style (colour, line style, end marker)
    styles = {(s["color"], s["ls"], s["marker"]) for s in llplot.TRACK_STYLES.values()}
    assert len(styles) == 3 and len({s[0] for s in styles}) == 3 and len({s[1] for s in styles}) == 3
    assert drawn["title"].endswith(": LLPLOT ground tracks")


def test_main_axes_are_zoomed_to_the_track_far_stations_on_the_overview(flight, drawn):
    xs = np.concatenate([drawn[k][0] for k in drawn["tracks"]])
    ys = np.concatenate([drawn[k][1] for k in drawn["tracks"]])
    (x0, x1), (y0, y1) = drawn["xlim"], drawn["ylim"]
    assert x0 < xs.min() and x1 > xs.max() and y0 < ys.min() and y1 > ys.max()
    # zoomed: the tracks fill most of the longer axis (not 5 % of a station-sized extent)
    assert max(np.ptp(xs) / (x1 - x0), np.ptp(ys) / (y1 - y0)) > 0.8
    lat0, lon0 = drawn["center"]
    far = [s for s in flight.channels
           if not (x0 <= llplot.project(s.lat_deg, s.lon_deg, lat0, lon0)[0][0] <= x1
                   and y0 <= llplot.project(s.lat_deg, s.lon_deg, lat0, lon0)[1][0] <= y1)]
    assert far, "the channel plan has stations off the flown area"
    for s in far:
        assert not any(t.startswith(s.name) for t in drawn["stations_main"])
        assert s.name in drawn["stations_overview"]
        sx, sy = (v[0] for v in llplot.project(s.lat_deg, s.lon_deg, lat0, lon0))
        assert drawn["overview_xlim"][0] < sx < drawn["overview_xlim"][1]
        assert drawn["overview_ylim"][0] < sy < drawn["overview_ylim"][1]
    # the overview holds the main area too
    assert drawn["overview_xlim"][0] <= x0 and drawn["overview_xlim"][1] >= x1


def test_labels_do_not_overlap_and_only_flown_landmarks_are_labelled(flight, drawn):
    for key in ("label_boxes", "overview_label_boxes"):
        boxes = drawn[key]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not boxes[i][1].overlaps(boxes[j][1]), (boxes[i][0], boxes[j][0])
    route = {1, 12, 13, 14}                                       # marked by the observer
    labelled = set(drawn["landmarks_labelled"])
    assert route <= labelled
    assert set(drawn["landmarks_drawn"]) >= labelled
    lat0, lon0 = drawn["center"]
    xs = np.concatenate([drawn[k][0] for k in drawn["tracks"]])
    ys = np.concatenate([drawn[k][1] for k in drawn["tracks"]])
    for n in drawn["landmarks_drawn"]:
        lm = catalog.landmark(n)
        x, y = (v[0] for v in llplot.project(lm.lat_deg, lm.lon_deg, lat0, lon0))
        flown = np.hypot(xs - x, ys - y).min() <= llplot.FLOWN_OVER_NMI
        assert (n in labelled) == (n in route or flown), n
    assert sorted(t.split()[0] for t, _ in drawn["label_boxes"] if t.split()[0].isdigit()) == sorted(map(str, labelled))


def test_place_labels_separates_labels_of_coincident_points():
    import matplotlib.figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    fig = matplotlib.figure.Figure(figsize=(5, 5))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 10)
    items = [(5.0, 5.0, f"label number {k}", {"fontsize": 8}) for k in range(6)]
    notes = llplot.place_labels(ax, items)
    fig.canvas.draw()
    boxes = [Text.get_window_extent(n, fig.canvas.get_renderer()) for n in notes]   # the text, not its leader
    assert all(not boxes[i].overlaps(boxes[j]) for i in range(6) for j in range(i + 1, 6))


def test_llplot_without_reference_files(tmp_path):
    fl = build_flight(tmp_path, duration_s=600.0, seed=42, write_truth=False)
    drawn = llplot.run(fl.dir).drawn
    assert drawn["tracks"] == ["navigator (STATE)"]
    assert cli_main(["llplot", str(tmp_path / "missing")]) == 2


def test_title_names_the_flight_and_date(flight):
    header = flight.dir / "header.json"
    h = json.loads(header.read_text())
    h.update({"flight": "TRI-790814", "run": 1, "date": "1979-08-14"})
    header.write_text(json.dumps(h))
    assert llplot.run(flight.dir).drawn["title"] == "TRI-790814 run 1, 1979-08-14: LLPLOT ground tracks"


def test_a_track_at_rest_is_drawn(tmp_path):
    """A laboratory run: the navigator sits still (the overview's provisional limits keep
    its box from collapsing to zero height, which was a singular-matrix traceback)."""
    from tetradcore.io import provenance, write_parquet

    t = np.arange(0.0, 300.0)
    write_parquet(tmp_path / "state.parquet",
                  {"t_s": t, "lat_deg": np.full(t.size, 37.4158), "lon_deg": np.full(t.size, -122.0547),
                   "nav": np.ones(t.size, bool), "event": np.zeros(t.size, np.int64)},
                  {"t_s": "s", "lat_deg": "deg", "lon_deg": "deg", "nav": "1", "event": "1"}, provenance("test", []))
    drawn = llplot.run(tmp_path).drawn
    (x0, x1), (y0, y1) = drawn["xlim"], drawn["ylim"]
    assert x0 < 0.0 < x1 and y0 < 0.0 < y1 and (x1 - x0) >= 1.0
    assert drawn["title"] == f"{tmp_path.name}: LLPLOT ground tracks"


def test_the_truth_track_read_by_row_groups_is_the_whole_tables_thinned(tmp_path):
    """truth.parquet of two runs (run 1 a tenth of a degree north) in row groups of an
    odd size: the truth drawn is every step-th row of the folder's run from the
    navigator's first navigation time, as thinning the whole table gives."""
    import pandas as pd

    from pipeline.plotting import truth_of_run
    from tetradcore.io import ParquetStream, provenance

    fl = build_flight(tmp_path, duration_s=600.0, seed=43, no_dme=True)
    coarse = pd.read_parquet(fl.dir / "truth.parquet")                  # 1 Hz: resampled to 10 Hz
    t = np.arange(coarse["t_s"].min(), coarse["t_s"].max(), 0.1)
    one = pd.DataFrame({"t_s": t, **{c: np.interp(t, coarse["t_s"], coarse[c]) for c in ("lat_deg", "lon_deg")}})
    both = pd.concat([one.assign(lat_deg=one["lat_deg"] + 0.1, run=1), one.assign(run=2)], ignore_index=True)
    with ParquetStream(fl.dir / "truth.parquet", {c: "1" for c in both}, prov=provenance("test", [])) as out:
        for k in range(0, len(both), 997):
            out.write(both.iloc[k:k + 997].reset_index(drop=True))
        out.close()
    h = json.loads((fl.dir / "header.json").read_text())
    (fl.dir / "header.json").write_text(json.dumps({**h, "run": 2}))
    drawn = llplot.run(fl.dir).drawn
    state = pd.read_parquet(fl.dir / "state.parquet")
    whole = truth_of_run(both, fl.dir)
    whole = whole[whole["t_s"] >= state.loc[state["nav"], "t_s"].min()]
    want = llplot._thin(whole)
    lat0, lon0 = drawn["center"]
    x, y = llplot.project(want["lat_deg"], want["lon_deg"], lat0, lon0)
    assert len(want) >= llplot.TRACK_MAX_POINTS and len(want) < len(whole) / 3
    np.testing.assert_array_equal(drawn["truth"][0], x)
    np.testing.assert_array_equal(drawn["truth"][1], y)


def test_a_state_file_that_is_not_parquet_is_one_line(tmp_path, capsys):
    (tmp_path / "state.parquet").write_text("not parquet\n")
    assert cli_main(["llplot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "state.parquet: not a parquet file (ArrowInvalid" in err[0]
