"""The CPU1 frame loop (njit): alignment frames at 20 Hz, then navigation at 40 Hz.

Called by :func:`navsim.cpu1.run_cpu1`, which prepares every input; see that module
and docs/cpu1.md for the meaning of each step.  The loop's inputs and outputs are
``typing.NamedTuple`` s of arrays and scalars, which numba compiles as tuples with
named, statically typed members:

- :class:`SensorInputs`: the cumulative 160-Hz counts, the barometric altitude and
  the numbers of alignment and navigation frames;
- :class:`Compensation`: the compensation coefficients (scale, bias), the least-squares
  solution matrices, parity vectors and count weights, the accelerometer lever arms
  of the size-effect compensation;
- :class:`LoopSettings`: gains and thresholds: the gyrocompassing gain schedule,
  the voting thresholds, the vertical-loop gains and the algorithm switches;
- :class:`InitialState`: position, attitude and velocity at the start, sensors
  excluded at power-up;
- :class:`FailureInjection`: the simulated failure (sensor column, kind, magnitude,
  onset sample);
- :class:`FrameOutputs`: one element (or row) per frame of every output, filled in
  place by :func:`run_frames`; :func:`empty_outputs` allocates it;
- :class:`LoopState`: everything the loop carries from frame to frame (updated in place,
  :func:`new_loop_state` before the first frame), so that a run can be fed a stretch of
  samples at a time (``SensorInputs.sample0``) with the result of feeding it whole.

Every member is typed exactly (float64 arrays and floats, int64, bool) by the
constructors in :mod:`navsim.cpu1.computer`, so that one compiled specialization
serves every call.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from navsim.cpu1.align import align_update, level_matrix
from navsim.cpu1.kernel import frame_increments, matmul3, orthonormalize, rotvec_to_mat
from navsim.cpu1.navigate import mat_ew_init, nav_step, wander_position
from tapeformat.layout import MODE_BITS
from tetradcore import earth
from tetradcore.assembly.redundancy import FAIL_KINDS

#: :attr:`FailureInjection.kind` codes (tetradcore.assembly.redundancy.FAIL_KINDS).
FAIL_BIAS, FAIL_SCALE, FAIL_OPEN, FAIL_HARDOVER = (FAIL_KINDS[k] for k in (
    "bias", "scale", "open", "hardover"))

#: Least significant bits of the MODE word's fields (tapeformat.layout.MODE_BITS).
_MODE_LSB = {name: lsb for name, lsb, _ in MODE_BITS}
_NAV, _TETRAD, _GDET, _ADET, _EXG, _EXA, _SIM_G, _SIM_A, _BARO = (_MODE_LSB[k] for k in (
    "nav", "tetrad", "gyro_fail_detected", "accel_fail_detected", "excluded_gyro",
    "excluded_accel", "sim_gyro_fail", "sim_accel_fail", "baro_stab"))


class SensorInputs(NamedTuple):
    """The sensor data of one run.

    Attributes
    ----------
    counts : (m+1, 8) float64 cumulative counts, gyro 1-4 then accelerometer 1-4, of
        samples ``sample0 .. sample0 + m`` of the run (the whole run: ``sample0 = 0``).
    baro_alt_m : (m+1,) float64 barometric altitude at the same samples, m.
    baro_on : bool, baro-inertial stabilization of the vertical channel.
    n_align_frames : int, 20-Hz alignment frames (8 samples each), first.
    n_nav_frames : int, 40-Hz navigation frames (4 samples each), after them.
    h_s : float, sample interval, s.
    sample0 : int, the run's sample index of ``counts[0]``.
    """

    counts: np.ndarray
    baro_alt_m: np.ndarray
    baro_on: bool
    n_align_frames: int
    n_nav_frames: int
    h_s: float
    sample0: int


class Compensation(NamedTuple):
    """Sensor compensation, least-squares solution and parity of the assembly.

    Attributes
    ----------
    scale : (8,) SI increment per count (rad, m/s).
    bias : (8,) bias compensation, rad/s and m/s².
    quant : bool, readout-hysteresis quantization compensation.
    mg, ma : (5, 3, 4) gyro and accelerometer solution matrices (row 0 tetrad, row
        k sensor k excluded).
    vg, va : (4,) gyro and accelerometer parity vectors.
    wg, wa : float, gyro and accelerometer count weights (rad, m/s per count).
    aaxes : (4, 3) accelerometer input axes, Tetrad frame.
    lever_m : (4, 3) accelerometer positions, m (zeros when ``size_on`` is False).
    size_on : bool, accelerometer size-effect compensation.
    """

    scale: np.ndarray
    bias: np.ndarray
    quant: bool
    mg: np.ndarray
    ma: np.ndarray
    vg: np.ndarray
    va: np.ndarray
    wg: float
    wa: float
    aaxes: np.ndarray
    lever_m: np.ndarray
    size_on: bool


class LoopSettings(NamedTuple):
    """Gains, thresholds and algorithm switches.

    Attributes
    ----------
    align_gains : (max(n_align_frames, 1), 3) gyrocompassing gains per alignment frame.
    level_frames : int, coarse-level frames at the start of alignment.
    gyro_thresholds, accel_thresholds : (3,) voting-threshold coefficients
        (constant, per s, per s²) of the squared parity sum.
    k1, k2, k3 : float, vertical-loop gains (1/s, 1/s², 1/s³).
    coning : bool, coning and sculling compensation.
    ortho_every : int, orthonormalize the direction cosines every this many frames.
    tetrad : bool, least squares of four sensors (False: triad, sensors 1-3).
    """

    align_gains: np.ndarray
    level_frames: int
    gyro_thresholds: np.ndarray
    accel_thresholds: np.ndarray
    k1: float
    k2: float
    k3: float
    coning: bool
    ortho_every: int
    tetrad: bool


class InitialState(NamedTuple):
    """The state entered before the run.

    Attributes
    ----------
    lat_rad, lon_rad, alt_m : float, initial position.
    mat_nb : (3, 3) body-to-NED direction cosines (navigation without alignment).
    vel_ned_mps : (3,) velocity (navigation without alignment).
    excluded_gyro, excluded_accel : int, sensor switched out at power-up (0 none, 1-4).
    """

    lat_rad: float
    lon_rad: float
    alt_m: float
    mat_nb: np.ndarray
    vel_ned_mps: np.ndarray
    excluded_gyro: int
    excluded_accel: int


class FailureInjection(NamedTuple):
    """CPU1's failure-simulation software.

    Attributes
    ----------
    column : int, count column 0-7 of the failed sensor (-1: no failure).
    kind : int, ``FAIL_BIAS``, ``FAIL_SCALE``, ``FAIL_OPEN``, ``FAIL_HARDOVER`` (0 none).
    magnitude : float, bias step (rad/s or m/s²), scale-factor step, or hard-over
        counts per 40-Hz frame.
    onset_sample : int, the failure acts on sample intervals starting at this index.
    """

    column: int
    kind: int
    magnitude: float
    onset_sample: int


class FrameOutputs(NamedTuple):
    """The loop's outputs, one element (or row) per frame; SI units, angles rad.

    The float members are the :class:`navsim.cpu1.Cpu1Output` fields of the same
    names; the int64 members are converted there (``mode`` to uint16, the flags to
    bool, the exclusions to int8).
    """

    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    baro_alt_m: np.ndarray
    vn_mps: np.ndarray
    ve_mps: np.ndarray
    vu_mps: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    heading_rad: np.ndarray
    wander_rad: np.ndarray
    rate_b_rad_s: np.ndarray        #: (n, 3)
    f_b_mps2: np.ndarray            #: (n, 3)
    gpar_counts: np.ndarray
    apar_counts: np.ndarray
    gpar10_counts: np.ndarray
    apar10_counts: np.ndarray
    heading_est_rad: np.ndarray
    ground_speed_mps: np.ndarray
    track_rad: np.ndarray
    gpar_sum_counts: np.ndarray
    apar_sum_counts: np.ndarray
    mat_lb: np.ndarray              #: (n, 3, 3) level-to-body C^b_n
    mode: np.ndarray                #: int64 MODE word
    gyro_fail_detected: np.ndarray  #: int64 0/1
    accel_fail_detected: np.ndarray  #: int64 0/1
    excluded_gyro: np.ndarray       #: int64 0-4
    excluded_accel: np.ndarray      #: int64 0-4
    sample_index: np.ndarray        #: int64, sample at the end of the frame


_INT_OUTPUTS = ("mode", "gyro_fail_detected", "accel_fail_detected", "excluded_gyro",
                "excluded_accel", "sample_index")
_SHAPES = {"rate_b_rad_s": (3,), "f_b_mps2": (3,), "mat_lb": (3, 3)}


def empty_outputs(n_frames: int) -> FrameOutputs:
    """:class:`FrameOutputs` for ``n_frames`` frames (floats NaN, integers 0)."""
    arrays = {}
    for name in FrameOutputs._fields:
        shape = (n_frames, *_SHAPES.get(name, ()))
        arrays[name] = (np.zeros(shape, np.int64) if name in _INT_OUTPUTS
                        else np.full(shape, np.nan))
    return FrameOutputs(**arrays)


class LoopState(NamedTuple):
    """Everything the frame loop carries from one frame to the next (so that a run can
    be fed to :func:`run_frames` a stretch of samples at a time with the same result).

    Attributes
    ----------
    ints : (8,) int64: next frame, its first sample, gyro and accelerometer failure
        detected, gyro and accelerometer excluded (0-4).
    floats : (4,) float64: gyro and accelerometer parity sums, the wander angle at the
        switch to navigation.
    The arrays are the loop's working and navigation state (names as in
    :func:`run_frames`): sub-sample sums, readout signs, rate history, alignment
    attitude and filter, navigation direction cosines and velocity, parity windows.
    """

    ints: np.ndarray
    floats: np.ndarray
    sub: np.ndarray
    msum: np.ndarray
    qsign: np.ndarray
    dth: np.ndarray
    dv: np.ndarray
    phi: np.ndarray
    dvb: np.ndarray
    wk: np.ndarray
    wv: np.ndarray
    tmp: np.ndarray
    tmp2: np.ndarray
    rg10: np.ndarray
    ra10: np.ndarray
    w_prev: np.ndarray
    c_b0b: np.ndarray
    dv_b0: np.ndarray
    t_hat: np.ndarray
    om: np.ndarray
    v0: np.ndarray
    c_wb: np.ndarray
    c_ew: np.ndarray
    vel: np.ndarray
    vc: np.ndarray
    c_nb: np.ndarray
    mframe: np.ndarray
    thf: np.ndarray
    vf: np.ndarray


#: :attr:`LoopState.ints` slots.
_K, _I0, _GD, _AD, _XG, _XA = range(6)
#: :attr:`LoopState.floats` slots.
_SG, _SA, _PSI0 = range(3)
_STATE_SHAPES = {"sub": (4, 8), "msum": (8,), "qsign": (8,), "dth": (4, 3), "dv": (4, 3), "phi": (3,),
                 "dvb": (3,), "wk": (4, 3, 3), "wv": (4, 3), "tmp": (3, 3), "tmp2": (3, 3), "rg10": (10,),
                 "ra10": (10,), "w_prev": (3, 3), "c_b0b": (3, 3), "dv_b0": (3,), "t_hat": (3, 3),
                 "om": (2,), "v0": (2,), "c_wb": (3, 3), "c_ew": (3, 3), "vel": (3,), "vc": (2,),
                 "c_nb": (3, 3), "mframe": (8,), "thf": (3,), "vf": (3,)}


def new_loop_state(init) -> LoopState:
    """The loop's state before the first frame (:class:`InitialState` ``init``)."""
    arrays = {name: np.zeros(shape) for name, shape in _STATE_SHAPES.items()}
    arrays["c_b0b"] = np.eye(3)
    arrays["t_hat"] = np.eye(3)
    ints = np.zeros(8, np.int64)
    ints[_XG] = int(init.excluded_gyro)
    ints[_XA] = int(init.excluded_accel)
    return LoopState(ints=ints, floats=np.zeros(4), **arrays)


@njit(cache=True)
def _frame_subsamples(counts, i0, nsamp, h, scale, bias, fcol, fkind, fmag, fonset,
                      quant, qsign, sub, msum):
    """Compensated increments of one frame, grouped into four sub-samples.

    counts rows i0 .. i0+nsamp (nsamp = 4 or 8); failure applied to column fcol for
    sample intervals starting at or after sample index fonset; sub (4, 8) and msum (8,)
    are written (SI units).
    """
    per = nsamp // 4
    for c in range(8):
        msum[c] = 0.0
        for j in range(4):
            sub[j, c] = 0.0
    for j in range(nsamp):
        i = i0 + j
        for c in range(8):
            dc = counts[i + 1, c] - counts[i, c]
            if c == fcol and i >= fonset:
                if fkind == FAIL_BIAS:
                    dc += fmag * h / scale[c]
                elif fkind == FAIL_SCALE:
                    dc *= 1.0 + fmag
                elif fkind == FAIL_OPEN:
                    dc = 0.0
                elif fkind == FAIL_HARDOVER:
                    dc = fmag / 4.0
            m = dc * scale[c] - bias[c] * h
            if quant:
                if dc > 0.0:
                    s = 1.0
                elif dc < 0.0:
                    s = -1.0
                else:
                    s = qsign[c]
                m += 0.5 * (s - qsign[c]) * scale[c]
                qsign[c] = s
            sub[j // per, c] += m
            msum[c] += m


@njit(cache=True)
def _orthogonal(sub, msum, comp, eg, ea, h, w_prev, dth, dv):
    """Orthogonal sub-sample increments (dth, dv (4, 3)) from compensated ones, with
    the accelerometer size effect removed from ``sub`` and ``msum`` (in place).

    ``comp`` is the :class:`Compensation`; ``eg``, ``ea`` the rows of its solution
    matrices in use; ``w_prev`` (3, 3) the rate history of the size-effect term.
    """
    mg, ma, size_on, lever, aaxes = comp.mg, comp.ma, comp.size_on, comp.lever_m, comp.aaxes
    for j in range(4):
        for a in range(3):
            dth[j, a] = (mg[eg, a, 0] * sub[j, 0] + mg[eg, a, 1] * sub[j, 1]
                         + mg[eg, a, 2] * sub[j, 2] + mg[eg, a, 3] * sub[j, 3])
    if size_on:
        # u_i · [(ω(t_j) − ω(t_{j−1})) × r_i + ω_j × (ω_j × r_i) h] with ω_j the mean rate
        # of sub-sample j and ω(t_j) the rate at its end, extrapolated from the last three
        # means (11ω_j − 7ω_{j−1} + 2ω_{j−2})/6 (exact for a quadratic ω(t)); the plain
        # difference ω_j − ω_{j−1} lags ω̇ by h/2, an error that coning motion rectifies.
        # w_prev rows: ω_{j−1}, ω_{j−2}, ω(t_{j−1})
        for j in range(4):
            w0 = dth[j, 0] / h
            w1 = dth[j, 1] / h
            w2 = dth[j, 2] / h
            x0 = (11.0 * w0 - 7.0 * w_prev[0, 0] + 2.0 * w_prev[1, 0]) / 6.0
            x1 = (11.0 * w1 - 7.0 * w_prev[0, 1] + 2.0 * w_prev[1, 1]) / 6.0
            x2 = (11.0 * w2 - 7.0 * w_prev[0, 2] + 2.0 * w_prev[1, 2]) / 6.0
            d0, d1, d2 = x0 - w_prev[2, 0], x1 - w_prev[2, 1], x2 - w_prev[2, 2]
            for i in range(4):
                r0, r1, r2 = lever[i, 0], lever[i, 1], lever[i, 2]
                c0 = w1 * r2 - w2 * r1
                c1 = w2 * r0 - w0 * r2
                c2 = w0 * r1 - w1 * r0
                e0 = (w1 * c2 - w2 * c1) * h + (d1 * r2 - d2 * r1)
                e1 = (w2 * c0 - w0 * c2) * h + (d2 * r0 - d0 * r2)
                e2 = (w0 * c1 - w1 * c0) * h + (d0 * r1 - d1 * r0)
                corr = aaxes[i, 0] * e0 + aaxes[i, 1] * e1 + aaxes[i, 2] * e2
                sub[j, 4 + i] -= corr
                msum[4 + i] -= corr
            for a in range(3):
                w_prev[1, a] = w_prev[0, a]
            w_prev[0, 0], w_prev[0, 1], w_prev[0, 2] = w0, w1, w2
            w_prev[2, 0], w_prev[2, 1], w_prev[2, 2] = x0, x1, x2
    for j in range(4):
        for a in range(3):
            dv[j, a] = (ma[ea, a, 0] * sub[j, 4] + ma[ea, a, 1] * sub[j, 5]
                        + ma[ea, a, 2] * sub[j, 6] + ma[ea, a, 3] * sub[j, 7])


@njit(cache=True, nogil=True, _nrt=False)
def run_frames(inputs, comp, settings, init, failure, out, state):
    """Run the frames of one run whose samples ``inputs.counts`` holds, filling ``out``.

    Parameters
    ----------
    inputs : SensorInputs (the whole run, or a stretch of it: ``inputs.sample0``)
    comp : Compensation
    settings : LoopSettings
    init : InitialState
    failure : FailureInjection
    out : FrameOutputs with room for the frames done (:func:`empty_outputs`); row 0 is
        the first frame done by this call.
    state : LoopState, carried from the previous call (:func:`new_loop_state` before the
        first): updated in place.

    Returns
    -------
    int : the number of frames done (every frame of the run whose last sample is in
    ``inputs.counts``, from the state's next frame on).

    Notes
    -----
    Compiled without reference counting (``_nrt=False``: it allocates nothing and copies
    arrays element by element), which spares each frame the atomic increments and
    decrements of the arrays handed to its compiled helpers; it releases the GIL.
    """
    counts = inputs.counts
    baro = inputs.baro_alt_m
    baro_on = inputs.baro_on
    n_af = inputs.n_align_frames
    n_nf = inputs.n_nav_frames
    h = inputs.h_s
    base = inputs.sample0
    last = base + counts.shape[0] - 1        # the last sample held
    scale, bias, quant = comp.scale, comp.bias, comp.quant
    vg, va, wg, wa = comp.vg, comp.va, comp.wg, comp.wa
    gains, level_frames = settings.align_gains, settings.level_frames
    kg, ka = settings.gyro_thresholds, settings.accel_thresholds
    k1, k2, k3 = settings.k1, settings.k2, settings.k3
    coning, ortho_every, tetrad = settings.coning, settings.ortho_every, settings.tetrad
    lat0, lon0, alt0 = init.lat_rad, init.lon_rad, init.alt_m
    c_nb0, vel_ned0 = init.mat_nb, init.vel_ned_mps
    fcol, fkind, fmag, fonset = (failure.column, failure.kind, failure.magnitude,
                                 failure.onset_sample)
    sub, msum, qsign, dth, dv = state.sub, state.msum, state.qsign, state.dth, state.dv
    phi, dvb, wk, wv, tmp, tmp2 = state.phi, state.dvb, state.wk, state.wv, state.tmp, state.tmp2
    rg10, ra10, w_prev = state.rg10, state.ra10, state.w_prev
    ints, floats = state.ints, state.floats
    s_g = floats[_SG]
    s_a = floats[_SA]
    psi0 = floats[_PSI0]
    gdet = ints[_GD]
    adet = ints[_AD]
    exg = ints[_XG]
    exa = ints[_XA]
    fsensor_g = fcol >= 0 and fcol < 4
    fsensor_a = fcol >= 4
    # alignment state
    c_b0b, dv_b0, t_hat, om, v0 = state.c_b0b, state.dv_b0, state.t_hat, state.om, state.v0
    g_align = earth.gravity_mps2(lat0, alt0)
    oz = -earth.OMEGA_IE_RAD_S * math.sin(lat0)
    # navigation state
    c_wb, c_ew, vel, vc, c_nb = state.c_wb, state.c_ew, state.vel, state.vc, state.c_nb
    n_tot = n_af + n_nf
    k_first = ints[_K]
    i0 = ints[_I0]
    mframe, thf, vf = state.mframe, state.thf, state.vf
    k = k_first
    while k < n_tot:
        nav = k >= n_af
        nsamp = 4 if nav else 8
        if i0 + nsamp > last:
            break
        r = k - k_first                # output row
        dt = 4 * h                     # interval of one four-sample group
        dt_frame = nsamp * h
        if k == n_af:
            # navigate-mode initialization
            if n_af > 0:
                t_al = n_af * 8 * h
                rotvec_to_mat(-om[0] * t_al, -om[1] * t_al, -oz * t_al, tmp)
                matmul3(tmp, t_hat, tmp2)
                matmul3(tmp2, c_b0b, c_wb)
                psi0 = math.atan2(-om[1], om[0])
                mat_ew_init(lat0, lon0, psi0, c_ew)
                for a in range(vel.shape[0]):
                    vel[a] = 0.0
            else:
                for a in range(3):
                    for b in range(3):
                        c_wb[a, b] = c_nb0[a, b]
                mat_ew_init(lat0, lon0, 0.0, c_ew)
                for a in range(vel.shape[0]):
                    vel[a] = vel_ned0[a]
            vc[0] = alt0
            vc[1] = 0.0
        # sensor processing in groups of four samples (one group per 40-Hz frame,
        # two per 20-Hz alignment frame): the attitude and velocity algorithms always
        # see four 160-Hz sub-samples
        eg = exg if exg > 0 else (0 if tetrad else 4)
        ea = exa if exa > 0 else (0 if tetrad else 4)
        for c in range(8):
            mframe[c] = 0.0
        for a in range(3):
            thf[a] = 0.0
            vf[a] = 0.0
        for grp in range(nsamp // 4):
            _frame_subsamples(counts, i0 - base + 4 * grp, 4, h, scale, bias, fcol, fkind, fmag,
                              fonset - base, quant, qsign, sub, msum)
            _orthogonal(sub, msum, comp, eg, ea, h, w_prev, dth, dv)
            for c in range(8):
                mframe[c] += msum[c]
            for j in range(4):
                for a in range(3):
                    thf[a] += dth[j, a]
                    vf[a] += dv[j, a]
            if not nav:
                frame_increments(dth, dv, coning, phi, dvb)
                for a in range(3):
                    dv_b0[a] += (c_b0b[a, 0] * dvb[0] + c_b0b[a, 1] * dvb[1]
                                 + c_b0b[a, 2] * dvb[2])
                rotvec_to_mat(phi[0], phi[1], phi[2], tmp)
                matmul3(c_b0b, tmp, tmp2)
                for a in range(3):
                    for b in range(3):
                        c_b0b[a, b] = tmp2[a, b]
            else:
                nav_step(c_wb, c_ew, vel, vc, dth, dv, dt, baro[i0 + 4 - base], baro_on,
                         k1, k2, k3, coning, wk, wv)
        i_end = i0 + nsamp
        # parity residuals (counts) and voting
        rg = (vg[0] * mframe[0] + vg[1] * mframe[1] + vg[2] * mframe[2] + vg[3] * mframe[3]) / wg
        ra = (va[0] * mframe[4] + va[1] * mframe[5] + va[2] * mframe[6] + va[3] * mframe[7]) / wa
        rg10[k % 10] = rg
        ra10[k % 10] = ra
        s_g += rg
        s_a += ra
        t_run = i_end * h
        if gdet == 0 and s_g * s_g > kg[0] + kg[1] * t_run + kg[2] * t_run * t_run:
            gdet = 1
            if fsensor_g:
                exg = fcol + 1
        if adet == 0 and s_a * s_a > ka[0] + ka[1] * t_run + ka[2] * t_run * t_run:
            adet = 1
            if fsensor_a:
                exa = fcol - 3
        # outputs common to both modes
        out.gpar_counts[r] = rg
        out.apar_counts[r] = ra
        out.gpar10_counts[r] = rg10.sum()
        out.apar10_counts[r] = ra10.sum()
        out.gpar_sum_counts[r] = s_g
        out.apar_sum_counts[r] = s_a
        out.rate_b_rad_s[r, 0] = thf[0] / dt_frame
        out.rate_b_rad_s[r, 1] = thf[1] / dt_frame
        out.rate_b_rad_s[r, 2] = thf[2] / dt_frame
        out.f_b_mps2[r, 0] = vf[0] / dt_frame
        out.f_b_mps2[r, 1] = vf[1] / dt_frame
        out.f_b_mps2[r, 2] = vf[2] / dt_frame
        out.baro_alt_m[r] = baro[i_end - base]
        mode = 0
        if nav:
            mode |= 1 << _NAV
        if tetrad:
            mode |= 1 << _TETRAD
        mode |= gdet << _GDET
        mode |= adet << _ADET
        mode |= exg << _EXG
        mode |= exa << _EXA
        if fsensor_g and i_end > fonset:
            mode |= 1 << _SIM_G
        if fsensor_a and i_end > fonset:
            mode |= 1 << _SIM_A
        if baro_on and nav:
            mode |= 1 << _BARO
        out.mode[r] = mode
        out.gyro_fail_detected[r] = gdet
        out.accel_fail_detected[r] = adet
        out.excluded_gyro[r] = exg
        out.excluded_accel[r] = exa
        out.sample_index[r] = i_end
        if not nav:
            # ---- alignment: estimation at 20 Hz
            if (k + 1) % ortho_every == 0:
                orthonormalize(c_b0b, tmp)
            t_al = (k + 1) * dt_frame
            zx = 0.0
            zy = 0.0
            if k + 1 == level_frames:
                level_matrix(dv_b0[0], dv_b0[1], dv_b0[2], t_hat)
            if k + 1 > level_frames:
                zx, zy = align_update(t_hat, om, v0, dv_b0, t_al, g_align, oz,
                                      gains[k, 0], gains[k, 1], gains[k, 2], wk)
            # attitude relative to L(t) = E(t) T̂ C^{b0}_b
            rotvec_to_mat(-om[0] * t_al, -om[1] * t_al, -oz * t_al, tmp)
            matmul3(tmp, t_hat, tmp2)
            matmul3(tmp2, c_b0b, c_nb)
            psi = math.atan2(-om[1], om[0])
            yaw_l = math.atan2(c_nb[1, 0], c_nb[0, 0])
            cp, sp = math.cos(psi), math.sin(psi)
            out.lat_rad[r] = lat0
            out.lon_rad[r] = lon0
            out.alt_m[r] = alt0
            out.vn_mps[r] = cp * zx - sp * zy
            out.ve_mps[r] = sp * zx + cp * zy
            out.vu_mps[r] = 0.0
            out.wander_rad[r] = psi
            if k + 1 > level_frames:
                he = psi + yaw_l
                he = math.atan2(math.sin(he), math.cos(he))
                out.heading_est_rad[r] = he
            else:
                out.heading_est_rad[r] = np.nan
            out.heading_rad[r] = out.heading_est_rad[r]
            # level-to-body in true-north level axes: rotate L(t) by ψ0
            for a in range(3):
                x_ = c_nb[0, a]
                y_ = c_nb[1, a]
                c_nb[0, a] = cp * x_ - sp * y_
                c_nb[1, a] = sp * x_ + cp * y_
        else:
            # ---- navigation
            if (k - n_af + 1) % ortho_every == 0:
                orthonormalize(c_wb, tmp)
                orthonormalize(c_ew, tmp)
            lat, lon, wander = wander_position(c_ew)
            ca, sa = math.cos(wander), math.sin(wander)
            vn = ca * vel[0] - sa * vel[1]
            ve = sa * vel[0] + ca * vel[1]
            for a in range(3):
                c_nb[0, a] = ca * c_wb[0, a] - sa * c_wb[1, a]
                c_nb[1, a] = sa * c_wb[0, a] + ca * c_wb[1, a]
                c_nb[2, a] = c_wb[2, a]
            out.lat_rad[r] = lat
            out.lon_rad[r] = lon
            out.alt_m[r] = vc[0]
            out.vn_mps[r] = vn
            out.ve_mps[r] = ve
            out.vu_mps[r] = -vel[2]
            out.wander_rad[r] = wander
            out.heading_rad[r] = math.atan2(c_nb[1, 0], c_nb[0, 0])
            out.heading_est_rad[r] = np.nan
        out.roll_rad[r] = math.atan2(c_nb[2, 1], c_nb[2, 2])
        out.pitch_rad[r] = -math.asin(max(-1.0, min(1.0, c_nb[2, 0])))
        out.ground_speed_mps[r] = math.sqrt(out.vn_mps[r] ** 2 + out.ve_mps[r] ** 2)
        out.track_rad[r] = math.atan2(out.ve_mps[r], out.vn_mps[r])
        for a in range(3):
            for b in range(3):
                out.mat_lb[r, a, b] = c_nb[b, a]
        i0 = i_end
        k += 1
    ints[_K] = k
    ints[_I0] = i0
    ints[_GD] = gdet
    ints[_AD] = adet
    ints[_XG] = exg
    ints[_XA] = exa
    floats[_SG] = s_g
    floats[_SA] = s_a
    floats[_PSI0] = psi0
    return k - k_first
