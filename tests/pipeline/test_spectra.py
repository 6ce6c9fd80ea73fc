"""pipeline.spectra: Welch PSD at a resolution, peaks and rotor labels, Allan read-off."""

import math

import numpy as np
import pytest

from pipeline import spectra
from tetradcore.errors import TetradError

FS = 40.0


def _tone(f_hz, seconds=120.0, amp=1.0, noise=0.01, seed=0, extra=()):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FS)) / FS
    x = amp * np.sin(2 * math.pi * f_hz * t + 0.4) + noise * rng.standard_normal(len(t))
    for f2, a2 in extra:
        x += a2 * np.sin(2 * math.pi * f2 * t)
    return x


def test_welch_resolution_and_segments_are_as_asked():
    psd = spectra.welch_psd(_tone(3.0), FS, resolution_hz=0.05)
    assert psd.nperseg == 800 and psd.resolution_hz == pytest.approx(0.05)
    assert psd.n_segments == 1 + (4800 - 800) // 400
    assert np.diff(psd.freq_hz)[0] == pytest.approx(0.05)
    assert "resolution 0.05 Hz" in psd.describe() and "hann" in psd.describe()


def test_parseval_white_noise_level():
    # one-sided PSD of unit-variance white noise at fs is 2/fs
    x = np.random.default_rng(3).standard_normal(int(600 * FS))
    psd = spectra.welch_psd(x, FS, 0.5)
    assert np.median(psd.psd[2:-2]) == pytest.approx(2 / FS, rel=0.1)


@pytest.mark.parametrize("f_true", [10.5, 10.8, 10.12])
def test_blade_passage_peak_labelled_2rev_and_1rev_found(f_true):
    x = _tone(f_true, extra=((f_true / 2, 0.05), (7.3, 0.05)))
    psd = spectra.welch_psd(x, FS, 0.05)
    peaks = spectra.find_spectral_peaks(psd, rotor=spectra.rotor_for("UH-1H"))
    top = peaks.iloc[0]
    assert abs(top.freq_hz - f_true) < 0.02
    assert top.label == "2/rev" and top.harmonic == 2
    one = peaks[peaks.label == "1/rev"]
    assert len(one) == 1 and abs(one.freq_hz.iloc[0] - f_true / 2) < 0.05
    other = peaks[np.abs(peaks.freq_hz - 7.3) < 0.05]
    assert len(other) == 1 and other.label.iloc[0] == ""


def test_no_rotor_labels_for_the_lab_table():
    psd = spectra.welch_psd(_tone(2.0), FS, 0.05)
    peaks = spectra.find_spectral_peaks(psd, rotor=spectra.rotor_for("LAB"))
    assert spectra.rotor_for("LAB") is None
    assert abs(peaks.freq_hz.iloc[0] - 2.0) < 0.01 and peaks.label.iloc[0] == ""


def test_noise_alone_gives_no_peaks():
    x = np.random.default_rng(5).standard_normal(int(300 * FS))
    peaks = spectra.find_spectral_peaks(spectra.welch_psd(x, FS, 0.1))
    assert len(peaks) == 0


def test_too_short_for_the_resolution_is_one_clear_line():
    with pytest.raises(TetradError) as exc:
        spectra.welch_psd(np.zeros(400), FS, 0.05, what="seg")
    assert str(exc.value) == (
        "seg is too short for a 0.05-Hz resolution: 400 samples (10.00 s) at 40 Hz, needs at least 800 (20.00 s); "
        "give a longer --start/--end or a coarser --resolution"
    )
    assert "\n" not in str(exc.value)


def _quantized_gyro(arw_deg_per_sqrt_hr, seconds, rate_arcsec_s=12.0, q_arcsec=1.57, seed=0):
    rng = np.random.default_rng(seed)
    n = int(seconds * FS)
    n_arcsec = arw_deg_per_sqrt_hr * 60.0          # arcsec/sqrt(s)
    dth = rate_arcsec_s / FS + n_arcsec / math.sqrt(FS) * rng.standard_normal(n)
    ang = np.concatenate([[0.0], np.cumsum(dth)]) + rng.uniform(0, q_arcsec)
    return np.floor(ang / q_arcsec) * q_arcsec / 3600.0   # deg, quantized with remainder kept


@pytest.mark.parametrize("arw, rate", [(0.01, 12.0), (0.01, 0.0), (0.02, 9.0)])
def test_allan_recovers_arw_within_10_percent(arw, rate):
    angle_deg = _quantized_gyro(arw, 3600.0, rate_arcsec_s=rate, seed=7)
    tau, adev = spectra.allan_deviation(angle_deg, FS)
    ro = spectra.allan_readoff(tau, adev, 3600.0, quantum=1.57 / 3600)
    assert ro.n * 60 == pytest.approx(arw, rel=0.10)
    assert ro.tau_n_s[0] > 0 and ro.tau_n_s[1] <= 360.0


def test_allan_white_phase_noise_reads_quantization():
    # white angle noise of sigma s: Allan variance 3 s^2 / tau^2, i.e. Q = s
    s = 2e-4
    x = s * np.random.default_rng(2).standard_normal(int(600 * FS))
    tau, adev = spectra.allan_deviation(x, FS)
    ro = spectra.allan_readoff(tau, adev, 600.0)
    assert ro.q == pytest.approx(s, rel=0.05)
    assert adev[0] == pytest.approx(math.sqrt(3) * s * FS, rel=0.05)


def test_allan_bias_instability_is_the_minimum_over_0_664():
    angle_deg = _quantized_gyro(0.01, 1200.0)
    tau, adev = spectra.allan_deviation(angle_deg, FS)
    ro = spectra.allan_readoff(tau, adev, 1200.0, quantum=1.57 / 3600)
    assert ro.b * 0.6643 == pytest.approx(adev.min(), rel=1e-3)
    assert ro.b_is_bound          # white noise only: the deviation still falls at the end


def test_allan_too_short():
    with pytest.raises(TetradError, match="too short for an Allan deviation: 10 samples"):
        spectra.allan_deviation(np.zeros(10), FS)


def test_harmonic_above_nyquist_is_labelled_as_its_alias():
    # 2/rev at 10.5 Hz and 4/rev at 21 Hz sampled at 40 Hz: the 4/rev shows at 19 Hz
    x = _tone(10.5, extra=((21.0, 0.1),))
    peaks = spectra.find_spectral_peaks(spectra.welch_psd(x, FS, 0.05), rotor=spectra.rotor_for("UH-1H"))
    alias = peaks[peaks.label == "4/rev alias"]
    assert len(alias) == 1 and abs(alias.freq_hz.iloc[0] - 19.0) < 0.02
    assert spectra.apparent_hz(21.0, 40.0) == pytest.approx(19.0)
    assert spectra.apparent_hz(10.5, 10.0) == pytest.approx(0.5)


def test_no_rotor_labels_when_the_blade_passage_is_above_nyquist():
    # 10-Hz FAST data (D = 4): the 10.5-Hz 2/rev folds to 0.5 Hz, where it cannot be
    # told from the aircraft's motion, so the speed is not measured and nothing labelled
    fs = 10.0
    t = np.arange(int(600 * fs)) / fs
    x = np.sin(2 * math.pi * 10.5 * t) + 0.01 * np.random.default_rng(1).standard_normal(len(t))
    psd = spectra.welch_psd(x, fs, 0.02)
    peaks = spectra.find_spectral_peaks(psd, rotor=spectra.rotor_for("UH-1H"))
    assert abs(peaks.freq_hz.iloc[0] - 0.5) < 0.02 and peaks.label.iloc[0] == ""
    assert spectra.rotor_rate_from_peaks(peaks.freq_hz.to_numpy(), peaks.power.to_numpy(), spectra.rotor_for("UH-1H"), fs) == (5.4, False)
