"""tetradcore.assembly.parity: the frame parity in counts, the parity weights of the
four-sensor residual, and the n-sensor parity matrix (left null space)."""

import numpy as np
import pytest

from tetradcore.assembly.calibration import NOMINAL_AXES, Calibration
from tetradcore.assembly.parity import count_parity_weights, frame_parity_counts, parity_matrix, parity_vectors_counts
from tetradcore.assembly.redundancy import parity_vector
from tetradcore.units import DEG_PER_HR_RAD_PER_S, GYRO_COUNT_RAD, SQRT3


def _perturbed_cal(seed=0):
    rng = np.random.default_rng(seed)
    axes = NOMINAL_AXES + rng.normal(0, 5e-5, (4, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return Calibration(gbias_deg_per_hr=rng.normal(0, 0.05, 4), abias_ftps2=rng.normal(0, 1e-3, 4), gsf=rng.normal(0, 1e-4, 4),
                       asf=rng.normal(0, 1e-4, 4), gaxes=axes, aaxes=axes[::-1][[3, 2, 1, 0]])


def test_nominal_parity_weights_are_minus_one_over_root3_and_one():
    w = count_parity_weights(Calibration())
    np.testing.assert_allclose(w, [-1 / SQRT3, -1 / SQRT3, -1 / SQRT3, 1.0], atol=1e-15)
    np.testing.assert_allclose(count_parity_weights(Calibration(), "accel"), w)


@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_parity_weight_is_the_change_of_the_residual_per_count(sensor):
    """Derived from the compensation's linearity, checked on the navigator's code with a
    calibration that is not nominal (biases, scale factors, misaligned axes)."""
    cal = _perturbed_cal()
    rng = np.random.default_rng(1)
    g = rng.integers(-20, 20, (50, 4)).astype(float)
    a = rng.integers(-20, 20, (50, 4)).astype(float)
    dt = np.full(50, 0.025)
    base = frame_parity_counts(g, a, dt, cal)[0 if sensor == "gyro" else 1]
    w = count_parity_weights(cal, sensor)
    for k in range(4):
        g2, a2 = g.copy(), a.copy()
        (g2 if sensor == "gyro" else a2)[:, k] += 3.0
        moved = frame_parity_counts(g2, a2, dt, cal)[0 if sensor == "gyro" else 1]
        np.testing.assert_allclose(moved - base, 3.0 * w[k], rtol=1e-9, atol=1e-9)


def test_frame_parity_of_consistent_counts_is_zero():
    """Counts of one body rotation on the nominal axes have no parity."""
    x = np.array([[3.0, -2.0, 5.0]]) * SQRT3
    m = x @ NOMINAL_AXES.T                         # exact on these axes
    gp, ap = frame_parity_counts(m, m, np.array([0.025]), Calibration())
    assert abs(gp[0]) < 1e-12 and abs(ap[0]) < 1e-12


@pytest.mark.parametrize("n", [4, 5, 6, 8])
def test_parity_matrix_is_an_orthonormal_left_null_space(n):
    rng = np.random.default_rng(n)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    v = parity_matrix(axes)
    assert v.shape == (n - 3, n)
    np.testing.assert_allclose(v @ axes, 0, atol=1e-12)
    np.testing.assert_allclose(v @ v.T, np.eye(n - 3), atol=1e-12)
    hat = axes @ np.linalg.solve(axes.T @ axes, axes.T)
    np.testing.assert_allclose(np.linalg.norm(v, axis=0), np.sqrt(1 - np.diag(hat)), atol=1e-12)


def test_parity_matrix_of_the_tetrad_is_its_parity_vector_normalised():
    v = parity_matrix(NOMINAL_AXES)[0]
    p = parity_vector(NOMINAL_AXES)
    p = p / np.linalg.norm(p)
    assert np.allclose(v, p) or np.allclose(v, -p)


def test_parity_vectors_counts_generalise_the_compensation():
    """For the Tetrad's four gyros the n-sensor parity equals CPU1's residual divided by
    |parity_vector| (up to the row's sign), biases and scale factors included."""
    cal = _perturbed_cal(3)
    rng = np.random.default_rng(2)
    g = rng.integers(-30, 30, (40, 4)).astype(float)
    dt = np.full(40, 0.025)
    gp, _ = frame_parity_counts(g, np.zeros_like(g), dt, cal)
    pv = parity_vectors_counts(g, dt, cal.gaxes, GYRO_COUNT_RAD, sf=cal.gsf, bias_si_per_s=cal.gbias_deg_per_hr * DEG_PER_HR_RAD_PER_S)[:, 0]
    scale = np.linalg.norm(parity_vector(cal.gaxes))
    assert np.allclose(pv * scale, gp, atol=1e-9) or np.allclose(-pv * scale, gp, atol=1e-9)


def test_parity_matrix_refuses_too_few_or_coplanar_axes():
    with pytest.raises(ValueError):
        parity_matrix(NOMINAL_AXES[:3])
    with pytest.raises(ValueError):
        parity_matrix(np.array([[1, 0, 0], [0, 1, 0], [1, 1, 0], [1, -1, 0]], float) / [[1], [1], [2 ** 0.5], [2 ** 0.5]])
