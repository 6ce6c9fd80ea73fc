"""CPU1 redundancy management: geometry, parity sensitivities, voting, simulated failures."""


import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1
from tests.support.navsynth import (
    MOFFETT_ALT_M,
    MOFFETT_LAT_RAD,
    MOFFETT_LON_RAD,
    counts_from_increments,
    stationary_rates,
)
from tetradcore.assembly.calibration import NOMINAL_AXES, Calibration
from tetradcore.assembly.redundancy import (
    SimFailure,
    VotingThresholds,
    parity_residual,
    parity_vector,
    solution_matrices,
    threshold_counts2,
    window_sums,
)
from tetradcore.units import GYRO_COUNT_RAD, SQRT3

INIT = InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M, heading_rad=0.0)


def _rotating_counts(seconds, rate_b=(0.02, -0.015, 0.03), quantize=True, seed=0):
    """Counts of a body turning at a constant rate (plus Earth rate) with gravity
    reaction; quantized running totals (floor) when asked."""
    h = 1 / 160
    n = int(seconds * 160)
    w_e, f_b = stationary_rates(MOFFETT_LAT_RAD, MOFFETT_ALT_M)
    rng = np.random.default_rng(seed)
    dth = np.tile((np.asarray(rate_b) + w_e) * h, (n, 1)) * (1 + 0.3 * rng.standard_normal((n, 1)))
    dv = np.tile(f_b * h, (n, 1))
    return np.arange(n + 1) * h, counts_from_increments(dth, dv, quantize=quantize)


def _run(t, c, failure=None, **cfg):
    cfg.setdefault("align_s", 0)
    cfg.setdefault("baro", False)
    return run_cpu1(c, t, Calibration(), INIT, Cpu1Config(**cfg), failure)


def test_parity_vector_and_solutions_nominal_and_skewed():
    v = parity_vector(NOMINAL_AXES)
    assert v == pytest.approx([-1 / SQRT3, -1 / SQRT3, -1 / SQRT3, 1.0], abs=1e-15)
    rng = np.random.default_rng(3)
    axes = Rotation.from_rotvec(rng.normal(size=(4, 3)) * 3e-4).apply(NOMINAL_AXES)
    v = parity_vector(axes)
    assert np.abs(v @ axes).max() < 1e-15 and v[3] == 1.0
    x = rng.normal(size=3)
    m = axes @ x
    for mat in solution_matrices(axes):
        assert mat @ m == pytest.approx(x, abs=1e-14)
    # with sensor k excluded its measurement does not matter
    bad = m.copy()
    bad[1] += 1.0
    assert solution_matrices(axes)[2] @ bad == pytest.approx(x, abs=1e-14)
    assert parity_residual(m, axes) == pytest.approx(0.0, abs=1e-15)


def test_window_sums_and_threshold():
    r = np.arange(25.0)
    w = window_sums(r, 10)
    assert w[5] == sum(range(6)) and w[20] == sum(range(11, 21))
    th = VotingThresholds(8.0, 0.3, 0.03)
    assert threshold_counts2(100.0, th) == pytest.approx(64 + 0.09 * 100 + 0.0009 * 1e4)


def test_quantized_parity_within_quantization_bound():
    t, c = _rotating_counts(120.0)
    out = _run(t, c)
    # per-frame residual of floored running counts: |r| < 1 + 3/√3 counts
    assert np.abs(out.gpar_counts).max() < 1 + SQRT3
    assert np.abs(out.gpar_counts).max() > 1.0       # quantization is really there
    assert np.abs(out.apar_counts).max() < 1 + SQRT3
    # the sum telescopes: the integrated residual stays bounded by the same bound
    assert np.abs(out.gpar_sum_counts).max() < 1 + SQRT3
    assert not out.gyro_fail_detected.any() and not out.accel_fail_detected.any()


@pytest.mark.parametrize("index", [1, 2, 3, 4])
def test_bias_step_shifts_mean_residual(index):
    b_counts = 0.5                                 # counts per 40-Hz frame
    t, c = _rotating_counts(60.0)
    rate = b_counts * GYRO_COUNT_RAD * 40.0
    big = VotingThresholds(1e9, 0.0, 0.0)
    out = _run(t, c, SimFailure("bias", "gyro", index, rate, 20.0), gyro_thresholds=big)
    before = out.gpar_counts[(out.t_s > 1) & (out.t_s <= 20)].mean()
    after = out.gpar_counts[out.t_s > 20.5].mean()
    expected = b_counts if index == 4 else -b_counts / SQRT3
    assert after - before == pytest.approx(expected, abs=0.01)
    # four sensors cannot identify: the shift is b·v_k, the same signature up to scale
    assert (out.mode[out.t_s > 20.5] >> 10 & 1).all() and not (out.mode[out.t_s < 19] >> 10 & 1).any()


def test_gyro2_failure_detected_and_switched_out():
    t, c = _rotating_counts(30.0)
    f = SimFailure.bias_deg_per_hr(2, 200.0, onset_s=10.0)
    out = _run(t, c, f)
    det = np.flatnonzero(out.gyro_fail_detected)
    assert det.size and 10.0 < out.t_s[det[0]] < 12.0
    assert (out.excluded_gyro[det] == 2).all() and (out.excluded_gyro[: det[0]] == 0).all()
    assert ((out.mode[det] >> 2) & 1).all() and ((out.mode[det] >> 4) & 7 == 2).all()
    assert not out.accel_fail_detected.any()
    # with gyro 2 out, attitude follows the direct solution of gyros 1, 3, 4
    ref = _run(t, c, exclude_gyro=2)
    late = out.t_s > 20
    assert np.abs(out.heading_rad[late] - ref.heading_rad[late]).max() < 2e-4


@pytest.mark.parametrize("kind,mag", [("open", 0.0), ("hardover", 500.0), ("scale", 0.01)])
def test_other_failure_kinds_detected(kind, mag):
    t, c = _rotating_counts(30.0, rate_b=(0.3, 0.2, -0.4))
    out = _run(t, c, SimFailure(kind, "gyro", 1, mag, 5.0))
    det = np.flatnonzero(out.gyro_fail_detected)
    assert det.size and out.t_s[det[0]] > 5.0 and out.excluded_gyro[-1] == 1


def test_accelerometer_failure_detected():
    t, c = _rotating_counts(30.0)
    out = _run(t, c, SimFailure.bias_ug(3, 5000.0, onset_s=5.0))
    det = np.flatnonzero(out.accel_fail_detected)
    assert det.size and out.t_s[det[0]] > 5.0
    assert out.excluded_accel[-1] == 3 and not out.gyro_fail_detected.any()
    assert ((out.mode[-1] >> 7) & 7) == 3 and (out.mode[-1] >> 11) & 1


def test_triad_mode_ignores_sensor4():
    t, c = _rotating_counts(20.0, quantize=False)
    c4 = c.copy()
    c4[:, 3] += np.arange(c.shape[0]) * 3.0          # gyro 4 drifts away
    a = _run(t, c, mode="triad")
    b = _run(t, c4, mode="triad")
    assert np.abs(a.heading_rad - b.heading_rad).max() == 0.0
    assert ((b.mode >> 1) & 1 == 0).all()


def test_sim_failure_validation():
    with pytest.raises(ValueError, match="kind 'stuck'"):
        SimFailure("stuck", "gyro", 1)
    with pytest.raises(ValueError, match="index 5"):
        SimFailure("bias", "gyro", 5)
    assert SimFailure("open", "accel", 2).column == 5
