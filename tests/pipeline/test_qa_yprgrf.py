"""QA: yprgrf on a motion-table run (lab-sine-2hz showed a false 1-deg roll error and a
heading line at 360 deg against a truth at 0 deg)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline import yprgrf


def _lab(heading_jitter_deg=0.03):
    t = np.concatenate([np.arange(-60.0, 0.0, 2.0), np.arange(0.0, 300.0, 1.0)]) + 0.125
    roll = np.sin(2 * np.pi * 2.0 * t)                         # 2 Hz, 1 deg, sampled at 1 Hz: always +1
    heading = heading_jitter_deg * np.sin(t / 7.0)              # about north, both signs
    state = pd.DataFrame({"t_s": t, "nav": t >= 0, "vn_mps": 0.0, "ve_mps": 0.0, "alt_m": 5.0,
                          "heading_deg": heading, "pitch_deg": 0.0, "roll_deg": roll, "event": 0})
    tt = np.arange(-60.0, 300.0, 0.025)
    truth = pd.DataFrame({"t_s": tt, "vn_mps": 0.0, "ve_mps": 0.0, "alt_m": 5.0,
                          "heading_deg": np.mod(heading_jitter_deg * np.sin(tt / 7.0), 360.0),
                          "pitch_deg": 0.0, "roll_deg": np.sin(2 * np.pi * 2.0 * tt)})
    return state, truth


def _line(ax, label):
    (ln,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)


def test_truth_is_compared_at_the_navigator_instants():
    state, truth = _lab()
    fig = yprgrf.plot_yprgrf(state, truth)
    roll_ax = fig.axes[5]
    xn, yn = _line(roll_ax, "navigator")
    xt, yt = _line(roll_ax, yprgrf.TRUTH_LABEL)
    assert np.array_equal(xt, xn)
    # the aliased 2-Hz motion reads the same in truth and navigator (a 1-s mean would be 0)
    assert np.nanmax(np.abs(yt - yn)) < 1e-3
    assert np.nanmin(yt[xt >= 0]) > 0.99


def test_heading_about_north_is_shown_in_plus_minus_180():
    state, truth = _lab()
    fig = yprgrf.plot_yprgrf(state, truth)
    ax = fig.axes[3]
    assert ax.get_ylabel() == "yaw (true heading), deg (±180)"
    _, yn = _line(ax, "navigator")
    _, yt = _line(ax, yprgrf.TRUTH_LABEL)
    assert not np.isnan(yn).any() and not np.isnan(yt).any()      # no wrap breaks
    assert np.abs(yn).max() < 0.05 and np.abs(yt).max() < 0.05


def test_heading_of_a_flight_stays_0_to_360():
    state, truth = _lab()
    state["heading_deg"] = np.linspace(0.0, 720.0, len(state))
    fig = yprgrf.plot_yprgrf(state, None)
    ax = fig.axes[3]
    assert ax.get_ylabel() == "yaw (true heading), deg"
    _, yn = _line(ax, "navigator")
    assert np.nanmin(yn) >= 0.0 and np.nanmax(yn) < 360.0
