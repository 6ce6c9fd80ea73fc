"""Exact, analytic truth trajectories.

A :class:`Trajectory` is a closed-form function of time: latitude, longitude, height
and the three Euler angles are piecewise quintic polynomials on a uniform 1-s knot
grid (C² across knots: continuous acceleration and angular acceleration), plus sums
of sinusoids with smooth envelopes (rotor 2/rev and 4/rev vibration, random-phase
turbulence, motion-table profiles), plus an optional classical coning factor.  Body
rates and specific force are the exact derivatives of these functions on the WGS-84
ellipsoid (:mod:`tetradcore.earth`)::

    ω_ib_b = ω_nb_b + C_bn (ω_ie_n + ω_en_n)
    f_b    = C_bn (v̇_n + (2 ω_ie_n + ω_en_n) × v_n − g_n)

where ``v̇_n`` is the derivative of the NED velocity components and ``g_n`` normal
gravity.  Sensor increments (:func:`navsim.sensors.exact_increments`) are
Gauss-Lobatto quadratures of these closed forms over each sample interval; the knot
grid is aligned with the 160-Hz sample grid, so each interval sees one polynomial
plus sinusoids and the quadrature error is at the 1e-13 level.

Build a trajectory with :func:`build_trajectory` (a plan from :mod:`navsim.plans`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from navsim.truth import kernel as _kernel

#: Knot spacing of the piecewise polynomials, s (a multiple of the 1/160-s sample interval).
KNOT_DT_S = 1.0
#: Channels of the piecewise polynomials.
CHANNELS = ("lat_rad", "lon_rad", "alt_m", "roll_rad", "pitch_rad", "heading_rad")
#: Fewest points (or intervals) a thread of :func:`run_sections` is given.
MIN_SECTION = 8192


def kernel_threads() -> int:
    """Threads the trajectory kernels may use: numba's thread count (``NUMBA_NUM_THREADS``,
    by default the machine's cores; 1 makes every evaluation sequential)."""
    from numba import config

    return max(1, int(config.NUMBA_NUM_THREADS))


_POOL = None                             # (executor, its workers), made on first use
_POOL_LOCK = threading.Lock()


def _pool(workers: int):
    """The module's thread pool with at least ``workers`` workers (and at least
    :func:`kernel_threads`; made or enlarged once, under a lock: several threads may
    evaluate trajectories at once)."""
    global _POOL
    workers = max(int(workers), kernel_threads())
    with _POOL_LOCK:
        if _POOL is None or _POOL[1] < workers:
            from concurrent.futures import ThreadPoolExecutor

            _POOL = (ThreadPoolExecutor(max_workers=workers, thread_name_prefix="navsim-truth"), workers)
        return _POOL[0]


def _sections(n: int, align: int, threads: int | None) -> list[tuple[int, int]]:
    """The contiguous sections ``(i0, i1)`` covering ``0 .. n`` that :func:`run_sections`
    and :func:`start_sections` give their threads: one per thread, each a multiple of
    ``align`` long (but the last) and at least :data:`MIN_SECTION`."""
    k = max(1, min(kernel_threads() if threads is None else int(threads), n // MIN_SECTION))
    if k == 1:
        return [(0, n)]
    per = (n + k - 1) // k                             # ceil(n / k), rounded up to a multiple of align
    per = (per + align - 1) // align * align
    return [(a, min(n, a + per)) for a in range(0, n, per)]


def run_sections(fn, n: int, align: int, *args, scratch=None, threads: int | None = None) -> None:
    """Call ``fn(i0, i1, *args, *scratch())`` over contiguous sections covering ``0 .. n``,
    one per thread (``threads``, default :func:`kernel_threads`; each section a multiple
    of ``align`` long and at least :data:`MIN_SECTION`), the sections on a thread pool.

    ``fn`` is a compiled kernel that releases the GIL (``nogil``), allocates nothing and
    writes rows ``i0 .. i1-1`` of its outputs only; ``scratch`` (a callable, or None for
    none) makes each section's scratch arrays, on the calling thread: a worker that
    allocated them would take memory from an allocator arena of its own, which the C
    library does not hand back (the peak memory of a long flight grew by 20 MB an hour).
    ``fn`` is compiled once, called from Python only, so the results are those of
    ``fn(0, n, *args, *scratch())`` bit for bit (tests/navsim/test_trajectory.py).
    """
    bounds = _sections(n, align, threads)

    def extra():
        return () if scratch is None else scratch()

    if len(bounds) == 1:
        fn(0, n, *args, *extra())
        return
    pool = _pool(len(bounds) - 1)
    futures = [pool.submit(fn, a, b, *args, *extra()) for a, b in bounds[1:]]
    fn(bounds[0][0], bounds[0][1], *args, *extra())   # the first section on the calling thread
    for f in futures:
        f.result()


class Pending:
    """Kernel sections started by :func:`start_sections`; :meth:`wait` waits for them and
    returns ``finish()`` (made on the waiting thread: the outputs' post-processing
    allocates there, not on a worker)."""

    def __init__(self, futures: list, finish):
        self._futures = futures
        self._finish = finish

    def wait(self):
        for f in self._futures:
            f.result()
        self._futures = []
        return self._finish()


def start_sections(fn, n: int, align: int, *args, scratch=None, threads: int | None = None,
                   executor=None) -> list:
    """:func:`run_sections` that returns at once: every section is submitted to the
    module's pool (the caller goes on with its own work meanwhile) and the list of their
    futures is returned.  ``executor``: run the whole range as one section on that
    executor instead (a caller's background thread).  With one thread and no executor
    the kernel runs now, on the calling thread (nothing runs beside the caller).

    The output and scratch arrays are made by the caller (as for :func:`run_sections`),
    so the workers allocate nothing; the results are those of :func:`run_sections` bit
    for bit (the same compiled kernel: the sections do not change them).
    """
    def extra():
        return () if scratch is None else scratch()

    if executor is not None:
        return [executor.submit(fn, 0, n, *args, *extra())]
    bounds = _sections(n, align, threads)
    if len(bounds) == 1 and (kernel_threads() if threads is None else int(threads)) <= 1:
        fn(0, n, *args, *extra())
        return []
    pool = _pool(len(bounds))
    return [pool.submit(fn, a, b, *args, *extra()) for a, b in bounds]


@dataclass
class TruthSample:
    """The true state at a set of times (arrays, first axis = time)."""

    t_s: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    vel_ned_mps: np.ndarray         #: (n, 3) velocity over the Earth, NED
    mat_nb: np.ndarray              #: (n, 3, 3) body-to-NED direction cosines
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    heading_rad: np.ndarray         #: true heading in [0, 2π)
    omega_ib_b_rad_s: np.ndarray    #: (n, 3) inertial angular rate, body axes
    f_b_mps2: np.ndarray            #: (n, 3) specific force at the reference point, body axes


@dataclass
class Term:
    """One perturbation sinusoid: ``E(t)·(a·sin ωt + b·cos ωt)`` on the six channels."""

    omega_rad_s: float
    a: np.ndarray                   #: (6,) sine amplitudes, channel units
    b: np.ndarray                   #: (6,) cosine amplitudes
    env: int = -1                   #: envelope index, −1 for none
    label: str = ""


def hermite_coef(p: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Quintic Hermite segments (power basis, ascending) matching value, first and
    second derivative at both ends of every knot interval.

    Parameters
    ----------
    p, v, a : (nk,) values, derivatives and second derivatives at the knots.
    dt : knot spacing.

    Returns
    -------
    (nk−1, 6) coefficients.
    """
    p0, p1 = p[:-1], p[1:]
    v0, v1 = v[:-1], v[1:]
    a0, a1 = a[:-1], a[1:]
    T = dt
    c = np.empty((p0.size, 6))
    c[:, 0] = p0
    c[:, 1] = v0
    c[:, 2] = a0 / 2.0
    c[:, 3] = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c[:, 4] = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c[:, 5] = (12 * (p1 - p0) - 6 * (v1 + v0) * T - (a0 - a1) * T**2) / (2 * T**5)
    return c


def fd_derivatives(y: np.ndarray, dt: float, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives of a finely sampled smooth signal, fourth-order
    central differences (second order at the two ends).

    ``at``: only at these indices (increasing), from the five samples around each: the
    values of the whole-signal derivatives there, bit for bit (the same elementwise
    operations on the same samples; the trajectory builder wants them at the knots only,
    a twentieth of its fine grid)."""
    if at is not None:
        return _fd_derivatives_at(np.asarray(y, float), dt, np.asarray(at, np.int64))
    d1 = np.empty_like(y)
    d2 = np.empty_like(y)
    d1[2:-2] = (-y[4:] + 8 * y[3:-1] - 8 * y[1:-3] + y[:-4]) / (12 * dt)
    d2[2:-2] = (-y[4:] + 16 * y[3:-1] - 30 * y[2:-2] + 16 * y[1:-3] - y[:-4]) / (12 * dt * dt)
    d1[:2] = np.gradient(y[:4], dt)[:2]
    d1[-2:] = np.gradient(y[-4:], dt)[-2:]
    d2[:2] = d2[2]
    d2[-2:] = d2[-3]
    return d1, d2


def _fd_derivatives_at(y: np.ndarray, dt: float, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`fd_derivatives` ``(y, dt)[k][at]``: the central differences at the inner
    indices of ``at``, the end rules from the first and last five samples."""
    n = y.size
    if n < 5:
        d1, d2 = fd_derivatives(y, dt)
        return d1[at], d2[at]
    d1 = np.empty(at.size)
    d2 = np.empty(at.size)
    inner = (at >= 2) & (at <= n - 3)
    i = at[inner]
    ym2, ym1, y0, yp1, yp2 = y[i - 2], y[i - 1], y[i], y[i + 1], y[i + 2]
    d1[inner] = (-yp2 + 8 * yp1 - 8 * ym1 + ym2) / (12 * dt)
    d2[inner] = (-yp2 + 16 * yp1 - 30 * y0 + 16 * ym1 - ym2) / (12 * dt * dt)
    for edge, base in ((at < 2, 0), (at > n - 3, n - 5)):
        if np.any(edge):
            e1, e2 = fd_derivatives(y[base:base + 5], dt)
            d1[edge] = e1[at[edge] - base]
            d2[edge] = e2[at[edge] - base]
    return d1, d2


@dataclass
class Trajectory:
    """An analytic truth trajectory (see the module docstring).

    Attributes
    ----------
    t_start_s, t_end_s : navigation times of the start (= −alignment duration) and end.
    marks : list of (t_s, landmark_number) observer marks.
    segments : list of dicts (leg index, kind, t_start_s, t_end_s) of the flown legs.
    plan : the :class:`navsim.plans.Plan` flown (None for synthetic trajectories).
    """

    t_start_s: float
    t_end_s: float
    knot_t0_s: float
    knot_dt_s: float
    coef: np.ndarray                       #: (nch, nseg, 6)
    terms: list[Term] = field(default_factory=list)
    cone_alpha_rad: float = 0.0
    cone_omega_rad_s: float = 0.0
    marks: list[tuple[float, int]] = field(default_factory=list)
    segments: list[dict] = field(default_factory=list)
    plan: Any = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.coef = np.ascontiguousarray(self.coef, dtype=float)
        K = len(self.terms)
        self._om = np.array([t.omega_rad_s for t in self.terms], dtype=float).reshape(K)
        self._ta = np.array([np.asarray(t.a, float) for t in self.terms]).reshape(K, 6)
        self._tb = np.array([np.asarray(t.b, float) for t in self.terms]).reshape(K, 6)
        self._tenv = np.array([t.env for t in self.terms], dtype=np.int64).reshape(K)
        if K and self._tenv.max() >= self.coef.shape[0] - _kernel.N_BASE:
            raise ValueError("perturbation term refers to a missing envelope channel")

    # -- evaluation ----------------------------------------------------------------------
    def kernel_args(self):
        """The arrays the numba kernels take (after the time arguments)."""
        return (self.knot_t0_s, self.knot_dt_s, self.coef, self._om, self._ta, self._tb,
                self._tenv, float(self.cone_alpha_rad), float(self.cone_omega_rad_s))

    def sample(self, t_s) -> TruthSample:
        """The true state at times ``t_s`` (array-like, s of navigation time)."""
        t = np.ascontiguousarray(np.atleast_1d(np.asarray(t_s, dtype=float)))
        out = self._sample_arrays(t.size)
        run_sections(_kernel._sample_core, t.size, 1, t, *self.kernel_args(), *out,
                     scratch=lambda: _kernel.sample_scratch(self._om, self.coef))
        return _truth_sample(t, *out)

    def sample_start(self, t_s, executor=None) -> Pending:
        """:meth:`sample` started on worker threads (:func:`start_sections`; ``executor``:
        on that one instead): ``.wait()`` gives the :class:`TruthSample`, the same values."""
        t = np.ascontiguousarray(np.atleast_1d(np.asarray(t_s, dtype=float)))
        out = self._sample_arrays(t.size)
        futures = start_sections(_kernel._sample_core, t.size, 1, t, *self.kernel_args(), *out,
                                 scratch=lambda: _kernel.sample_scratch(self._om, self.coef), executor=executor)
        return Pending(futures, lambda: _truth_sample(t, *out))

    @staticmethod
    def _sample_arrays(n: int) -> tuple:
        """The kernel's outputs for ``n`` times: pos, v_n, mat_nb, w_b, f_b."""
        return np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3))

    def increments(self, t_edges_s, quad_points: int = 4):
        """Quadrature of ω_ib_b, f_b and ω ωᵀ over each interval of ``t_edges_s``.

        Returns
        -------
        dtheta_b (n,3) rad, dv_b (n,3) m/s, dww (n,6) rad²/s (xx, xy, xz, yy, yz, zz of
        ∫ω ωᵀ dt), w_edge (n+1,3) rad/s: ω_ib_b at the edges.
        """
        args, out, scratch = self._increments_args(t_edges_s, quad_points)
        run_sections(_kernel._increments_core, out[0].shape[0], _kernel.ANCHOR_INTERVALS, *args, *out,
                     scratch=scratch)
        return out

    def increments_start(self, t_edges_s, quad_points: int = 4) -> Pending:
        """:meth:`increments` started on the worker threads (:func:`start_sections`):
        ``.wait()`` gives its four arrays, the same values bit for bit."""
        args, out, scratch = self._increments_args(t_edges_s, quad_points)
        futures = start_sections(_kernel._increments_core, out[0].shape[0], _kernel.ANCHOR_INTERVALS, *args,
                                 *out, scratch=scratch)
        return Pending(futures, lambda: out)

    def _increments_args(self, t_edges_s, quad_points: int):
        """The kernel's inputs (edges ... cone), its outputs (dth, dv, dww, w_edge) and the
        maker of its scratch arrays, for :meth:`increments`."""
        edges = np.ascontiguousarray(np.asarray(t_edges_s, dtype=float))
        n = edges.size - 1
        if n < 1:
            raise ValueError("need at least two edges")
        d = np.diff(edges)
        if np.any(d <= 0):
            raise ValueError("edges must increase")
        uniform = bool(np.all(np.abs(d - d[0]) <= 1e-9 * d[0]))
        xq, wq = _lobatto(quad_points)
        out = (np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 6)), np.empty((n + 1, 3)))
        return ((edges, uniform, xq, wq, *self.kernel_args()), out,
                lambda: _kernel.increments_scratch(xq, self._om, self.coef))

    def to_truth_table(self, rate_hz: float = 40.0) -> dict[str, np.ndarray]:
        """Columns of truth.parquet (docs/format.md section 9) at ``rate_hz`` from t_start to t_end.

        Keys: t_s, lat_deg, lon_deg, alt_m, vn_mps, ve_mps, vu_mps, roll_deg, pitch_deg,
        heading_deg (heading in [0, 360)).
        """
        n = self.truth_rows(rate_hz)
        return self._truth_rows(rate_hz, 0, n)

    def truth_rows(self, rate_hz: float = 40.0) -> int:
        """Rows of :meth:`to_truth_table` at ``rate_hz``."""
        return int(np.floor((self.t_end_s - self.t_start_s) * rate_hz + 1e-9)) + 1

    def truth_table_chunks(self, rate_hz: float = 40.0, rows: int = 24_000, first: Pending | None = None):
        """:meth:`to_truth_table` in pieces of ``rows`` rows (a generator of dicts): the
        same values, never the whole table at once.  Each next piece is sampled on the
        worker threads while the caller uses the last (two pieces at most exist at once);
        ``first``: the first piece, already started (:meth:`truth_rows_start`)."""
        n = self.truth_rows(rate_hz)
        rows = int(rows)
        nxt = first if first is not None else self.truth_rows_start(rate_hz, 0, min(n, rows))
        for a in range(0, n, rows):
            cur = nxt
            if a + rows < n:
                nxt = self.truth_rows_start(rate_hz, a + rows, min(n, a + 2 * rows))
            yield cur.wait()

    def truth_rows_start(self, rate_hz: float, a: int, b: int, executor=None, one_section: bool = False) -> Pending:
        """Rows ``a .. b-1`` of :meth:`to_truth_table`, started on worker threads (or on
        ``executor``; ``one_section``: as one section on one worker of the kernels' pool,
        which leaves the other cores to the caller): ``.wait()`` gives the dict of columns.

        The workers sample the rows (:func:`navsim.truth.kernel._truth_core`) and make the
        columns of their sections (:func:`_truth_section`) into arrays made here."""
        t = self.t_start_s + np.arange(a, b) / rate_hz
        n = t.size
        pos, v_n, mat = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3, 3))
        cols = {"t_s": t, "lat_deg": np.empty(n), "lon_deg": np.empty(n), "alt_m": pos[:, 2],
                "vn_mps": v_n[:, 0], "ve_mps": v_n[:, 1], "vu_mps": np.empty(n), "roll_deg": np.empty(n),
                "pitch_deg": np.empty(n), "heading_deg": np.empty(n)}
        if one_section and executor is None:
            executor = _pool(1)
        futures = start_sections(_truth_section, n, 1, t, *self.kernel_args(), pos, v_n, mat, cols,
                                 scratch=lambda: _kernel.truth_scratch(self._om, self.coef), executor=executor)
        return Pending(futures, lambda: cols)

    def _truth_rows(self, rate_hz: float, a: int, b: int) -> dict[str, np.ndarray]:
        return self.truth_rows_start(rate_hz, a, b).wait()

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


def _euler(mat):
    """Roll, pitch and heading (rad; heading in [0, 2π)) of body-to-NED matrices (n, 3, 3)."""
    roll = np.arctan2(mat[:, 2, 1], mat[:, 2, 2])
    pitch = -np.arcsin(np.clip(mat[:, 2, 0], -1.0, 1.0))
    heading = np.mod(np.arctan2(mat[:, 1, 0], mat[:, 0, 0]), 2 * np.pi)
    return roll, pitch, heading


def _truth_sample(t, pos, v_n, mat, w_b, f_b) -> TruthSample:
    """The :class:`TruthSample` of the sampling kernel's outputs at times ``t``."""
    return TruthSample(t, pos[:, 0], pos[:, 1], pos[:, 2], v_n, mat, *_euler(mat), w_b, f_b)


def _truth_section(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat, cols, *scratch):
    """Rows ``i0 .. i1-1`` of truth.parquet (a section of :meth:`Trajectory.truth_rows_start`):
    the truth kernel's position, velocity and attitude there (:func:`navsim.truth.kernel._truth_core`:
    the values of :meth:`Trajectory.sample`, bit for bit), then the columns of
    :meth:`Trajectory.to_truth_table` from them, written into ``cols`` (arrays made by the
    caller: a worker allocates nothing; elementwise, so the sections do not change them).
    ``alt_m``, ``vn_mps``, ``ve_mps`` are views of ``pos`` and ``v_n``."""
    _kernel._truth_core(i0, i1, t, t0, dt, coef, om, ta, tb, tenv, cone_a, cone_w, pos, v_n, mat, *scratch)
    s = slice(i0, i1)
    np.rad2deg(pos[s, 0], out=cols["lat_deg"][s])
    np.rad2deg(pos[s, 1], out=cols["lon_deg"][s])
    np.negative(v_n[s, 2], out=cols["vu_mps"][s])
    roll = cols["roll_deg"][s]                       # the operations of _euler, in place
    np.arctan2(mat[s, 2, 1], mat[s, 2, 2], out=roll)
    np.rad2deg(roll, out=roll)
    pitch = cols["pitch_deg"][s]
    np.clip(mat[s, 2, 0], -1.0, 1.0, out=pitch)
    np.arcsin(pitch, out=pitch)
    np.negative(pitch, out=pitch)
    np.rad2deg(pitch, out=pitch)
    heading = cols["heading_deg"][s]
    np.arctan2(mat[s, 1, 0], mat[s, 0, 0], out=heading)
    np.mod(heading, 2 * np.pi, out=heading)
    np.rad2deg(heading, out=heading)


_LOBATTO: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _lobatto(m: int):
    if m not in _LOBATTO:
        _LOBATTO[m] = _kernel.lobatto(m)
    return _LOBATTO[m]


def from_knots(t_start_s: float, t_end_s: float, knot_t0_s: float, knot_dt_s: float,
               values: np.ndarray, d1: np.ndarray, d2: np.ndarray, **kw) -> Trajectory:
    """A trajectory from knot values and derivatives of every channel.

    Parameters
    ----------
    values, d1, d2 : (nch, nk) channel values and their first and second time
        derivatives at the knots ``knot_t0_s + k·knot_dt_s`` (channels as
        :data:`CHANNELS`, then envelopes).
    **kw : further :class:`Trajectory` fields (terms, cone, marks, ...).
    """
    nch, nk = values.shape
    coef = np.empty((nch, nk - 1, 6))
    for c in range(nch):
        coef[c] = hermite_coef(values[c], d1[c], d2[c], knot_dt_s)
    return Trajectory(t_start_s=t_start_s, t_end_s=t_end_s, knot_t0_s=knot_t0_s,
                      knot_dt_s=knot_dt_s, coef=coef, **kw)
