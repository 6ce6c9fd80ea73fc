"""The truth trajectory: what the aircraft (or the motion table) really did.

- :mod:`~navsim.truth.trajectory`: the piecewise-quintic :class:`Trajectory` and its
  exact sensor increments;
- :mod:`~navsim.truth.flight`: helicopter flight dynamics from a plan's legs;
- :mod:`~navsim.truth.motion_table`: the laboratory motion-simulator profiles;
- :mod:`~navsim.truth.kernel`: the numba kernels (polynomials, quadrature);
- :mod:`~navsim.truth.build`: :func:`build_trajectory`, plan -> trajectory.
"""

from navsim.truth.build import build_trajectory
from navsim.truth.trajectory import Trajectory

__all__ = ["Trajectory", "build_trajectory"]
