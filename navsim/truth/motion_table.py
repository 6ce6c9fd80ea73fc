"""The Ames three-axis motion simulator (report appendix D) as a truth trajectory.

The sensor assembly sits on a hydraulic three-axis gimballed table in the laboratory
near Moffett Field; its gimbal angles (roll, pitch, yaw about the alignment heading)
follow the plan's profile within the table's ±15° limits:

* ``static``: at rest;
* ``sine``: a sinusoid of one frequency on the listed axes (with two axes, the second
  lags the first by 90°, a coning motion);
* ``sweep``: a stepped sine sweep (``f_start_hz`` to ``f_stop_hz`` by ``step_hz``,
  ``dwell_s`` each), amplitude limited to ``rate_limit_deg_s`` peak rate.

Each motion starts and stops through smooth (C²) ramps.  The position is fixed on the
rotating Earth, so the gyros see the Earth rate plus the table motion and the
accelerometers normal gravity.

:func:`stationary_trajectory` and :func:`coning_trajectory` build the synthetic
trajectories of the closed-form tests.
"""

from __future__ import annotations

import numpy as np

from navsim.truth.trajectory import KNOT_DT_S, Term, Trajectory, from_knots

TABLE_HEIGHT_M = 1.0      #: sensor assembly above the laboratory floor
_AXIS_CH = {"roll": 3, "pitch": 4, "yaw": 5}


def _smoothstep(x):
    """C² quintic ramp 0 -> 1 on [0, 1] with its first two derivatives (per unit x)."""
    x = np.clip(x, 0.0, 1.0)
    s = x**3 * (10 - 15 * x + 6 * x * x)
    d1 = 30 * x**2 * (1 - x) ** 2
    d2 = 60 * x * (1 - x) * (1 - 2 * x)
    return s, d1, d2


def window(t, a, b, ramp):
    """Smooth window: 0 before ``a``, rises over ``ramp`` s, 1, falls to 0 at ``b``.

    Returns value, first and second derivative at ``t``.
    """
    s1, d11, d12 = _smoothstep((t - a) / ramp)
    s2, d21, d22 = _smoothstep((b - t) / ramp)
    v = s1 * s2
    d1 = d11 / ramp * s2 - s1 * d21 / ramp
    d2 = d12 / ramp**2 * s2 - 2 * d11 * d21 / ramp**2 + s1 * d22 / ramp**2
    return v, d1, d2


def _static_knots(t_start, t_end, lat, lon, alt, roll, pitch, heading, n_env=0):
    nk = int(round((t_end - t_start) / KNOT_DT_S)) + 1
    vals = np.zeros((6 + n_env, nk))
    vals[0], vals[1], vals[2] = lat, lon, alt
    vals[3], vals[4], vals[5] = roll, pitch, heading
    return nk, vals, np.zeros_like(vals), np.zeros_like(vals)


def stationary_trajectory(lat_rad, lon_rad, alt_m, duration_s, roll_rad=0.0, pitch_rad=0.0,
                          heading_rad=0.0, t_start_s=0.0) -> Trajectory:
    """At rest on the rotating Earth: ω_ib = C_bn ω_ie, f = −C_bn g."""
    t_end = t_start_s + np.ceil(duration_s / KNOT_DT_S) * KNOT_DT_S
    _, v, d1, d2 = _static_knots(t_start_s, t_end, lat_rad, lon_rad, alt_m, roll_rad, pitch_rad, heading_rad)
    return from_knots(t_start_s, float(t_end), t_start_s, KNOT_DT_S, v, d1, d2,
                      info={"kind": "stationary"})


def coning_trajectory(alpha_rad, omega_rad_s, lat_rad, lon_rad, alt_m, duration_s,
                      heading_rad=0.0, t_start_s=0.0) -> Trajectory:
    """Classical coning (half-cone angle α, rate Ω) at a fixed point.

    Body rate relative to the level frame: Ω (cos α − 1, −sin α sin Ωt, sin α cos Ωt);
    the gyros also see the Earth rate.
    """
    traj = stationary_trajectory(lat_rad, lon_rad, alt_m, duration_s, heading_rad=heading_rad,
                                 t_start_s=t_start_s)
    traj.cone_alpha_rad = float(alpha_rad)
    traj.cone_omega_rad_s = float(omega_rad_s)
    traj.info = {"kind": "coning", "alpha_rad": float(alpha_rad), "omega_rad_s": float(omega_rad_s)}
    return traj


def build_lab_trajectory(plan, rng: np.random.Generator | None = None) -> Trajectory:
    """The truth trajectory of a motion-table plan (aircraft ``LAB``).

    ``rng`` is accepted for symmetry with flights; table profiles are deterministic.
    """
    t0 = -plan.alignment.duration_s
    t = 0.0
    windows = []          # (a, b, ramp) per envelope
    terms: list[Term] = []
    segments = [{"leg": 0, "type": "alignment", "t_start_s": t0, "t_end_s": 0.0}]
    for leg in plan.legs:
        P = leg.params
        if leg.type == "static":
            dur = P["duration_s"]
        elif leg.type == "sine":
            dur = P["duration_s"]
            f = P["freq_hz"]
            ramp = float(min(max(2.0, np.ceil(2.0 / f)), max(dur / 4, 1.0)))
            windows.append((t, t + dur, ramp))
            _sine_terms(terms, P["axes"], f, P["amplitude_rad"], t, len(windows) - 1, leg.type)
        else:  # sweep
            freqs = np.arange(P["f_start_hz"], P["f_stop_hz"] + 1e-9, P["step_hz"])
            dwell = P["dwell_s"]
            for j, f in enumerate(freqs):
                amp = min(P["amplitude_rad"], P["rate_limit_rad_s"] / (2 * np.pi * f))
                ramp = float(min(2.0, dwell / 4))
                ta = t + j * dwell
                windows.append((ta, ta + dwell, ramp))
                _sine_terms(terms, P["axes"], f, amp, ta, len(windows) - 1, f"sweep {f:g} Hz")
            dur = dwell * len(freqs)
        segments.append({"leg": leg.index, "type": leg.type, "t_start_s": t, "t_end_s": t + dur})
        t += dur
    t_end = float(np.ceil(t / KNOT_DT_S) * KNOT_DT_S)
    alt = plan.start_alt_m + TABLE_HEIGHT_M
    nk, vals, d1, d2 = _static_knots(t0, t_end, plan.start_lat_rad, plan.start_lon_rad, alt,
                                     0.0, 0.0, plan.alignment.heading_rad, n_env=len(windows))
    tk = t0 + KNOT_DT_S * np.arange(nk)
    for e, (a, b, ramp) in enumerate(windows):
        vals[6 + e], d1[6 + e], d2[6 + e] = window(tk, a, b, ramp)
    return from_knots(t0, t_end, t0, KNOT_DT_S, vals, d1, d2, terms=terms, segments=segments,
                      plan=plan, marks=[], info={"kind": "lab"})


def _sine_terms(terms, axes, f_hz, amp_rad, t_a, env, label):
    """A sin(ω(t − t_a) − k·π/2) on the k-th listed axis, as a·sin ωt + b·cos ωt."""
    w = 2 * np.pi * f_hz
    for k, ax in enumerate(axes):
        ph = -w * t_a - k * np.pi / 2
        a = np.zeros(6)
        b = np.zeros(6)
        a[_AXIS_CH[ax]] = amp_rad * np.cos(ph)
        b[_AXIS_CH[ax]] = amp_rad * np.sin(ph)
        terms.append(Term(w, a, b, env, label))
