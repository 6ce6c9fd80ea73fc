"""tetrad llplot: tracks, labels, projection and scale bar."""

import numpy as np
import pytest

from pipeline import llplot
from pipeline.cli import main as cli_main
from pipeline.commands import dmetoo as dmetoo_cmd
from reference import geodesy
from tests.support.dmeflight import build_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    fl = build_flight(tmp_path_factory.mktemp("ll"), duration_s=1200.0, seed=41)
    assert dmetoo_cmd.main([str(fl.dir)]) == 0
    return fl


def test_projection_is_equidistant_about_the_centre():
    x, y = llplot.project([37.5, 37.4], [-121.9, -122.0], 37.4, -122.0)
    d, az = geodesy.geodesic(37.4, -122.0, 37.5, -121.9)
    assert np.hypot(x[0], y[0]) * 1852 == pytest.approx(float(d), rel=1e-9)
    assert (x[1], y[1]) == (0.0, 0.0)


def test_llplot_draws_tracks_landmarks_stations_and_scale(flight):
    assert cli_main(["llplot", str(flight.dir)]) == 0
    assert (flight.dir / "plots" / "llplot.png").stat().st_size > 10_000
    drawn = llplot.run(flight.dir).drawn
    assert drawn["tracks"] == ["navigator (STATE)", "DME reference", "truth"]
    assert drawn["xlabel"] == "east, n.mi." and drawn["ylabel"] == "north, n.mi."
    for lab in ("landmark 1", "landmark 12", "landmark 13", "landmark 14", "Moffett Field"):
        assert lab in drawn["labels"]
    for ch in flight.channels:
        assert ch.name in drawn["labels"]
    x, y = drawn["navigator (STATE)"]
    assert drawn["xlim"][0] < x.min() and drawn["xlim"][1] > x.max()
    assert drawn["ylim"][0] < y.min() and drawn["ylim"][1] > y.max()
    assert drawn["scale_bar_nmi"] in (1, 2, 5, 10, 20, 25, 50, 100)
    # the navigator and truth tracks differ by the navigator error (< 1 n.mi. here), DME ~ truth
    xt, yt = drawn["truth"]
    assert np.ptp(x) == pytest.approx(np.ptp(xt), abs=1.0)


def test_llplot_without_reference_files(tmp_path):
    fl = build_flight(tmp_path, duration_s=600.0, seed=42, write_truth=False)
    drawn = llplot.run(fl.dir).drawn
    assert drawn["tracks"] == ["navigator (STATE)"]
    assert cli_main(["llplot", str(tmp_path / "missing")]) == 2
