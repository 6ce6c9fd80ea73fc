"""Spectra and Allan deviation of FAST channels (FOOREA), with rotor-harmonic labels.

* :func:`welch_psd`: Welch power spectral density at a requested frequency resolution
  (the segment length is ``1 / resolution``), Hann window, 50 % overlap, linear detrend
  of each segment. A record shorter than one segment is a :class:`TetradError`.
* :func:`find_spectral_peaks`: the dominant local maxima of a PSD, with sub-bin
  frequency by parabolic interpolation of log power, and rotor-harmonic labels
  (:func:`label_harmonics`) when the aircraft is a helicopter (:data:`ROTORCRAFT`).
* :func:`allan_deviation`: overlapping Allan deviation of a rate signal given as its
  cumulative angle (allantools ``oadev`` on phase data), and :func:`allan_readoff`:
  quantization (slope −1 in deviation), angle random walk (slope −1/2) and bias
  instability (the minimum) read off it, after IEEE Std 952-1997, annex C.

Rotor rates
-----------
The UH-1H (and UH-1B) has a two-bladed main rotor governed at a nominal 324 rpm
(power-on range 294 to 324 rpm, power-off up to 339 rpm), so 1/rev is 5.4 Hz and the
blade-passage 2/rev is 10.8 Hz nominal. The flight-test report measured the 2/rev at
about 10.5 Hz (315 rpm). Rather than assume either, :func:`label_harmonics` takes the
rotor speed of a spectrum from its largest peak inside the 2/rev band of the governed
range (9.8 to 11.3 Hz), falling back to the nominal rate when that band has no peak,
and labels every other peak against that rotor speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import optimize, signal

from tetradcore.errors import TetradError


@dataclass(frozen=True)
class Rotor:
    """Main-rotor data of a helicopter: blades and governed speed range, rpm."""

    blades: int
    nominal_rpm: float
    min_rpm: float
    max_rpm: float

    @property
    def nominal_hz(self) -> float:
        """1/rev at the nominal speed, Hz."""
        return self.nominal_rpm / 60.0


#: Helicopters the header's AIRCRAFT field may name (upper case), with their main rotor.
ROTORCRAFT: dict[str, Rotor] = {
    "UH-1H": Rotor(blades=2, nominal_rpm=324.0, min_rpm=294.0, max_rpm=339.0),
    "UH-1B": Rotor(blades=2, nominal_rpm=324.0, min_rpm=294.0, max_rpm=339.0),
}

#: Highest rotor harmonic (n/rev) a peak is labelled with.
MAX_HARMONIC = 8


def rotor_for(aircraft: str) -> Rotor | None:
    """The main rotor of the header's aircraft, or ``None`` (a fixed-wing or the lab table)."""
    return ROTORCRAFT.get(str(aircraft).strip().upper())


# --------------------------------------------------------------------------- PSD


@dataclass
class Psd:
    """A Welch PSD and how it was made.

    Attributes
    ----------
    freq_hz, psd : frequencies and one-sided power spectral density (unit² / Hz).
    fs_hz : sampling rate; resolution_hz : bin spacing (fs / nperseg).
    nperseg, noverlap, n_segments, window : the Welch parameters.
    """

    freq_hz: np.ndarray
    psd: np.ndarray
    fs_hz: float
    resolution_hz: float
    nperseg: int
    noverlap: int
    n_segments: int
    window: str = "hann"

    def describe(self) -> str:
        """One line for a plot: method, window, segment length, overlap, resolution."""
        return (
            f"Welch, {self.window} window, {self.nperseg} samples ({self.nperseg / self.fs_hz:g} s) per segment, "
            f"{100 * self.noverlap // self.nperseg}% overlap, {self.n_segments} segments, "
            f"resolution {self.resolution_hz:.3g} Hz"
        )


def welch_psd(x: np.ndarray, fs_hz: float, resolution_hz: float = 0.05, what: str = "segment") -> Psd:
    """Welch PSD of ``x`` with bins ``resolution_hz`` apart.

    Parameters
    ----------
    x : samples, evenly spaced at ``fs_hz``.
    fs_hz : sampling rate, Hz.
    resolution_hz : wanted bin spacing; the segment length is ``round(fs / resolution)``.
    what : the name of the data in the error message.

    Raises
    ------
    TetradError : fewer samples than one segment (the record is too short for the
        resolution), or a resolution that is not positive or is coarser than fs / 8.
    """
    x = np.asarray(x, dtype=float)
    if not resolution_hz > 0:
        raise TetradError(f"--resolution must be positive (got {resolution_hz:g} Hz)")
    nperseg = int(round(fs_hz / resolution_hz))
    if nperseg < 8:
        raise TetradError(f"--resolution {resolution_hz:g} Hz is too coarse for {fs_hz:g} Hz sampling (at most {fs_hz / 8:g} Hz)")
    if len(x) < nperseg:
        raise TetradError(
            f"{what} is too short for a {resolution_hz:g}-Hz resolution: {len(x)} samples ({len(x) / fs_hz:.2f} s) "
            f"at {fs_hz:g} Hz, needs at least {nperseg} ({nperseg / fs_hz:.2f} s); "
            "give a longer --start/--end or a coarser --resolution"
        )
    if not np.all(np.isfinite(x)):
        raise TetradError(f"{what} holds {int(np.sum(~np.isfinite(x)))} missing samples (a data gap); choose a segment without gaps")
    noverlap = nperseg // 2
    f, p = signal.welch(x, fs=fs_hz, window="hann", nperseg=nperseg, noverlap=noverlap, detrend="linear", scaling="density")
    n_seg = 1 + (len(x) - nperseg) // (nperseg - noverlap)
    return Psd(f, p, float(fs_hz), float(fs_hz / nperseg), nperseg, noverlap, int(n_seg))


# --------------------------------------------------------------------------- peaks


def find_spectral_peaks(
    psd: Psd,
    n_peaks: int = 6,
    fmin_hz: float | None = None,
    min_snr_db: float = 10.0,
    floor_width_hz: float = 2.0,
    rotor: Rotor | None = None,
) -> pd.DataFrame:
    """The dominant peaks of a PSD, largest power first.

    Parameters
    ----------
    psd : from :func:`welch_psd`.
    n_peaks : at most this many peaks.
    fmin_hz : ignore peaks below this frequency (default two bins, i.e. the detrend's
        residue at DC).
    min_snr_db : a local maximum counts as a peak only when it stands this far above
        the local noise floor, the running median of the PSD over ``floor_width_hz``
        (a Welch estimate of few segments fluctuates by several dB, so 10 dB).
    rotor : label peaks with rotor harmonics (see :func:`label_harmonics`).

    Returns
    -------
    DataFrame with columns ``freq_hz`` (interpolated), ``power`` (PSD at the peak bin),
    ``snr_db`` (above the local floor), ``harmonic`` (n/rev, 0 when none) and ``label``
    (e.g. ``"2/rev"``).
    """
    from scipy.ndimage import median_filter

    f, p = psd.freq_hz, psd.psd
    if fmin_hz is None:
        fmin_hz = 2 * psd.resolution_hz
    logp = np.log10(np.maximum(p, np.finfo(float).tiny))
    width = max(5, int(round(floor_width_hz / psd.resolution_hz)) | 1)
    floor = median_filter(logp, size=width, mode="nearest")
    idx, _ = signal.find_peaks(logp)
    snr_db = 10 * (logp[idx] - floor[idx])
    keep = (f[idx] >= fmin_hz) & (snr_db >= min_snr_db)
    idx, snr_db = idx[keep], snr_db[keep]
    order = np.argsort(p[idx])[::-1][:n_peaks]
    idx, snr_db = idx[order], snr_db[order]
    # parabolic interpolation of log power over the three bins around each maximum
    fi = f[idx].astype(float)
    inner = (idx > 0) & (idx < len(f) - 1)
    i = idx[inner]
    y0, y1, y2 = logp[i - 1], logp[i], logp[i + 1]
    den = y0 - 2 * y1 + y2
    delta = np.where(den != 0, 0.5 * (y0 - y2) / np.where(den != 0, den, 1.0), 0.0)
    fi[inner] = f[i] + np.clip(delta, -0.5, 0.5) * psd.resolution_hz
    peaks = pd.DataFrame({"freq_hz": fi, "power": p[idx], "snr_db": snr_db})
    harmonic, label = label_harmonics(peaks["freq_hz"].to_numpy(), peaks["power"].to_numpy(), rotor, psd.resolution_hz, psd.fs_hz)
    peaks["harmonic"] = harmonic
    peaks["label"] = label
    return peaks.reset_index(drop=True)


def apparent_hz(f_hz, fs_hz: float | None):
    """Where a frequency appears in a spectrum sampled at ``fs_hz`` (folded into
    0 .. fs/2); unchanged without a sampling rate."""
    f = np.asarray(f_hz, dtype=float)
    if not fs_hz:
        return f
    return np.abs(np.mod(f + fs_hz / 2, fs_hz) - fs_hz / 2)


def rotor_rate_from_peaks(freq_hz: np.ndarray, power: np.ndarray, rotor: Rotor, fs_hz: float | None = None) -> tuple[float, bool]:
    """The 1/rev frequency of a spectrum, from its blade-passage (2/rev) peak.

    Returns ``(f_1rev_hz, measured)``: from the largest peak inside the blade-passage
    band of the governed speed range (``measured`` True), else the nominal 1/rev
    (``measured`` False). When that band is not wholly below the Nyquist frequency of
    ``fs_hz`` (decimated FAST data: D = 4 gives 10 Hz) the speed is not measured: a
    folded blade-passage line cannot be told from the aircraft's own low-frequency
    motion.
    """
    lo = rotor.blades * rotor.min_rpm / 60.0
    hi = rotor.blades * rotor.max_rpm / 60.0
    freq_hz, power = np.asarray(freq_hz, float), np.asarray(power, float)
    inband = (freq_hz >= lo) & (freq_hz <= hi)
    if (fs_hz and hi >= fs_hz / 2) or not inband.any():
        return rotor.nominal_hz, False
    k = np.flatnonzero(inband)[np.argmax(power[inband])]
    return float(freq_hz[k]) / rotor.blades, True


def label_harmonics(
    freq_hz: np.ndarray, power: np.ndarray, rotor: Rotor | None, resolution_hz: float, fs_hz: float | None = None
) -> tuple[np.ndarray, list[str]]:
    """Rotor-harmonic number (n/rev) and label of each peak; 0 and ``""`` when none.

    A peak is the n/rev harmonic when it lies within ``(2 + n/4)`` resolution bins
    of where n times the rotor's 1/rev (:func:`rotor_rate_from_peaks`) appears,
    n = 1 .. :data:`MAX_HARMONIC` (5 % when the spectrum has no blade-passage peak and
    the nominal speed is used). A harmonic above the Nyquist frequency of ``fs_hz``
    appears folded and is labelled ``"n/rev alias"`` (the 4/rev at 21 Hz shows at 19 Hz
    in 40-Hz FAST data), but only when the rotor speed was measured from the spectrum.
    """
    n = np.zeros(len(freq_hz), dtype=np.int64)
    labels = [""] * len(freq_hz)
    if rotor is None or len(freq_hz) == 0:
        return n, labels
    f1, measured = rotor_rate_from_peaks(np.asarray(freq_hz), np.asarray(power), rotor, fs_hz)
    harm = np.arange(1, MAX_HARMONIC + 1)
    true = harm * f1
    seen = apparent_hz(true, fs_hz)
    nyquist = fs_hz / 2 if fs_hz else np.inf
    # measured rotor speed (to a fraction of a bin): two bins plus a quarter bin per
    # harmonic number; nominal speed: the governed range, about 5 %
    tol = (2 + harm / 4) * resolution_hz if measured else np.maximum(2 * resolution_hz, 0.05 * true)
    # aliases only for a measured rotor speed
    usable = (true <= nyquist) | measured
    for j, f in enumerate(freq_hz):
        d = np.where(usable, np.abs(f - seen), np.inf)
        k = int(np.argmin(d))
        if d[k] <= tol[k]:
            n[j] = harm[k]
            labels[j] = f"{harm[k]}/rev" + (" alias" if true[k] > nyquist else "")
    return n, labels


# --------------------------------------------------------------------------- Allan


_BI_FACTOR = 2 * math.log(2) / math.pi   # (0.664)²: flicker-rate Allan variance per B²


@dataclass
class AllanReadoff:
    """Noise coefficients read off an Allan deviation (see :func:`allan_readoff`).

    In the signal's units, ``u`` the angle unit of the cumulative input (deg for the
    gyro channels): ``q`` angle quantization noise (u), ``n`` angle random walk
    (u/√s), ``b`` bias instability (u/s), ``tau_b_s`` the averaging time of the
    deviation's minimum, ``tau_n_s`` the range of averaging times the ARW was read
    from, ``b_is_bound`` True when the deviation has no minimum inside the record
    (``b`` is then only an upper bound).
    """

    q: float
    n: float
    b: float
    tau_b_s: float
    tau_n_s: tuple[float, float]
    b_is_bound: bool

    def terms(self, tau_s: np.ndarray) -> dict[str, np.ndarray]:
        """Each term's Allan deviation alone: the slope lines of a plot."""
        tau_s = np.asarray(tau_s, dtype=float)
        return {
            "quantization, slope -1": math.sqrt(3) * self.q / tau_s,
            "angle random walk, slope -1/2": self.n / np.sqrt(tau_s),
            "bias instability, slope 0": np.full_like(tau_s, math.sqrt(_BI_FACTOR) * self.b),
        }


def allan_deviation(angle: np.ndarray, fs_hz: float, n_taus: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of a rate, computed from its cumulative angle.

    Parameters
    ----------
    angle : cumulative angle (any unit u), evenly sampled at ``fs_hz``.
    fs_hz : sampling rate.
    n_taus : number of log-spaced averaging times from 1/fs to a quarter of the record.

    Returns
    -------
    tau_s, adev (u/s).

    Raises
    ------
    TetradError : fewer than 64 samples.
    """
    angle = np.asarray(angle, dtype=float)
    if len(angle) < 64:
        raise TetradError(f"static segment too short for an Allan deviation: {len(angle)} samples, needs at least 64")
    import allantools

    m = np.unique(np.round(np.logspace(0, np.log10(max(len(angle) // 4, 2)), n_taus)).astype(np.int64))
    taus, adev, _err, _ns = allantools.oadev(angle, rate=fs_hz, data_type="phase", taus=m / fs_hz)
    return np.asarray(taus), np.asarray(adev)


def _fit_one(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> float:
    """Weighted least squares of ``y = c x`` with ``c >= 0``."""
    den = float(np.sum(w * x * x))
    return max(float(np.sum(w * x * y)) / den, 0.0) if den > 0 else float("nan")


def allan_readoff(tau_s: np.ndarray, adev: np.ndarray, record_s: float, quantum: float | None = None) -> AllanReadoff:
    """Read angle random walk, quantization and bias instability off an Allan deviation.

    The Allan variance of a laser gyro is modelled as
    ``σ²(τ) = 3 Q² / τ² + N² / τ + (2 ln 2 / π) B²`` (IEEE Std 952, annex C).

    * ARW ``N``: least squares of ``σ² − q² / (4 τ²)`` against ``1 / τ`` over the
      averaging times where the white quantization term of the known count ``quantum``
      ``q`` (Q = q / √12, so 3Q²/τ² = q²/(4τ²)) is at most 30 % of the measured
      variance and ``τ ≤ record / 10``. The quantum is subtracted, not fitted, because
      a laser gyro's quantization error is only white when the angle moves through
      many counts between samples; on a nearly stationary axis it is strongly
      correlated and a fitted slope −1 term would leak into ``N``. Without a
      quantum, ``Q`` and ``N`` are fitted together over ``τ ≤ record / 10``.
    * Quantization ``Q``: ``σ(τ) τ / √3`` fitted where the ARW term is at most 30 % of
      the variance (the shortest averaging times).
    * Bias instability ``B``: the minimum of the deviation divided by 0.664.

    Each point is weighted by its number of independent differences, ``record / τ``,
    divided by its variance squared.
    """
    tau_s = np.asarray(tau_s, dtype=float)
    avar = np.asarray(adev, dtype=float) ** 2
    ok = (avar > 0) & (tau_s <= record_s / 10)
    if ok.sum() < 3:
        raise TetradError(f"record of {record_s:g} s too short for an Allan read-off (needs at least 3 averaging times below a tenth of it)")
    t, a = tau_s[ok], avar[ok]
    w = (record_s / t) / a**2
    if quantum is not None:
        qw = quantum**2 / (4 * t**2)
        m = qw <= 0.3 * a
        if m.sum() < 2:
            raise TetradError(
                f"record of {record_s:g} s too short to read the angle random walk past the quantization "
                f"(quantization dominates up to tau = {t[-1]:g} s)"
            )
        n2 = _fit_one(1 / t[m], a[m] - qw[m], w[m])
        tau_n = (float(t[m][0]), float(t[m][-1]))
    else:
        x = np.column_stack([3 / t**2, 1 / t]) * np.sqrt(w)[:, None]
        (q2_, n2), _ = optimize.nnls(x, a * np.sqrt(w))
        tau_n = (float(t[0]), float(t[-1]))
    mq = n2 / t <= 0.3 * a
    q2 = _fit_one(3 / t[mq] ** 2, a[mq] - n2 / t[mq], w[mq]) if mq.any() else float("nan")
    full = np.asarray(adev, dtype=float)
    k = int(np.argmin(full))
    b = float(full[k]) / math.sqrt(_BI_FACTOR)
    return AllanReadoff(
        q=math.sqrt(q2) if np.isfinite(q2) else float("nan"),
        n=math.sqrt(n2),
        b=b,
        tau_b_s=float(tau_s[k]),
        tau_n_s=tau_n,
        b_is_bound=k >= len(full) - 2,
    )
