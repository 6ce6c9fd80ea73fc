"""The default flight through every stage, as `make` runs it (typical tape faults), checked
against the simulator's truth: the properties the issues ask of the whole chain."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.commands import dmetoo as dmetoo_cmd
from pipeline.commands import fltst, simulate
from pipeline.commands import foorea as foorea_cmd
from pipeline.commands import gtonyk as gtonyk_cmd
from pipeline.commands import llplot as llplot_cmd
from pipeline.commands import mygraf as mygraf_cmd
from pipeline.commands import yprgrf as yprgrf_cmd
from tetradcore import io

pytestmark = pytest.mark.slow          # over 10 s: left out by pytest -m "not slow"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("e2e") / "triangle"
    assert simulate.main(["triangle", "-o", str(d), "--seed", "1", "--faults", "typical"]) == 0
    assert fltst.main([str(d / "tape.tap"), "-o", str(d)]) == 1          # typical faults lose records
    assert dmetoo_cmd.main([str(d)]) == 0
    return d


def _truth_at(d, t_s):
    truth = pd.read_parquet(d / "truth.parquet")
    truth = truth[truth["run"] == 1] if "run" in truth.columns else truth
    return {c: np.interp(t_s, truth.t_s, truth[c]) for c in ("lat_deg", "lon_deg", "alt_m")}


def _ne_m(lat_deg, lon_deg, ref):
    import pymap3d

    e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, 0.0, ref["lat_deg"], ref["lon_deg"], 0.0)
    return n, e


def test_smoothed_dme_reference_within_100_m_of_truth(flight):
    dme = pd.read_parquet(flight / "dme.parquet")
    tr = _truth_at(flight, dme.t_s.to_numpy())
    n, e = _ne_m(dme.lat_deg.to_numpy(), dme.lon_deg.to_numpy(), tr)
    rms = float(np.sqrt(np.mean(n**2 + e**2)))
    assert rms <= 100.0, rms
    # and the sigmas are of the size of the errors (not a thousand times off either way)
    ratio = np.sqrt(np.mean(n**2)) / np.median(dme.sigma_n_m)
    assert 0.2 < ratio < 5.0, ratio


def test_residuals_equal_the_navigators_true_error_within_the_reference_error(flight):
    res = pd.read_parquet(flight / "residuals.parquet")
    st = pd.read_parquet(flight / "state.parquet").set_index("t_s").loc[res.t_s]
    tr = _truth_at(flight, res.t_s.to_numpy())
    true_dn, true_de = _ne_m(st.lat_deg.to_numpy(), st.lon_deg.to_numpy(), tr)
    err = np.hypot(res.dn_m - true_dn, res.de_m - true_de)
    assert np.sqrt(np.mean(err**2)) <= 100.0
    assert np.sqrt(np.mean(true_dn**2 + true_de**2)) > 300.0       # a real navigation error was measured


def test_station_biases_recovered_within_their_sigmas(flight):
    est = io.read_provenance(flight / "dme.parquet")["quality"]["station_bias_m"]
    truth = io.read_provenance(flight / "truth.parquet")["quality"]["true_errors"][0]["dme_station_bias_m"]
    z = [(est[name][0] - truth[name]) / est[name][1] for name in est]
    assert len(z) == 6
    assert max(abs(v) for v in z) < 3.0, z
    assert np.sqrt(np.mean(np.square(z))) < 2.0, z


def test_gtonyk_error_growth_like_the_report(flight, capsys):
    assert gtonyk_cmd.main([str(flight)]) == 0
    doc = json.loads((flight / "tiltdrift.json").read_text())
    assert set(doc) >= {"north", "east", "error_growth_knots", "error_growth_sigma_knots", "n_samples", "residual_rms_m"}
    assert 0.2 < doc["error_growth_knots"] < 4.0          # the Tetrad's 1-3 knots class
    assert doc["n_samples"] >= 60


def test_plots_of_the_default_flight(flight, capsys):
    assert yprgrf_cmd.main([str(flight)]) == 0
    assert llplot_cmd.main([str(flight)]) == 0
    for name in ("yprgrf.png", "llplot.png", "dmetoo.png"):
        assert (flight / "plots" / name).stat().st_size > 20_000


def test_foorea_finds_the_two_per_rev_on_the_default_flight(flight, capsys):
    """Report Figure 30: the 10.5-Hz 2/rev predominates in the pitch-gyro spectrum."""
    assert foorea_cmd.main([str(flight)]) == 0
    peaks = pd.read_csv(flight / "foorea-gyro2.csv")
    top = peaks.iloc[0]
    assert top.channel == "gyro2" and top.label == "2/rev"
    assert abs(top.freq_hz - 10.5) < 0.1


def test_mygraf_parity_quiet_on_a_healthy_flight(flight, capsys):
    assert mygraf_cmd.main([str(flight)]) == 0
    par = pd.read_parquet(flight / "parity.parquet")
    # healthy sensors: the per-frame gyro residual is quantisation plus the readout errors
    # (dither-stripping residual, latch jitter: navsim.readout), so it passes the old
    # quantisation bound 1 + sqrt(3) on many frames but stays within the closed-form worst
    # case of all those terms (plus 0.3 count of body-rate terms) on frames not touched by
    # an unrepairable tape fault; the 10-frame sums stay inside the 8-count threshold
    from navsim.readout import gyro_parity_bound_counts
    from navsim.sensors import SensorErrors

    g = par.filter(like="gpar").iloc[:, 0].to_numpy()
    g = g[np.isfinite(g)]
    bound = sum(gyro_parity_bound_counts(SensorErrors(), 1).values()) + 0.3
    assert np.mean(np.abs(g) <= bound) > 0.999
    assert np.mean(np.abs(g) > 1 + np.sqrt(3)) > 0.01              # not quantisation alone
    assert not par["gyro_alarm"].any() and not par["accel_alarm"].any()
    # large residuals are followed by one of opposite sign: negative lag-1 correlation, printed
    out = capsys.readouterr().out
    rho = float(out.split("lag-1 autocorrelation")[1].split()[0])
    assert rho < -0.3, rho


def test_recorded_parity_extrema_match_the_1979_flights(flight):
    """STATE's parity extrema against report Table 8 (1979, UH-1H): the mean over the
    slow blocks of the recorded 10-frame-sum extrema (what the tables tabulate, see
    docs/navsim.md) within 25 % of the mean of the flights: gyro +3.53 / -3.61, accel
    +1.24 / -1.31 counts."""
    st = pd.read_parquet(flight / "state.parquet")
    nav = st[st["nav"].astype(bool)]
    means = {c: float(nav[c].mean()) for c in ("gpmax_counts", "gpmin_counts", "apmax_counts", "apmin_counts")}
    want = {"gpmax_counts": 3.53, "gpmin_counts": -3.61, "apmax_counts": 1.24, "apmin_counts": -1.31}
    for c, w in want.items():
        assert abs(means[c] / w - 1) < 0.25, (c, means[c], w)      # reached: +3.30/-3.29, +1.21/-1.30 (seed 1)
    # the gyro extremes of the whole flight stay near the report's "about 4 counts"
    assert nav["gpmax_counts"].max() < 5.5 and nav["gpmin_counts"].min() > -5.5


def test_final_errors_in_fltst_txt_match_the_recorded_words_at_the_benchmark(flight):
    """Final errors (report Tables 3-9): recorded position minus the benchmark's, recorded
    velocity, at the last observer mark over a surveyed benchmark (Moffett Field A)."""
    import pymap3d

    from reference.catalog import landmark
    from tetradcore.units import FTPS_MPS, KNOT_MPS, NMI_M

    perf = json.loads((flight / "performance.json").read_text())
    assert perf["final_landmark"] == 1
    st = pd.read_parquet(flight / "state.parquet")
    row = st[st.t_s == perf["final_t_s"]].iloc[0]
    bm = landmark(1)
    e, n, _ = pymap3d.geodetic2enu(row.lat_deg, row.lon_deg, 0.0, bm.lat_deg, bm.lon_deg, 0.0)
    assert perf["dn_err_nmi"] == pytest.approx(n / NMI_M, rel=1e-3)          # ENU vs local radii: 0.1%
    assert perf["de_err_nmi"] == pytest.approx(e / NMI_M, rel=1e-3)
    assert perf["vn_err_ftps"] == pytest.approx(row.vn_mps / FTPS_MPS, abs=1e-6)
    assert perf["v_err_knots"] == pytest.approx(np.hypot(row.vn_mps, row.ve_mps) / KNOT_MPS, abs=1e-6)
    # the aircraft truly hovers over the benchmark there: the recorded errors are the navigator's
    tr = _truth_at(flight, np.array([perf["final_t_s"]]))
    tn, te = _ne_m(tr["lat_deg"], tr["lon_deg"], {"lat_deg": bm.lat_deg, "lon_deg": bm.lon_deg})
    assert np.hypot(tn, te)[0] < 30.0
    assert "Final RSS pos err, n.mi." in (flight / "fltst.txt").read_text()


def test_default_tape_is_the_one_docs_navsim_quotes(flight):
    """The default flight's tape is byte for byte the one docs/navsim.md gives the sha256 of."""
    import re

    from tetradcore.io import sha256_file

    doc = (Path(__file__).resolve().parents[2] / "docs" / "navsim.md").read_text()
    quoted = re.search(r"Default flight \(`tetrad simulate triangle --seed 1 --faults typical`\): the tape's\s+"
                       r"sha256 is `([0-9a-f]{64})`", doc)
    assert quoted, "docs/navsim.md no longer quotes the default tape's sha256"
    assert sha256_file(flight / "tape.tap") == quoted.group(1)


def test_the_default_flight_figure_docs_gtonyk_quotes(flight, capsys):
    """docs/gtonyk.md quotes the default flight's classical error growth; a fresh run gives
    it to the printed precision (the docs stay true)."""
    import re

    doc_text = (Path(__file__).resolve().parents[2] / "docs" / "gtonyk.md").read_text()
    quoted = re.search(r"classical fit of DMETOO's residuals: error growth (\d+\.\d+) ± (\d+\.\d+) knot", doc_text)
    assert quoted, "docs/gtonyk.md no longer quotes the default flight's figure"
    assert gtonyk_cmd.main([str(flight)]) == 0
    capsys.readouterr()
    fit = json.loads((flight / "tiltdrift.json").read_text())
    assert f"{fit['error_growth_knots']:.2f}" == quoted.group(1)
    assert f"{fit['error_growth_sigma_knots']:.2f}" == quoted.group(2)
