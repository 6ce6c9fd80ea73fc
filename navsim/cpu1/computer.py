"""CPU1, the Tetrad navigation computer, on arrays of 160-Hz sensor counts.

``run_cpu1`` runs the airborne software of the report's Appendix C on cumulative
counts from any source (the sensor simulation, or raw sums decoded from a tape):
sensor compensation (tetradcore.assembly.compensation), redundancy management with parity and
voting and the simulated failures (tetradcore.assembly.redundancy), alignment at 20 Hz
(navsim.cpu1.align) and strapdown navigation at 40 Hz (navsim.cpu1.navigate).  The frame loop
is compiled with numba (navsim.cpu1.loop).  ``Cpu1Stream`` is the same fed the counts a
stretch at a time (its state carried; the outputs bit for bit those of ``run_cpu1``), as
``tetrad simulate`` does for flights of any length.  Algorithms and conventions: docs/cpu1.md;
the interface: docs/internal-api.md.

Example
-------
>>> out = run_cpu1(counts, t_s, calibration, InitialConditions(lat, lon, alt))  # doctest: +SKIP
>>> out.lat_rad[-1], out.heading_est_rad[~out.nav][-1]                          # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navsim.cpu1.align import euler_to_mat, gain_schedule
from navsim.cpu1.loop import (
    Compensation,
    FailureInjection,
    InitialState,
    LoopSettings,
    SensorInputs,
    empty_outputs,
    new_loop_state,
    run_frames,
)
from navsim.cpu1.navigate import vertical_gains
from tapeformat.layout import mode_nav
from tetradcore import earth
from tetradcore.assembly.calibration import Calibration
from tetradcore.assembly.compensation import compensation_coefficients, count_weights_si
from tetradcore.assembly.redundancy import (
    ACCEL_THRESHOLDS,
    GYRO_THRESHOLDS,
    SimFailure,
    VotingThresholds,
    parity_vector,
    solution_matrices,
)
from tetradcore.units import ALIGN_HZ, NAV_HZ, SAMPLE_HZ

__all__ = ["InitialConditions", "Cpu1Config", "Cpu1Output", "SimFailure",
           "VotingThresholds", "run_cpu1", "Cpu1Stream", "AUTO_ALIGN_S"]

#: The automatic switch from alignment to navigation (report: preset 5-min alignment).
AUTO_ALIGN_S = 300.0
SAMPLES_PER_ALIGN_FRAME = int(SAMPLE_HZ / ALIGN_HZ)   # 8
SAMPLES_PER_NAV_FRAME = int(SAMPLE_HZ / NAV_HZ)       # 4


@dataclass
class InitialConditions:
    """What the crew enters before alignment (and, for ``align_s = 0``, the attitude).

    ``heading_rad``, ``roll_rad``, ``pitch_rad`` and ``vel_ned_mps`` are used only when
    navigation starts without alignment (``Cpu1Config.align_s == 0``), e.g. to
    initialize from truth; gyrocompassing finds the heading by itself.
    """

    lat_rad: float
    lon_rad: float
    alt_m: float
    heading_rad: float | None = None
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    vel_ned_mps: tuple = (0.0, 0.0, 0.0)


@dataclass
class Cpu1Config:
    """CPU1 settings (the CDU and SSEU entries of the real system).

    Attributes
    ----------
    mode : "tetrad" (least squares of four sensors) or "triad" (sensors 1-3).
    align_s : alignment duration, s; None = the automatic 5-minute switch; 0 = no
        alignment (navigate from ``InitialConditions``).
    level_s : coarse-level interval at the start of alignment, s.
    align_sigma_v_mps, align_sigma_tilt0_rad, align_sigma_rate0_rad_s,
    align_q_tilt_rad_rt_s, align_q_rate_rad_s_rt_s : the statistics behind the
        precomputed gyrocompassing gains (velocity disturbance, initial tilt and
        Earth-rate uncertainty, process noise).
    align_sigma_v0_mps : uncertainty of the aircraft's velocity at the start of
        alignment (vibration on the skids), an estimated state.
    baro : baro-inertial altitude stabilization on (needs ``baro_alt_m``).
    baro_tau_s : time constant of the third-order vertical loop (triple pole), s.
    coning : coning and sculling compensation (off: single-sample algorithm).
    ortho_every : orthogonalize the direction cosines every this many frames.
    quant_comp : readout-hysteresis quantization compensation (tetradcore.assembly.compensation).
    accel_lever_m : (4, 3) accelerometer positions from the reference point, Tetrad
        frame, m, for the size-effect compensation; None = no compensation.
    exclude_gyro, exclude_accel : sensor switched out at power-up (0 none, 1-4).
    gyro_thresholds, accel_thresholds : voting-threshold coefficients.
    jitter_s : the 40-Hz interrupt to the recorder comes 0..jitter_s late (uniform);
        frame times ``t_s`` stay nominal, ``t_irq_s`` holds the actual instants.
    """

    mode: str = "tetrad"
    align_s: float | None = None
    level_s: float = 2.0
    align_sigma_v_mps: float = 0.03
    align_sigma_tilt0_rad: float = 2e-3
    align_sigma_rate0_rad_s: float = earth.OMEGA_IE_RAD_S
    align_q_tilt_rad_rt_s: float = 1e-6
    align_q_rate_rad_s_rt_s: float = 1e-10
    align_sigma_v0_mps: float = 0.02
    baro: bool = True
    baro_tau_s: float = 60.0
    coning: bool = True
    ortho_every: int = 40
    quant_comp: bool = False
    accel_lever_m: np.ndarray | None = None
    exclude_gyro: int = 0
    exclude_accel: int = 0
    gyro_thresholds: VotingThresholds = field(default_factory=lambda: GYRO_THRESHOLDS)
    accel_thresholds: VotingThresholds = field(default_factory=lambda: ACCEL_THRESHOLDS)
    jitter_s: float = 0.0

    def __post_init__(self):
        if self.mode not in ("tetrad", "triad"):
            raise ValueError(f"CPU1 mode {self.mode!r}: expected tetrad or triad")
        for name in ("exclude_gyro", "exclude_accel"):
            if not 0 <= int(getattr(self, name)) <= 4:
                raise ValueError(f"{name} = {getattr(self, name)}: expected 0-4")


@dataclass
class Cpu1Output:
    """CPU1 outputs, one row per frame (alignment frames at 20 Hz first, then 40 Hz).

    See docs/internal-api.md for the field list.  Angles rad, SI units; ``mat_lb``
    is the level (true-north NED) to body direction-cosine matrix C^b_n.
    """

    t_s: np.ndarray
    t_irq_s: np.ndarray
    mode: np.ndarray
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
    mat_lb: np.ndarray
    rate_b_rad_s: np.ndarray
    f_b_mps2: np.ndarray
    gpar_counts: np.ndarray
    apar_counts: np.ndarray
    gpar10_counts: np.ndarray
    apar10_counts: np.ndarray
    gpar_sum_counts: np.ndarray
    apar_sum_counts: np.ndarray
    gyro_fail_detected: np.ndarray
    accel_fail_detected: np.ndarray
    excluded_gyro: np.ndarray
    excluded_accel: np.ndarray
    sample_index: np.ndarray
    heading_est_rad: np.ndarray
    ground_speed_mps: np.ndarray
    track_rad: np.ndarray
    n_align_frames: int = 0

    @property
    def nav(self) -> np.ndarray:
        """True for navigation frames."""
        return mode_nav(self.mode)

    def __len__(self):
        return len(self.t_s)


def _check_inputs(counts, t_s):
    c = np.asarray(counts)
    if c.ndim != 2 or c.shape[1] != 8:
        raise ValueError(f"counts: expected shape (n+1, 8) (gyro 1-4, accel 1-4), got {c.shape}")
    t = np.asarray(t_s, float)
    if t.shape != (c.shape[0],):
        raise ValueError(f"t_s: expected shape ({c.shape[0]},) like counts, got {t.shape}")
    if t.size > 1:
        dt = np.diff(t)
        bad = np.flatnonzero(np.abs(dt * SAMPLE_HZ - 1.0) > 1e-6)
        if bad.size:
            raise ValueError(f"t_s: sample {bad[0] + 1} is {dt[bad[0]]:.6g} s after the "
                             f"previous one; CPU1 needs uniform {SAMPLE_HZ:g}-Hz samples")
    return c.astype(np.float64), t


def run_cpu1(counts, t_s, calibration: Calibration, init: InitialConditions,
             config: Cpu1Config | None = None, failure: SimFailure | None = None,
             baro_alt_m=None, rng: np.random.Generator | None = None) -> Cpu1Output:
    """Run CPU1 (alignment, then navigation) on cumulative 160-Hz counts.

    Parameters
    ----------
    counts : (n+1, 8) cumulative counts (int or float), gyro 1-4 then accelerometer
        1-4, 0 (or anything) at ``t_s[0]``; only differences are used.
    t_s : (n+1,) sample instants, uniform at 160 Hz.
    calibration : the compensation the navigator applies (the tape header's).
    init : initial position (and attitude when ``config.align_s == 0``).
    config : CPU1 settings; default ``Cpu1Config()``.
    failure : simulated failure applied by CPU1's failure-simulation software.
    baro_alt_m : (n+1,) barometric altitude at each sample, m; needed when
        ``config.baro`` (without it the vertical channel runs pure inertial).
    rng : generator for the interrupt jitter (only used if ``config.jitter_s > 0``).

    Returns
    -------
    Cpu1Output.  Alignment occupies the first ``align_s`` (8 samples per 20-Hz frame),
    navigation the rest (4 samples per 40-Hz frame); a trailing partial frame is
    dropped.  ``t_s`` is nominal navigation time, 0 at the switch to navigation.
    The whole run in one :meth:`Cpu1Stream.feed`.
    """
    c, t = _check_inputs(counts, t_s)
    n_samp = c.shape[0] - 1
    stream = Cpu1Stream(calibration, init, n_samp, config, failure, baro=baro_alt_m is not None, rng=rng)
    baro = (np.zeros(n_samp + 1) if baro_alt_m is None
            else np.asarray(baro_alt_m, float).reshape(n_samp + 1))
    return stream.feed(c, baro)


class Cpu1Stream:
    """CPU1 on a run's counts fed a stretch at a time (:meth:`feed`), state carried.

    The frame loop's whole state (:class:`navsim.cpu1.loop.LoopState`) is kept between
    calls and the samples of a frame that a stretch leaves incomplete are held back
    for the next, so the outputs do not depend on how the run is cut: the frames of
    all :meth:`feed` calls, concatenated, are :func:`run_cpu1`'s, bit for bit.

    Parameters
    ----------
    calibration, init, config, failure, rng : as :func:`run_cpu1`.
    n_samples : sample intervals of the whole run (fixes the numbers of frames).
    baro : barometric altitudes will be fed (with ``config.baro``: baro-inertial loop).

    Raises
    ------
    ValueError
        A run shorter than its alignment, a bad configuration.
    """

    def __init__(self, calibration: Calibration, init: InitialConditions, n_samples: int,
                 config: Cpu1Config | None = None, failure: SimFailure | None = None,
                 baro: bool = False, rng: np.random.Generator | None = None):
        cfg = config or Cpu1Config()
        self.cfg = cfg
        n_samp = int(n_samples)
        h = 1.0 / SAMPLE_HZ
        align_s = AUTO_ALIGN_S if cfg.align_s is None else float(cfg.align_s)
        n_af = int(round(align_s * ALIGN_HZ))
        if n_af * SAMPLES_PER_ALIGN_FRAME > n_samp:
            raise ValueError(f"counts hold {n_samp * h:.3f} s, shorter than the {align_s:g}-s "
                             "alignment")
        i_switch = n_af * SAMPLES_PER_ALIGN_FRAME
        n_nf = (n_samp - i_switch) // SAMPLES_PER_NAV_FRAME
        if n_af == 0 and init.heading_rad is None:
            raise ValueError("navigation without alignment needs init.heading_rad")
        level_frames = max(1, int(round(cfg.level_s * ALIGN_HZ)))
        if n_af and level_frames >= n_af:
            raise ValueError(f"level_s = {cfg.level_s} s is not shorter than the alignment")

        scale, bias = compensation_coefficients(calibration)
        wg, wa = count_weights_si(calibration)
        lever = (np.zeros((4, 3)) if cfg.accel_lever_m is None
                 else np.asarray(cfg.accel_lever_m, float).reshape(4, 3))
        self.comp = Compensation(
            scale=np.asarray(scale, float), bias=np.asarray(bias, float),
            quant=bool(cfg.quant_comp), mg=solution_matrices(calibration.gaxes),
            ma=solution_matrices(calibration.aaxes), vg=np.asarray(parity_vector(calibration.gaxes), float),
            va=np.asarray(parity_vector(calibration.aaxes), float), wg=float(wg), wa=float(wa),
            aaxes=np.asarray(calibration.aaxes, float), lever_m=lever,
            size_on=cfg.accel_lever_m is not None)

        if failure is not None:
            self.fail = FailureInjection(
                column=int(failure.column), kind=int(failure.kind_code),
                magnitude=float(failure.magnitude),
                onset_sample=i_switch + int(math.ceil(failure.onset_s * SAMPLE_HZ - 1e-9)))
        else:
            self.fail = FailureInjection(column=-1, kind=0, magnitude=0.0, onset_sample=0)

        g0 = float(earth.gravity_mps2(init.lat_rad, init.alt_m))
        gains = gain_schedule(max(n_af, 1), 1.0 / ALIGN_HZ, level_frames, g0,
                              cfg.align_sigma_v_mps, cfg.align_sigma_tilt0_rad,
                              cfg.align_sigma_rate0_rad_s, cfg.align_q_tilt_rad_rt_s,
                              cfg.align_q_rate_rad_s_rt_s, cfg.align_sigma_v0_mps)
        k1, k2, k3 = vertical_gains(cfg.baro_tau_s, init.lat_rad, init.alt_m)
        self.settings = LoopSettings(
            align_gains=np.asarray(gains, float), level_frames=int(level_frames),
            gyro_thresholds=np.asarray(cfg.gyro_thresholds.coefficients(), float),
            accel_thresholds=np.asarray(cfg.accel_thresholds.coefficients(), float),
            k1=float(k1), k2=float(k2), k3=float(k3), coning=bool(cfg.coning),
            ortho_every=int(cfg.ortho_every), tetrad=cfg.mode == "tetrad")

        c_nb0 = np.empty((3, 3))
        euler_to_mat(init.roll_rad, init.pitch_rad, init.heading_rad or 0.0, c_nb0)
        self.state0 = InitialState(
            lat_rad=float(init.lat_rad), lon_rad=float(init.lon_rad), alt_m=float(init.alt_m),
            mat_nb=c_nb0, vel_ned_mps=np.asarray(init.vel_ned_mps, float).reshape(3),
            excluded_gyro=int(cfg.exclude_gyro), excluded_accel=int(cfg.exclude_accel))
        self.loop = new_loop_state(self.state0)
        self.baro_on = bool(cfg.baro) and bool(baro)
        self.n_af, self.n_nf, self.i_switch, self.h = n_af, int(n_nf), i_switch, h
        self.rng = rng
        self._counts = np.zeros((0, 8))   # samples from the next frame's first on
        self._baro = np.zeros(0)
        self._sample0 = 0                 # run sample index of _counts[0]
        self._started = None              # the feed whose output is not yet taken

    @property
    def n_frames(self) -> int:
        """Frames of the whole run (alignment and navigation)."""
        return self.n_af + self.n_nf

    @property
    def frames_done(self) -> int:
        return int(self.loop.ints[0])

    def feed(self, counts, baro_alt_m=None) -> Cpu1Output:
        """The frames completed by the next samples of the run.

        Parameters
        ----------
        counts : (m, 8) cumulative counts of the next samples (the first call: from
            sample 0 of the run on, sample 0 included); float64 or int.
        baro_alt_m : (m,) barometric altitudes at the same samples, m (or None).

        Returns
        -------
        Cpu1Output of the frames whose last sample has now arrived (possibly none).
        """
        return self.feed_start(counts, baro_alt_m).wait()

    def feed_start(self, counts, baro_alt_m=None, executor=None) -> "StartedFeed":
        """:meth:`feed` with the frame loop run on ``executor`` (a worker thread; None:
        now): the caller goes on with its own work and takes the output with
        ``.wait()``, before it feeds again.  The frame loop releases the GIL and its
        input and output arrays are made here, on the calling thread (a worker
        allocates nothing); the outputs are :meth:`feed`'s bit for bit."""
        if self._started is not None:
            raise RuntimeError("Cpu1Stream.feed_start: the last feed's output was not taken")
        c = np.asarray(counts, np.float64)
        b = np.zeros(c.shape[0]) if baro_alt_m is None else np.asarray(baro_alt_m, float)
        if self._counts.shape[0]:
            c = np.concatenate([self._counts, c])
            b = np.concatenate([self._baro, b])
        inputs = SensorInputs(counts=np.ascontiguousarray(c), baro_alt_m=np.ascontiguousarray(b),
                              baro_on=self.baro_on, n_align_frames=self.n_af, n_nav_frames=self.n_nf,
                              h_s=self.h, sample0=int(self._sample0))
        room = max(0, min(self.n_frames - self.frames_done, (c.shape[0] - 1) // SAMPLES_PER_NAV_FRAME))
        fo = empty_outputs(room)
        args = (inputs, self.comp, self.settings, self.state0, self.fail, fo, self.loop)
        job = None if executor is None else executor.submit(run_frames, *args)
        done = run_frames(*args) if job is None else None
        self._started = StartedFeed(self, job, done, c, b, fo)
        return self._started

    def _finish(self, done: int, c, b, fo) -> Cpu1Output:
        """The output of a feed whose frame loop has run ``done`` frames."""
        self._started = None
        if done < fo.mode.shape[0]:
            fo = type(fo)(*(a[:done] for a in fo))
        # keep the samples from the next frame's first on
        i0 = int(self.loop.ints[1])
        keep = i0 - self._sample0
        self._counts, self._baro, self._sample0 = c[keep:], b[keep:], i0
        return self._output(fo)

    def _output(self, fo) -> Cpu1Output:
        cfg, h = self.cfg, self.h
        n = fo.mode.shape[0]
        t_nom = (fo.sample_index - self.i_switch) * h
        if cfg.jitter_s > 0:
            if self.rng is None:
                self.rng = np.random.default_rng(0)
            t_irq = t_nom + self.rng.uniform(0.0, cfg.jitter_s, n)
        else:
            t_irq = t_nom.copy()
        return Cpu1Output(
            t_s=t_nom, t_irq_s=t_irq, mode=fo.mode.astype(np.uint16),
            lat_rad=fo.lat_rad, lon_rad=fo.lon_rad, alt_m=fo.alt_m,
            baro_alt_m=fo.baro_alt_m, vn_mps=fo.vn_mps, ve_mps=fo.ve_mps,
            vu_mps=fo.vu_mps, roll_rad=fo.roll_rad, pitch_rad=fo.pitch_rad,
            heading_rad=fo.heading_rad, wander_rad=fo.wander_rad, mat_lb=fo.mat_lb,
            rate_b_rad_s=fo.rate_b_rad_s, f_b_mps2=fo.f_b_mps2,
            gpar_counts=fo.gpar_counts, apar_counts=fo.apar_counts,
            gpar10_counts=fo.gpar10_counts, apar10_counts=fo.apar10_counts,
            gpar_sum_counts=fo.gpar_sum_counts, apar_sum_counts=fo.apar_sum_counts,
            gyro_fail_detected=fo.gyro_fail_detected.astype(bool),
            accel_fail_detected=fo.accel_fail_detected.astype(bool),
            excluded_gyro=fo.excluded_gyro.astype(np.int8),
            excluded_accel=fo.excluded_accel.astype(np.int8),
            sample_index=fo.sample_index, heading_est_rad=fo.heading_est_rad,
            ground_speed_mps=fo.ground_speed_mps, track_rad=fo.track_rad, n_align_frames=self.n_af)


class StartedFeed:
    """A :meth:`Cpu1Stream.feed_start` in progress: :meth:`wait` gives its output."""

    def __init__(self, stream, job, done, c, b, fo):
        self._stream, self._job, self._done, self._args = stream, job, done, (c, b, fo)
        self._out = None

    def wait(self) -> Cpu1Output:
        """The :class:`Cpu1Output` of the feed (waits for the frame loop)."""
        if self._out is None:
            done = self._done if self._job is None else self._job.result()
            self._out = self._stream._finish(int(done), *self._args)
            self._args = None
        return self._out


def concat_outputs(outs) -> Cpu1Output:
    """The frames of several :class:`Cpu1Output` (in order) as one."""
    from dataclasses import fields as _fields

    outs = list(outs)
    kw = {}
    for f in _fields(Cpu1Output):
        if f.name == "n_align_frames":
            continue
        kw[f.name] = np.concatenate([getattr(o, f.name) for o in outs])
    return Cpu1Output(**kw, n_align_frames=outs[0].n_align_frames if outs else 0)
