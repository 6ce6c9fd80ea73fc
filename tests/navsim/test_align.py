"""CPU1 alignment: closed forms of gyrocompassing, njit step against its reference."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from navsim.cpu1 import AUTO_ALIGN_S, Cpu1Config, InitialConditions, run_cpu1
from navsim.cpu1.align import align_update, align_update_reference, gain_schedule, gravity_integral_h
from tests.support.navsynth import MOFFETT_ALT_M, MOFFETT_LAT_RAD, MOFFETT_LON_RAD, mat_nb, stationary_counts
from tetradcore import earth
from tetradcore.assembly.calibration import Calibration
from tetradcore.units import ARCSEC_RAD, DEG_PER_HR_RAD_PER_S, G0_MPS2

LAT = MOFFETT_LAT_RAD
INIT = InitialConditions(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M)
HDG, ROLL, PITCH = math.radians(52.2), math.radians(1.5), math.radians(-2.0)


def _align(seconds_nav=10.0, config=None, heading=HDG, roll=ROLL, pitch=PITCH, **kw):
    t, c = stationary_counts(AUTO_ALIGN_S + seconds_nav, roll=roll, pitch=pitch,
                             heading=heading, **kw)
    return run_cpu1(c, t - AUTO_ALIGN_S, Calibration(), INIT, config or Cpu1Config(),
                    baro_alt_m=np.full(t.size, MOFFETT_ALT_M))


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def test_align_step_matches_reference():
    rng = np.random.default_rng(5)
    t_hat = Rotation.from_rotvec([1e-2, -2e-2, 0.0]).as_matrix()
    om = np.array([3e-5, -4e-5])
    g = 9.8
    t = 120.0
    # an accumulation close to the stationary one so that z is of realistic size
    dv = -t_hat.T @ np.array([0.0, 0.0, g * t]) + rng.normal(size=3) * 0.01
    v0 = np.array([0.003, -0.002])
    ref_t, ref_om, ref_v0, ref_z = align_update_reference(t_hat, om, v0, dv, t, g, -4.4e-5,
                                                          1e-4, 2e-8, 0.05)
    got_t, got_om, got_v0 = t_hat.copy(), om.copy(), v0.copy()
    z = align_update(got_t, got_om, got_v0, dv, t, g, -4.4e-5, 1e-4, 2e-8, 0.05,
                     np.empty((2, 3, 3)))
    assert np.abs(got_t - ref_t).max() < 1e-12
    assert np.abs(got_om - ref_om).max() < 1e-12
    assert np.abs(got_v0 - ref_v0).max() < 1e-12
    # z is a difference of ~1200 m/s terms: compare relative to the accumulation
    assert np.abs(np.array(z) - ref_z).max() < 1e-12 * np.linalg.norm(dv)


def test_gravity_integral_small_angle_limit():
    gx, gy = gravity_integral_h(3e-5, -2e-5, -4e-5, 200.0, 9.8)
    # to second order (third-order terms are 1e-5 here): g (t²/2 Ωy + t³/6 Ωx Ωz, −t²/2 Ωx + t³/6 Ωy Ωz)
    g, t, ox, oy, oz = 9.8, 200.0, 3e-5, -2e-5, -4e-5
    assert gx == pytest.approx(g * (t ** 2 / 2 * oy + t ** 3 / 6 * ox * oz), rel=2e-5)
    assert gy == pytest.approx(g * (-t ** 2 / 2 * ox + t ** 3 / 6 * oy * oz), rel=2e-5)
    # both branches (series below ωt = 1e-3) agree at the switch
    w = math.sqrt(ox * ox + oy * oy + oz * oz)
    a = gravity_integral_h(ox, oy, oz, 0.999e-3 / w, g)
    b = gravity_integral_h(ox, oy, oz, 1.001e-3 / w, g)
    assert np.array(a) * (1.001 / 0.999) ** 2 == pytest.approx(np.array(b), rel=1e-5)


def test_gain_schedule_decays():
    k = gain_schedule(6000, 0.05, 40, 9.8, 0.03, 2e-3, 7e-5, 1e-6, 1e-10, 0.02)
    assert k.shape == (6000, 3) and (k[:40] == 0).all()
    assert abs(k[-1, 1]) < abs(k[600, 1]) < abs(k[100, 1])
    assert abs(k[-1, 2]) < abs(k[100, 2])


def test_perfect_alignment_heading_and_tilts():
    out = _align()
    al = ~out.nav
    assert al.sum() == AUTO_ALIGN_S * 20 and out.n_align_frames == 6000
    assert out.t_s[al].max() == 0.0 and out.t_s[0] == pytest.approx(-AUTO_ALIGN_S + 0.05)
    assert ((out.mode[al] & 1) == 0).all() and (out.mode[~al] & 1).all()
    i = out.n_align_frames                       # first navigation frame
    assert abs(np.degrees(_wrap(out.heading_rad[i] - HDG))) < 0.05
    assert abs(out.roll_rad[i] - ROLL) < 2 * ARCSEC_RAD
    assert abs(out.pitch_rad[i] - PITCH) < 2 * ARCSEC_RAD
    # the heading estimate during alignment (report figure 21) settles within 2 min
    he = out.heading_est_rad[al]
    assert np.isnan(he[:40]).all()
    t_al = out.t_s[al]
    late = t_al > -AUTO_ALIGN_S + 120
    assert np.abs(np.degrees(_wrap(he[late] - HDG))).max() < 0.05
    # the navigation frame is the Earth-fixed level frame of the alignment
    assert abs(np.degrees(_wrap(out.wander_rad[i] - HDG))) < 1.0


def test_east_gyro_bias_gives_heading_error():
    eps = 0.01 * DEG_PER_HR_RAD_PER_S
    c_bn = mat_nb(ROLL, PITCH, HDG).T
    out = _align(rate_err_b=c_bn @ [0.0, eps, 0.0])
    i = out.n_align_frames
    expected = eps / (earth.OMEGA_IE_RAD_S * math.cos(LAT))     # 2.9 arcmin
    assert math.degrees(expected) * 60 == pytest.approx(2.9, abs=0.05)
    err = _wrap(out.heading_rad[i] - HDG)
    assert -err == pytest.approx(expected, rel=0.20)


def test_accelerometer_bias_gives_tilt():
    b = 100e-6 * G0_MPS2
    out = _align(roll=0.0, pitch=0.0, heading=0.0, accel_err_b=[b, 0.0, 0.0])
    i = out.n_align_frames
    assert out.pitch_rad[i] == pytest.approx(b / float(earth.gravity_mps2(LAT, MOFFETT_ALT_M)),
                                             rel=0.10)
    out = _align(roll=0.0, pitch=0.0, heading=0.0, accel_err_b=[0.0, b, 0.0])
    assert -out.roll_rad[i] == pytest.approx(b / 9.8, rel=0.10)


def test_plan_duration_and_navigation_after_alignment():
    t, c = stationary_counts(190.0, roll=ROLL, pitch=PITCH, heading=HDG)
    out = run_cpu1(c, t - 180.0, Calibration(), INIT, Cpu1Config(align_s=180.0),
                   baro_alt_m=np.full(t.size, MOFFETT_ALT_M))
    assert out.n_align_frames == 3600 and out.nav.sum() == 400
    d = earth.ned_displacement_m(MOFFETT_LAT_RAD, MOFFETT_LON_RAD, MOFFETT_ALT_M,
                                 out.lat_rad[out.nav], out.lon_rad[out.nav], out.alt_m[out.nav])
    assert np.hypot(d[:, 0], d[:, 1]).max() < 0.01
    with pytest.raises(ValueError, match="shorter than the 300-s alignment"):
        run_cpu1(c, t, Calibration(), INIT, Cpu1Config())


@pytest.mark.slow
def test_heading_settles_with_skid_vibration_and_gusts():
    """The triangle plan's alignment: rotor turning on the skids, gusts (navsim.truth.trajectory)."""
    from navsim.plans import load_plan
    from navsim.sensors import SensorErrors, exact_increments, simulate_sensors
    from navsim.truth import build_trajectory
    from tests.support.navsynth import counts_from_increments

    plan = load_plan("triangle")
    assert plan.alignment.rotor and plan.alignment.gust_deg > 0
    traj = build_trajectory(plan, np.random.default_rng(2))
    init = InitialConditions(plan.start_lat_rad, plan.start_lon_rad, plan.start_alt_m)
    rec = simulate_sensors(traj, SensorErrors(), np.random.default_rng(3), t_end_s=5.0)
    dth, dv = exact_increments(traj, rec.t_s)
    truth = traj.sample(rec.t_s)
    for counts, cal, tol_deg in ((counts_from_increments(dth, dv), Calibration(), 0.05),
                                 (rec.counts, rec.calibration, 0.1)):
        out = run_cpu1(counts, rec.t_s, cal, init, Cpu1Config(align_s=300.0),
                       baro_alt_m=truth.alt_m)
        al = ~out.nav
        he = out.heading_est_rad[al]
        late = out.t_s[al] >= -180.0                 # two minutes into the alignment
        if cal is rec.calibration:
            # real sensors: settled within 0.1° of the final estimate (which carries
            # the gyro-bias heading error ε/(Ω cos L), about 0.1° here)
            assert np.abs(np.degrees(_wrap(he[late] - he[-1]))).max() < tol_deg
        else:
            err = _wrap(he - truth.heading_rad[out.sample_index[al]])
            assert np.abs(np.degrees(err[late])).max() < tol_deg        # reached: 0.006°
