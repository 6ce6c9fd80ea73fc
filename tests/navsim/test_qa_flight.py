"""QA: the simulated aircraft lands on the point its plan names, so observer marks are true.

Found by running enroute-crows through every stage: the landing on Crows Landing N
(report Table 2, landmark 8) came right after a 360-deg turn over Crows Landing R with the
aircraft heading away from N; the approach logic read "point behind" as "arrived" and set
down 3 km short, and the observer's mark (made at touchdown) then put a false 1.6 n.mi.
error into FLTST's and DMETOO's landmark fixes.  Landmark 10 was 555 m off the same way.
"""

from __future__ import annotations

import numpy as np
import pytest

from navsim.plans import load_plan
from navsim.truth import build_trajectory
from reference.catalog import landmark
from tetradcore import earth

MARK_TOLERANCE_M = 60.0      #: as test_trajectory.test_marks_over_landmarks


def _mark_offsets_m(traj):
    out = []
    for t, n in traj.marks:
        lm = landmark(n)
        s = traj.sample([t])
        d = earth.ned_displacement_m(np.deg2rad(lm.lat_deg), np.deg2rad(lm.lon_deg), 0.0,
                                     s.lat_rad[0], s.lon_rad[0], 0.0)
        out.append((n, float(np.hypot(d[0], d[1]))))
    return out


@pytest.mark.parametrize("name", ["enroute-crows", "moffett-local"])
def test_every_mark_of_the_builtin_flights_is_over_its_landmark(name):
    traj = build_trajectory(load_plan(name), np.random.default_rng(0))
    offsets = _mark_offsets_m(traj)
    assert offsets
    assert all(d < MARK_TOLERANCE_M for _, d in offsets), offsets


PLAN_BEHIND = """
name = "qa-land-behind"
date = "1979-08-14"
start_utc = "17:10:00"
aircraft = "UH-1H"
start = "MOFFETT-A"
[alignment]
duration_s = 30
heading_deg = {heading}
[[legs]]
type = "takeoff"
[[legs]]
type = "hover"
duration_s = 5
[[legs]]
type = "land"
at = "MOFFETT-D"
approach_kt = 20
duration_s = 5
"""


@pytest.mark.parametrize("heading", [90, 0, 180, 270])
def test_land_on_a_point_behind_or_abeam(tmp_path, heading):
    """Moffett D is 140 m west-north-west of Moffett A: behind the aircraft at heading
    90, abeam at 0 and 180, ahead at 270.  In every case it must touch down on D."""
    p = tmp_path / "plan.toml"
    p.write_text(PLAN_BEHIND.format(heading=heading))
    traj = build_trajectory(load_plan(p), np.random.default_rng(0))
    lm_a, lm_d = landmark("MOFFETT-A"), landmark("MOFFETT-D")
    sep = earth.ned_displacement_m(np.deg2rad(lm_a.lat_deg), np.deg2rad(lm_a.lon_deg), 0.0,
                                   np.deg2rad(lm_d.lat_deg), np.deg2rad(lm_d.lon_deg), 0.0)
    assert 100.0 < np.hypot(sep[0], sep[1]) < 200.0
    (n, d), = _mark_offsets_m(traj)
    assert n == lm_d.number
    assert d < MARK_TOLERANCE_M
    # and it stays there: the end of the flight is on D, at rest
    tab = traj.to_truth_table(1.0)
    end = earth.ned_displacement_m(np.deg2rad(lm_d.lat_deg), np.deg2rad(lm_d.lon_deg), 0.0,
                                   np.deg2rad(tab["lat_deg"][-1]), np.deg2rad(tab["lon_deg"][-1]), 0.0)
    assert np.hypot(end[0], end[1]) < MARK_TOLERANCE_M
    assert np.hypot(tab["vn_mps"][-1], tab["ve_mps"][-1]) < 0.01


def test_simulate_runs_cpu1_with_the_size_effect_compensation(monkeypatch, tmp_path):
    """The sensor model puts the accelerometers at lever arms from the reference point;
    CPU1 ran without them (size effect uncompensated), so lab-sweep's table motion
    rectified into 2.6 kn of error growth against 0.9 kn static (seed 1; with the
    compensation the sweep shows 1.6 kn, the misalignment x coning-rate drift, docs/cpu1.md)."""
    from navsim import simulate as sim

    seen = {}

    class Stop(Exception):
        pass

    def fake_cpu1(calibration, init, n_samples, cfg, *a, **k):
        seen["lever"] = cfg.accel_lever_m
        raise Stop

    monkeypatch.setattr(sim, "Cpu1Stream", fake_cpu1)     # the name simulate calls
    with pytest.raises(Stop):
        sim.simulate("lab-static", tmp_path / "o", seed=1, faults="none")
    from navsim.sensors import DEFAULT_LEVER_ARMS_M

    assert seen["lever"] is not None
    np.testing.assert_allclose(np.asarray(seen["lever"]).reshape(4, 3), DEFAULT_LEVER_ARMS_M)
