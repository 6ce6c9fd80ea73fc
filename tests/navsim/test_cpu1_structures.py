"""CPU1's frame loop on named structures: the outputs equal those of the index-matrix
loop it replaced, pinned to the bit on three short runs (alignment and navigation with a
gyro bias failure, quantization and size-effect compensation, baro; navigation from
given attitude in triad mode with an accelerometer excluded and a hard-over; a gyro
scale failure during alignment), and every loop output is a ``Cpu1Output`` field."""

import math
from dataclasses import fields

import numpy as np
import pytest

from navsim.cpu1 import Cpu1Config, Cpu1Output, InitialConditions, run_cpu1
from navsim.cpu1.loop import (
    Compensation,
    FailureInjection,
    FrameOutputs,
    InitialState,
    LoopSettings,
    SensorInputs,
    empty_outputs,
)
from tests.support.navsynth import MOFFETT_ALT_M, MOFFETT_LAT_RAD, MOFFETT_LON_RAD, stationary_counts
from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.redundancy import SimFailure

#: Computed with the index-matrix loop (26 float and 6 int columns) before the change:
#: the last frame's lat, lon, vn, ve, alt (float.hex) and MODE word.
PINNED = {
    "align_nav_bias": ("0x1.4e5a0986e9898p-1", "-0x1.10ac5319fd961p+1", "0x1.1eb746096b53ap-1",
                       "-0x1.f5518a657ae27p-2", "0x1.e38af29f97de6p+1", 5167),
    "triad_hardover": ("0x1.4e5a52e05aa56p-1", "-0x1.10ac4cf45b3cfp+1", "0x1.5ebbb4b4987e9p-2",
                       "0x1.c85c67b89c14ap-13", "-0x1.1b7ab37372f6ep+3", 2445),
    "align_scale": ("0x1.4e59ec13351c2p-1", "-0x1.10ac5928d42ccp+1", "0x1.2c134fe77d821p-2",
                    "-0x1.6244c86b7a240p-1", "0x1.810cd69234e15p+2", 5199),
}


@pytest.fixture(scope="module")
def runs():
    """The three 60-s runs on noisy, rounded stationary counts."""
    t, c = stationary_counts(60.0, roll=0.03, pitch=-0.02, heading=math.radians(130.0))
    rng = np.random.default_rng(7)
    c = c + np.cumsum(np.vstack([np.zeros((1, 8)), rng.normal(0, 0.7, (c.shape[0] - 1, 8))]), axis=0)
    c = c.round().astype(np.int64)
    baro = MOFFETT_ALT_M + 1.5 + 0.3 * np.sin(t / 7.0)
    lever = np.array([[0.05, 0.0, -0.02], [0.0, 0.05, 0.01], [-0.04, 0.0, 0.03], [0.0, -0.05, 0.0]])
    init = InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M)
    init0 = InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M,
                              heading_rad=math.radians(130.0), roll_rad=0.03, pitch_rad=-0.02,
                              vel_ned_mps=(0.2, -0.1, 0.0))
    return {
        "align_nav_bias": run_cpu1(
            c, t - 30.0, Calibration(), init,
            Cpu1Config(align_s=30.0, quant_comp=True, accel_lever_m=lever, jitter_s=0.001),
            failure=SimFailure.bias_deg_per_hr(2, 50.0, onset_s=10.0), baro_alt_m=baro,
            rng=np.random.default_rng(3)),
        "triad_hardover": run_cpu1(
            c, t, Calibration(), init0,
            Cpu1Config(align_s=0, mode="triad", exclude_accel=2, coning=False, baro=False),
            failure=SimFailure("hardover", "accel", 3, 40.0, onset_s=5.0)),
        "align_scale": run_cpu1(
            c, t - 20.0, Calibration(), init, Cpu1Config(align_s=20.0, level_s=1.0, ortho_every=7),
            failure=SimFailure("scale", "gyro", 4, 0.01, onset_s=-5.0), baro_alt_m=baro),
    }


@pytest.mark.parametrize("name", sorted(PINNED))
def test_outputs_equal_the_matrix_loop(runs, name):
    """The last frame's navigation values equal the index-matrix loop's to 1e-12 (the
    pinned digest was taken with one compilation: a fresh numba compilation of the same
    loop moves the last bits of a float, so the floats are compared to round-off and the
    integer MODE word exactly)."""
    out = runs[name]
    lat, lon, vn, ve, alt, mode = PINNED[name]
    got = (out.lat_rad[-1], out.lon_rad[-1], out.vn_mps[-1], out.ve_mps[-1], out.alt_m[-1])
    want = tuple(float.fromhex(v) for v in (lat, lon, vn, ve, alt))
    for g, w in zip(got, want):
        assert g == pytest.approx(w, rel=1e-12, abs=1e-12)
    assert int(out.mode[-1]) == mode


def test_failures_show_in_the_pinned_runs(runs):
    """The pinned runs exercise detection and exclusion (not only quiet navigation)."""
    a = runs["align_nav_bias"]
    assert a.gyro_fail_detected[-1] and a.excluded_gyro[-1] == 2 and not a.gyro_fail_detected[0]
    b = runs["triad_hardover"]
    assert b.accel_fail_detected[-1] and b.excluded_accel[0] == 2 and b.nav.all()
    d = runs["align_scale"]
    assert (~d.nav).sum() == 400 and d.nav[-1]


def test_frame_outputs_are_cpu1_output_fields():
    names = {f.name for f in fields(Cpu1Output)}
    assert set(FrameOutputs._fields) <= names
    fo = empty_outputs(5)
    assert fo.mat_lb.shape == (5, 3, 3) and fo.rate_b_rad_s.shape == (5, 3)
    assert fo.lat_rad.shape == (5,) and np.isnan(fo.lat_rad).all()
    assert fo.mode.dtype == np.int64 and fo.sample_index.dtype == np.int64 and not fo.mode.any()


def test_structures_are_named_tuples_of_typed_members():
    """Each input structure names its members once; run_cpu1 builds them (see computer)."""
    for cls in (SensorInputs, Compensation, LoopSettings, InitialState, FailureInjection,
                FrameOutputs):
        assert issubclass(cls, tuple) and cls._fields == tuple(cls.__annotations__)
    assert FailureInjection(-1, 0, 0.0, 0).column == -1
