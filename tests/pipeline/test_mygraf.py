"""tetrad mygraf: increments, parity residuals and window sums, threshold crossing, plots.

Runs on synthetic flight folders (tests/support/synthflight.py, a test fixture).
"""

import math

import numpy as np
import pandas as pd
import pytest

from pipeline import mygraf, plotting
from pipeline.commands import mygraf as mygraf_cmd
from tests.support.synthflight import SynthSpec, make_flight
from tetradcore.assembly.calibration import NOMINAL_AXES, Calibration
from tetradcore.assembly.parity import frame_parity_counts
from tetradcore.errors import TetradError
from tetradcore.io import read_provenance, read_units
from tetradcore.units import ARCSEC_RAD, DEG_PER_HR_RAD_PER_S, GYRO_COUNT_ARCSEC, NAV_FRAME_S, SQRT3

QUANT_BOUND = 1 + SQRT3   # |sum over sensors of parity coefficient x (difference of two errors in [0, 1))|


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return make_flight(tmp_path_factory.mktemp("mygraf") / "flight", SynthSpec(duration_s=30.0))


def test_nominal_parity_is_the_documented_formula():
    rng = np.random.default_rng(0)
    g = rng.integers(-50, 50, (20, 4)).astype(float)
    a = rng.integers(-50, 50, (20, 4)).astype(float)
    gp, ap = frame_parity_counts(g, a, np.full(20, NAV_FRAME_S), Calibration())
    np.testing.assert_allclose(gp, g[:, 3] - g[:, :3].sum(axis=1) / SQRT3, atol=1e-12)
    np.testing.assert_allclose(ap, a[:, 3] - a[:, :3].sum(axis=1) / SQRT3, atol=1e-12)


def test_increments_consistent_with_the_estimated_axes_and_bias_give_zero_parity():
    # misaligned estimated axes, biases and scale factors: counts generated exactly as
    # the calibration believes the sensors behave must have no parity residual
    rng = np.random.default_rng(1)
    axes = NOMINAL_AXES + rng.normal(0, 1e-3, (4, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    cal = Calibration(gbias_deg_per_hr=[0.5, -0.3, 0.2, 1.0], gsf=[1e-4, -2e-4, 3e-5, 5e-5], gaxes=axes,
                      abias_ftps2=[0.01, 0.02, -0.01, 0.03], asf=[1e-4, 0, 0, -1e-4], aaxes=axes)
    n, dt = 50, NAV_FRAME_S
    dth = rng.normal(0, 1e-3, (n, 3))                       # rad per frame
    dv = rng.normal(0, 0.05, (n, 3))                        # ft/s per frame
    g_w = cal.gweight_arcsec * ARCSEC_RAD
    g = (dth @ axes.T + cal.gbias_deg_per_hr * DEG_PER_HR_RAD_PER_S * dt) / g_w / (1 + cal.gsf)
    a = (dv @ axes.T + cal.abias_ftps2 * dt) / cal.aweight_ftps / (1 + cal.asf)
    gp, ap = frame_parity_counts(g, a, np.full(n, dt), cal)
    assert np.max(np.abs(gp)) < 1e-9 and np.max(np.abs(ap)) < 1e-9
    # and a 1-count error on sensor 4 is a 1-count residual, on sensor 1 -1/sqrt(3)
    g2 = g.copy()
    g2[:, 3] += 1.0
    g2[:, 0] += 1.0
    gp2, _ = frame_parity_counts(g2, a, np.full(n, dt), cal)
    # (coefficients of the misaligned axes differ from 1 and -1/sqrt(3) by ~1e-3)
    np.testing.assert_allclose(gp2, 1.0 - 1 / SQRT3, atol=5e-3)
    assert np.ptp(gp2) < 1e-9


def test_window_sum_matches_a_direct_sum():
    r = np.random.default_rng(2).normal(size=200)
    r[57] = np.nan
    s = mygraf.window_sum(r, 10)
    for k in (9, 56, 60, 66, 67, 199):
        window = r[k - 9 : k + 1]
        if np.isnan(window).any():
            assert np.isnan(s[k])
        else:
            assert s[k] == pytest.approx(window.sum(), abs=1e-12)
    assert np.isnan(s[:9]).all()


def test_quantized_fault_free_residual_stays_within_the_quantization_bound(flight):
    assert mygraf_cmd.main([str(flight)]) == 0
    par = pd.read_parquet(flight / "parity.parquet")
    gp = par["gpar_counts"].to_numpy()[1:]
    assert np.isnan(par["gpar_counts"].iloc[0])            # the first frame has no increment
    assert np.max(np.abs(gp)) < QUANT_BOUND
    # window sums of a fault-free run telescope: bounded by the same bound
    assert np.nanmax(np.abs(par["gpar_sum_counts"])) < QUANT_BOUND
    assert not par["gyro_alarm"].any() and not par["accel_alarm"].any()
    units = read_units(flight / "parity.parquet")
    assert units["t_s"] == "s" and units["gpar_sum_counts"] == "count"
    prov = read_provenance(flight / "parity.parquet")
    assert prov["stage"] == "mygraf" and prov["parameters"]["threshold_counts"] == 8.0
    assert set(prov["inputs"]) == {"fast", "header", "state"}


@pytest.mark.parametrize(
    "step_counts, threshold, window, exact",
    [(10.0, 95.0, 20, True), (3.0, 8.0, 10, False), (1.0, 8.0, 10, False)],
)
def test_bias_step_on_the_skew_gyro_crosses_at_the_predicted_frame(tmp_path, step_counts, threshold, window, exact):
    onset_s = 10.0
    step_deg_per_hr = step_counts * GYRO_COUNT_ARCSEC / NAV_FRAME_S   # 1 arcsec/s = 1 deg/hr
    spec = SynthSpec(duration_s=20.0, arw_deg_per_sqrt_hr=0.0, step_gyro=4, step_deg_per_hr=step_deg_per_hr, step_onset_s=onset_s)
    folder = make_flight(tmp_path / "f", spec)
    par = _parity_of(folder, window, threshold)
    onset_frame = round((onset_s + 100.0) / NAV_FRAME_S)     # fixture navigation starts 100 s earlier
    k0 = math.floor(threshold / step_counts) + 1              # frames of step whose sum first exceeds it
    assert k0 <= window
    predicted = onset_frame + k0
    hit = mygraf.first_crossing(par["gpar_sum_counts"].to_numpy(), threshold)
    crossed = int(par["frame"].iloc[hit])
    # quantization moves the sum by less than QUANT_BOUND counts: the band of frames
    lo = onset_frame + math.floor((threshold - QUANT_BOUND) / step_counts) + 1
    hi = onset_frame + math.floor((threshold + QUANT_BOUND) / step_counts) + 1
    assert lo <= crossed <= hi
    if exact:
        assert lo == hi == predicted and crossed == predicted
    # the mean residual after onset shifts by the step (sensor 4 enters with coefficient 1)
    after = par["gpar_counts"][par["frame"] > onset_frame + 1]
    assert after.mean() == pytest.approx(step_counts, abs=0.05)


def _parity_of(folder, window=10, threshold=8.0):
    """The stage's computation without its plots (mygraf.main is run by other tests)."""
    from pipeline.flightdir import load_flight

    f = load_flight(folder)
    return mygraf.compute_parity(mygraf.sensor_increments(f.fast), f.calibration, window, threshold, f.fast)


def test_lost_record_leaves_a_gap_not_a_spike(tmp_path):
    folder = make_flight(tmp_path / "g", SynthSpec(duration_s=10.0))
    from tetradcore.io import provenance, read_parquet, write_parquet
    from tetradcore.io import read_units as ru

    fast = read_parquet(folder / "fast.parquet")
    fast = fast[(fast["t_s"] < 104.0) | (fast["t_s"] > 105.0)]        # one slow block lost
    write_parquet(folder / "fast.parquet", fast, ru(folder / "fast.parquet"), provenance("fltst", []))
    par = _parity_of(folder)
    after = np.flatnonzero(par["t_s"] > 105.0)[0]
    assert np.isnan(par["gpar_counts"].iloc[after])
    assert np.isnan(par["gpar_sum_counts"].iloc[after : after + 10]).all()
    assert np.isfinite(par["gpar_sum_counts"].iloc[after + 10])
    assert np.nanmax(np.abs(par["gpar_counts"])) < QUANT_BOUND
    assert (~mygraf.sensor_increments(read_parquet(folder / "fast.parquet")).valid[1:]).sum() == 1


def test_plots_have_their_panels_labels_and_units(flight):
    from pipeline.flightdir import load_flight

    f = load_flight(flight, want=("state",))
    inc = mygraf.sensor_increments(f.fast)
    for kind, unit in (("gyro", "deg/s"), ("accel", "ft/s²")):
        fig = mygraf.plot_sensors(inc, f.calibration, kind, f)
        axes = [ax for ax in fig.axes if ax.get_ylabel().endswith("counts/frame")]
        assert len(axes) == 4
        for i, ax in enumerate(axes):
            assert ax.get_ylabel().startswith(("gyro" if kind == "gyro" else "accelerometer") + f" {i + 1} (")
            assert [c.get_ylabel() for c in ax.child_axes] == [unit]
            # this short segment has fewer than 3 frames a pixel: a plain line of every frame
            # (longer ones are min/max bands, test_plot_envelope_band_holds_every_spike...)
            assert len(inc.t_s) < plotting.ENVELOPE_MIN_SAMPLES_PER_BIN * ax.get_window_extent().width
            assert len(ax.lines) == 1 and len(ax.lines[0].get_xdata()) == len(inc.t_s)
            np.testing.assert_allclose(ax.lines[0].get_xdata(), inc.t_s / 60.0)
        assert axes[-1].get_xlabel() == "navigation time, min"
        assert axes[0].get_title().startswith(f"{f.header['flight']} run {f.header['run']}, {f.header['date']}: ")
    par = mygraf.compute_parity(inc, f.calibration, 10, 8.0, f.fast)
    fig = mygraf.plot_parity(par, 8.0, 10, f.state, f)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == [
        "gyro parity\nresidual, counts",
        "gyro parity\nsum, counts",
        "accelerometer parity\nresidual, counts",
        "accelerometer parity\nsum, counts",
        "slow-block parity\nsum extrema, counts",
    ]
    sum_ax = fig.axes[1]
    assert sorted(line.get_ydata()[0] for line in sum_ax.lines[1:]) == [-8.0, 8.0]   # threshold lines
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["computed", "recorded GPAR"]
    assert [t.get_text() for t in fig.axes[4].get_legend().get_texts()][:4] == ["GPMAX", "GPMIN", "APMAX", "APMIN"]
    for name in ("mygraf-gyro.png", "mygraf-accel.png", "mygraf-parity.png"):
        assert (flight / "plots" / name).stat().st_size > 10_000


def test_errors_are_one_line(tmp_path, flight):
    with pytest.raises(TetradError, match=r"no such flight folder"):
        mygraf_cmd.main([str(tmp_path / "nowhere")])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(TetradError, match=r"empty/fast.parquet: no such file"):
        mygraf_cmd.main([str(empty)])
    with pytest.raises(TetradError, match=r"--window must be at least 1 frame"):
        mygraf_cmd.main([str(flight), "--window", "0"])
    with pytest.raises(TetradError, match=r"no fast data between 500.0 s and 600.0 s \(the data span 100.025 s to 130.000 s\)"):
        mygraf_cmd.main([str(flight), "--start", "500", "--end", "600"])


def test_parity_equals_cpu1_for_the_same_frames(tmp_path):
    """CPU1 on 160-Hz counts; FAST built from its counts at the frame ends (what FLTST
    writes for D = 1); MYGRAF's residuals and 10-frame sums equal CPU1's. CPU1 sums
    four compensated sub-samples where MYGRAF compensates the frame sum, so they agree
    to rounding (1e-12 count; 2e-15 seen), not bit for bit."""
    import json

    from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1
    from pipeline.flightdir import calibration_to_header
    from tetradcore.io import provenance, write_parquet
    from tetradcore.units import ACCEL_COUNT_MPS, G0_MPS2, GYRO_COUNT_RAD, SAMPLE_HZ

    rng = np.random.default_rng(4)
    n = int(20 * SAMPLE_HZ)
    t = np.arange(n + 1) / SAMPLE_HZ
    w = 2 * math.pi * 10.5
    axes = NOMINAL_AXES + rng.normal(0, 2e-4, (4, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    theta = np.outer(t, [1e-5, -2e-5, 5e-5]) + 0.002 / w * (1 - np.cos(w * t))[:, None] * [1.0, 0.7, -0.4]
    vel = np.outer(t, [0.0, 0.0, -G0_MPS2]) + 0.3 / w * (1 - np.cos(w * t))[:, None] * [0.5, -1.0, 0.8]
    counts = np.column_stack([np.floor(theta @ axes.T / GYRO_COUNT_RAD + 0.3), np.floor(vel @ axes.T / ACCEL_COUNT_MPS + 0.6)])
    counts[:, 3] += np.floor(0.2 * np.arange(n + 1) / 4)      # a skew-gyro bias of 0.05 count/sample
    cal = Calibration(gbias_deg_per_hr=[0.02, -0.01, 0.03, 0.5], gsf=[1e-5, -2e-5, 0, 3e-5], gaxes=axes,
                      abias_ftps2=[0.001, -0.002, 0.0, 0.003], asf=[2e-5, 0, -1e-5, 0], aaxes=axes)
    init = InitialConditions(lat_rad=0.6528, lon_rad=-2.1302, alt_m=5.0, heading_rad=0.3)
    out = run_cpu1(counts.astype(np.int64), t - t[0], cal, init, Cpu1Config(align_s=0.0, baro=False))
    nav = (out.mode & 1) == 1
    idx = out.sample_index[nav]
    folder = tmp_path / "cpu1"
    cols = {"t_s": out.t_s[nav], "block": (np.floor(out.t_s[nav]) + 1).astype(np.int64)}
    for i in range(4):
        cols[f"gsum{i + 1}_counts"] = counts[idx, i].astype(np.int64)
    for i in range(4):
        cols[f"asum{i + 1}_counts"] = counts[idx, 4 + i].astype(np.int64)
    write_parquet(folder / "fast.parquet", cols, {k: ("s" if k == "t_s" else "count") for k in cols}, provenance("test", []))
    (folder / "header.json").write_text(json.dumps({"flight": "CPU1", "aircraft": "LAB", "run": 1, "calibration": calibration_to_header(cal)}))
    assert mygraf_cmd.main([str(folder)]) == 0
    par = pd.read_parquet(folder / "parity.parquet")
    np.testing.assert_allclose(par["gpar_counts"][1:], out.gpar_counts[nav][1:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(par["apar_counts"][1:], out.apar_counts[nav][1:], rtol=0, atol=1e-12)
    full = np.isfinite(par["gpar_sum_counts"].to_numpy())
    assert full.sum() == len(par) - 10
    np.testing.assert_allclose(par["gpar_sum_counts"][full], out.gpar10_counts[nav][full], rtol=0, atol=1e-12)
    np.testing.assert_allclose(par["apar_sum_counts"][full], out.apar10_counts[nav][full], rtol=0, atol=1e-12)
    # the skew-gyro bias beyond the compensated 0.5 deg/hr shows as a mean residual
    assert np.nanmean(par["gpar_counts"]) == pytest.approx(0.2 - cal.gbias_deg_per_hr[3] * 0.025 / GYRO_COUNT_ARCSEC, abs=0.02)


# --------------------------------------------------------------------------- full chain


def test_simulated_tape_parity_equals_recorded_gpar_to_its_resolution(simulated_flight):
    """tetrad simulate + fltst (no tape faults): the recorded GPAR/APAR are CPU1's
    residuals rounded to 1/16 count, so MYGRAF's differ from them by half an LSB at most;
    APAR also holds CPU1's size-effect compensation of the accelerometers (lever arms,
    not on tape), a few hundredths of a count in this flight: one more LSB allowed."""
    folder = simulated_flight("heli")
    assert mygraf_cmd.main([str(folder)]) == 0
    par = pd.read_parquet(folder / "parity.parquet")
    for key in ("gpar", "apar"):
        calc, rec = par[f"{key}_counts"].to_numpy(), par[f"{key}_rec_counts"].to_numpy()
        ok = np.isfinite(calc) & np.isfinite(rec)
        assert ok.sum() == len(par) - 1
        tol = 1 / 32 if key == "gpar" else 1 / 32 + 1 / 16
        assert np.max(np.abs(calc[ok] - rec[ok])) <= tol + 1e-9, key


def test_simulated_skew_gyro_bias_step_crosses_at_the_predicted_frame(simulated_flight):
    from tests.support.synthflight import HELI_STEP_DEG_PER_HR, HELI_STEP_ONSET_S

    folder = simulated_flight("heli")
    step_counts = HELI_STEP_DEG_PER_HR * NAV_FRAME_S / GYRO_COUNT_ARCSEC      # 10 counts/frame
    threshold, window = 95.0, 20
    par = _parity_of(folder, window, threshold)
    onset_frame = round(HELI_STEP_ONSET_S / NAV_FRAME_S)
    predicted = onset_frame + math.floor(threshold / step_counts) + 1
    margin = QUANT_BOUND + 0.5              # quantization, and the simulated noise and errors
    assert math.floor((threshold - margin) / step_counts) == math.floor((threshold + margin) / step_counts)
    hit = mygraf.first_crossing(par["gpar_sum_counts"].to_numpy(), threshold)
    assert int(par["frame"].iloc[hit]) == predicted
    before = par[(par["frame"] < onset_frame) & np.isfinite(par["gpar_sum_counts"])]
    assert np.abs(before["gpar_sum_counts"]).max() < margin


def test_decimated_fast_data_residual_spans_d_frames(tmp_path, capsys):
    from tetradcore.io import provenance, read_parquet, write_parquet
    from tetradcore.io import read_units as ru

    folder = make_flight(tmp_path / "d4", SynthSpec(duration_s=20.0))
    full = _parity_of(folder)
    fast = read_parquet(folder / "fast.parquet")
    write_parquet(folder / "fast.parquet", fast.iloc[3::4], ru(folder / "fast.parquet"), provenance("fltst", []))
    assert mygraf_cmd.main([str(folder)]) == 0
    assert "fast data every 4 frames: the parity window is 8 frames (2 rows), not 10" in capsys.readouterr().out
    par = pd.read_parquet(folder / "parity.parquet")
    # linear: the residual of a 4-frame increment is the sum of the four frame residuals
    per4 = full["gpar_counts"].to_numpy()[4:].reshape(-1, 4).sum(axis=1)
    np.testing.assert_allclose(par["gpar_counts"].to_numpy()[1:], per4, atol=1e-9)
    assert read_provenance(folder / "parity.parquet")["parameters"]["window_frames_summed"] == 8


def test_plot_envelope_keeps_extremes_and_gaps():
    t = np.arange(100_000) * NAV_FRAME_S
    y = np.sin(t)
    y[54_321] = 50.0
    y[70_000:71_000] = np.nan
    te, ye = plotting.envelope(t, y, max_points=2000)
    assert len(te) <= 2100 and np.nanmax(ye) == 50.0 and np.nanmin(ye) == pytest.approx(-1.0, abs=1e-6)
    assert np.isnan(ye).any() and np.all(np.diff(te) >= 0)
    short = plotting.envelope(t[:10], y[:10])
    assert np.array_equal(short[1], y[:10])


def _bins_brute_force(t, y, n_bins, t0, t1):
    """The reference of pipeline.plotting.minmax_bins: one bin at a time."""
    w = (t1 - t0) / n_bins
    out = np.full((4, n_bins), np.nan)
    for k in range(n_bins):
        a, b = t0 + k * w, t0 + (k + 1) * w
        inside = (t >= a) & ((t < b) if k < n_bins - 1 else (t <= t1))
        v = y[inside & np.isfinite(y)]
        out[3, k] = v.size
        if v.size:
            out[0, k], out[1, k], out[2, k] = v.min(), v.max(), v.mean()
    return out


@pytest.mark.parametrize("seed, n, n_bins, shuffle", [(1, 5000, 97, False), (2, 3000, 500, True), (3, 40, 200, False)])
def test_minmax_bins_equals_brute_force(seed, n, n_bins, shuffle):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 100.0, n))
    y = rng.standard_normal(n)
    y[rng.integers(0, n, n // 20)] = np.nan                 # lost samples
    y[(t > 40.0) & (t < 47.0)] = np.nan                      # a gap several bins wide
    if shuffle:
        order = rng.permutation(n)
        t, y = t[order], y[order]
    got = plotting.minmax_bins(t, y, n_bins, (0.0, 100.0))
    ref = _bins_brute_force(t, y, n_bins, 0.0, 100.0)
    np.testing.assert_allclose(got.lo, ref[0])
    np.testing.assert_allclose(got.hi, ref[1])
    np.testing.assert_allclose(got.mean, ref[2])
    np.testing.assert_array_equal(got.count, ref[3])
    np.testing.assert_allclose(got.t, (np.arange(n_bins) + 0.5) * 100.0 / n_bins)
    assert np.isnan(got.lo[int(41 / 100 * n_bins) + 1 : int(46 / 100 * n_bins)]).all()


def test_plot_envelope_band_holds_every_spike_and_short_series_stay_lines():
    import matplotlib.figure

    t = np.arange(48_000) * NAV_FRAME_S / 60.0
    y = np.sin(2 * np.pi * 10.5 * t * 60.0)
    y[31_337] = 9.0
    ax = matplotlib.figure.Figure(figsize=(8, 3)).subplots()
    got = plotting.plot_envelope(ax, t, y, label="gyro 2")
    assert got["mode"] == "envelope" and got["n_bins"] == int(ax.get_window_extent().width)
    assert np.nanmax(got["bins"].hi) == 9.0 and np.nanmin(got["bins"].lo) == pytest.approx(-1.0, abs=1e-3)
    assert [h.get_label() for h in ax.get_legend_handles_labels()[0]] == [f"gyro 2 ({plotting.ENVELOPE_LEGEND})"]
    ax2 = matplotlib.figure.Figure(figsize=(8, 3)).subplots()
    assert plotting.plot_envelope(ax2, t[:500], y[:500], label="short")["mode"] == "line"
    assert len(ax2.lines[0].get_xdata()) == 500


def test_flightdir_errors_name_file_and_field(tmp_path, flight):
    import json
    import shutil

    from pipeline.flightdir import load_flight
    from tetradcore.io import provenance, read_parquet, write_parquet
    from tetradcore.io import read_units as ru

    f = tmp_path / "f"
    shutil.copytree(flight, f)
    fast = read_parquet(f / "fast.parquet")
    write_parquet(f / "fast.parquet", fast.drop(columns=["gsum1_counts", "gsum2_counts"]), ru(f / "fast.parquet"), provenance("fltst", []))
    with pytest.raises(TetradError, match=r"f/fast.parquet: missing column 'gsum1_counts' \(and 1 more\)$"):
        mygraf_cmd.main([str(f)])
    header = json.loads((f / "header.json").read_text())
    del header["calibration"]["gaxes"]
    (f / "header.json").write_text(json.dumps(header))
    with pytest.raises(TetradError, match=r"f/header.json: calibration field 'gaxes' is missing$"):
        load_flight(f)
    (f / "header.json").write_text("{not json")
    with pytest.raises(TetradError, match=r"f/header.json: not valid JSON \(line 1, column 2"):
        load_flight(f)
    (f / "header.json").write_text(json.dumps({"run": 1, "header": None}))
    with pytest.raises(TetradError, match=r"f/header.json: no 'calibration' object in the header$"):
        load_flight(f)
