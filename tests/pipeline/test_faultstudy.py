"""FAULTSTUDY: the off-line parity-residual failure-detection study.

Closed forms on noise-free counts (detection frame, onset estimate, five- and
six-sensor isolation, the threshold trade), the statistics on a stationary recording
(monotone in level, the √3 between orthogonal and skew, onset estimates within a
frame), the outputs and the one-line errors."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from pipeline import cli
from pipeline.commands import faultstudy as command
from pipeline.faultstudy import StudyOptions, load_segments, run, study
from pipeline.faultstudy.cases import (
    GYRO_LEVELS_DEG_PER_HR,
    draw_cases,
    environment_rng,
    failure_counts,
    level_counts_per_s,
)
from pipeline.faultstudy.detection import (
    case_residuals,
    detect_cases,
    first_detection,
    first_detection_reference,
    onset_estimate,
    onset_estimate_reference,
)
from pipeline.faultstudy.isolation import (
    FIVE_AXES,
    SIX_AXES,
    glr_isolate,
    isolation_cases,
    parity_weights,
    synthesize_counts,
)
from pipeline.faultstudy.report import level_at_half
from pipeline.faultstudy.segments import environment_name
from tests.support.synthflight import SynthSpec, make_flight, write_fast_from_counts
from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.parity import count_parity_weights, frame_parity_counts, parity_matrix, parity_vectors_counts
from tetradcore.units import GYRO_COUNT_RAD, NAV_FRAME_S, SQRT3

AXIS_WEIGHT = {"x": 1 / SQRT3, "y": 1 / SQRT3, "z": 1 / SQRT3, "skew": 1.0}
AXIS_COLUMN = {"x": 0, "y": 1, "z": 2, "skew": 3}


def _noise_free_folder(path, frames=1200, aircraft="LAB"):
    """fast.parquet of a perfect assembly at rest in inertial space: every count zero."""
    path.mkdir(parents=True, exist_ok=True)
    t = 100.0 + np.arange(1, frames + 1) * NAV_FRAME_S
    return write_fast_from_counts(path, t, np.zeros((frames, 8), np.int64), Calibration(), aircraft=aircraft)


@pytest.fixture(scope="module")
def stationary(tmp_path_factory):
    """A 60-s stationary recording: Earth-rate-sized rates, no vibration, angle random
    walk and the quantisation of the real counters."""
    folder = tmp_path_factory.mktemp("fs") / "lab-static"
    return make_flight(folder, SynthSpec(duration_s=60.0, aircraft="LAB", vib_rate_amp_rad_s=0.0, vib_acc_amp_mps2=0.0, seed=1))


def _closed_form_frame(level, phase, weight, threshold, frames):
    """First k with floor(phase + k·f)·|w| > threshold (f counts per frame), 0 if none
    (the accumulator's and the comparison's 1e-9-count tolerances included)."""
    f = level_counts_per_s([level], "gyro", Calibration())[0] * NAV_FRAME_S
    for k in range(1, frames + 1):
        if math.floor(phase + k * f + 1e-9) * weight > threshold + 1e-9:
            return k
    return 0


# --------------------------------------------------------------------------- parity


def test_parity_weight_of_each_axis_derived_and_measured():
    """1 for the skew gyro, 1/√3 for an orthogonal one (parity_residual's v_4 = 1
    normalisation); measured as the change of the residual for one added count."""
    cal = Calibration()
    w = count_parity_weights(cal)
    for axis, col in AXIS_COLUMN.items():
        g = np.zeros((1, 4))
        g[0, col] = 1.0
        gp, _ = frame_parity_counts(g, np.zeros((1, 4)), np.array([NAV_FRAME_S]), cal)
        assert abs(gp[0]) == pytest.approx(AXIS_WEIGHT[axis], rel=1e-12)
        assert gp[0] == pytest.approx(w[col], rel=1e-12)


# --------------------------------------------------------------------------- cases


def test_failure_counts_carry_the_remainder():
    """10 deg/hr: one count every six or seven frames; the total after k frames is
    floor(phase + k·f)."""
    f_cps = level_counts_per_s([10.0], "gyro", Calibration())
    assert f_cps[0] * NAV_FRAME_S == pytest.approx(10.0 / 62.8, rel=1e-3)
    dt = np.full((3, 400), NAV_FRAME_S)
    phases = np.array([0.0, 0.5, 0.99])
    c = failure_counts(f_cps, dt, phases)[0]
    assert set(np.unique(c)) <= {0.0, 1.0}
    k = np.arange(1, 401)
    np.testing.assert_array_equal(np.cumsum(c, axis=1), np.floor(phases[:, None] + k * f_cps[0] * NAV_FRAME_S + 1e-9))
    gaps = np.diff(np.flatnonzero(c[0]))
    assert set(gaps) <= {6, 7}


def test_cases_are_spread_over_the_segment_and_seeded():
    d1 = draw_cases(10_000, 80, 200, environment_rng(1, "stationary"))
    d2 = draw_cases(10_000, 80, 200, environment_rng(1, "stationary"))
    np.testing.assert_array_equal(d1.onsets, d2.onsets)
    assert np.all(np.diff(d1.onsets) > 0) and d1.onsets[0] >= 0 and d1.onsets[-1] <= 10_000 - 200
    assert np.histogram(d1.onsets, bins=8, range=(0, 9800))[0].min() >= 9       # one per stratum of 122 frames
    assert not np.array_equal(d1.onsets, draw_cases(10_000, 80, 200, environment_rng(1, "flight")).onsets)
    assert np.all((d1.phases >= 0) & (d1.phases < 1))


def test_levels_of_the_study():
    assert GYRO_LEVELS_DEG_PER_HR[:40] == tuple(float(v) for v in range(10, 401, 10))
    assert GYRO_LEVELS_DEG_PER_HR[40:] == (420.0, 430.0, 450.0, 500.0, 600.0, 700.0, 770.0, 850.0, 1000.0)


# --------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("threshold", [5.0, 8.0, 3.3])
def test_noise_free_detection_frame_is_the_closed_form_for_every_level(tmp_path, threshold):
    """On zero counts the residual is the failure's counts times the parity weight: the
    case is detected in the first frame whose accumulated counts × weight exceed the
    threshold, the accumulator's phase at onset included; for all 49 levels, 80 cases."""
    seg = load_segments([_noise_free_folder(tmp_path / "quiet")], StudyOptions())[0]
    draw = draw_cases(seg.n_frames, 80, 200, environment_rng(1, seg.environment))
    rates = level_counts_per_s(GYRO_LEVELS_DEG_PER_HR, "gyro", seg.cal)
    for axis, col in AXIS_COLUMN.items():
        res = case_residuals(seg, sensor="gyro", column=col, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates, frames=200)
        det = first_detection(res, threshold)
        expect = np.array([[_closed_form_frame(lv, ph, AXIS_WEIGHT[axis], threshold, 200) for ph in draw.phases] for lv in GYRO_LEVELS_DEG_PER_HR])
        np.testing.assert_array_equal(det, expect)


def test_noise_free_onset_estimate_is_exact(tmp_path):
    """The estimate is the first frame carrying a failure count: the onset itself once
    the failure adds a count per frame (≥ 62.8 deg/hr), and the frame of the first count
    below that (nothing before it can show the failure)."""
    seg = load_segments([_noise_free_folder(tmp_path / "quiet")], StudyOptions())[0]
    draw = draw_cases(seg.n_frames, 80, 200, environment_rng(1, seg.environment))
    rates = level_counts_per_s(GYRO_LEVELS_DEG_PER_HR, "gyro", seg.cal)
    for col in (0, 3):
        res = case_residuals(seg, sensor="gyro", column=col, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates, frames=200)
        det = first_detection(res, 5.0)
        est = onset_estimate(res, det, 5.0, 0.1)
        fail = failure_counts(rates, np.full((80, 200), NAV_FRAME_S), draw.phases)
        first_count = np.argmax(fail > 0, axis=-1)
        assert (det > 0).all()
        np.testing.assert_array_equal(est, first_count)
        big = rates * NAV_FRAME_S >= 1.0
        assert (est[big] == 0).all()


def test_vectorised_kernels_match_the_plain_loops():
    rng = np.random.default_rng(5)
    res = rng.normal(0.3, 1.0, (300, 60)).round(3)
    det = first_detection(res, 5.0)
    est = onset_estimate(res, det, 5.0, 0.1)
    for i in range(len(res)):
        assert det[i] == first_detection_reference(res[i], 5.0)
        ref = onset_estimate_reference(res[i], int(det[i]), 5.0, 0.1)
        assert (np.isnan(ref) and np.isnan(est[i])) or ref == est[i]


@pytest.mark.parametrize("axes", [FIVE_AXES, SIX_AXES], ids=["five", "six"])
def test_noise_free_isolation_is_always_correct(axes):
    """Zero counts: the true sensor's statistic after N counts is N·|V_k|, detected in the
    first frame it exceeds the threshold, and isolated correctly at every level."""
    n = len(axes)
    w = parity_weights(axes)
    np.testing.assert_allclose(w, math.sqrt(1 - 3 / n), rtol=1e-12)         # symmetric assemblies: h_kk = 3/n
    counts = np.zeros((2000, n))
    dt = np.full(2000, NAV_FRAME_S)
    draw = draw_cases(2000, 60, 200, environment_rng(2, "quiet"))
    rates = level_counts_per_s(GYRO_LEVELS_DEG_PER_HR, "gyro", Calibration())
    out, failed = isolation_cases(counts, dt, axes, GYRO_COUNT_RAD, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates, frames=200, threshold_counts=5.0)
    assert set(failed) == set(range(n))
    expect = np.array([[_closed_form_frame(lv, ph, w[0], 5.0, 200) for ph in draw.phases] for lv in GYRO_LEVELS_DEG_PER_HR])
    np.testing.assert_array_equal(out.detected, expect)
    hit = out.detected > 0
    assert hit.all()
    assert (out.isolated[hit] == np.broadcast_to(failed, hit.shape)[hit]).all()


def test_synthesised_counts_follow_the_motion_and_have_no_parity_beyond_quantisation(stationary):
    seg = load_segments([stationary], StudyOptions())[0]
    counts = synthesize_counts(seg.gyro_counts, seg.dt_s, seg.cal, SIX_AXES, np.random.default_rng(0))
    assert np.all(counts == np.round(counts))
    # the running parity of quantised counts stays within the counters' phases
    running = np.cumsum(counts @ parity_matrix(SIX_AXES).T, axis=0)
    assert np.abs(running).max() < np.abs(parity_matrix(SIX_AXES)).sum(axis=1).max() + 1e-6


def test_trade_matches_the_closed_form_on_noise_free_counts(tmp_path):
    folder = _noise_free_folder(tmp_path / "quiet", frames=24_000)
    res = run([folder], tmp_path / "out", cases=4, levels=(400.0,), isolation=False, plots=False)
    tr = res.tables.trade
    assert set(tr["threshold_counts"]) == {5.0, 8.0, 16.0}
    within = tr[tr["closed_form_s"] < 500]
    assert len(within) > 10
    assert within["measured_s"].notna().all()
    # phase 0: floor(r t)·|w| > d is reached within a frame and one count of the closed form
    rate = level_counts_per_s(within["level"].to_numpy(), "gyro", Calibration())
    slack = NAV_FRAME_S + 1.0 / rate
    assert np.all(within["measured_s"] >= within["closed_form_s"] - 1e-9)
    assert np.all(within["measured_s"] <= within["closed_form_s"] + slack)
    assert tr["false_alarm_s"].isna().all()
    # the report's point: 8 counts, 0.01 deg/hr, skew gyro: d / (r·1) = 1256 s, about 20 min
    pt = tr[(tr["level"] == 0.01) & (tr["threshold_counts"] == 8.0) & (tr["axis"] == "skew")]
    assert pt["closed_form_s"].iloc[0] == pytest.approx(8.0 / (0.01 / 62.8 * 40), rel=2e-3)


# --------------------------------------------------------------------------- statistics


@pytest.fixture(scope="module")
def stationary_study(stationary):
    opts = StudyOptions(isolation=False, trade=False)
    segs = load_segments([stationary], opts)
    return segs[0], study(segs, opts)


def test_detection_monotone_in_level_on_stationary_data(stationary_study):
    seg, tables = stationary_study
    det = tables.detection
    for axis in ("x", "y", "z", "orthogonal", "skew"):
        d = det[(det["axis"] == axis) & (det["level_deg_per_hr"] > 0)].sort_values("level_deg_per_hr")
        cum = d[[f"frame{k}" for k in range(1, 11)]].to_numpy().cumsum(axis=1)
        cases = d["cases"].to_numpy()[0]
        # within k frames: non-decreasing in level up to a few cases of sampling noise
        assert (np.diff(cum, axis=0) >= -0.05 * cases).all(), axis
        assert (d["never"].to_numpy() == 0).all()
        assert cum[-1, 0] == cases and cum[0, 0] == 0


def test_orthogonal_to_skew_level_ratio_is_root3(stationary_study):
    """The level detected in the first frame half the time: √3 higher for an orthogonal
    gyro than for the skew one (within 10 %; the integer counts bias it low, see
    docs/faultstudy.md)."""
    seg, tables = stationary_study
    lo = level_at_half(tables.detection, seg.environment, "orthogonal")
    ls = level_at_half(tables.detection, seg.environment, "skew")
    assert lo / ls == pytest.approx(SQRT3, rel=0.10)


def test_onset_estimate_within_one_frame_on_stationary_data(stationary_study):
    seg, tables = stationary_study
    on = tables.onset
    for axis in ("orthogonal", "skew"):
        half = level_at_half(tables.detection, seg.environment, axis)
        sel = on[(on["axis"] == axis) & (on["level"] > half)]
        assert len(sel) and (sel["max_late_frames"] <= 1).all() and (sel["detected"] > 0).all()


def test_false_detections_are_reported(stationary_study):
    seg, tables = stationary_study
    det = tables.detection
    none = det[det["level_deg_per_hr"] == 0]
    assert set(none["axis"]) == {"x", "y", "z", "orthogonal", "skew"}
    total = none[[f"frame{k}" for k in range(1, 11)] + ["later", "never"]].sum(axis=1)
    np.testing.assert_array_equal(total, none["cases"])
    nz = tables.noise.iloc[0]
    assert nz["window_max_abs_counts"] < 5.0 and (none["never"] == none["cases"]).all()    # a quiet table: none
    assert nz["remainder_max_abs_counts"] < nz["quantisation_bound_counts"] + 1.0


# --------------------------------------------------------------------------- outputs


def test_command_writes_the_csv_text_and_figures(stationary, tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main(["faultstudy", str(stationary), "-o", str(out), "--cases", "20", "--frames", "4", "--seed", "3"])
    assert rc == 0
    csv = pd.read_csv(out / "faultstudy.csv")
    assert list(csv.columns) == ["environment", "sensor", "axis", "level_deg_per_hr", "cases", "frame1", "frame2", "frame3", "frame4", "later", "never"]
    assert set(csv["environment"]) == {"stationary"} and set(csv["sensor"]) == {"gyro"}
    assert len(csv) == 5 * 50
    pooled = csv[csv["axis"] == "orthogonal"].set_index("level_deg_per_hr")
    parts = csv[csv["axis"].isin(["x", "y", "z"])].groupby("level_deg_per_hr")[["frame1", "frame2", "later", "never", "cases"]].sum()
    pd.testing.assert_frame_equal(pooled[["frame1", "frame2", "later", "never", "cases"]], parts, check_names=False)
    txt = (out / "faultstudy.txt").read_text()
    assert "Table 15" in txt and "Table 16" in txt and "False detections" in txt and "never isolate" in txt
    assert "62.8 deg/hr" in txt
    for name in ("stationary", "onset", "trade", "isolation"):
        assert (out / "plots" / f"faultstudy-{name}.png").stat().st_size > 10_000
    for name in ("onset", "trade", "isolation", "noise"):
        assert (out / f"faultstudy-{name}.csv").exists()
    prov = json.loads((out / "faultstudy.json").read_text())
    assert prov["stage"] == "faultstudy" and prov["parameters"]["cases"] == 20 and prov["parameters"]["seed"] == 3
    iso = pd.read_csv(out / "faultstudy-isolation.csv")
    assert set(iso["sensors"]) == {5, 6}
    assert (iso["correct"] + iso["false_isolation"] == iso["detected"]).all()
    assert "µs per case" in capsys.readouterr().out


def test_accelerometer_study(stationary, tmp_path):
    res = run([stationary], tmp_path / "out", sensor="accel", cases=10, levels=(20_000.0, 100_000.0, 200_000.0), trade=False, plots=False)
    csv = pd.read_csv(res.paths["csv"])
    assert "level_ug" in csv.columns and set(csv["sensor"]) == {"accel"}
    skew = csv[(csv["axis"] == "skew")].set_index("level_ug")
    assert skew.loc[200_000.0, "frame1"] == 10                 # 16 counts per frame: the first frame
    assert res.tables.isolation.empty                          # the isolation study is the gyros'


def test_environment_names(tmp_path):
    for name, header, expect in (("a", {"aircraft": "UH-1H"}, "flight"), ("b", {"aircraft": "LAB", "flight": "LAB-SINE01"}, "sine-0.1hz"),
                                 ("c", {"aircraft": "LAB", "flight": "LAB-SINE2"}, "sine-2hz"), ("lab-static", {"aircraft": "LAB"}, "stationary"),
                                 ("run7", {"aircraft": "LAB", "flight": "X"}, "run7")):
        (tmp_path / name).mkdir()
        assert environment_name(tmp_path / name, header) == expect
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "plan.toml").write_text('name = "lab-sine-2hz"\n')
    assert environment_name(tmp_path / "p", {"aircraft": "LAB", "flight": "T"}) == "sine-2hz"


# --------------------------------------------------------------------------- errors


def _one_line_exit2(capsys, argv):
    assert cli.main(["faultstudy", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tetrad faultstudy: ") and "Traceback" not in err[0]
    return err[0]


def test_bad_input_is_one_line_exit_2(stationary, tmp_path, capsys):
    out = str(tmp_path / "out")
    (tmp_path / "empty").mkdir()
    assert "fast.parquet" in _one_line_exit2(capsys, [str(tmp_path / "empty"), "-o", out])
    nogyro = tmp_path / "nogyro"
    make_flight(nogyro, SynthSpec(duration_s=20.0))
    fast = pd.read_parquet(nogyro / "fast.parquet").drop(columns=["gsum3_counts"])
    fast.to_parquet(nogyro / "fast.parquet")
    assert "gsum3_counts" in _one_line_exit2(capsys, [str(nogyro), "-o", out])
    short = _noise_free_folder(tmp_path / "short", frames=250)
    assert "cases need" in _one_line_exit2(capsys, [str(short), "-o", out])
    assert "--threshold" in _one_line_exit2(capsys, [str(stationary), "-o", out, "--threshold", "0"])
    assert "--threshold" in _one_line_exit2(capsys, [str(stationary), "-o", out, "--threshold", "-3"])
    assert "--cases" in _one_line_exit2(capsys, [str(stationary), "-o", out, "--cases", "0"])
    assert "--frames" in _one_line_exit2(capsys, [str(stationary), "-o", out, "--frames", "0"])
    _one_line_exit2(capsys, [str(stationary), "-o", out, "--sensor", "baro"])
    assert not (tmp_path / "out" / "faultstudy.csv").exists()


def test_command_module_runs_alone():
    p = command.build_parser()
    args = p.parse_args(["a", "b", "-o", "x"])
    assert args.dirs == ["a", "b"] and args.threshold == 5.0 and args.cases == 80 and args.frames == 10 and args.sensor == "gyro"
    assert ("faultstudy", "pipeline.commands.faultstudy", "off-line parity failure-detection study on recorded raw sums") in cli.STAGES


def test_blockwise_detection_is_the_full_rerun(stationary):
    """detect_cases (blocks of frames, undetected cases carried on) gives exactly the
    detection frames and onset estimates of the full rerun of every frame."""
    seg = load_segments([stationary], StudyOptions())[0]
    draw = draw_cases(seg.n_frames, 40, 200, environment_rng(4, seg.environment))
    rates = level_counts_per_s((0.0, 10.0, 40.0, 90.0, 250.0, 600.0), "gyro", seg.cal)
    for col in (1, 3):
        res = case_residuals(seg, sensor="gyro", column=col, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates, frames=200)
        det = first_detection(res, 5.0)
        found = detect_cases(seg, sensor="gyro", column=col, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates, frames=200,
                             threshold_counts=5.0, fraction=0.1)
        np.testing.assert_array_equal(found.frames, det)
        np.testing.assert_array_equal(found.onset_late, onset_estimate(res, det, 5.0, 0.1))


def test_blockwise_isolation_is_the_full_rerun(stationary):
    seg = load_segments([stationary], StudyOptions())[0]
    counts = synthesize_counts(seg.gyro_counts, seg.dt_s, seg.cal, FIVE_AXES, np.random.default_rng(1))
    draw = draw_cases(seg.n_frames, 30, 200, environment_rng(5, seg.environment))
    rates = level_counts_per_s((0.0, 15.0, 60.0, 300.0), "gyro", seg.cal)
    out, failed = isolation_cases(counts, seg.dt_s, FIVE_AXES, GYRO_COUNT_RAD, onsets=draw.onsets, phases=draw.phases, rates_counts_per_s=rates,
                                  frames=200, threshold_counts=5.0)
    win = counts[draw.onsets[:, None] + np.arange(200)]
    fail = failure_counts(rates, np.full((30, 200), NAV_FRAME_S), draw.phases)
    for i in range(len(rates)):
        c = win.copy()
        c[np.arange(30), :, failed] += fail[i]
        full = glr_isolate(parity_vectors_counts(c, NAV_FRAME_S, FIVE_AXES, GYRO_COUNT_RAD), FIVE_AXES, 5.0)
        np.testing.assert_array_equal(out.detected[i], full.detected)
        np.testing.assert_array_equal(out.isolated[i], full.isolated)
