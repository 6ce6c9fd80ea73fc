"""DMETOO's reference sigmas on simulated flights (the small version of bench/calibrate_dmetoo.py).

Three flights, one per plan (seed 1, typical tape faults, independent draws per plan),
simulated, decoded and reduced, the smoothed reference compared with truth.parquet.
The tolerances are statistical and pass for a calibrated reference (pooled share
within 2 sigma 0.95, z rms 1) with the flight-to-flight scatter of three flights; the
earlier kinematic navigator-error model fails them (east: 0.855 within 2 sigma, z rms
1.37, horizontal RMS 20.4 m; the physical model: 0.937, 0.96, 13.7 m).
"""

import numpy as np
import pytest

from bench.calibrate_dmetoo import PLANS, dme_statistics, make_flight, reduce_flight
from reference.smoother import SmootherConfig


@pytest.fixture(scope="module")
def flight_dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("calibration")
    return [make_flight(root, plan, 1) for plan in PLANS]


def check_calibration(dirs, config: SmootherConfig) -> dict:
    """Assert the statistical tolerances of the reference over the flights; returns the figures."""
    st = dme_statistics([reduce_flight(d, config) for d in dirs])
    for ax in ("n", "e"):
        assert st[ax]["within_2sigma"] >= 0.90, (ax, st[ax])
        assert 0.5 <= st[ax]["z_rms"] <= 1.2, (ax, st[ax])
        assert st[ax]["within_1sigma"] >= 0.60, (ax, st[ax])
    assert 0.6 <= st["bias_z_rms"] <= 1.4 and np.all(np.abs(st["bias_z"]) < 3.5), st["bias_z"]
    assert st["horizontal_rms_m"] < 18.0, st["horizontal_rms_m"]
    return st


@pytest.mark.slow
def test_reference_sigmas_hold_on_simulated_flights(flight_dirs):
    check_calibration(flight_dirs, SmootherConfig())
