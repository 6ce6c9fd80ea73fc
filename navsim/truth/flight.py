"""Helicopter flights: the nominal kinematics that shape a truth trajectory.

A small guidance-and-dynamics model (numba, 20 Hz) flies the plan's legs: speed, turn
rate and climb rate follow rate-limited references through critically damped
second-order responses, so acceleration is continuous; the aircraft steers by pursuit
toward each target; turns are coordinated (bank = atan(V·r/g)); pitch varies with
speed and longitudinal acceleration.  Its output is sampled at the 1-s knots (values
and derivatives) and becomes the piecewise-quintic truth of :mod:`navsim.truth.trajectory`;
the nominal model's own accuracy does not matter, only its smoothness.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navsim.plans import PlanError
from navsim.truth.trajectory import KNOT_DT_S, Term, fd_derivatives, from_knots
from tetradcore import earth
from tetradcore.units import DEG_RAD, G0_MPS2

FINE_DT_S = 0.05                 #: step of the nominal model, s (KNOT_DT_S / 20)
#: Flight time the nominal model's first buffer holds, s (a longer flight takes a second pass).
TYPICAL_FLIGHT_S = 4 * 3600.0
#: The longest a run (alignment and flight) may span, s: the time code is a time of day
#: (docs/format.md section 5).
MAX_RUN_S = 24 * 3600.0
SENSOR_HEIGHT_M = 1.2            #: sensor assembly above the ground when on the skids
LANDED_PITCH_RAD = 1.5 * DEG_RAD  #: attitude on the skids / in the hover
HOVER_PITCH_RAD = 1.5 * DEG_RAD
PITCH_PER_MPS = -3.5 * DEG_RAD / 46.0   #: nose-down trim with speed (−3.5° at 90 kt)
ACCEL_MAX_MPS2 = 0.8             #: longitudinal acceleration limit
VZ_ACCEL_MAX_MPS2 = 0.4          #: vertical acceleration limit
TURN_ACC_MAX_RAD_S2 = 1.0 * DEG_RAD   #: turn-rate change limit (roll-in), rad/s²
TURN_RATE_MAX_RAD_S = 3.0 * DEG_RAD   #: pursuit-steering turn-rate limit
W_V, W_Z, W_R = 1.0, 1.0, 1.5    #: natural frequencies of the tracking responses, rad/s
LAND_OFF_NOSE_RAD = 30.0 * DEG_RAD   #: landing point this far off the nose: turn toward it first
LAND_REACHED_M = 60.0            #: the approach ends (hover, let-down) only this close to the point

# leg codes of the numba model
GROUND, TAKEOFF, HOVER, CLIMB, CRUISE, TURN, LAND = range(7)
_CODES = {"ground": GROUND, "takeoff": TAKEOFF, "hover": HOVER, "climb": CLIMB,
          "descend": CLIMB, "cruise": CRUISE, "turn360": TURN, "land": LAND}


@njit(cache=True)
def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def _ratelim(ref, cmd, k, lim, dt):
    d = k * (cmd - ref)
    if d > lim:
        d = lim
    elif d < -lim:
        d = -lim
    return ref + d * dt


@njit(cache=True)
def _zcmd_to(target, h, lim, gain):
    """Climb-rate command toward ``target``: proportional, at most ``lim``, and never
    faster than the vertical acceleration limit can stop within the remaining height
    (with a margin for the tracking lag), so a let-down does not overshoot the ground."""
    e = target - h
    v = min(lim, gain * abs(e), 0.5 * np.sqrt(2.0 * VZ_ACCEL_MAX_MPS2 * abs(e)))
    return v if e >= 0.0 else -v


@njit(cache=True)
def _dyn_step(lat, lon, h, V, Vd, Vref, chi, r, rd, rref, vz, vzd, vzref, vcmd, rcmd, zcmd, rm, rn, dt):
    """One step of the nominal dynamics: rate-limited references, critically damped
    tracking of speed V, turn rate r and climb rate vz (each with its derivative),
    then the kinematics on the ellipsoid (radii rm, rn at the current latitude)."""
    Vref = _ratelim(Vref, vcmd, 0.5, ACCEL_MAX_MPS2, dt)
    Va = W_V * W_V * (Vref - V) - 2.0 * W_V * Vd
    rref = _ratelim(rref, rcmd, 1.0, TURN_ACC_MAX_RAD_S2, dt)
    ra = W_R * W_R * (rref - r) - 2.0 * W_R * rd
    vzref = _ratelim(vzref, zcmd, 0.5, VZ_ACCEL_MAX_MPS2, dt)
    za = W_Z * W_Z * (vzref - vz) - 2.0 * W_Z * vzd
    V += Vd * dt + 0.5 * Va * dt * dt
    Vd += Va * dt
    r += rd * dt + 0.5 * ra * dt * dt
    rd += ra * dt
    vz += vzd * dt + 0.5 * za * dt * dt
    vzd += za * dt
    chi += r * dt
    lat += V * np.cos(chi) / (rm + h) * dt
    lon += V * np.sin(chi) / ((rn + h) * np.cos(lat)) * dt
    h += vz * dt
    return lat, lon, h, V, Vd, Vref, chi, r, rd, rref, vz, vzd, vzref


@njit(cache=True)
def _fly(legs, lat0, lon0, h0, chi0, t0, dt, nmax, out, leg_t):
    """Integrate the nominal model; returns the number of samples written.

    ``legs (n, 12)``: code, duration, lat, lon, ground alt, speed, alt command (NaN:
    keep), rate, sign, hover height, approach speed, (unused).
    ``out (nmax, 12)``: t, lat, lon, h, V, Vdot, chi, r, vz, air, leg, hground.
    ``leg_t (n, 2)``: start and end time of each leg.
    """
    lat, lon, h, chi = lat0, lon0, h0, chi0
    V = 0.0
    Vd = 0.0
    Vref = 0.0
    r = 0.0
    rd = 0.0
    rref = 0.0
    vz = 0.0
    vzd = 0.0
    vzref = 0.0
    hg = h0                   # current ground (sensor) height reference
    onground = True
    t = t0
    k = 0
    nlegs = legs.shape[0]
    speed_cmd = 0.0
    alt_cmd = h0
    for il in range(nlegs):
        code = int(legs[il, 0])
        leg_t[il, 0] = t
        tl = 0.0
        turned = 0.0
        phase = 0
        if code == TAKEOFF:
            alt_cmd = hg + legs[il, 9]
        elif code == CLIMB:
            alt_cmd = legs[il, 6]
        elif code == CRUISE:
            speed_cmd = legs[il, 5]
            if not np.isnan(legs[il, 6]):
                alt_cmd = legs[il, 6]
        elif code == HOVER:
            speed_cmd = 0.0
        elif code == LAND:
            speed_cmd = legs[il, 10]
        hold_t = 0.0
        done = False
        while not done and k < nmax:
            # ---- guidance: commands for speed, turn rate, climb rate
            rm, rn = earth.radii_m(lat)
            vcmd = speed_cmd
            rcmd = 0.0
            zcmd = 0.0
            rate = legs[il, 7]
            if code == GROUND:
                if tl >= legs[il, 1]:
                    done = True
            elif code == TAKEOFF:
                onground = False
                zcmd = min(rate, max(-rate, 0.4 * (alt_cmd - h)))
                vcmd = 0.0
                if abs(alt_cmd - h) < 0.05 and abs(vz) < 0.02:
                    done = True
            elif code == HOVER:
                vcmd = 0.0
                zcmd = min(1.5, max(-1.5, 0.3 * (alt_cmd - h)))
                if tl >= legs[il, 1]:
                    done = True
            elif code == CLIMB:
                zcmd = min(rate, max(-rate, 0.3 * (alt_cmd - h)))
                if abs(alt_cmd - h) < 0.3 and abs(vz) < 0.05:
                    done = True
            elif code == CRUISE or code == LAND:
                dn = (legs[il, 2] - lat) * (rm + h)
                de = _wrap(legs[il, 3] - lon) * (rn + h) * np.cos(lat)
                dist = np.sqrt(dn * dn + de * de)
                along = dn * np.cos(chi) + de * np.sin(chi)
                if code == CRUISE:
                    zcmd = min(rate, max(-rate, 0.3 * (alt_cmd - h)))
                    if dist > 30.0:
                        err = _wrap(np.arctan2(de, dn) - chi)
                        rcmd = min(TURN_RATE_MAX_RAD_S, max(-TURN_RATE_MAX_RAD_S, 0.15 * err))
                    if along <= 0.0 and dist < 300.0:
                        done = True
                else:
                    hover_alt = legs[il, 4] + SENSOR_HEIGHT_M + legs[il, 9]
                    if phase == 0:
                        # approach: descend toward hover height, decelerate to the point
                        # glide slope of about 6 deg down to the hover height over the point
                        togo = along
                        vturn = legs[il, 10]
                        if dist > 40.0:
                            err = _wrap(np.arctan2(de, dn) - chi)
                            rcmd = min(TURN_RATE_MAX_RAD_S, max(-TURN_RATE_MAX_RAD_S, 0.15 * err))
                            if abs(err) > LAND_OFF_NOSE_RAD:
                                # the point is abeam or behind (after a turn over another
                                # point): slow down and turn toward it, on a turn radius of
                                # at most a quarter of the distance, and keep the height
                                togo = dist
                                vturn = max(0.25 * TURN_RATE_MAX_RAD_S * dist, legs[il, 10] * np.cos(err))
                        h_des = min(max(alt_cmd, hover_alt), hover_alt + 0.1 * max(togo, 0.0))
                        zcmd = _zcmd_to(h_des, h, 3.0, 0.08)
                        vcmd = min(legs[il, 10], vturn, np.sqrt(2.0 * 0.35 * max(togo, 0.0)))
                        if along < 1.0 and V < 0.3 and dist < LAND_REACHED_M:
                            phase = 1
                            hold_t = 0.0
                            # over the landing point: its ground is the reference of the
                            # air/ground envelopes (turbulence fades in the last metres)
                            hg = legs[il, 4] + SENSOR_HEIGHT_M
                    elif phase == 1:
                        # settle in the hover, then let down
                        vcmd = 0.0
                        zcmd = _zcmd_to(hover_alt, h, 2.5, 0.08)
                        hold_t += dt
                        if hold_t > 8.0 and abs(hover_alt - h) < 0.3:
                            phase = 2
                    elif phase == 2:
                        gnd = legs[il, 4] + SENSOR_HEIGHT_M
                        vcmd = 0.0
                        zcmd = _zcmd_to(gnd, h, 0.6, 0.08) - 0.002
                        if h - gnd < 0.002 and abs(vz) < 0.01:
                            phase = 3
                            hold_t = 0.0
                            hg = gnd
                            onground = True
                            V = 0.0
                            Vd = 0.0
                            Vref = 0.0
                            vz = 0.0
                            vzd = 0.0
                            vzref = 0.0
                            r = 0.0
                            rd = 0.0
                            rref = 0.0
                            h = gnd
                            alt_cmd = gnd
                    else:
                        hold_t += dt
                        if hold_t >= legs[il, 1]:
                            done = True
            elif code == TURN:
                zcmd = min(1.5, max(-1.5, 0.3 * (alt_cmd - h)))
                rcmd = legs[il, 8] * rate
                if abs(turned) >= 2.0 * np.pi:
                    done = True
            # ---- dynamics: rate-limited references, critically damped tracking
            if not onground:
                chi_old = chi
                (lat, lon, h, V, Vd, Vref, chi, r, rd, rref, vz, vzd, vzref) = _dyn_step(
                    lat, lon, h, V, Vd, Vref, chi, r, rd, rref, vz, vzd, vzref, vcmd, rcmd, zcmd, rm, rn, dt)
                turned += chi - chi_old
            air = min(1.0, max(0.0, (h - hg) / 3.0))
            out[k, 0] = t
            out[k, 1] = lat
            out[k, 2] = lon
            out[k, 3] = h
            out[k, 4] = V
            out[k, 5] = Vd
            out[k, 6] = chi
            out[k, 7] = r
            out[k, 8] = vz
            out[k, 9] = air
            out[k, 10] = il
            out[k, 11] = hg
            k += 1
            t += dt
            tl += dt
        leg_t[il, 1] = t
    return k


def _legs_array(plan):
    rows = []
    for leg in plan.legs:
        P = leg.params
        row = np.full(12, np.nan)
        row[0] = _CODES[leg.type]
        row[1] = P.get("duration_s", 0.0)
        if leg.target is not None:
            row[2], row[3], row[4] = leg.target
        row[5] = P.get("speed_mps", np.nan)
        row[6] = P.get("alt_m", np.nan)
        row[7] = P.get("rate_mps", P.get("rate_rad_s", 0.0))
        row[8] = P.get("sign", 1.0)
        row[9] = P.get("hover_m", 10.0 * 0.3048)
        row[10] = P.get("approach_mps", np.nan)
        rows.append(row)
    return np.array(rows)


def _check_sequence(plan):
    """Plan-level checks that need the order of the legs (raise PlanError)."""
    air = False
    for leg in plan.legs:
        where = f"{plan.source}: leg {leg.index} ({leg.type})"
        if leg.type == "takeoff":
            if air:
                raise PlanError(f"{where}: already airborne")
            air = True
        elif leg.type == "ground":
            if air:
                raise PlanError(f"{where}: the aircraft is airborne (land first)")
        elif leg.type == "land":
            if not air:
                raise PlanError(f"{where}: the aircraft is on the ground (take off first)")
            air = False
        elif not air:
            raise PlanError(f"{where}: the aircraft is on the ground (add a takeoff leg first)")
    if air:
        raise PlanError(f"{plan.source}: leg {plan.legs[-1].index} ({plan.legs[-1].type}): "
                        "the plan must end on the ground (add a land leg)")


def build_flight_trajectory(plan, rng: np.random.Generator):
    """The truth trajectory of a helicopter flight plan."""
    _check_sequence(plan)
    legs = _legs_array(plan)
    al = plan.alignment
    h0 = plan.start_alt_m + SENSOR_HEIGHT_M
    # ground wait for the alignment, then the legs
    legs = np.vstack([[GROUND, al.duration_s] + [np.nan] * 10, legs])
    t0 = -al.duration_s
    # the nominal model is integrated into a buffer sized for a typical flight, then
    # (only when that is too short) for twice that, up to the longest run a tape allows
    # (docs/format.md: a run never spans more than 24 h, the time code's day): the result
    # does not depend on the buffer, only the memory does (96 bytes per 0.05 s)
    leg_t = np.zeros((legs.shape[0], 2))
    span_s = TYPICAL_FLIGHT_S
    while True:
        nmax = int((al.duration_s + span_s) / FINE_DT_S)
        out = np.empty((nmax, 12))
        leg_t[:] = 0.0
        n = _fly(legs, plan.start_lat_rad, plan.start_lon_rad, h0, al.heading_rad, t0, FINE_DT_S, nmax, out,
                 leg_t)
        if n < nmax:
            break
        if span_s >= MAX_RUN_S - al.duration_s:
            raise PlanError(f"{plan.source}: the run (alignment and flight) does not end within "
                            f"{MAX_RUN_S / 3600:.0f} h, the longest a run may span "
                            "(a cruise leg whose target cannot be reached?)")
        span_s = min(2.0 * span_s, MAX_RUN_S - al.duration_s)
    # pad on the ground to a whole knot beyond the end (in the buffer when it has room)
    t_end = t0 + np.ceil((out[n - 1, 0] - t0) / KNOT_DT_S + 1e-9) * KNOT_DT_S + KNOT_DT_S
    npad = int(round((t_end - out[n - 1, 0]) / FINE_DT_S)) + 3
    if n + npad <= nmax:
        fine = out[:n + npad]
    else:
        fine = np.empty((n + npad, 12))
        fine[:n] = out[:n]
    del out
    fine[n:] = fine[n - 1]
    fine[n:, 0] = fine[n - 1, 0] + FINE_DT_S * np.arange(1, npad + 1)
    t = fine[:, 0]
    # check turn360 legs start over their landmark
    for i, leg in enumerate(plan.legs, start=1):
        if leg.type == "turn360":
            j = int(np.searchsorted(t, leg_t[i, 0]))
            rm, rn = earth.radii_m(fine[j, 1])
            dn = (leg.target[0] - fine[j, 1]) * rm
            de = (leg.target[1] - fine[j, 2]) * rn * np.cos(fine[j, 1])
            d = float(np.hypot(dn, de))
            if d > 300.0:
                raise PlanError(f"{plan.source}: leg {leg.index} (turn360): the aircraft is {d:.0f} m "
                                "from the turn point (add a cruise leg to it first)")
    return _assemble(plan, rng, fine, leg_t)


def _smooth01(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10 - 15 * x + 6 * x * x)


def _assemble(plan, rng, fine, leg_t):
    t = fine[:, 0]
    lat, lon, h, V, Vd, chi, r = (fine[:, i] for i in range(1, 8))
    air = _smooth01(fine[:, 9])
    roll = np.arctan(V * r / G0_MPS2)
    pitch = HOVER_PITCH_RAD + PITCH_PER_MPS * V - np.arctan(Vd / G0_MPS2)
    al = plan.alignment
    vib = plan.vibration
    rotor_on = np.ones_like(t) if al.rotor else _smooth01(t / 30.0)
    env_rotor = rotor_on * (vib.ground_ratio + (1.0 - vib.ground_ratio) * air)
    env_air = air
    env_ground = 1.0 - air
    chans = [lat, lon, h, roll, pitch, chi, env_rotor, env_air, env_ground]
    t0 = t[0]
    step = int(round(KNOT_DT_S / FINE_DT_S))
    # fine samples at the knots (the fine grid starts on the first knot)
    idx = np.arange(0, t.size, step)
    nk = idx.size
    t_end = t0 + (nk - 1) * KNOT_DT_S
    vals = np.empty((len(chans), nk))
    d1 = np.empty_like(vals)
    d2 = np.empty_like(vals)
    for c, y in enumerate(chans):
        y0 = y[0]
        vals[c] = y[idx]
        d1[c], d2[c] = fd_derivatives(y - y0, FINE_DT_S, at=idx)
    # the ends: at rest on the ground
    d1[:, 0] = d2[:, 0] = 0.0
    d1[:, -1] = d2[:, -1] = 0.0
    terms = _terms(plan, rng, lat[0], h[0])
    segments = [{"leg": 0, "type": "alignment", "t_start_s": float(leg_t[0, 0]), "t_end_s": float(leg_t[0, 1])}]
    for i, leg in enumerate(plan.legs, start=1):
        segments.append({"leg": leg.index, "type": leg.type, "t_start_s": float(leg_t[i, 0]),
                         "t_end_s": float(leg_t[i, 1])})
    marks = _marks(plan, fine, leg_t)
    traj = from_knots(t0, float(t_end), t0, KNOT_DT_S, vals, d1, d2, terms=terms,
                      marks=marks, segments=segments, plan=plan,
                      info={"kind": "flight", "envelopes": ["rotor", "air", "ground"]})
    return traj


def _marks(plan, fine, leg_t):
    marks = []
    t = fine[:, 0]
    for i, leg in enumerate(plan.legs, start=1):
        if not leg.mark or leg.landmark is None:
            continue
        a, b = np.searchsorted(t, [leg_t[i, 0], leg_t[i, 1]])
        if leg.type == "turn360":
            a, b = max(a - 200, 0), min(a + 200, t.size)   # the pass over the point at turn entry
        seg = fine[a:max(b, a + 1)]
        rm, rn = earth.radii_m(leg.target[0])
        dn = (seg[:, 1] - leg.target[0]) * rm
        de = (seg[:, 2] - leg.target[1]) * rn * np.cos(leg.target[0])
        d = np.hypot(dn, de)
        if leg.type == "land":
            # at touchdown: the first sample back on the ground
            on = np.nonzero((seg[:, 3] - seg[:, 11]) < 0.01)[0]
            j = int(on[0]) if on.size else int(np.argmin(d))
        else:
            j = int(np.argmin(d))
        tm = float(seg[j, 0])
        if not any(n == leg.landmark and abs(tm - t0) < 30.0 for t0, n in marks):
            marks.append((tm, int(leg.landmark)))
    return marks


def _phase_pairs(rng, K):
    ph = rng.uniform(0.0, 2.0 * np.pi, size=(K, 6))
    return np.sin(ph), np.cos(ph)


def _terms(plan, rng, lat0, h0):
    """Rotor vibration, flight turbulence and ground gusts as perturbation terms."""
    rm, rn = earth.radii_m(lat0)
    # displacement (north, east, down metres) -> channel units (lat, lon, h)
    to_ch = np.array([1.0 / (rm + h0), 1.0 / ((rn + h0) * np.cos(lat0)), -1.0])
    terms: list[Term] = []
    vib, tu, al = plan.vibration, plan.turbulence, plan.alignment

    def add(omega, ang_amp_rad, lin_amp_m, env, label):
        s, c = _phase_pairs(rng, 1)
        amp = np.concatenate([lin_amp_m * to_ch, np.full(3, ang_amp_rad)])
        terms.append(Term(float(omega), amp * s[0], amp * c[0], env, label))

    # rotor: 2/rev and 4/rev, angular rate amplitude and linear acceleration amplitude
    for harm, ratio in ((1.0, 1.0), (2.0, vib.four_per_rev)):
        w = 2 * np.pi * vib.rotor_hz * harm
        ang = ratio * vib.angular_deg_s * DEG_RAD / w
        lin = ratio * vib.linear_g * G0_MPS2 / w**2
        if ang > 0 or lin > 0:
            add(w, ang, lin, 0, f"rotor {2 * int(harm)}/rev")
    # flight turbulence: K shared frequencies, independent phases per axis
    K = tu.components
    if K and (tu.attitude_deg > 0 or tu.linear_mps2 > 0):
        f = np.exp(rng.uniform(np.log(tu.band_hz[0]), np.log(tu.band_hz[1]), K))
        # the airframe's attitude response rolls off above the break frequency (first-order
        # low pass in amplitude), so turbulence rates stay below the rotor 2/rev line at
        # 1-2 Hz as in the report's spectra; the weights keep the rms attitude at
        # attitude_deg per axis
        shape = 1.0 / (1.0 + (f / tu.break_hz) ** 2)
        weight = shape * np.sqrt(2.0 / np.sum(shape**2))
        for fk, wk in zip(f, weight):
            w = 2 * np.pi * fk
            add(w, tu.attitude_deg * DEG_RAD * wk,
                tu.linear_mps2 * np.sqrt(2.0 / K) / w**2, 1, "turbulence")
    # gusts on the skids (ground): 4 components, 0.5-3 Hz
    if al.gust_deg > 0 or al.gust_mps2 > 0:
        Kg = 4
        f = np.exp(rng.uniform(np.log(0.5), np.log(3.0), Kg))
        for fk in f:
            w = 2 * np.pi * fk
            add(w, al.gust_deg * DEG_RAD * np.sqrt(2.0 / Kg), al.gust_mps2 * np.sqrt(2.0 / Kg) / w**2,
                2, "ground gust")
    return terms
