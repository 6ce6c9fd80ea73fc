"""CPU1 on the motion-table profiles: why two-axis 2-Hz motion raises the error growth.

The two-axis sinusoid (pitch a·sin Ωt, roll lagging by 90°) is a coning motion: the
body z gyro sees a steady rate κ = aΩ·J₁(a) ≈ a²Ω/2 (395 deg/hr for 1° at 2 Hz).  A
gyro-triad error matrix E (estimated minus true rate = E ω) turns it into the steady
level drift κ·(E_xz + E_zx, E_yz + E_zy) in the level frame (docs/cpu1.md, "Motion-table
runs").  These tests pin that explanation against the navigator itself, and show that
with perfect sensors the motion alone causes no drift.
"""

import dataclasses

import numpy as np
import pytest
from scipy.special import j1

from navsim.cpu1 import SAMPLES_PER_NAV_FRAME, Cpu1Config, InitialConditions, run_cpu1
from navsim.plans import load_plan
from navsim.sensors import DEFAULT_LEVER_ARMS_M, SensorErrors, SensorFault, draw_truth, simulate_sensors
from navsim.truth import build_trajectory
from tetradcore import earth
from tetradcore.assembly.calibration import NOMINAL_AXES
from tetradcore.assembly.redundancy import solution_matrices
from tetradcore.units import DEG_PER_HR_RAD_PER_S, SAMPLE_HZ

AMP_DEG, FREQ_HZ = 1.0, 2.0
T_MOTION_S = (30.0, 930.0)      # the sine leg of the short plans below
FINE = dict(gyro_count_arcsec=1e-5, accel_count_ftps=1e-7)   # (almost) no quantisation

PLAN = """
name = "{name}"
description = "short motion-table test"
date = "1980-03-12"
start_utc = "18:30:00"
aircraft = "LAB"
flight = "LAB-TEST"
start = "MOFFETT-A"
start_offset_m = [-380.0, -820.0]

[alignment]
duration_s = 300
heading_deg = 0
rotor = false

[[legs]]
type = "static"
duration_s = 30

[[legs]]
type = "{kind}"
{sine}duration_s = 900

[[legs]]
type = "static"
duration_s = 30
"""
SINE = f'axes = ["pitch", "roll"]\nfreq_hz = {FREQ_HZ}\namplitude_deg = {AMP_DEG}\n'


@pytest.fixture(scope="module")
def trajs(tmp_path_factory):
    d = tmp_path_factory.mktemp("plans")
    out = {}
    for kind, sine in (("static", ""), ("sine", SINE)):
        p = d / f"{kind}.toml"
        p.write_text(PLAN.format(name=f"lab-test-{kind}", kind=kind, sine=sine))
        out[kind] = build_trajectory(load_plan(p), None)
    return out


def nav_error_m(traj, errors, lever=None):
    """Horizontal position error (north, east) of CPU1 against truth, per nav frame."""
    plan = traj.plan
    srec = simulate_sensors(traj, errors, np.random.default_rng(5))
    init = InitialConditions(plan.start_lat_rad, plan.start_lon_rad, plan.start_alt_m)
    cfg = Cpu1Config(align_s=float(-traj.t_start_s), baro=False, accel_lever_m=lever)
    out = run_cpu1(srec.counts, srec.t_s, srec.calibration, init, cfg)
    nav = out.nav
    tr = traj.sample(out.t_s[nav])
    rm, rn = earth.radii_m(plan.start_lat_rad)
    dn = (out.lat_rad[nav] - tr.lat_rad) * (rm + tr.alt_m)
    de = (out.lon_rad[nav] - tr.lon_rad) * (rn + tr.alt_m) * np.cos(tr.lat_rad)
    return out.t_s[nav], np.column_stack([dn, de]), srec


def test_coning_rate_of_the_two_axis_sine(trajs):
    """Mean body z rate over whole periods = aΩ·J₁(a) (Euler kinematics ω_z = −θ̇ sin φ)."""
    traj = trajs["sine"]
    w = 2 * np.pi * FREQ_HZ
    t = np.arange(100.0, 900.0, 1 / 400.0)          # 1600 whole periods, inside the motion
    s = traj.sample(t)
    lat = traj.plan.start_lat_rad
    w_ie_n = earth.OMEGA_IE_RAD_S * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    a = np.radians(AMP_DEG)
    kappa = a * w * j1(a)
    mean = (s.omega_ib_b_rad_s - np.einsum("nji,j->ni", s.mat_nb, w_ie_n)).mean(0)
    assert kappa / DEG_PER_HR_RAD_PER_S == pytest.approx(394.7, abs=0.2)
    assert mean[2] == pytest.approx(kappa, rel=1e-6)
    assert abs(mean[0]) < 1e-6 * kappa and abs(mean[1]) < 1e-6 * kappa


def test_perfect_sensors_do_not_drift_on_the_2hz_table(trajs):
    """Coning/sculling, the size-effect compensation and the table's own rate and
    specific force are consistent: perfect sensors on 15 min of 2-Hz coning stay within
    a metre and a half (0.61 m found; a 0.01 deg/hr level drift gives ~60 m, the former
    half-sample-lagged size-effect compensation 8 m)."""
    _, err, _ = nav_error_m(trajs["sine"], dataclasses.replace(SensorErrors.perfect(), **FINE))
    assert np.max(np.hypot(*err.T)) < 1.5
    lev = dataclasses.replace(SensorErrors.perfect(), lever_arms_m=DEFAULT_LEVER_ARMS_M.copy(), **FINE)
    _, err, _ = nav_error_m(trajs["sine"], lev, lever=DEFAULT_LEVER_ARMS_M.copy())
    assert np.max(np.hypot(*err.T)) < 1.5


def test_gyro_misalignment_times_coning_is_a_level_drift(trajs):
    """Misaligned gyro axes on the 2-Hz table = a static table plus the closed-form drift.

    Residual gyro misalignments (30" rms, six times the default budget) and scale-factor
    residuals: the extra error of the moving table over the static one equals that of
    perfect sensors with constant gyro biases κ·(E_xz+E_zx, E_yz+E_zy, E_zz−E_xx−E_yy)
    during the motion.
    """
    bad = dataclasses.replace(SensorErrors.perfect(), gyro_misalign_residual_arcsec=30.0,
                              gyro_sf_residual_ppm=50.0, **FINE)
    t, e_sine, srec = nav_error_m(trajs["sine"], bad)
    _, e_static, _ = nav_error_m(trajs["static"], bad)
    # the error matrix the run drew (same generator as simulate_sensors)
    truth = draw_truth(bad, np.random.default_rng(5))
    assert np.allclose(truth.calibration.gaxes, srec.calibration.gaxes)
    E = solution_matrices(truth.calibration.gaxes)[0] @ np.diag(1.0 / (1.0 + truth.gyro_sf)) @ truth.gyro_axes - np.eye(3)
    a = np.radians(AMP_DEG)
    kappa = a * 2 * np.pi * FREQ_HZ * j1(a)
    drift = kappa * np.array([E[0, 2] + E[2, 0], E[1, 2] + E[2, 1], E[2, 2] - E[0, 0] - E[1, 1]])
    assert 0.01 < np.hypot(*drift[:2]) / DEG_PER_HR_RAD_PER_S < 0.5   # a sizeable drift
    faults = [SensorFault("bias", "gyro", i + 1, T_MOTION_S[0], float(NOMINAL_AXES[i] @ drift / DEG_PER_HR_RAD_PER_S),
                          end_s=T_MOTION_S[1]) for i in range(4)]
    equiv = dataclasses.replace(SensorErrors.perfect(), faults=faults, **FINE)
    _, e_equiv, _ = nav_error_m(trajs["static"], equiv)
    extra = e_sine - e_static
    end = np.searchsorted(t, T_MOTION_S[1])
    scale = np.max(np.hypot(*e_equiv[:end].T))
    assert scale > 50.0                                           # tens of metres and more
    assert np.max(np.hypot(*(extra - e_equiv)[:end].T)) < 0.02 * scale   # 0.3 % found


def test_size_effect_compensation_against_truth(trajs):
    """Specific force per 40-Hz frame after the size-effect compensation = the truth at
    the reference point, on the 2-Hz table (angular acceleration aΩ² = 2.8 rad/s²).

    The uncompensated size effect is 0.064 m/s² here; differencing the sub-sample mean
    rates (ω_j − ω_{j−1}) lags ω̇ by h/2 and left 2.5e-3 m/s², which the coning motion
    rectified (77 m on lab-sweep with perfect sensors); the end-point rates extrapolated
    from three means leave 9e-6 m/s².
    """
    traj = trajs["sine"]
    plan = traj.plan
    lever = DEFAULT_LEVER_ARMS_M.copy()
    e = dataclasses.replace(SensorErrors.perfect(), lever_arms_m=lever, **FINE)
    srec = simulate_sensors(traj, e, np.random.default_rng(5), t_end_s=60.0)
    init = InitialConditions(plan.start_lat_rad, plan.start_lon_rad, plan.start_alt_m)
    out = run_cpu1(srec.counts, srec.t_s, srec.calibration, init,
                   Cpu1Config(align_s=300.0, baro=False, accel_lever_m=lever))
    _, dv, _, _ = traj.increments(srec.t_s)
    cum = np.vstack([np.zeros(3), np.cumsum(dv, 0)])
    nav = out.nav
    i_end = out.sample_index[nav]
    f_true = (cum[i_end] - cum[i_end - SAMPLES_PER_NAV_FRAME]) * (SAMPLE_HZ / SAMPLES_PER_NAV_FRAME)
    moving = (out.t_s[nav] > 40.0) & (out.t_s[nav] < 58.0)
    err = out.f_b_mps2[nav][moving] - f_true[moving]
    assert np.abs(err).max() < 5e-5
    raw = run_cpu1(srec.counts, srec.t_s, srec.calibration, init, Cpu1Config(align_s=300.0, baro=False))
    assert np.abs(raw.f_b_mps2[nav][moving] - f_true[moving]).max() > 0.03   # the effect is there
