"""Repair and unwrap the recorded raw sensor sums of the fast data (docs/format.md section 6).

A raw sum (GSUM1..4, ASUM1..4) is the running total of one sensor's counts, recorded
as a 16-bit word that wraps modulo 2^16.  Fast frames carry no bit-repair words, so
this module repairs them from their own structure:

* **Bit-5 / bit-12 flips.**  A flipped bit 5 or 12 (docs/format.md section 3) changes one frame's
  sum by exactly ±32 or ±4096 counts (±4128 when both flip): a spike in the running
  total that reverses at the next frame.  Each frame is predicted from its neighbours
  in the same uniformly spaced segment with a short interpolation filter (exact for
  cubic trends, flat over the lower 60 % of the band so that rotor vibration is
  largely predicted too); a frame whose residual is explained by one of the three
  exact XOR masks much better than by no flip, judged against the local residual
  scale, is repaired.
* **Groups.**  The four gyro (or accelerometer) sums recorded at the same frames are
  repaired together (:func:`repair_group_flips`): the parity of the totals locates the
  flipped frames and the combination of flips, the sums' own predictors, fitted to
  their vibration lines, tell sensors 1-3 apart; where the parity does not hold, or in
  short segments, each sum is repaired alone as above.
* **Garbled words of drive-flagged records.**  A record the drive flagged may carry
  random bytes in its fast words; :func:`repair_flagged_garbles` replaces a raw sum
  of such a record that departs from the cubic through its neighbours by far more than
  the local scale.
* **Unwrapping.**  Inside a segment consecutive frames are one frame interval apart
  and the increment is taken as the signed 16-bit difference (a sensor would need
  32768 counts per frame, over 500 deg/s, to break that).  Across a gap (lost
  records, or a change of decimation) the increment is ``diff + 65536 k``; ``k`` is
  chosen nearest to the increment predicted by integrating the rate, linearly
  interpolated between the rates measured just before and just after the gap.  The
  choice is *unambiguous* when the allowance of that prediction (the fit's scatter and
  the change of the prediction with the polynomial degree, see :func:`predict_gap`)
  cannot reach the midpoint between the chosen candidate and the next one, half a
  wrap away; otherwise the gap is flagged ambiguous (the nearest candidate is still
  used).

The first recorded frame keeps its raw value (0..65535); later frames add unwrapped
increments, so ``counts[i] - counts[0]`` is the sensor's count change, exactly,
and ``counts[i] ≡ raw[i] (mod 2^16)`` after repair.

Everything is vectorised with numpy (the running medians of the local scales and the
parity's trend too: :func:`short_rolling_median`, :func:`segment_median`); the long
running median of the garble repair is a compiled recursion (:func:`rolling_median`);
each has a pure-Python reference of one step.  The only Python loops are over gaps,
the few search passes, and the neighbour classes of the fitted predictors.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass, field

import numpy as np

from tetradcore.assembly.redundancy import parity_vector
from tetradcore.jit import LazyKernels

#: the compiled kernel, made on first use (:mod:`tetradcore.jit`): importing this module,
#: and decoding a tape without drive-flagged records, never imports numba
_LAZY = LazyKernels(globals())
njit = _LAZY.njit

WRAP = 1 << 16                     #: modulus of a recorded 16-bit sum
HALF_WRAP = 1 << 15
FLIP_MASKS = np.array([1 << 5, 1 << 12, (1 << 5) | (1 << 12)], dtype=np.int64)  #: XOR masks tried
HALF_TAPS = 6                      #: neighbours used on each side of a frame
BAND_FRACTION = 0.6                #: fraction of the Nyquist band the predictor is flat over
RIDGE = 1e-3                       #: ridge weight on the filter taps (noise gain)
GAP_WINDOW_S = 2.0                 #: data used on each side of a gap to predict across it, s
MIN_WINDOW_FRAMES = 6              #: ... but at least this many frames when available
#: Log-likelihood threshold for a flip: flips are rare, so the flipped hypothesis must
#: explain the residual better by this many units of (residual/sigma)^2 / 2.
FLIP_THRESHOLD = 10.0
SIGMA_FLOOR_COUNTS = 1.0           #: smallest residual scale (count quantisation)
GAIN_SAMPLES = 2000                #: interior frames sampled for the edge-predictor gains
GAIN_STRIDE = 5                    #: ... at least every this many frames
SIGMA_CHUNK_FRAMES = 50            #: frames per chunk of the local residual scale
SIGMA_CHUNKS = 5                   #: chunks in the rolling median of the scale
EXPLAIN_SIGMAS = 4.5               #: after a repair no residual nearby may exceed this many sigmas
ROBUST_CAP = 6.0                   #: a residual beyond this many sigmas costs no more (outliers)
SUSPECT_SIGMAS = 3.0               #: frames with a residual above this many sigmas are searched
GAP_MARGIN_COUNTS = 64.0           #: fixed allowance in a gap's prediction uncertainty
# parity (sensor redundancy) of a group of four sums
PARITY_HALF_WINDOW = 6             #: frames on each side in the running median of the parity
MIN_PARITY_SEGMENT = 2 * PARITY_HALF_WINDOW + 1   #: shorter segments: per-sum repair only
PARITY_SIGMA_COUNTS = 0.7          #: scale of the parity's quantisation noise (within +-(1+sqrt3)/2)
PARITY_TOL_COUNTS = 3.0            #: a repair must leave the frame's parity within this of its trend
PARITY_SUSPECT_COUNTS = 4.0        #: a frame whose parity departs this much is searched
PARITY_DRIFT_COUNTS = 0.5          #: a median parity change per frame above this is removed before the median
PARITY_MAX_SPREAD_COUNTS = 1.0     #: largest median |change - drift| where the parity is used (0.4, at most 0.65, when it holds)
#: Cost of leaving a frame's parity unexplained (a random bit error, a garbled word): a
#: combination of flips that the sums' own predictors reject costs more than this.
PARITY_UNEXPLAINED_COST = 5.0 * FLIP_THRESHOLD
GROUP_PASSES = 8                   #: search passes of the group repair
MEDIAN_BLOCK = 16384               #: samples per block of :func:`segment_median` (bounds its temporaries)
#: Every combination of the four masks (0, 32, 4096, 4128) over four sensors: (256, 4) indices.
_COMBOS = np.stack(np.meshgrid(*[np.arange(4)] * 4, indexing="ij"), -1).reshape(-1, 4)
_MASKS0 = np.concatenate([[0], FLIP_MASKS])


@dataclass
class GapInfo:
    """The unwrap decision across one break between segments.

    Attributes
    ----------
    index : index of the first frame after the break.
    dt_s : time from the last frame before to the first frame after.
    wraps : chosen number of whole 2^16 wraps added to the signed difference.
    predicted_counts : increment predicted from the rates on both sides.
    chosen_counts : increment used.
    uncertainty_counts : allowance on the prediction.
    ambiguous : True when the allowance reaches half a wrap from the chosen candidate.
    """

    index: int
    dt_s: float
    wraps: int
    predicted_counts: float
    chosen_counts: int
    uncertainty_counts: float
    ambiguous: bool

    def as_dict(self) -> dict:
        return {
            "index": int(self.index),
            "dt_s": float(self.dt_s),
            "wraps": int(self.wraps),
            "predicted_counts": float(self.predicted_counts),
            "chosen_counts": int(self.chosen_counts),
            "uncertainty_counts": float(self.uncertainty_counts),
            "ambiguous": bool(self.ambiguous),
        }


@dataclass
class SumResult:
    """Repaired and unwrapped raw sum of one sensor.

    Attributes
    ----------
    counts : (n,) int64 unwrapped running total.
    flip_mask : (n,) int64 XOR mask applied to each frame's raw word (0 = none).
    gap_ambiguous : (n,) bool, True at the first frame after an ambiguous gap.
    gaps : every break between segments, in order.
    """

    counts: np.ndarray
    flip_mask: np.ndarray
    gap_ambiguous: np.ndarray
    gaps: list[GapInfo] = field(default_factory=list)

    @property
    def n_repaired(self) -> int:
        return int(np.count_nonzero(self.flip_mask))

    @property
    def n_ambiguous(self) -> int:
        return int(sum(g.ambiguous for g in self.gaps))


# --- predictor design ------------------------------------------------------------------


def _design(left: int, right: int) -> np.ndarray:
    """Interpolation weights for offsets -left..-1, 1..right (length 2*HALF_TAPS).

    Minimises the prediction error over the band [0, BAND_FRACTION*pi] plus a small
    ridge on the taps, subject to exactness for polynomials up to degree 3 (degree
    ``left + right - 1`` when fewer neighbours are available, degree 2 at most for a
    one-sided extrapolation).
    """
    offsets = np.array([k for k in range(-left, 0)] + [k for k in range(1, right + 1)], dtype=float)
    out = np.zeros(2 * HALF_TAPS)
    if offsets.size == 0:
        return out
    deg = min(3 if (left and right) else 2, offsets.size - 1)
    w = np.linspace(0.0, BAND_FRACTION * np.pi, 64)
    # real least squares on cos and sin parts of 1 - sum h_k exp(j w k)
    a = np.vstack([np.cos(np.outer(w, offsets)), np.sin(np.outer(w, offsets))]) / np.sqrt(w.size)
    b = np.concatenate([np.ones(w.size), np.zeros(w.size)]) / np.sqrt(w.size)
    q = a.T @ a + RIDGE * np.eye(offsets.size)
    c = np.vstack([offsets**p for p in range(deg + 1)])            # exactness constraints
    d = np.zeros(deg + 1)
    d[0] = 1.0
    kkt = np.block([[q, c.T], [c, np.zeros((deg + 1, deg + 1))]])
    rhs = np.concatenate([a.T @ b, d])
    h = np.linalg.lstsq(kkt, rhs, rcond=None)[0][: offsets.size]
    idx = (offsets + HALF_TAPS - (offsets > 0)).astype(int)        # -M..-1 -> 0..M-1, 1..M -> M..2M-1
    out[idx] = h
    return out


@functools.cache
def _design_table() -> tuple[np.ndarray, np.ndarray]:
    """Weights H[left, right, :] and each design's residual-scale gain relative to the interior."""
    m = HALF_TAPS
    table = np.zeros((m + 1, m + 1, 2 * m))
    for left in range(m + 1):
        for right in range(m + 1):
            table[left, right] = _design(left, right)
    # scale gain: white-noise gain and band error, relative to the interior design
    w = np.linspace(0.0, np.pi, 256)
    offs = np.concatenate([np.arange(-m, 0), np.arange(1, m + 1)]).astype(float)
    resp = 1.0 - np.einsum("lrk,wk->lrw", table, np.exp(1j * np.outer(w, offs)))
    band_rms = np.sqrt(np.mean(np.abs(resp) ** 2, axis=-1))
    gain = band_rms / band_rms[m, m]
    gain[0, 0] = np.inf
    return table, np.maximum(gain, 1.0)


def _offsets() -> np.ndarray:
    m = HALF_TAPS
    return np.concatenate([np.arange(-m, 0), np.arange(1, m + 1)])


# --- segments ---------------------------------------------------------------------------


def segment_starts(t_s: np.ndarray, frame_dt_s: float | np.ndarray, tol_s: float = 1e-3) -> np.ndarray:
    """Bool (n,): True where a uniformly spaced segment starts.

    Parameters
    ----------
    t_s : (n,) frame times, s.
    frame_dt_s : nominal frame spacing (scalar, or (n,) per frame: D × 0.025 s of the
        frame's record).

    A segment breaks at frame i when ``t_s[i] - t_s[i-1]`` is not the nominal spacing
    (lost records) or the spacing changes (a new decimation).
    """
    t_s = np.asarray(t_s, dtype=float)
    n = t_s.size
    dt_nom = np.broadcast_to(np.asarray(frame_dt_s, dtype=float), (n,))
    start = np.ones(n, dtype=bool)
    if n > 1:
        ok = np.abs(np.diff(t_s) - dt_nom[1:]) <= tol_s
        ok &= np.abs(dt_nom[1:] - dt_nom[:-1]) <= tol_s
        start[1:] = ~ok
    return start


def _signed16(d: np.ndarray) -> np.ndarray:
    """``d`` as a signed 16-bit difference, -32768..32767 (``d`` mod 2^16, shifted).

    For integers by a mask (two's complement: ``v & 0xFFFF`` is ``v mod 2^16`` for any
    sign, and much cheaper than ``%``); other types by ``%``.
    """
    d = np.asarray(d)
    if d.dtype.kind == "i":
        return ((d + HALF_WRAP) & (WRAP - 1)) - HALF_WRAP
    return ((d + HALF_WRAP) % WRAP) - HALF_WRAP


# --- flip repair -------------------------------------------------------------------------


def _residuals(x: np.ndarray, weights: np.ndarray, gather: np.ndarray) -> np.ndarray:
    return x - np.einsum("nk,nk->n", weights, x[gather])


def _class_gains(x, pr: "_Predictor") -> np.ndarray:
    """Per neighbour class (``left * (HALF_TAPS + 1) + right``, (HALF_TAPS + 1)² values):
    the residual scale of its predictor (``pr``) relative to the interior predictor.

    Near a segment edge fewer neighbours are available and the prediction is worse.
    Each edge design present is applied to (a subsample of) the interior frames of
    the same series (:attr:`_Predictor.gain_sample`); the ratio of median absolute
    residuals to the interior design's is the gain (>= 1), assuming the signal's
    spectrum is the same along the series.  The interior class, and classes absent,
    have gain 1 (4 for every class when the series has too few interior frames);
    :func:`_apply_class_gains` scales a per-frame scale by them.
    """
    m = HALF_TAPS
    by_class = np.ones((m + 1) ** 2)
    inner, gather = pr.gain_sample
    if inner.size < 8:
        return by_class * 4.0
    xg = x[gather]
    edge = pr.edge_classes
    # the interior design (row 0) and every edge design present, applied at once (einsum's own
    # loop: a BLAS product of this shape starts threads that cost more than it on a busy machine)
    designs = pr.table.reshape(-1, 2 * m)[np.concatenate([[m * (m + 1) + m], edge])]
    dev = np.abs(x[inner][None, :] - np.einsum("ck,sk->cs", designs, xg))
    # each row's median (np.median's figures: the middle value, or the mean of the two middle ones)
    h = dev.shape[1] // 2
    if dev.shape[1] % 2:
        med = np.partition(dev, h, axis=1)[:, h]
    else:
        part = np.partition(dev, (h - 1, h), axis=1)
        med = (part[:, h - 1] + part[:, h]) / 2
    by_class[edge] = np.maximum(1.0, med[1:] / (med[0] + 1e-9))
    return by_class


def _apply_class_gains(scale: np.ndarray, pr: "_Predictor", gains: np.ndarray) -> np.ndarray:
    """``scale * gains[pr.cls]`` (:func:`_class_gains`), multiplying only the frames whose
    gain is not 1: the edge frames (``scale`` is modified in place and returned)."""
    if gains[HALF_TAPS * (HALF_TAPS + 1) + HALF_TAPS] != 1.0:      # too few interior frames: every class
        return scale * gains[pr.cls]
    scale[pr.edge] *= gains[pr.cls[pr.edge]]
    return scale


def _classes(cls: np.ndarray) -> np.ndarray:
    """The neighbour classes (``left * (HALF_TAPS + 1) + right``) present, ascending."""
    return np.flatnonzero(np.bincount(cls, minlength=(HALF_TAPS + 1) ** 2))


@functools.cache
def _exact_null_space(lo: int, ro: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Taps of neighbour class (lo, ro): which offsets, and the null space of the
    polynomial exactness constraints (:func:`_design`) that :func:`_adaptive_table` fits in."""
    off = _offsets()
    sel = (off >= -lo) & (off <= ro)
    offs = off[sel].astype(float)
    deg = min(3 if (lo and ro) else 2, offs.size - 1)
    cmat = np.vstack([offs**p for p in range(deg + 1)])
    return sel, np.linalg.svd(cmat)[2][deg + 1 :].T, deg


def _chunk_medians(values: np.ndarray, overwrite: bool = False) -> np.ndarray:
    """Median of the finite values of each row of ``values`` (2-D), NaN for a row without one.

    The same figures as ``np.nanmedian(values, axis=1)`` (the mean of the two middle
    values for an even count), vectorised: NaN sorts last, so the middle of the first
    ``count`` sorted values is picked by index.  A row whose largest sorted value is
    finite is all finite, its middle at a fixed index (the common case: one pass); only
    the other rows count their finite values.  ``overwrite``: sort ``values`` in place
    (a temporary of the caller's: no copy of it).
    """
    if overwrite:
        values.sort(axis=1)
        srt = values
    else:
        srt = np.sort(values, axis=1)
    rows, width = values.shape
    if width == 0:
        return np.full(rows, np.nan)
    m = width // 2
    med = srt[:, m].copy() if width % 2 else 0.5 * (srt[:, m - 1] + srt[:, m])
    part = np.flatnonzero(~np.isfinite(srt[:, -1]))
    if part.size:
        sp = srt[part]
        cnt = np.count_nonzero(np.isfinite(sp), axis=1)
        lo = np.maximum((cnt - 1) // 2, 0)
        hi = np.maximum(cnt // 2, 0)
        k = np.arange(part.size)
        pm = np.where(cnt % 2 == 1, sp[k, hi], 0.5 * (sp[k, lo] + sp[k, hi]))
        med[part] = np.where(cnt > 0, pm, np.nan)
    return med


def running_max(x: np.ndarray, size: int) -> np.ndarray:
    """Centred running maximum over ``size`` (odd) samples, over the part of each window
    inside the series.

    The figures of :func:`scipy.ndimage.maximum_filter1d` with its default ``reflect``
    mode (a reflected sample is one the window holds already), or ``constant`` with a
    ``cval`` at most the series' minimum; without scipy (0.4-0.6 s of imports that a
    decode need not pay).  Doubling windows (a sparse table): after k passes ``m[j]`` is
    the maximum over the 2^k samples from j, and a window of ``size`` is the maximum of
    two of them overlapping, so log2(size) vectorised passes, exact.
    """
    x = np.asarray(x)
    if size % 2 != 1:
        raise ValueError(f"running_max: size {size} must be odd")
    n, half = x.size, size // 2
    if n == 0 or half == 0:
        return x.copy()
    lowest = -np.inf if x.dtype.kind == "f" else np.iinfo(x.dtype).min
    m = np.full(n + 2 * half, lowest, dtype=x.dtype)
    m[half:half + n] = x
    w = 1
    while 2 * w <= size:
        m = np.maximum(m[:-w], m[w:])
        w *= 2
    return np.maximum(m[:n], m[size - w:size - w + n])


@njit(cache=True)
def _rolling_median_kernel(x, half, min_periods, out):  # pragma: no cover - compiled
    """Centred running median of the finite values of ``x`` over ``2 half + 1`` samples.

    A sorted buffer of the window's finite values is kept: each step removes the value
    leaving at ``i - half - 1`` and inserts the one entering at ``i + half`` (binary
    search, shift), so a step costs O(window) moves and no sort.
    """
    n = x.size
    buf = np.empty(2 * half + 1)
    cnt = 0
    for j in range(min(half, n)):                      # the window of sample 0 before its centre
        v = x[j]
        if np.isfinite(v):
            k = np.searchsorted(buf[:cnt], v)
            buf[k + 1:cnt + 1] = buf[k:cnt].copy()
            buf[k] = v
            cnt += 1
    for i in range(n):
        j = i - half - 1
        if j >= 0:
            v = x[j]
            if np.isfinite(v):
                k = np.searchsorted(buf[:cnt], v)
                buf[k:cnt - 1] = buf[k + 1:cnt].copy()
                cnt -= 1
        j = i + half
        if j < n:
            v = x[j]
            if np.isfinite(v):
                k = np.searchsorted(buf[:cnt], v)
                buf[k + 1:cnt + 1] = buf[k:cnt].copy()
                buf[k] = v
                cnt += 1
        if cnt >= min_periods and cnt > 0:
            m = cnt // 2
            out[i] = buf[m] if cnt % 2 == 1 else (buf[m] + buf[m - 1]) / 2
        else:
            out[i] = np.nan


def rolling_median(x: np.ndarray, window: int, min_periods: int = 1) -> np.ndarray:
    """Centred running median over ``window`` (odd) samples, NaN skipped.

    The figures of ``pandas.Series(x).rolling(window, center=True,
    min_periods=min_periods).median()`` (NaN where fewer than ``min_periods`` finite
    values are in the window), by the compiled kernel :func:`_rolling_median_kernel`;
    :func:`rolling_median_step` is its pure-Python reference for one sample.
    """
    if window % 2 != 1:
        raise ValueError(f"rolling_median: window {window} must be odd")
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty(x.size)
    _LAZY.kernel("_rolling_median_kernel")(x, window // 2, max(int(min_periods), 1), out)
    return out


_LAZY.seal()
compile_kernels = _LAZY.compile
__getattr__ = _LAZY.getattr
__dir__ = _LAZY.dir


def rolling_median_step(x, i: int, window: int, min_periods: int = 1) -> float:
    """The running median at sample ``i`` (pure Python, the reference of :func:`rolling_median`)."""
    half = window // 2
    vals = sorted(float(v) for v in x[max(0, i - half):i + half + 1] if np.isfinite(v))
    if len(vals) < max(min_periods, 1):
        return float("nan")
    m = len(vals) // 2
    return vals[m] if len(vals) % 2 else (vals[m - 1] + vals[m]) / 2


def short_rolling_median(x: np.ndarray, window: int) -> np.ndarray:
    """:func:`rolling_median` with ``min_periods`` 1 for a short window, vectorised: the
    windows (NaN beyond the ends) as rows of :func:`_chunk_medians`; when ``x`` is all
    finite, the windows inside the series as ``window`` shifted slices whose middle
    :func:`select_middle` picks (the same value), and the ``window // 2`` cut windows at
    each end sorted one by one (a few floats each).  Without compiled code, so a clean
    tape's decode never starts the compiler's runtime (about 50 MB)."""
    half = window // 2
    x = np.asarray(x, float)
    n = x.size
    if n <= 2 * half or not np.isfinite(x).all():
        padded = np.concatenate([np.full(half, np.nan), x, np.full(half, np.nan)])
        return _chunk_medians(np.lib.stride_tricks.sliding_window_view(padded, window))
    out = np.empty(n)
    out[half:n - half] = select_middle([x[j:n - 2 * half + j] for j in range(window)])
    for i in (*range(half), *range(n - half, n)):           # min_periods 1: the values inside
        vals = sorted(x[max(i - half, 0):i + half + 1].tolist())
        m = len(vals) // 2
        out[i] = vals[m] if len(vals) % 2 else 0.5 * (vals[m - 1] + vals[m])
    return out


def _local_scale(absr: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Robust local scale of residuals: chunk medians, then a rolling median over chunks
    (the floor and the factor applied to the chunks, then repeated over their frames)."""
    n = absr.size
    nchunk = -(-n // SIGMA_CHUNK_FRAMES)
    padded = np.empty(nchunk * SIGMA_CHUNK_FRAMES)
    padded[n:] = np.nan
    padded[:n] = absr
    np.copyto(padded[:n], np.nan, where=~valid)
    med = _chunk_medians(padded.reshape(nchunk, SIGMA_CHUNK_FRAMES), overwrite=True)
    med = _fill_nan(short_rolling_median(med, SIGMA_CHUNKS))
    if not np.isfinite(med).all():
        med = np.full(nchunk, SIGMA_FLOOR_COUNTS / 1.4826)
    return np.repeat(np.maximum(med * 1.4826, SIGMA_FLOOR_COUNTS), SIGMA_CHUNK_FRAMES)[:n]


def _fill_nan(v: np.ndarray) -> np.ndarray:
    """NaN replaced by the last finite value before, then (at the start) the first after."""
    ok = np.isfinite(v)
    if ok.all() or not ok.any():
        return v
    idx = np.where(ok, np.arange(v.size), -1)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(ok))
    idx[idx < 0] = first
    return v[idx]


class _Predictor:
    """Per-frame interpolation weights of one series, applied cheaply.

    Interior frames (``HALF_TAPS`` neighbours on both sides inside their segment) share
    one filter, applied as shifted slices; the few frames near segment edges get their
    own designs, applied by gathering.
    """

    def __init__(self, seg_start: np.ndarray, table: np.ndarray | None = None):
        n = seg_start.size
        self.n = n
        seg_id = np.cumsum(seg_start) - 1
        starts = np.flatnonzero(seg_start)
        ends = np.append(starts[1:], n)
        idx = np.arange(n)
        #: each frame's segment [seg_lo, seg_hi)
        self.seg_lo, self.seg_hi = starts[seg_id], ends[seg_id]
        self.left = np.minimum(HALF_TAPS, idx - self.seg_lo)
        self.right = np.minimum(HALF_TAPS, self.seg_hi - 1 - idx)
        self.usable = (self.left + self.right) >= 2
        self.interior = (self.left == HALF_TAPS) & (self.right == HALF_TAPS)
        self.edge = np.flatnonzero(~self.interior & self.usable)
        self.offsets = _offsets()
        self.edge_g = np.clip(self.edge[:, None] + self.offsets[None, :], 0, n - 1)
        m = HALF_TAPS
        self.cls = self.left * (m + 1) + self.right                 # neighbour class of each frame
        present = _classes(self.cls[self.usable])
        #: classes with weights to fit (a null space left by the exactness), for _adaptive_table
        self.fitted_classes = tuple(int(c) for c in present if _exact_null_space(*divmod(int(c), m + 1))[1].shape[1])
        #: edge classes present (all but the interior one), for _class_gains
        self.edge_classes = present[present != m * (m + 1) + m]
        #: the interior frames sampled by _class_gains, and their neighbours' indices (n_s, 2M)
        inner = np.flatnonzero(self.interior)
        inner = inner[:: max(GAIN_STRIDE, inner.size // GAIN_SAMPLES)]
        self.gain_sample = (inner, inner[:, None] + self.offsets[None, :])
        self._set_table(_design_table()[0] if table is None else table)

    def _set_table(self, table: np.ndarray) -> None:
        """Weights ``table[left, right]`` (:func:`_design_table`'s layout) for the frames' classes."""
        self.table = table
        self.h_int = table[HALF_TAPS, HALF_TAPS]
        self.edge_w = table[self.left[self.edge], self.right[self.edge]]

    def with_table(self, table: np.ndarray) -> "_Predictor":
        """The same segments' predictor with other weights (the geometry is shared, not rebuilt)."""
        new = copy.copy(self)
        new._set_table(table)
        return new

    def weights_at(self, j: np.ndarray) -> np.ndarray:
        """(len(j), 2M) weights of frames j (0 where unusable)."""
        w = self.table[self.left[j], self.right[j]].copy()
        w[~self.usable[j]] = 0.0
        return w

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """x minus its prediction; 0 at unusable frames.

        Interior frames: ``x[i] - Σ_o h_o x[i + o]``, accumulated as shifted slices (one
        multiply-add over the whole series per tap: much cheaper than ``np.convolve``'s
        per-output dot for a 12-tap filter); frames near edges by their own designs.
        """
        n = x.size
        pred = np.zeros(n)
        for o, h in zip(self.offsets.tolist(), self.h_int.tolist()):
            if abs(o) >= n:
                continue
            if o < 0:
                pred[-o:] += h * x[: n + o]
            else:
                pred[: n - o] += h * x[o:]
        r = x - pred
        if self.edge.size:
            r[self.edge] = x[self.edge] - np.einsum("nk,nk->n", self.edge_w, x[self.edge_g])
        r[~self.usable] = 0.0
        return r

    def update(self, r: np.ndarray, x: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """``r`` (the :meth:`residuals` of ``x`` before it changed at ``frames``) made the
        residuals of ``x`` again, in place, and returned.

        Only the rows whose residual reads a changed frame (within ``HALF_TAPS`` of one)
        are recomputed, each by the operations of :meth:`residuals` in the same order (the
        interior filter's taps added from zero one by one; every edge frame by its design),
        so the figures are those of a full recomputation; unusable rows stay 0.
        """
        n = x.size
        m = HALF_TAPS
        frames = np.asarray(frames, np.int64).ravel()
        if frames.size == 0:
            return r
        rows = np.unique(np.clip(frames[:, None] + np.arange(-m, m + 1)[None, :], 0, n - 1))
        j = rows[self.interior[rows]]
        if j.size:
            pred = np.zeros(j.size)
            for o, h in zip(self.offsets.tolist(), self.h_int.tolist()):
                pred += h * x[j + o]
            r[j] = x[j] - pred
        if self.edge.size:
            r[self.edge] = x[self.edge] - np.einsum("nk,nk->n", self.edge_w, x[self.edge_g])
        return r


def _adaptive_table(x: np.ndarray, pr: _Predictor, exclude: np.ndarray) -> np.ndarray:
    """Interpolation weights fitted to the series itself (least squares), per neighbour class.

    The fixed design predicts the band up to :data:`BAND_FRACTION` of Nyquist but
    amplifies lines above it (the rotor's 4/rev, 21 Hz, appears at 19 Hz in 40-Hz
    frames); fitted weights learn the series' own vibration lines and predict them.
    For every class of neighbours present (left, right), the weights minimise the
    squared prediction error over a sample of interior frames (away from the frames in
    ``exclude``: suspected flips), with the same exactness for polynomials as
    :func:`_design` and a small ridge; classes without enough data keep the fixed design.

    With ``a`` (s, 2M) the sampled neighbours minus the frame (``x[i + o] - x[i]``), the
    prediction error of weights ``h`` is ``-a h``.  A class's weights are ``h = h0 + N z``
    (``h0`` its fixed design, exact already; ``N`` the null space of its exactness
    constraints, :func:`_exact_null_space`), so ``z`` solves the ridge normal equations
    ``(Nᵀ aᵀ a N + ρ I) z = -Nᵀ aᵀ a h0 - ρ Nᵀ h0``.  Every class's ``N`` (zero on
    the taps it does not use) lies in the span of ``Q``, the null space of the quadratic
    constraints on all 2M taps (:func:`_quadratic_null_space`), so ``a N = (a Q)(Qᵀ N)``:
    one product ``b = a Q`` (the motion up to quadratics taken out, so the Gram matrix
    ``bᵀ b`` keeps its precision) and ``bᵀ a`` serve every class; the classes' normal
    equations, at most (2M-3)-square, are solved as one stack (:func:`_class_stack`,
    zero-padded).  The figures equal the per-class least squares to rounding
    (a test compares them).
    """
    m = HALF_TAPS
    table = pr.table.copy()
    ok = pr.interior & ~(running_max(exclude.astype(np.uint8), 4 * m + 1) > 0)
    sample = np.flatnonzero(ok)
    if sample.size < 20 * 2 * m:
        return table
    sample = sample[:: max(1, sample.size // (2 * GAIN_SAMPLES))]
    classes = pr.fitted_classes
    if not classes:
        return table
    mq, null, h0, nh0 = _class_stack(classes)
    off = _offsets()
    a_all = x[sample[:, None] + off[None, :]] - x[sample][:, None]       # error = -a @ h (sum h = 1)
    b = a_all @ _quadratic_null_space()                                 # (s, 2M - 3)
    gram = b.T @ b
    ba = b.T @ a_all                                                    # (2M - 3, 2M): bᵀ a h0 = ba h0
    rho = 0.05 * sample.size                                            # ridge on the taps, counts^2
    mqt = mq.transpose(0, 2, 1)
    lhs = mqt @ gram @ mq + rho * np.eye(mq.shape[2])                   # (C, D, D), D the largest null space
    rhs = -(mqt @ (ba @ h0.T).T[:, :, None])[:, :, 0] - rho * nh0      # (C, D)
    z = np.linalg.solve(lhs, rhs[:, :, None])[:, :, 0]                 # 0 on a class's padding
    table.reshape(-1, 2 * m)[list(classes)] = h0 + (null @ z[:, :, None])[:, :, 0]
    return table


@functools.cache
def _class_stack(classes: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The constants of :func:`_adaptive_table`'s classes, stacked and zero-padded to the
    largest null-space dimension D: Qᵀ N (C, 2M-3, D), N on all 2M taps (C, 2M, D), the
    fixed designs h0 (C, 2M) and Nᵀ h0 (C, D).  A padded column of N is zero, so its
    normal equation reads ρ z = 0."""
    m = HALF_TAPS
    table = _design_table()[0]
    dims = [_exact_null_space(*divmod(c, m + 1))[1].shape[1] for c in classes]
    d = max(dims)
    mq = np.zeros((len(classes), 2 * m - 3, d))
    null = np.zeros((len(classes), 2 * m, d))
    h0 = np.zeros((len(classes), 2 * m))
    for k, c in enumerate(classes):
        lo, ro = divmod(c, m + 1)
        sel, nul, _ = _exact_null_space(lo, ro)
        mq[k, :, : dims[k]] = _null_in_quadratic(lo, ro)
        null[k][np.ix_(sel, np.arange(dims[k]))] = nul
        h0[k] = table[lo, ro]
    nh0 = np.einsum("ckd,ck->cd", null, h0)
    for a in (mq, null, h0, nh0):
        a.flags.writeable = False
    return mq, null, h0, nh0


@functools.cache
def _quadratic_null_space() -> np.ndarray:
    """(2M, 2M - 3) orthonormal null space of the constraints exact for quadratics on all
    2M taps: it holds every class's null space (:func:`_exact_null_space`), zero-padded."""
    offs = _offsets().astype(float)
    return np.linalg.svd(np.vstack([offs**p for p in range(3)]))[2][3:].T


@functools.cache
def _null_in_quadratic(lo: int, ro: int) -> np.ndarray:
    """Qᵀ N: the null space of class (lo, ro), zero-padded to 2M taps, in the basis of
    :func:`_quadratic_null_space` (exact: N lies in its span)."""
    sel, null, _ = _exact_null_space(lo, ro)
    full = np.zeros((2 * HALF_TAPS, null.shape[1]))
    full[sel] = null
    return _quadratic_null_space().T @ full


def _fixed_outliers(x: np.ndarray, base: _Predictor) -> np.ndarray:
    """Frames whose residual with the fixed design (``base``) exceeds :data:`SUSPECT_SIGMAS`
    local scales: left out of the fit of :func:`_adaptive_table`."""
    r = np.abs(base.residuals(x))
    return r > SUSPECT_SIGMAS * _local_scale(r, base.interior)


def _fitted_predictor(x: np.ndarray, seg_start: np.ndarray, exclude: np.ndarray | None = None,
                      base: _Predictor | None = None) -> _Predictor:
    """A predictor whose weights are fitted to the series x (:func:`_adaptive_table`), away
    from the frames in ``exclude`` and from the outliers of a first pass with the fixed design
    (``base``: the fixed-design predictor of ``seg_start``, built when not given)."""
    base = _Predictor(seg_start) if base is None else base
    bad = _fixed_outliers(x, base)
    if exclude is not None:
        bad |= exclude
    return base.with_table(_adaptive_table(x, base, bad))


@dataclass
class _SumFit:
    """One sum's fitted predictor, its residuals and their inverse variances (0 where unusable)."""

    pr: _Predictor
    r: np.ndarray
    inv_var: np.ndarray


def _fit_sum(x: np.ndarray, base: _Predictor, bad: np.ndarray) -> _SumFit:
    """The fit of :func:`_fitted_predictor` away from ``bad``, with the residual scale of
    :func:`repair_flips`: the local scale times the edge designs' gains (:func:`_class_gains`)."""
    pr = base.with_table(_adaptive_table(x, base, bad))
    r = pr.residuals(x)
    sigma = _apply_class_gains(_local_scale(np.abs(r), pr.interior), pr, _class_gains(x, pr))
    return _SumFit(pr, r, np.where(pr.usable, 1.0 / sigma**2, 0.0))


def repair_flips(counts: np.ndarray, raw: np.ndarray, seg_start: np.ndarray, passes: int = 8,
                 fit: _SumFit | None = None) -> np.ndarray:
    """XOR masks (n,) that repair bit-5/12 flips in one sensor's raw sums.

    Each frame is predicted from up to ``HALF_TAPS`` neighbours on each side within its
    segment; the residuals ``r`` are weighted by a local robust scale ``sigma``
    (scaled up for the weaker predictors near segment edges).  For every suspicious
    frame ``f`` (a residual above :data:`SUSPECT_SIGMAS`, or near one) and mask ``m``
    the change of ``J = sum (r / sigma)^2`` that flipping ``f`` by ``m`` would make is
    computed in closed form (``r`` is linear in the values), and likewise for two
    flips in adjacent frames (a burst: two same-sign flips side by side look like a
    plateau that no single flip explains).  Flips that lower ``J / 2`` by more than
    :data:`FLIP_THRESHOLD` per flip, leave no residual above :data:`EXPLAIN_SIGMAS`
    nearby (so a manoeuvre or landing transient is never "repaired") and are the best
    within the reach of their influence are applied; the search repeats until nothing
    is left to repair.  The cost is robust (capped at :data:`ROBUST_CAP` sigmas per
    residual) so an unrepairable error is not explained by flipping its neighbours.

    Parameters
    ----------
    counts : (n,) sums unwrapped inside segments (any offset per segment; int64, or
        those integers as float64).
    raw : (n,) recorded 16-bit words.
    seg_start : (n,) bool, True at the first frame of each uniform segment.
    passes : maximum number of search passes.
    fit : the series' fit (:func:`_fit_sum` away from :func:`_fixed_outliers`) when made
        already (:func:`repair_group_flips` shares it); made here when not given.

    Returns
    -------
    mask : (n,) int64 XOR mask per frame (0, 32, 4096 or 4128).
    """
    n = counts.size
    mask = np.zeros(n, dtype=np.int64)
    if n < 3:
        return mask
    m_ = HALF_TAPS
    raw = np.asarray(raw, dtype=np.int64)
    x = counts.astype(np.float64)
    if fit is None:
        base = _Predictor(np.asarray(seg_start, dtype=bool))
        fit = _fit_sum(x, base, _fixed_outliers(x, base))
    pr, inv_var = fit.pr, fit.inv_var
    r = fit.r.copy()                                # updated in place below; the fit may be shared
    reach = 2 * m_
    inv_sd = np.sqrt(inv_var)
    for _ in range(passes):
        susp = np.abs(r) * inv_sd > SUSPECT_SIGMAS
        if not susp.any():
            break
        cand = np.flatnonzero(running_max(susp.astype(np.uint8), 2 * m_ + 1) > 0)
        c1 = np.minimum(cand + 1, n - 1)
        # rows j = f + span around each candidate and the row coefficients of x
        span = np.arange(-m_, m_ + 2)
        jrow = cand[:, None] + span[None, :]
        rows = np.clip(jrow, 0, n - 1)                                    # (c, 2M+2)
        valid = (jrow >= 0) & (jrow < n)
        # the coefficient of x[j + q - M] in row j's residual: 1 for q = M, else minus the
        # row's weight on that tap (0 for a row that is not usable); only the two taps
        # read, that of x[f] (q = f - j + M) and of x[f+1], gathered
        usable_rows = pr.usable[rows]
        left, right = pr.left[rows], pr.right[rows]

        def coef_at(q):
            tap = np.clip(np.where(q < m_, q, q - 1), 0, 2 * m_ - 1)
            w = np.where(usable_rows, pr.table[left, right, tap[None, :]], 0.0)
            return np.where(q[None, :] == m_, 1.0, -w)

        q0 = m_ - span                                                    # f - j + M
        q1 = q0 + 1
        ok0 = valid & ((q0 >= 0) & (q0 <= 2 * m_))[None, :]
        ok1 = valid & ((q1 >= 0) & (q1 <= 2 * m_))[None, :] & (cand[:, None] + 1 < n)
        a0 = np.where(ok0, coef_at(q0), 0.0)                              # A_f[j]
        a1 = np.where(ok1, coef_at(q1), 0.0)                              # A_{f+1}[j]
        iv = inv_var[rows] * valid
        rr = r[rows]
        cur = raw[cand] ^ mask[cand]
        cur1 = raw[c1] ^ mask[c1]
        d0 = ((cur[:, None] ^ FLIP_MASKS[None, :]) - cur[:, None]).astype(float)      # (c, 3)
        d1 = ((cur1[:, None] ^ FLIP_MASKS[None, :]) - cur1[:, None]).astype(float)
        d1[cand + 1 >= n] = 0.0
        # robust cost: each residual costs (r/sigma)^2 / 2, at most ROBUST_CAP^2 / 2, so that an
        # unrepairable error (a random bit, a garbled byte) is not "explained" by flipping its neighbours
        cap = ROBUST_CAP**2

        def cost(res):
            return 0.5 * np.sum(np.minimum(res**2 * iv[:, None, :], cap), axis=-1)

        old = cost(rr[:, None, :])[:, 0]
        s0 = old[:, None] - cost(rr[:, None, :] + d0[:, :, None] * a0[:, None, :])                  # (c, 3)
        both = (d0[:, :, None, None] * a0[:, None, None, :] + d1[:, None, :, None] * a1[:, None, None, :])
        pair = old[:, None] - cost((rr[:, None, None, :] + both).reshape(cand.size, 9, -1))         # (c, 9)
        pair[cand == n - 1] = -np.inf
        best_s = np.argmax(s0, axis=1)
        best_p = np.argmax(pair, axis=1)
        k = np.arange(cand.size)
        pen_s = s0[k, best_s] - FLIP_THRESHOLD
        pen_p = pair[k, best_p] - 2.0 * FLIP_THRESHOLD
        use_pair = pen_p > pen_s
        score = np.full(n, -np.inf)
        score[cand] = np.where(pr.usable[cand], np.maximum(pen_s, pen_p), -np.inf)
        is_max = score >= running_max(score, 2 * reach + 1)
        fix = (score[cand] > 0.0) & is_max[cand]
        if not fix.any():
            break
        fs, fp = fix & ~use_pair, fix & use_pair
        changes = [
            (cand[fs], d0[fs, best_s[fs]], best_s[fs]),
            (cand[fp], d0[fp, best_p[fp] // 3], best_p[fp] // 3),
            (c1[fp], d1[fp, best_p[fp] % 3], best_p[fp] % 3),
        ]
        for f, d, m in changes:
            mask[f] ^= FLIP_MASKS[m]
            x[f] += d
        r = pr.update(r, x, np.concatenate([f for f, _, _ in changes]))
    # a repair must explain its neighbourhood: where a residual above EXPLAIN_SIGMAS is left
    # within reach of a repaired frame, the anomaly was no flip (a transient): undo those repairs
    fixed = np.flatnonzero(mask)
    if fixed.size:
        z = np.abs(r) * inv_sd
        zmax = running_max(z, 2 * m_ + 1)          # z >= 0: as with 0 beyond the ends
        undo = fixed[zmax[fixed] > EXPLAIN_SIGMAS]
        mask[undo] = 0
    return mask


# --- group repair with the parity of four sensors ----------------------------------------


def parity_weights(axes, sf=None) -> np.ndarray:
    """Parity weights (4,) on raw counts: ``v_j (1 + sf_j)``, with v the parity vector of ``axes``.

    ``v`` (``tetradcore.assembly.redundancy.parity_vector``: vᵀA = 0, v_4 = 1) is
    (−1/√3, −1/√3, −1/√3, 1) for the nominal ortho-skew axes; the header's estimated
    axes and scale-factor corrections make ``weights · counts`` the parity of the
    compensated increments in counts of sensor 4 (the bias terms are a slow trend).
    """
    v = parity_vector(np.asarray(axes, float).reshape(4, 3))
    sf = np.zeros(4) if sf is None else np.asarray(sf, float).reshape(4)
    return v * (1.0 + sf)


def _local_unwrap(raw: np.ndarray, seg_start: np.ndarray) -> np.ndarray:
    """Sums unwrapped inside segments (signed 16-bit increments), zero at each segment start.

    In place in one array (:func:`_signed16`'s arithmetic): the temporaries of a (n, 4)
    difference cost more than the arithmetic."""
    raw = np.asarray(raw, dtype=np.int64)
    inc = np.empty(raw.shape, dtype=np.int64)
    inc[:1] = 0
    np.subtract(raw[1:], raw[:-1], out=inc[1:])
    inc += HALF_WRAP
    inc &= WRAP - 1
    inc -= HALF_WRAP
    inc[seg_start] = 0
    return np.cumsum(inc, axis=0, out=inc)


def parity_departure(x: np.ndarray, seg_start: np.ndarray, weights: np.ndarray,
                     base: "_Predictor | None" = None) -> tuple[np.ndarray, np.ndarray]:
    """Departure of each frame's parity of totals from its running median.

    Parameters
    ----------
    x : (n, 4) sums unwrapped inside segments.
    seg_start : (n,) segment starts.
    weights : (4,) parity weights (:func:`parity_weights`).
    base : :func:`segment_geometry` of ``seg_start`` when made already (its segment bounds
        are used).

    Returns
    -------
    e : (n,) ``q - median(q)`` with ``q = x @ weights``, the median over
        ``2 PARITY_HALF_WINDOW + 1`` frames of the same segment (the window slides
        inside the segment at its ends).  Quantisation keeps ``|e|`` within about
        ``(1 + √3)/2``; a flip of δ in sensor j of frame k adds ``w_j δ`` at k only.
    usable : (n,) False in segments shorter than :data:`MIN_PARITY_SEGMENT`, and in
        chunks of :data:`SIGMA_CHUNK_FRAMES` frames where the parity does not hold: the
        median departure of its frame-to-frame change from their median (the drift)
        beyond :data:`PARITY_MAX_SPREAD_COUNTS`.  A drift above
        :data:`PARITY_DRIFT_COUNTS` per frame (a bias failure) is removed before the median.
    """
    n = x.shape[0]
    q = x.astype(np.float64) @ np.asarray(weights, float)
    if base is not None:
        lo, hi = base.seg_lo, base.seg_hi
    else:
        seg_id = np.cumsum(seg_start) - 1
        starts = np.flatnonzero(seg_start)
        ends = np.append(starts[1:], n)
        lo, hi = starts[seg_id], ends[seg_id]
    usable = (hi - lo) >= MIN_PARITY_SEGMENT
    # the parity must hold: its increments stay within the quantisation around a slow drift
    # (residual biases; a sensor's bias failure).  Where they do not (sums of sensors that
    # are no ortho-skew group, an open or hard-over sensor) it says nothing
    nchunk = -(-n // SIGMA_CHUNK_FRAMES)
    padded = np.empty(nchunk * SIGMA_CHUNK_FRAMES)     # the increments, NaN where none, in chunks
    padded[:1] = np.nan
    padded[n:] = np.nan
    np.subtract(q[1:], q[:-1], out=padded[1:n])
    np.copyto(padded[:n], np.nan, where=seg_start | ~usable)
    chunks = padded.reshape(nchunk, SIGMA_CHUNK_FRAMES)
    drift = _chunk_medians(chunks, overwrite=True)          # each chunk's values sorted in place
    spread = _chunk_medians(np.abs(chunks - drift[:, None]), overwrite=True)
    usable &= np.repeat((spread <= PARITY_MAX_SPREAD_COUNTS) | ~np.isfinite(spread), SIGMA_CHUNK_FRAMES)[:n]
    # a drift of more than PARITY_DRIFT_COUNTS per frame is taken out before the median
    step = np.repeat(np.where(np.abs(drift) > PARITY_DRIFT_COUNTS, drift, 0.0), SIGMA_CHUNK_FRAMES)[:n]
    step[seg_start] = 0.0
    if step.any():
        q = q - np.cumsum(step)
    e = q - segment_median(q, lo, hi, PARITY_HALF_WINDOW)
    e[~usable] = 0.0
    return e, usable


def segment_median(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int) -> np.ndarray:
    """Median of ``2 k + 1`` values of ``q`` around each sample inside its segment.

    The window of sample i is centred on i, moved inside the segment [lo[i], hi[i]) at
    its ends, and its indices clipped into it (a segment shorter than the window repeats
    its end values), so it always holds ``2 k + 1`` values and the median is the middle
    one, selected by a compare-exchange network (:func:`select_middle`, elementwise
    minima and maxima over all samples at once: the same value that a sort would put in
    the middle, for finite ``q``; no compiled code on a clean tape's path, see
    :func:`short_rolling_median`).  Vectorised in three parts:

    * every sample's centred window ``q[i - k : i + k + 1]`` as shifted slices of ``q``
      (padded by ``k`` values at each end), no gather, two samples at a time
      (:func:`_window_medians`): right wherever the window lies inside the sample's
      segment;
    * a sample within ``k`` of an end of a segment of at least ``2 k + 1`` frames has
      the window of the segment's first or last full window: that sample's median,
      copied;
    * a sample of a shorter segment has its clipped window gathered.

    :func:`segment_median_step` is the pure-Python reference of one sample.
    """
    q = np.asarray(q, dtype=np.float64)
    n = q.size
    out = np.empty(n)
    if n == 0:
        return out
    idx = np.arange(n)
    centre = np.clip(idx, lo + k, np.maximum(hi - 1 - k, lo + k))
    short = (hi - lo) < 2 * k + 1
    padded = np.concatenate([np.full(k, q[0]), q, np.full(k, q[-1])])
    # in blocks of samples, so that the network's temporaries stay bounded
    for s in range(0, n, MEDIAN_BLOCK):
        e = min(s + MEDIAN_BLOCK, n)
        out[s:e] = _window_medians(padded, s, e, k)
    moved = np.flatnonzero((centre != idx) & ~short)
    out[moved] = out[centre[moved]]               # a centre of a long segment is its own centre
    few = np.flatnonzero(short)
    if few.size:
        ix = np.clip(centre[few, None] + np.arange(-k, k + 1)[None, :], lo[few, None], hi[few, None] - 1)
        out[few] = select_middle(list(q[ix].T))
    return out


def select_middle(cols: list[np.ndarray]) -> np.ndarray:
    """Elementwise middle value of an odd number of equal-length arrays (their median).

    Applies :func:`_median_network` for ``len(cols)`` inputs: each kept compare-exchange
    (i, j) puts the minimum on wire i and the maximum on wire j, only where a later step
    (or the output) reads it.  Exact for finite values (a NaN would spread instead of
    sorting last).
    """
    v = list(cols)
    if len(v) % 2 != 1:
        raise ValueError(f"select_middle: {len(v)} inputs, need an odd number")
    steps, (slot,) = _selection_network(len(v), (len(v) // 2,))
    return _apply_network(v, steps)[slot]


def _apply_network(v: list, steps) -> list:
    """The wires ``v`` after the compare-exchange ``steps`` of :func:`_selection_network`."""
    v = list(v)
    for i, j, keep_lo, keep_hi in steps:
        a, b = v[i], v[j]
        if keep_lo:
            v[i] = np.minimum(a, b)
        if keep_hi:
            v[j] = np.maximum(a, b)
    return v


def _window_medians(padded: np.ndarray, s: int, e: int, k: int) -> np.ndarray:
    """Median of ``padded[i : i + 2 k + 1]`` for i = s..e-1 (finite values), two at a time.

    The windows of i and i + 1 share the ``2 k`` values ``padded[i + 1 : i + 2 k + 1]``;
    with ``lo``, ``hi`` their values of rank k - 1 and k (:func:`_selection_network`, on
    every other i at once), the middle of the shared values and one more value ``a``
    is ``max(lo, min(a, hi))`` (a below ``lo`` leaves ``lo`` in the middle, above ``hi``
    leaves ``hi``): the same value :func:`select_middle` picks, at half its comparisons.
    """
    cnt = e - s
    if k == 0:
        return padded[s:e].copy()
    out = np.empty(cnt)
    m = cnt // 2
    if m:
        steps, (lo_slot, hi_slot) = _selection_network(2 * k, (k - 1, k))
        shared = _apply_network([padded[s + 1 + j : s + 1 + j + 2 * m : 2] for j in range(2 * k)], steps)
        lo, hi = shared[lo_slot], shared[hi_slot]
        out[0 : 2 * m : 2] = np.maximum(lo, np.minimum(padded[s : s + 2 * m : 2], hi))
        out[1 : 2 * m : 2] = np.maximum(lo, np.minimum(padded[s + 2 * k + 1 : s + 2 * k + 1 + 2 * m : 2], hi))
    if cnt % 2:
        out[-1] = select_middle([padded[e - 1 + j : e + j] for j in range(2 * k + 1)])[0]
    return out


def _batcher_pairs(lo: int, hi: int):
    """Compare-exchange pairs of Batcher's odd-even merge sort of wires lo..hi (inclusive,
    a power-of-two count): a sorting network (Knuth, TAOCP 5.3.4)."""
    def merge(lo, hi, r):
        step = 2 * r
        if step < hi - lo:
            yield from merge(lo, hi, step)
            yield from merge(lo + r, hi, step)
            yield from ((i, i + r) for i in range(lo + r, hi - r, step))
        else:
            yield (lo, lo + r)

    if hi - lo >= 1:
        mid = lo + (hi - lo) // 2
        yield from _batcher_pairs(lo, mid)
        yield from _batcher_pairs(mid + 1, hi)
        yield from merge(lo, hi, 1)


@functools.cache
def _median_network(size: int) -> tuple[tuple[int, int, bool, bool], ...]:
    """The steps (i, j, keep_min, keep_max) selecting the middle of ``size`` (odd) inputs
    (:func:`_selection_network` of rank ``size // 2``)."""
    return _selection_network(size, (size // 2,))[0]


@functools.cache
def _selection_network(size: int, ranks: tuple[int, ...]) -> tuple[tuple[tuple[int, int, bool, bool], ...],
                                                                   tuple[int, ...]]:
    """The steps (i, j, keep_min, keep_max) selecting the values of ``ranks`` (0: the
    smallest) of ``size`` inputs, and the wire holding each.

    Batcher's network on the next power of two; the wires from ``size`` on hold +inf
    (so rank r of the real inputs ends on the wire of rank r), and a step with a
    +inf wire is resolved here: a no-op when it is the upper wire, a swap of the wire
    names otherwise.  Then, from the outputs backwards, only the steps whose result is
    read later are kept, and of each only the half (minimum, maximum) that is read.
    """
    n2 = 1 << max(size - 1, 1).bit_length()
    name = list(range(n2))                                  # wire -> input slot (>= size: +inf)
    steps = []
    for i, j in _batcher_pairs(0, n2 - 1):
        a, b = name[i], name[j]
        if b >= size:                                       # upper wire +inf: nothing moves
            continue
        if a >= size:                                       # lower wire +inf: the real value goes down
            name[i], name[j] = b, a
            continue
        steps.append((a, b))                                # slots a, b: min to a, max to b
    # in slot terms: after a step, slot a holds the minimum and slot b the maximum
    outs = tuple(name[r] for r in ranks)
    need = set(outs)
    kept = []
    for a, b in reversed(steps):
        ka, kb = a in need, b in need
        if ka or kb:
            kept.append((a, b, ka, kb))
            need |= {a, b}
    return tuple(reversed(kept)), outs


def segment_median_step(q, lo: int, hi: int, i: int, k: int) -> float:
    """:func:`segment_median` at sample ``i`` of the segment [lo, hi) (pure Python)."""
    c = min(max(i, lo + k), max(hi - 1 - k, lo + k))
    vals = sorted(float(q[min(max(c + j, lo), hi - 1)]) for j in range(-k, k + 1))
    return vals[k]


class _SumModel:
    """One sum's predictor residuals and robust cost, for closed-form changes of single frames.

    The fit (:func:`_fit_sum`): the predictor's weights fitted to the series
    (:func:`_adaptive_table`), away from the outliers of a first pass with the fixed design
    and the frames the parity suspects.
    """

    def __init__(self, x: np.ndarray, fit: _SumFit):
        self.x = np.asarray(x, dtype=np.float64)        # the caller's values and residuals,
        self.pr = fit.pr
        self.r = fit.r                                  # copied by the first apply() (which moves them)
        self.inv_var = fit.inv_var
        self._own = False

    def suspicious(self) -> np.ndarray:
        return np.abs(self.r) * np.sqrt(self.inv_var) > SUSPECT_SIGMAS

    def cost_change(self, f: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(c, k): change of the robust cost when frame f[i] changes by d[i, :] (one at a time)."""
        m_ = HALF_TAPS
        n = self.x.size
        span = np.arange(-m_, m_ + 1)
        jrow = f[:, None] + span[None, :]                                  # rows whose residual uses x[f]
        valid = (jrow >= 0) & (jrow < n)
        rows = np.clip(jrow, 0, n - 1)
        q = -span                                                          # offset of f seen from row j
        tap = np.clip(q + m_ - (q > 0), 0, 2 * m_ - 1)
        pr = self.pr
        # the weight of row j's predictor on x[f] (rows that are not usable get 0 below)
        w_tap = pr.table[pr.left[rows], pr.right[rows], tap[None, :]]      # (c, 2M+1)
        a = np.where(q[None, :] == 0, 1.0, -w_tap)
        a = np.where(valid & pr.usable[rows], a, 0.0)
        iv = self.inv_var[rows] * valid
        rr = self.r[rows]
        cap = ROBUST_CAP**2
        old = 0.5 * np.sum(np.minimum(rr**2 * iv, cap), axis=-1)
        new = 0.5 * np.sum(np.minimum((rr[:, None, :] + d[:, :, None] * a[:, None, :]) ** 2 * iv[:, None, :], cap), axis=-1)
        return new - old[:, None]

    def apply(self, f: np.ndarray, d: np.ndarray) -> None:
        if not self._own:
            self.x, self.r, self._own = self.x.copy(), self.r.copy(), True
        self.x[f] += d
        self.r = self.pr.update(self.r, self.x, f)


def _combine(v: np.ndarray) -> np.ndarray:
    """(c, 256): ``v[:, 0, i0] + v[:, 1, i1] + v[:, 2, i2] + v[:, 3, i3]`` for every
    combination of :data:`_COMBOS` (index ``64 i0 + 16 i1 + 4 i2 + i3``), from ``v``
    (c, 4, 4), by broadcasting (no gathers), added in the order of ``sum`` over the
    sensors (from 0: the same figures, a zero's sign included)."""
    c = v.shape[0]
    t = np.add(v[:, 0], 0.0)[:, :, None] + v[:, 1][:, None, :]                  # (c, 4, 4)
    t = t[:, :, :, None] + v[:, 2][:, None, None, :]                             # (c, 4, 4, 4)
    return (t[:, :, :, :, None] + v[:, 3][:, None, None, None, :]).reshape(c, 256)


def segment_geometry(seg_start: np.ndarray) -> "_Predictor":
    """The segments' geometry and fixed-design predictor that :func:`repair_group_flips`
    builds from ``seg_start`` (True at index 0): built once, it can serve every group
    recorded at the same frames (``base``)."""
    seg_start = np.asarray(seg_start, dtype=bool).copy()
    if seg_start.size:
        seg_start[0] = True
    return _Predictor(seg_start)


def repair_group_flips(raw: np.ndarray, seg_start: np.ndarray, weights: np.ndarray,
                       passes: int = GROUP_PASSES, base: "_Predictor | None" = None) -> np.ndarray:
    """XOR masks (n, 4) repairing bit-5/12 flips in the four sums of one sensor kind.

    The parity of the totals, ``q = Σ w_j x_j`` (:func:`parity_weights`), is free of the
    motion and of the vibration: it follows a slow trend within the quantisation
    (:func:`parity_departure`).  A flip of δ in sensor j at frame k moves q at that
    frame only, by ``w_j δ``; a burst over several sums of the frame by the sum of
    theirs.  So the parity says which frames were hit and by which combination of
    flips, up to the sensors 1-3 (equal weights): those are told apart by each sum's
    own predictor (:func:`repair_flips`' interpolation residuals and robust cost).

    For every suspicious frame (parity departure above :data:`PARITY_SUSPECT_COUNTS`,
    or a predictor residual above :data:`SUSPECT_SIGMAS` in any of the four sums) all
    256 combinations of the masks 0, 32, 4096, 4128 over the four sensors are scored:
    the per-sum cost changes (closed form), plus :data:`FLIP_THRESHOLD` per flip (flips
    are rare), plus the parity cost ``(res / PARITY_SIGMA_COUNTS)² / 2`` of the frame's
    parity left after the combination.  A combination leaving more than
    :data:`PARITY_TOL_COUNTS` is excluded: a frame is either explained by flips or left
    as recorded, at a cost of :data:`PARITY_UNEXPLAINED_COST` (a random bit error, a
    garbled word; also a combination the sums' predictors reject that strongly).  The
    best combination replaces the frame's current one where it lowers the score most
    within the reach of the predictors; passes repeat until nothing changes.  Frames in
    segments too short for the parity's median are repaired sum by sum
    (:func:`repair_flips`).

    Parameters
    ----------
    raw : (n, 4) recorded 16-bit words of the four sums at the same frames.
    seg_start : (n,) bool, True at the first frame of each uniform segment.
    weights : (4,) parity weights.
    passes : maximum number of passes.
    base : :func:`segment_geometry` of ``seg_start``, when made already (shared by groups).

    Returns
    -------
    mask : (n, 4) int64 XOR mask per frame and sum.
    """
    raw = np.asarray(raw, dtype=np.int64) & 0xFFFF
    n = raw.shape[0]
    seg_start = np.asarray(seg_start, dtype=bool).copy()
    mask = np.zeros((n, 4), dtype=np.int64)
    if n < 3:
        return mask
    seg_start[0] = True
    x = _local_unwrap(raw, seg_start)
    if base is None:
        base = _Predictor(seg_start)                                  # the segments' geometry, shared
    elif base.n != n:
        raise ValueError(f"repair_group_flips: geometry of {base.n} frames for {n} frames")
    e, usable = parity_departure(x, seg_start, weights, base)
    xf = [x[:, j].astype(np.float64) for j in range(4)]
    outliers = [_fixed_outliers(xf[j], base) for j in range(4)]
    parity_susp = np.abs(e) > PARITY_SUSPECT_COUNTS
    fits = [_fit_sum(xf[j], base, outliers[j] | parity_susp) for j in range(4)]
    if not usable.all():                                              # short segments: sum by sum
        for j in range(4):
            # the fit away from the fixed design's outliers only: the same as the group's when
            # the parity suspects no other frame (e is 0 where the parity is not usable)
            own = fits[j] if np.array_equal(outliers[j], outliers[j] | parity_susp) else \
                _fit_sum(xf[j], base, outliers[j])
            mask[~usable, j] = repair_flips(xf[j], raw[:, j], seg_start, fit=own)[~usable]
    models = [_SumModel(xf[j], fits[j]) for j in range(4)]
    w = np.asarray(weights, float)
    reach = 2 * HALF_TAPS
    nflip = np.count_nonzero(_COMBOS, axis=1)                          # (256,)
    susp = np.abs(e) > PARITY_SUSPECT_COUNTS
    for mdl in models:
        susp |= mdl.suspicious()
    cand_all = np.flatnonzero(susp & usable)
    cand = cand_all
    for _ in range(passes):
        if cand.size == 0:
            break
        rw = raw[cand]                                                 # (c, 4)
        cur = mask[cand]
        opt = rw[:, :, None] ^ _MASKS0[None, None, :]                  # (c, 4, 4) words under each mask
        d = opt - (rw ^ cur)[:, :, None]                               # change from the current value
        g = np.stack([models[j].cost_change(cand, d[:, j, :].astype(float)) for j in range(4)], 1)   # (c, 4, 4)
        par = (opt - rw[:, :, None]) * w[None, :, None]                # parity change from the raw words
        total = _combine(g) + FLIP_THRESHOLD * nflip[None, :]
        res = e[cand, None] + _combine(par)                            # (c, 256)
        ok = np.abs(res) <= PARITY_TOL_COUNTS
        # a combination must explain the parity; if none does better than the unexplained frame
        # (no flips, at PARITY_UNEXPLAINED_COST), the frame is left as recorded
        total = total + np.where(ok, 0.5 * (res / PARITY_SIGMA_COUNTS) ** 2,
                                 np.where(nflip[None, :] == 0, PARITY_UNEXPLAINED_COST, np.inf))
        cur_ix = np.searchsorted(_MASKS0, cur) @ (4 ** np.arange(3, -1, -1))  # combo index of the current masks
        best = np.argmin(total, axis=1)
        k = np.arange(cand.size)
        gain = total[k, cur_ix] - total[k, best]
        score = np.full(n, -np.inf)
        score[cand] = np.where(best != cur_ix, gain, -np.inf)
        win = score >= running_max(score, 2 * reach + 1)
        fix = (score[cand] > 1e-9) & win[cand]
        if not fix.any():
            break
        f = cand[fix]
        new = _MASKS0[_COMBOS[best[fix]]]                              # (nf, 4)
        for j in range(4):
            dj = ((raw[f, j] ^ new[:, j]) - (raw[f, j] ^ mask[f, j])).astype(float)
            models[j].apply(f, dj)
        mask[f] = new
        # only candidates within reach of a change see a different cost in the next pass
        near = np.zeros(n, dtype=np.uint8)
        near[f] = 1
        cand = cand_all[running_max(near, 2 * reach + 1)[cand_all] > 0]
    return mask


def unwrap_group(
    raw: np.ndarray,
    t_s: np.ndarray,
    weights: np.ndarray,
    seg_start: np.ndarray | None = None,
    repair: bool = True,
    max_accel_counts_s2: float = 0.0,
    base: "_Predictor | None" = None,
) -> list[SumResult]:
    """Repair (with the parity, :func:`repair_group_flips`) and unwrap four sums of one kind.

    Parameters
    ----------
    raw : (n, 4) recorded 16-bit words of the four sums, all recorded at the same frames.
    t_s, seg_start, repair, max_accel_counts_s2 : as for :func:`unwrap_sum`.
    weights : (4,) parity weights (:func:`parity_weights`).
    base : :func:`segment_geometry` of ``seg_start`` when made already (groups recorded
        at the same frames share it).

    Returns
    -------
    list of four SumResult, sensors 1-4.
    """
    raw = np.asarray(raw).astype(np.int64)
    raw &= 0xFFFF
    t_s = np.asarray(t_s, dtype=float)
    if seg_start is None:
        dt = np.diff(t_s)
        seg_start = segment_starts(t_s, float(np.median(dt)) if dt.size else 1.0)
    mask = repair_group_flips(raw, seg_start, weights, base=base) if repair else np.zeros(raw.shape, np.int64)
    return [unwrap_sum(raw[:, j], t_s, seg_start, max_accel_counts_s2=max_accel_counts_s2, flip_mask=mask[:, j])
            for j in range(4)]


# --- unwrap across gaps ------------------------------------------------------------------


def _fit_offset(t: np.ndarray, c: np.ndarray, after: np.ndarray, deg: int) -> tuple[float, float, float]:
    """Least-squares polynomial of degree ``deg`` through both sides of a gap.

    The frames after the gap (``after`` True) carry an unknown constant offset, fitted
    with the polynomial.  Returns the offset, its standard error, and the rms residual.
    """
    span = max(t.max() - t.min(), 1e-9)
    tau = (t - 0.5 * (t.max() + t.min())) / (0.5 * span)
    a = np.column_stack([tau**p for p in range(deg + 1)] + [-after.astype(float)])
    sol, *_ = np.linalg.lstsq(a, c, rcond=None)
    res = c - a @ sol
    dof = c.size - a.shape[1]
    s2 = float(res @ res) / dof if dof > 0 else np.nan
    try:
        cov = np.linalg.inv(a.T @ a)
        with np.errstate(invalid="ignore"):         # an ill-conditioned fit: NaN, handled by the caller
            se = float(np.sqrt(max(s2, 0.0) * cov[-1, -1])) if dof > 0 else np.inf
    except np.linalg.LinAlgError:
        se = np.inf
    return float(sol[-1]), se, float(np.sqrt(s2)) if dof > 0 else np.nan


def predict_gap(t_before: np.ndarray, c_before: np.ndarray, t_after: np.ndarray, c_after: np.ndarray) -> tuple[float, float]:
    """Predicted count increment across a gap, and its uncertainty allowance.

    ``c_before`` are counts already continuous up to the gap, ``c_after`` the next
    segment's counts with an arbitrary offset.  A cubic (lower when few frames) through
    both sides with a free offset for the after side gives the prediction; the
    allowance is four standard errors of the offset plus twice the change of the
    prediction when the degree is lowered by one (the model error), plus
    :data:`GAP_MARGIN_COUNTS`.
    """
    t = np.concatenate([t_before, t_after])
    c = np.concatenate([c_before, c_after]).astype(float)
    after = np.concatenate([np.zeros(t_before.size, bool), np.ones(t_after.size, bool)])
    base = c_before[-1]
    c = c - base
    deg = min(3, t.size - 2)
    if deg < 1 or t_before.size < 2:
        return np.nan, np.inf
    off, se, _ = _fit_offset(t, c, after, deg)
    if deg >= 2:
        off_lo, _, _ = _fit_offset(t, c, after, deg - 1)
        model = abs(off - off_lo)
    else:
        model = np.inf if t_after.size < 2 else abs(off)      # a straight line only: be wary
    pred = (c_after[0] - base) + off
    if not np.isfinite(se):
        se = 0.0 if t.size > deg + 2 else np.inf
    unc = 4.0 * se + 2.0 * model + GAP_MARGIN_COUNTS
    return float(pred), float(unc)


def unwrap_sum(
    raw: np.ndarray,
    t_s: np.ndarray,
    seg_start: np.ndarray | None = None,
    repair: bool = True,
    max_accel_counts_s2: float = 0.0,
    flip_mask: np.ndarray | None = None,
) -> SumResult:
    """Repair and unwrap one sensor's recorded raw sums.

    Parameters
    ----------
    raw : (n,) recorded 16-bit words of the frames where this sum was recorded, in time order.
    t_s : (n,) nominal frame times, s.
    seg_start : (n,) bool, True where a uniformly spaced segment starts (a frame after
        lost data or after a change of decimation); default :func:`segment_starts`
        with the median spacing as the nominal one.
    repair : repair bit-5/12 flips first.
    max_accel_counts_s2 : largest plausible change of the count rate, counts/s^2 (an
        angular acceleration or a jerk the vehicle could have had unseen inside a gap);
        adds ``max_accel * dt^2 / 2`` to a gap's allowance, so long gaps become ambiguous.
    flip_mask : (n,) XOR masks found already (:func:`repair_group_flips`); replaces the
        sum's own repair.

    Returns
    -------
    SumResult
    """
    raw = np.asarray(raw, dtype=np.int64) & 0xFFFF
    t_s = np.asarray(t_s, dtype=float)
    n = raw.size
    if seg_start is None:
        dt = np.diff(t_s)
        seg_start = segment_starts(t_s, float(np.median(dt)) if dt.size else 1.0)
    seg_start = np.asarray(seg_start, dtype=bool).copy()
    if n:
        seg_start[0] = True
    if flip_mask is not None:
        mask = np.asarray(flip_mask, dtype=np.int64).reshape(n)
    elif repair:
        mask = repair_flips(_local_unwrap(raw, seg_start), raw, seg_start)   # unwrapped inside segments
    else:
        mask = np.zeros(n, dtype=np.int64)
    fixed = raw ^ mask
    local = _local_unwrap(fixed, seg_start)
    if n:
        local += fixed[0]
    gaps: list[GapInfo] = []
    ambiguous = np.zeros(n, dtype=bool)
    starts = np.flatnonzero(seg_start)
    ends = np.append(starts[1:], n)
    counts = local.copy()
    for s in range(1, starts.size):
        i_last, i_first = starts[s] - 1, starts[s]
        lo = np.searchsorted(t_s, t_s[i_last] - GAP_WINDOW_S, side="left")
        lo = min(lo, max(0, i_last + 1 - MIN_WINDOW_FRAMES))
        hi = np.searchsorted(t_s, t_s[i_first] + GAP_WINDOW_S, side="right")
        hi = min(max(hi, i_first + MIN_WINDOW_FRAMES), ends[s])
        pred, unc = predict_gap(t_s[lo : i_last + 1], counts[lo : i_last + 1], t_s[i_first:hi], local[i_first:hi])
        dt = t_s[i_first] - t_s[i_last]
        unc += 0.5 * float(max_accel_counts_s2) * dt**2
        diff = int(_signed16(fixed[i_first] - fixed[i_last]))
        if not np.isfinite(pred):
            pred = 0.0
        k = int(np.round((pred - diff) / WRAP))
        chosen = diff + k * WRAP
        err = abs(chosen - pred)
        # the choice is certain when the allowance around the prediction cannot reach the
        # midpoint to the next candidate (half a wrap from the chosen one)
        amb = bool(unc >= HALF_WRAP - err)
        gaps.append(GapInfo(int(i_first), float(dt), k, float(pred), int(chosen), float(unc), amb))
        ambiguous[i_first] = amb
        counts[i_first : ends[s]] += counts[i_last] + chosen - local[i_first]
    return SumResult(counts=counts, flip_mask=mask, gap_ambiguous=ambiguous, gaps=gaps)


# ------------------------------------------------------------------ garbled words of flagged records

#: A frame of a drive-flagged record (docs/format.md section 7.3: random byte errors) whose raw sum departs
#: from the cubic through its four neighbours by more than this many local scales, and
#: by at least GARBLE_MIN_COUNTS, is a garbled word: it is replaced by that cubic.
GARBLE_SIGMAS = 12.0
GARBLE_MIN_COUNTS = 64.0
GARBLE_SCALE_FRAMES = 401          #: running window of the local scale (median |residual|), frames
GARBLE_PASSES = 16                 #: passes (two garbled frames in a row converge over several)


def _cubic_residual(c: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """c[i] minus the cubic through c[i-2], c[i-1], c[i+1], c[i+2]; NaN where ``ok`` (the
    five frames in one uniform segment) does not hold."""
    r = np.full(c.size, np.nan)
    if c.size >= 5:
        i = np.arange(2, c.size - 2)
        pred = (-c[i - 2] + 4.0 * c[i - 1] + 4.0 * c[i + 1] - c[i + 2]) / 6.0
        r[i] = c[i] - pred
    r[~ok] = np.nan
    return r


def repair_flagged_garbles(counts: np.ndarray, seg_start: np.ndarray, flagged: np.ndarray) -> np.ndarray:
    """Replace garbled raw-sum frames of drive-flagged records; returns the replaced mask.

    Bit repair and the spike repair only know bit 5/12 flips; a flagged record's random
    bytes can land in the fast words with any value (a one-frame spike of thousands of
    counts in a running sum).  Only frames of flagged records are candidates, each needs
    two neighbours on each side in its uniform segment, and the largest departure within
    two frames is replaced first.  ``counts`` (int64) is modified in place.
    """
    n = counts.size
    done = np.zeros(n, bool)
    if n < 5 or not flagged.any():
        return done
    seg_id = np.cumsum(seg_start)
    ok = np.zeros(n, bool)
    ok[2:-2] = (seg_id[:-4] == seg_id[4:])             # frames i-2 .. i+2 in one segment
    cand = ok & flagged
    if not cand.any():
        return done
    c = counts.astype(float)
    for _ in range(GARBLE_PASSES):
        r = _cubic_residual(c, ok)
        a = np.abs(r)
        scale = rolling_median(np.where(flagged, np.nan, a), GARBLE_SCALE_FRAMES, 20)
        scale = np.where(np.isfinite(scale), scale, np.nanmedian(a[~flagged]) if (~flagged & ok).any() else 1.0)
        limit = np.maximum(GARBLE_MIN_COUNTS, GARBLE_SIGMAS * np.maximum(scale, 1.0))
        a_pad = np.pad(np.nan_to_num(a, nan=0.0), 2)
        local_max = a_pad[2:-2] >= np.max(np.stack([a_pad[k:k + n] for k in (0, 1, 3, 4)]), axis=0)
        # a frame already replaced is refined while its neighbour (a second garbled frame
        # in a row, replaced from a garbled cubic) still moves it
        hit = cand & local_max & ((a > limit) | (done & (a > 0.5)))
        if not hit.any():
            break
        i = np.flatnonzero(hit)
        c[i] = np.round(c[i] - r[i])
        done[i] = True
    counts[done] = c[done].astype(np.int64)
    return done
