"""tetrad dmetoo on a synthetic flight folder: outputs, residuals vs the true error, exits."""

import numpy as np
import pytest

from pipeline import dmetoo
from pipeline.cli import main as cli_main
from pipeline.commands import dmetoo as dmetoo_cmd
from tests.support.dmeflight import build_flight, schuler_error
from tetradcore.io import provenance, read_parquet, read_provenance, read_units, write_parquet


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return build_flight(tmp_path_factory.mktemp("dt"), duration_s=3600.0, seed=31, false_lock_prob=0.01)


def test_smooth_outputs_and_residuals_equal_true_navigator_error(flight):
    assert dmetoo_cmd.main([str(flight.dir)]) == 0
    d = flight.dir
    dme = read_parquet(d / "dme.parquet")
    res = read_parquet(d / "residuals.parquet")
    assert list(dme.columns) == ["t_s", "lat_deg", "lon_deg", "alt_m", "sigma_n_m", "sigma_e_m", "hdop", "n_ranges"]
    # the existing columns first, unchanged; truth.parquet present: the true error after them
    assert list(res.columns) == ["t_s", "dn_m", "de_m", "sigma_n_m", "sigma_e_m", "dn_truth_m", "de_truth_m"]
    assert read_units(d / "residuals.parquet")["dn_m"] == "m"
    assert read_units(d / "residuals.parquet")["dn_truth_m"] == "m"
    prov = read_provenance(d / "dme.parquet")
    assert prov["stage"] == "dmetoo" and "state" in prov["inputs"] and prov["quality"]["source"] == "smoothed"
    assert "truth" in read_provenance(d / "residuals.parquet")["inputs"]
    assert np.allclose(np.diff(res["t_s"]), 1.0)
    en, ee = schuler_error(res["t_s"].to_numpy())
    zn = (res["dn_m"] - en) / res["sigma_n_m"]
    ze = (res["de_m"] - ee) / res["sigma_e_m"]
    assert np.mean(np.abs(zn) < 3) > 0.9 and np.mean(np.abs(ze) < 3) > 0.9
    assert np.sqrt(np.mean(zn**2)) < 1.6 and np.sqrt(np.mean(ze**2)) < 1.6
    assert np.sqrt(np.mean((res["dn_m"] - en) ** 2 + (res["de_m"] - ee) ** 2)) < 100.0
    # the true error columns: the navigator's error the flight was built with (the
    # residuals above are that error seen through the DME reference)
    assert np.isfinite(res["dn_truth_m"]).all()
    np.testing.assert_allclose(res["dn_truth_m"], en, atol=2.0)
    np.testing.assert_allclose(res["de_truth_m"], ee, atol=2.0)
    text = (d / "dmetoo.txt").read_text()
    for word in ("Moffett Field", "HDOP", "bias nmi", "false locks rejected", "landmark fixes"):
        assert word in text
    assert (d / "plots" / "dmetoo.png").stat().st_size > 10_000


def test_epoch_method_and_plot_axes(flight):
    smoothed = dmetoo.run(flight.dir)
    before = {k: p.read_bytes() for k, p in smoothed.paths.items()}
    r = dmetoo.run(flight.dir, method="epoch")
    code, q = r.exit_code, r.quality
    assert code == 0
    # named by what produced them: the epoch fixes replace none of the smoothed reference's files
    assert {k: p.name for k, p in r.paths.items()} == {"dme": "dme-epoch.parquet", "residuals": "residuals-epoch.parquet",
                                                       "report": "dmetoo-epoch.txt", "plot": "dmetoo-epoch.png"}
    assert {k: p.read_bytes() for k, p in smoothed.paths.items()} == before
    res = read_parquet(flight.dir / "residuals-epoch.parquet")
    en, ee = schuler_error(res["t_s"].to_numpy())
    assert np.sqrt(np.mean((res["dn_m"] - en) ** 2)) < 2.0 * np.median(res["sigma_n_m"]) + 50
    plot = q["plot"]
    assert plot["ylabels"] == ["north position error, n.mi.", "east position error, n.mi.",
                               "north reference error, n.mi.", "east reference error, n.mi."]
    assert plot["title"] == f"{flight.dir.name}: {dmetoo.PLOT_TITLE}" or plot["title"].endswith(dmetoo.PLOT_TITLE)
    # the reference-minus-truth panels: (navigator - truth) - (navigator - reference)
    np.testing.assert_allclose(plot["ref_minus_truth"]["north"], (res["dn_truth_m"] - res["dn_m"]) / 1852)
    np.testing.assert_allclose(plot["ref_minus_truth"]["east"], (res["de_truth_m"] - res["de_m"]) / 1852)
    assert dmetoo.TRUE_LABEL in plot["legends"][0] and "DME reference − truth" in plot["legends"][2]
    assert 0.0 < plot["within_1sigma"]["north"] <= 1.0
    assert plot["xlabel"] == "navigation time, min"
    assert plot["xlim"][0] <= 0.0 and plot["xlim"][1] >= 3600 / 60 * 0.99
    lo, hi = plot["ylims"][0]
    assert lo <= res["dn_m"].min() / 1852 and hi >= res["dn_m"].max() / 1852
    assert "landmark fixes" in plot["legends"][0]


def test_no_dme_readings_gives_landmark_residuals_and_exit_1(tmp_path, capsys):
    fl = build_flight(tmp_path, duration_s=1800.0, seed=32, no_dme=True, write_truth=False)
    assert cli_main(["dmetoo", str(fl.dir)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no usable DME readings" in err[0] and "landmark fixes" in err[0]
    res = read_parquet(fl.dir / "residuals.parquet")
    assert list(res.columns) == ["t_s", "dn_m", "de_m", "sigma_n_m", "sigma_e_m"]     # no truth: no true error
    assert len(res) == len(fl.traj.marks) == 5
    en, ee = schuler_error(res["t_s"].to_numpy())
    assert np.all(np.abs(res["dn_m"] - en) < 3 * res["sigma_n_m"])
    assert (fl.dir / "plots" / "dmetoo.png").exists()


def test_bad_input_one_line_exit_2(tmp_path, capsys):
    assert cli_main(["dmetoo", str(tmp_path / "nowhere")]) == 2
    assert "nowhere: no such flight folder" in capsys.readouterr().err
    write_parquet(tmp_path / "state.parquet", {"t_s": np.arange(3.0)}, {"t_s": "s"}, provenance("fltst", []))
    assert cli_main(["dmetoo", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "state.parquet: missing column 'lat_deg'" in err
    assert cli_main(["dmetoo", str(tmp_path), "--method", "bogus"]) == 2


def test_corrupted_navigator_row_is_dropped_not_propagated(tmp_path):
    fl = build_flight(tmp_path, duration_s=900.0, seed=33)
    st = read_parquet(fl.dir / "state.parquet")
    i = int(np.flatnonzero(st["t_s"].to_numpy() == 400.0)[0])
    st.loc[i, "lat_deg"] = 14.915837            # a high bit of LAT lost in a bad record
    st.loc[i, "q_bad_record"] = True
    units = {c: read_units(fl.dir / "state.parquet")[c] for c in st.columns}
    write_parquet(fl.dir / "state.parquet", st, units, provenance("fltst", ["corrupted"]))
    r = dmetoo.run(fl.dir)
    code, q = r.exit_code, r.quality
    assert code == 0 and q["navigator_rows_dropped"] == 1
    res = read_parquet(fl.dir / "residuals.parquet")
    assert 400.0 not in set(res["t_s"]) and len(res) == 900
    en, ee = schuler_error(res["t_s"].to_numpy())
    assert np.sqrt(np.mean((res["dn_m"] - en) ** 2 + (res["de_m"] - ee) ** 2)) < 100.0
    assert "dropped as position/baro spikes (no residual there): 1" in (fl.dir / "dmetoo.txt").read_text()


def test_true_position_error_is_the_north_east_offset(tmp_path):
    """A navigator 0.01 deg north and 0.01 deg east of a straight truth track."""
    from reference.multilat import NavTrack
    from tetradcore.earth import ned_displacement_m

    t = np.arange(0.0, 100.0, 0.025)
    lat, lon = 37.0 + 1e-5 * t, -122.0 + 2e-5 * t
    write_parquet(tmp_path / "truth.parquet", {"t_s": t, "lat_deg": lat, "lon_deg": lon, "alt_m": np.full(t.size, 300.0)},
                  {"t_s": "s", "lat_deg": "deg", "lon_deg": "deg", "alt_m": "m"}, provenance("test", []))
    tn = np.arange(0.0, 100.0, 1.0)
    nav = NavTrack(tn, 37.0 + 1e-5 * tn + 0.01, -122.0 + 2e-5 * tn + 0.01, np.full(tn.size, 300.0))
    got = dmetoo.true_position_error(nav, tmp_path / "truth.parquet", np.array([10.0, 50.5, 150.0]))
    ref = ned_displacement_m(np.radians(37.0 + 1e-5 * 50.5), np.radians(-122.0 + 2e-5 * 50.5), 300.0,
                             np.radians(37.01 + 1e-5 * 50.5), np.radians(-121.99 + 2e-5 * 50.5), 300.0)
    assert got["dn_truth_m"][1] == pytest.approx(ref[0], abs=1e-6) and got["de_truth_m"][1] == pytest.approx(ref[1], abs=1e-6)
    assert 1100 < got["dn_truth_m"][0] < 1120 and 880 < got["de_truth_m"][0] < 895     # 0.01 deg at 37 deg N
    assert np.isnan(got["dn_truth_m"][2])                                              # beyond both tracks


def test_true_position_error_takes_the_folders_run(tmp_path):
    """A tape of two runs: one truth table, t_s restarting per run; header.json's run picks."""
    import json

    from reference.multilat import NavTrack

    t = np.arange(0.0, 100.0, 0.025)
    lat = np.concatenate([np.full(t.size, 37.0), np.full(t.size, 37.1)])
    write_parquet(tmp_path / "truth.parquet",
                  {"t_s": np.concatenate([t, t]), "lat_deg": lat, "lon_deg": np.full(2 * t.size, -122.0),
                   "alt_m": np.full(2 * t.size, 300.0), "run": np.repeat([1, 2], t.size)},
                  {"t_s": "s", "lat_deg": "deg", "lon_deg": "deg", "alt_m": "m", "run": "1"}, provenance("test", []))
    tn = np.arange(0.0, 100.0)
    nav = NavTrack(tn, np.full(tn.size, 37.1), np.full(tn.size, -122.0), np.full(tn.size, 300.0))
    for run, expect_m in ((1, 11_100.0), (2, 0.0)):
        (tmp_path / "header.json").write_text(json.dumps({"run": run}))
        got = dmetoo.true_position_error(nav, tmp_path / "truth.parquet", np.array([50.0]))
        assert got["dn_truth_m"][0] == pytest.approx(expect_m, abs=20.0), run
