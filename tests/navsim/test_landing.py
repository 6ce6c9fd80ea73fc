"""Let-downs end on the ground without overshoot: the nominal model's climb-rate command
respects the vertical acceleration limit and the tracking lag, so the aircraft never
sinks below the landing point and touchdown is no jump (a 3-m step there once made the
truth's vertical velocity reach 124 m/s, and FLTST rightly flagged the recorded spike)."""

import numpy as np
import pytest

from navsim.plans import load_plan
from navsim.truth import build_trajectory
from navsim.truth.flight import SENSOR_HEIGHT_M
from reference.catalog import landmark
from tetradcore import earth  # noqa: F401  (the model's radii)


@pytest.mark.parametrize("name", ["triangle", "enroute-crows", "moffett-local"])
def test_touchdowns_are_smooth_and_stay_above_the_ground(name):
    plan = load_plan(name)
    traj = build_trajectory(plan, np.random.default_rng(1))
    t = np.arange(traj.t_start_s, traj.t_end_s, 0.025)
    s = traj.sample(t)
    vu = -s.vel_ned_mps[:, 2]
    assert np.max(np.abs(vu)) < 6.0                          # a helicopter's climb/sink rates
    spans = {seg["leg"]: (seg["t_start_s"], seg["t_end_s"]) for seg in traj.segments}
    for leg in plan.legs:
        if leg.type != "land":
            continue
        ground = landmark(leg.landmark).alt_m + SENSOR_HEIGHT_M
        t0, t1 = spans[leg.index]
        near = (t >= t0) & (t <= t1)
        assert near.any()
        # vibration and gusts on the skids move the sensors by millimetres, no more
        assert s.alt_m[near].min() > ground - 0.05, (leg.index, s.alt_m[near].min(), ground)
