"""run_cpu1: the interface of docs/internal-api.md, input checks, timing, modes."""

import math
from dataclasses import fields

import numpy as np
import pytest

from navsim.cpu1 import AUTO_ALIGN_S, Cpu1Config, Cpu1Output, InitialConditions, run_cpu1
from tests.support.navsynth import MOFFETT_ALT_M, MOFFETT_LAT_RAD, MOFFETT_LON_RAD, stationary_counts
from tetradcore.assembly.calibration import Calibration

INIT = InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M)

API_FIELDS = ["t_s", "mode", "lat_rad", "lon_rad", "alt_m", "baro_alt_m", "vn_mps", "ve_mps",
              "vu_mps", "roll_rad", "pitch_rad", "heading_rad", "wander_rad", "mat_lb",
              "rate_b_rad_s", "f_b_mps2", "gpar_counts", "apar_counts", "gpar10_counts",
              "apar10_counts", "gyro_fail_detected", "accel_fail_detected", "excluded_gyro",
              "excluded_accel", "sample_index", "heading_est_rad"]


@pytest.fixture(scope="module")
def run():
    hdg = math.radians(200.0)
    t, c = stationary_counts(AUTO_ALIGN_S + 30.0, roll=0.02, pitch=-0.01, heading=hdg)
    baro = np.full(t.size, MOFFETT_ALT_M + 2.0)
    out = run_cpu1(c.round().astype(np.int64), t - AUTO_ALIGN_S, Calibration(), INIT,
                   Cpu1Config(jitter_s=0.002), baro_alt_m=baro, rng=np.random.default_rng(4))
    return out, t, hdg


def test_output_fields_and_shapes(run):
    out, t, _ = run
    names = {f.name for f in fields(Cpu1Output)}
    assert set(API_FIELDS) <= names
    n = 6000 + 1200
    assert len(out) == n
    for name in API_FIELDS:
        a = getattr(out, name)
        assert a.shape[0] == n, name
    assert out.mat_lb.shape == (n, 3, 3) and out.rate_b_rad_s.shape == (n, 3)
    assert out.mode.dtype == np.uint16


def test_frame_times_modes_and_samples(run):
    out, t, _ = run
    al = ~out.nav
    assert al.sum() == 6000
    # alignment at 20 Hz (8 samples), navigation at 40 Hz (4 samples), times nominal
    assert np.diff(out.sample_index[al]).tolist() == [8] * 5999
    assert (np.diff(out.sample_index[~al]) == 4).all()
    assert out.t_s[al][0] == pytest.approx(-AUTO_ALIGN_S + 0.05) and out.t_s[al][-1] == 0.0
    assert np.diff(out.t_s[~al]) == pytest.approx(0.025)
    # interrupt jitter: late by at most jitter_s, nominal times unchanged
    lag = out.t_irq_s - out.t_s
    assert (lag >= 0).all() and lag.max() <= 0.002 and lag.std() > 1e-4
    # MODE word (docs/format.md section 5): navigate bit, tetrad bit, baro in navigation only
    assert ((out.mode[al] & 1) == 0).all() and (out.mode[~al] & 1).all()
    assert ((out.mode >> 1) & 1).all()
    assert ((out.mode[~al] >> 12) & 1).all() and not ((out.mode[al] >> 12) & 1).any()
    assert (out.baro_alt_m == MOFFETT_ALT_M + 2.0).all()
    assert np.isnan(out.heading_est_rad[~al]).all() and np.isfinite(out.heading_est_rad[al][40:]).all()


def test_attitude_outputs_consistent(run):
    out, _, hdg = run
    k = -1
    c_bn = out.mat_lb[k]
    assert c_bn @ c_bn.T == pytest.approx(np.eye(3), abs=1e-12)
    c_nb = c_bn.T
    assert math.atan2(c_nb[2, 1], c_nb[2, 2]) == pytest.approx(out.roll_rad[k], abs=1e-12)
    assert math.atan2(c_nb[1, 0], c_nb[0, 0]) == pytest.approx(out.heading_rad[k], abs=1e-12)
    assert out.roll_rad[k] == pytest.approx(0.02, abs=1e-4)
    assert (out.heading_rad[k] - hdg + math.pi) % (2 * math.pi) - math.pi == pytest.approx(0, abs=1e-3)
    # stationary: body rate = Earth rate, specific force = gravity reaction
    from tetradcore import earth
    g = float(earth.gravity_mps2(MOFFETT_LAT_RAD, MOFFETT_ALT_M))
    assert np.linalg.norm(out.f_b_mps2[-400:].mean(0)) == pytest.approx(g, rel=1e-4)
    assert np.linalg.norm(out.rate_b_rad_s[-400:].mean(0)) == pytest.approx(7.29e-5, rel=0.05)
    assert out.ground_speed_mps[-1] < 0.01          # quantized counts: mm/s


def test_input_errors():
    t, c = stationary_counts(20.0)
    with pytest.raises(ValueError, match=r"counts: expected shape \(n\+1, 8\)"):
        run_cpu1(c[:, :6], t, Calibration(), INIT)
    with pytest.raises(ValueError, match="t_s: expected shape"):
        run_cpu1(c, t[:-1], Calibration(), INIT)
    t2 = t.copy()
    t2[100:] += 0.001
    with pytest.raises(ValueError, match=r"t_s: sample 100 is 0.00725 s after the previous one; CPU1 needs uniform 160-Hz"):
        run_cpu1(c, t2, Calibration(), INIT, Cpu1Config(align_s=10))
    with pytest.raises(ValueError, match="needs init.heading_rad"):
        run_cpu1(c, t, Calibration(), INIT, Cpu1Config(align_s=0))
    with pytest.raises(ValueError, match="CPU1 mode 'hexad'"):
        Cpu1Config(mode="hexad")
    with pytest.raises(ValueError, match="exclude_gyro = 5"):
        Cpu1Config(exclude_gyro=5)


def test_power_up_exclusion_and_triad_bits():
    t, c = stationary_counts(5.0, heading=0.5)
    init = InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M, heading_rad=0.5)
    out = run_cpu1(c, t, Calibration(), init, Cpu1Config(align_s=0, exclude_accel=4, mode="triad"))
    assert ((out.mode >> 7) & 7 == 4).all() and ((out.mode >> 1) & 1 == 0).all()
    assert (out.excluded_accel == 4).all() and not ((out.mode >> 12) & 1).any()
    assert len(out) == 200 and out.t_s[0] == pytest.approx(0.025)
