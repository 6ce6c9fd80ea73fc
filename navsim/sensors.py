"""The ortho-skew sensor assembly: exact increments, sensor errors, counts (issue 3).

(Work in progress: :func:`exact_increments` is final; the error model follows.)
"""

from __future__ import annotations

import numpy as np


def exact_increments(traj, t_edges_s, quad_points: int = 4):
    """Exact body-frame increments over each interval of ``t_edges_s``.

    ``dtheta_b = ∫ ω_ib_b dt`` and ``dv_b = ∫ f_b dt`` (reference point), by
    Gauss-Lobatto quadrature (``quad_points`` nodes, exact to polynomial degree
    2·quad_points − 3) of the analytic trajectory, never the navigator's discretisation.

    Returns
    -------
    dtheta_b : (n, 3) rad
    dv_b : (n, 3) m/s
    """
    dth, dv, _, _ = traj.increments(t_edges_s, quad_points=quad_points)
    return dth, dv
