"""The dispatcher from a plan to its truth trajectory: a flight or a motion-table profile."""

from __future__ import annotations

import numpy as np

from navsim.truth.flight import build_flight_trajectory
from navsim.truth.motion_table import build_lab_trajectory
from navsim.truth.trajectory import Trajectory


def build_trajectory(plan, rng: np.random.Generator) -> Trajectory:
    """The truth trajectory of a plan (a :class:`navsim.plans.Plan`).

    ``rng`` draws the turbulence and the phases of the rotor vibration; the same seed
    gives the same trajectory.  Motion-table profiles are deterministic (``rng`` may
    be None).
    """
    if plan.aircraft == "LAB":
        return build_lab_trajectory(plan, rng)
    if not isinstance(rng, np.random.Generator):
        raise TypeError("build_trajectory needs a seeded numpy.random.Generator for a flight "
                        "(turbulence and rotor phases)")
    return build_flight_trajectory(plan, rng)
