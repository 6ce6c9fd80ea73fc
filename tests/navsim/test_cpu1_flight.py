"""CPU1 against the simulator's truth: analytic trajectories (navsim.truth.trajectory) and the
sensor model (navsim.sensors)."""

import dataclasses
from importlib import resources

import numpy as np
import pytest

from navsim.cpu1 import Cpu1Config, InitialConditions, run_cpu1
from navsim.plans import load_plan
from navsim.sensors import SensorErrors, exact_increments, simulate_sensors
from navsim.truth import build_trajectory
from tests.support.navsynth import counts_from_increments
from tetradcore import earth
from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.redundancy import SimFailure
from tetradcore.units import KNOT_MPS


def _truth_init(traj, t=0.0):
    s = traj.sample(np.array([t]))
    return InitialConditions(float(s.lat_rad[0]), float(s.lon_rad[0]), float(s.alt_m[0]),
                             heading_rad=float(s.heading_rad[0]), roll_rad=float(s.roll_rad[0]),
                             pitch_rad=float(s.pitch_rad[0]), vel_ned_mps=tuple(s.vel_ned_mps[0]))


def _errors(out, traj, t_samples):
    tr = traj.sample(t_samples[out.sample_index])
    d = earth.ned_displacement_m(tr.lat_rad, tr.lon_rad, tr.alt_m, out.lat_rad, out.lon_rad,
                                 out.alt_m)
    return np.hypot(d[:, 0], d[:, 1]), tr


def _perfect_run(plan, seconds=None, coning=True):
    """Navigate from truth at t = 0 on exact (unquantized) increments of the trajectory."""
    traj = build_trajectory(plan, np.random.default_rng(1))
    t_end = traj.t_end_s if seconds is None else seconds
    edges = np.arange(int(t_end * 160) + 1) / 160.0
    dth, dv = exact_increments(traj, edges)
    out = run_cpu1(counts_from_increments(dth, dv), edges, Calibration(), _truth_init(traj),
                   Cpu1Config(align_s=0, coning=coning), baro_alt_m=traj.sample(edges).alt_m)
    return out, traj, edges


def test_smooth_one_hour_flight_perfect_sensors():
    plan = load_plan("triangle")
    plan = dataclasses.replace(
        plan, vibration=dataclasses.replace(plan.vibration, angular_deg_s=0.0, linear_g=0.0),
        turbulence=dataclasses.replace(plan.turbulence, attitude_deg=0.0, linear_mps2=0.0))
    out, traj, edges = _perfect_run(plan, 3600.0)
    err, tr = _errors(out, traj, edges)
    assert out.t_s[-1] == pytest.approx(3600.0)
    assert err.max() < 0.1, err.max()                 # reached: 0.014 m
    assert np.abs(out.vn_mps - tr.vel_ned_mps[:, 0]).max() < 1e-3
    assert np.hypot(tr.vel_ned_mps[:, 0], tr.vel_ned_mps[:, 1]).max() > 30.0   # it did fly


def test_triangle_with_rotor_vibration_perfect_sensors():
    out, traj, edges = _perfect_run(load_plan("triangle"))
    err, tr = _errors(out, traj, edges)
    assert err.max() < 10.0, err.max()                # reached: 0.05 m over 1.05 h
    dh = np.angle(np.exp(1j * (out.heading_rad - tr.heading_rad)))
    assert np.abs(dh).max() < 1e-6


def _sensor_run(plan, failure=None, seed=3):
    traj = build_trajectory(plan, np.random.default_rng(2))
    rec = simulate_sensors(traj, SensorErrors(), np.random.default_rng(seed))
    init = InitialConditions(plan.start_lat_rad, plan.start_lon_rad, plan.start_alt_m)
    cfg = Cpu1Config(align_s=-traj.t_start_s, accel_lever_m=rec.lever_arms_b_m)
    out = run_cpu1(rec.counts, rec.t_s, rec.calibration, init, cfg, failure,
                   baro_alt_m=traj.sample(rec.t_s).alt_m)
    return out, traj, rec


def test_gyro2_failure_detected_switched_out_three_gyro_navigation():
    onset = 60.0
    out, traj, rec = _sensor_run(load_plan("triangle"), SimFailure.bias_deg_per_hr(2, 200.0, onset))
    det = np.flatnonzero(out.gyro_fail_detected)
    assert det.size and onset < out.t_s[det[0]] < onset + 1.0      # reached: 0.125 s
    assert (out.excluded_gyro[det] == 2).all() and out.gyro_fail_detected[-1]
    assert not out.accel_fail_detected.any()
    err, _ = _errors(out, traj, rec.t_s)
    i0, i1 = np.searchsorted(out.t_s, [onset, onset + 3600.0])
    growth_kt = (err[i1] - err[i0]) / 3600.0 / KNOT_MPS
    assert growth_kt < 3.0, growth_kt                               # reached: 1.27 knots


def _long_plan(tmp_path, circuits=4):
    """The triangle with ``circuits`` more reservoir circuits: about 3.35 hours."""
    txt = resources.files("navsim").joinpath("plans", "triangle.toml").read_text()
    head, *legs = txt.split("[[legs]]")
    legs = legs[:14] + legs[6:14] * circuits + legs[14:]
    p = tmp_path / "triangle-3h.toml"
    p.write_text(head.replace('name = "triangle"', 'name = "triangle-3h"')
                 + "".join("[[legs]]" + leg for leg in legs))
    return load_plan(str(p))


def test_no_false_alarm_three_hour_vibrating_flight(tmp_path):
    out, traj, rec = _sensor_run(_long_plan(tmp_path))
    assert out.t_s[-1] > 3 * 3600
    assert not out.gyro_fail_detected.any() and not out.accel_fail_detected.any()
    assert (out.excluded_gyro == 0).all() and (out.excluded_accel == 0).all()
    # the per-frame gyro residual is no longer quantisation alone (1 + √3 = 2.73): the
    # readout errors (navsim.readout) add the dither-stripping residual and the latch
    # jitter; it stays within the closed-form worst case of those terms plus 0.3 count
    # for the body-rate terms, and the voting sums (which telescope) stay below threshold
    from navsim.readout import gyro_parity_bound_counts

    bound = sum(gyro_parity_bound_counts(SensorErrors(), 1).values()) + 0.3
    assert np.abs(out.gpar_counts[out.nav]).max() < bound           # reached: 4.9 (bound 6.5)
    assert np.abs(out.gpar_counts[out.nav]).max() > 3.0             # no longer quantisation alone
