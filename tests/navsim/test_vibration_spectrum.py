"""The default flight's motion has the report's spectrum: the rotor 2/rev dominates the
body rates (report Figure 30), above the turbulence, on every axis and for several seeds."""

import numpy as np
import pytest

from navsim.plans import load_plan
from navsim.truth import build_trajectory
from pipeline import spectra


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_per_rev_is_the_largest_rate_peak_in_cruise(seed):
    plan = load_plan("triangle")
    traj = build_trajectory(plan, np.random.default_rng(seed))
    t = np.arange(400.0, 700.0, 1.0 / 40.0)          # five minutes of steady cruise, 40-Hz frames
    rate_dps = np.degrees(traj.sample(t).omega_ib_b_rad_s)
    for axis in range(3):
        psd = spectra.welch_psd(rate_dps[:, axis], 40.0, resolution_hz=0.05)
        peaks = spectra.find_spectral_peaks(psd, n_peaks=3, rotor=spectra.rotor_for("UH-1H"))
        top = peaks.iloc[0]
        assert abs(top["freq_hz"] - plan.vibration.rotor_hz) < 0.1, (axis, peaks)
        assert top["label"] == "2/rev"
