"""tetrad foorea: 2/rev peak of a UH-1H flight, the lab's 2-Hz run, Allan ARW, plots, errors.

Runs on synthetic flight folders (tests/support/synthflight.py, a test fixture).
"""

import numpy as np
import pandas as pd
import pytest

from pipeline import foorea
from pipeline.commands import foorea as foorea_cmd
from pipeline.flightdir import load_flight
from tests.support.synthflight import SynthSpec, make_flight
from tetradcore.errors import TetradError


@pytest.fixture(scope="module")
def heli(tmp_path_factory):
    return make_flight(tmp_path_factory.mktemp("foorea") / "heli", SynthSpec(duration_s=60.0, vib_hz=10.5))


def test_uh1h_largest_peak_is_the_2rev(heli, capsys):
    assert foorea_cmd.main([str(heli)]) == 0
    peaks = pd.read_csv(heli / "foorea-gyro2.csv", keep_default_na=False)
    top = peaks.iloc[0]
    assert top["rank"] == 1 and top["channel"] == "gyro2"
    assert abs(top.freq_hz - 10.5) < 0.1
    assert top.label == "2/rev" and top.harmonic == 2
    assert top.power_unit == "(deg/s)^2/Hz"
    out = capsys.readouterr().out
    assert "gyro 2 (pitch, y axis)" in out and "resolution 0.05 Hz" in out


@pytest.mark.parametrize("vib_hz", [10.8, 10.2])
def test_2rev_follows_the_rotor_speed(tmp_path, vib_hz):
    folder = make_flight(tmp_path / "r", SynthSpec(duration_s=40.0, vib_hz=vib_hz))
    assert foorea_cmd.main([str(folder), "--channel", "accel3"]) == 0
    top = pd.read_csv(folder / "foorea-accel3.csv", keep_default_na=False).iloc[0]
    assert abs(top.freq_hz - vib_hz) < 0.1 and top.label == "2/rev"
    assert top.power_unit == "(ft/s²)^2/Hz"


def test_lab_2hz_run_peaks_at_2hz_without_rotor_labels(tmp_path):
    spec = SynthSpec(duration_s=40.0, aircraft="LAB", vib_rate_amp_rad_s=0.0, vib_acc_amp_mps2=0.0, low_hz=2.0, low_rate_amp_rad_s=0.05)
    folder = make_flight(tmp_path / "lab", spec)
    for channel in ("pitch-gyro", "roll-gyro"):
        assert foorea_cmd.main([str(folder), "--channel", channel]) == 0
        peaks = pd.read_csv(folder / f"foorea-{channel}.csv", keep_default_na=False)
        assert abs(peaks.freq_hz.iloc[0] - 2.0) < 0.05
        assert (peaks.label == "").all()
    assert (folder / "plots" / "foorea-pitch-gyro.png").exists()


def test_plots_have_their_panels_labels_and_units(heli):
    f = load_flight(heli)
    t, x, unit, label, psd, peaks = foorea.spectrum_of(f.fast, f.calibration, "gyro2", f.aircraft, 0.05, 6, None)
    fig = foorea.plot_spectrum(t, x, psd, peaks, unit, label, f)
    ax_t, ax_f = fig.axes
    assert ax_t.get_title().startswith("SYNTH-1 run 1, 1979-06-12: FOOREA gyro 2")
    assert ax_t.get_xlabel() == "navigation time, min" and ax_t.get_ylabel() == "gyro 2 (pitch, y axis),\ndeg/s"
    assert ax_f.get_xlabel() == "frequency, Hz" and ax_f.get_ylabel() == "power spectral density,\n(deg/s)²/Hz"
    assert ax_f.get_yscale() == "log"
    assert "hann window" in ax_f.get_title() and "resolution 0.05 Hz" in ax_f.get_title()
    texts = [a.get_text() for a in ax_f.texts]
    assert texts[0].startswith("10.50 Hz 2/rev")
    res = foorea.allan_of_gyros(f.fast.iloc[:800], f.calibration)
    fig = foorea.plot_allan(res, f)
    assert fig.texts[0].get_text() == "SYNTH-1 run 1, 1979-06-12: FOOREA gyro Allan deviation"
    assert len(fig.axes) == 4
    for ax in fig.axes:
        assert ax.get_xscale() == ax.get_yscale() == "log"
        assert ax.get_xlabel() == "averaging time τ, s" and ax.get_ylabel() == "Allan deviation, deg/hr"
        assert "ARW" in ax.get_title() and "deg/√hr" in ax.get_title()
        assert len(ax.lines) == 4                      # the deviation and three slope lines
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend[1:] == ["quantization, slope -1", "angle random walk, slope -1/2", "bias instability, slope 0"]


def test_segment_too_short_for_the_resolution_is_one_line(heli):
    with pytest.raises(TetradError) as exc:
        foorea_cmd.main([str(heli), "--start", "110", "--end", "115"])
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.endswith(
        "fast.parquet: segment of channel 'gyro2' is too short for a 0.05-Hz resolution: 200 samples (5.00 s) at 40 Hz, "
        "needs at least 800 (20.00 s); give a longer --start/--end or a coarser --resolution"
    )


def test_unknown_channel(heli):
    with pytest.raises(TetradError, match=r"unknown channel 'gyro9'; choose one of gyro1..gyro4, accel1..accel4, roll-gyro"):
        foorea_cmd.main([str(heli), "--channel", "gyro9"])


# --------------------------------------------------------------------------- full chain


def test_simulated_uh1h_flight_2rev_is_the_largest_peak(simulated_flight):
    from navsim.plans import load_plan
    folder = simulated_flight("heli")
    rotor_hz = load_plan(str(folder / "plan.toml")).vibration.rotor_hz
    assert foorea_cmd.main([str(folder)]) == 0
    peaks = pd.read_csv(folder / "foorea-gyro2.csv", keep_default_na=False)
    assert abs(peaks.freq_hz.iloc[0] - rotor_hz) < 0.1 and peaks.label.iloc[0] == "2/rev"
    # the weaker 4/rev (21 Hz) folds to 40 - 21 = 19 Hz in 40-Hz FAST data
    alias = peaks[peaks.label == "4/rev alias"]
    assert len(alias) == 1 and abs(alias.freq_hz.iloc[0] - (40.0 - 2 * rotor_hz)) < 0.1


def test_simulated_lab_2hz_run_peaks_at_2hz(simulated_flight):
    folder = simulated_flight("lab2hz")
    for channel in ("pitch-gyro", "roll-gyro"):
        assert foorea_cmd.main([str(folder), "--channel", channel]) == 0
        peaks = pd.read_csv(folder / f"foorea-{channel}.csv", keep_default_na=False)
        assert abs(peaks.freq_hz.iloc[0] - 2.0) < 0.05
        assert (peaks.label == "").all()


@pytest.mark.slow
def test_allan_of_a_simulated_static_run_recovers_the_configured_arw(tmp_path):
    """navsim.sensors on the lab-static profile (35 min), gyro ARW set to 0.01 deg/sqrt(hr)
    (at the default 0.004 the 35-min record reads it within about 12 %: the record's
    statistics, see docs/mygraf-foorea.md)."""
    import dataclasses

    from navsim.plans import load_plan
    from navsim.sensors import errors_for_plan, simulate_sensors
    from navsim.truth import build_trajectory
    from tests.support.synthflight import write_fast_from_counts
    from tetradcore.units import SUBSAMPLES

    plan = load_plan("lab-static")
    traj = build_trajectory(plan, np.random.default_rng(0))
    errors = dataclasses.replace(errors_for_plan(plan), gyro_arw_deg_per_rthr=0.01)
    quant_only = dataclasses.replace(errors, gyro_dither_strip_residual=0.0, gyro_readout_jitter_s=0.0,
                                     gyro_sample_skew_s=0.0)
    frames = slice(None, None, SUBSAMPLES)                       # 40-Hz frame ends
    arw = {}
    for name, errs in (("readout", errors), ("quantisation", quant_only)):
        rec = simulate_sensors(traj, errs, np.random.default_rng(1))
        d = tmp_path / name
        d.mkdir()
        write_fast_from_counts(d, rec.t_s[frames], rec.counts[frames], rec.calibration)
        assert foorea_cmd.main([str(d), "--allan"]) == 0
        arw[name] = pd.read_csv(d / "foorea-allan.csv").arw_deg_per_sqrt_hr.to_numpy()
    # counts quantised without readout errors: all four gyros read the configured ARW
    np.testing.assert_allclose(arw["quantisation"], errors.gyro_arw_deg_per_rthr, rtol=0.10)
    # with the readout errors (navsim.readout) gyros 1-3 still do; the skew gyro's
    # dither-stripping residual (1.9 arcsec, an angle error of 0.86 count rms against
    # the count's 0.29) is a white-phase term the read-off does not model (it subtracts
    # the count's quantization only), so part of it reads as angle random walk there
    np.testing.assert_allclose(arw["readout"][:3], errors.gyro_arw_deg_per_rthr, rtol=0.10)
    assert arw["readout"][3] > 1.2 * errors.gyro_arw_deg_per_rthr          # reached: 0.0152


def test_segment_with_a_lost_record_names_the_longest_clean_stretch(tmp_path):
    from tetradcore.io import provenance, read_parquet, read_units, write_parquet

    folder = make_flight(tmp_path / "gap", SynthSpec(duration_s=60.0))
    fast = read_parquet(folder / "fast.parquet")
    fast = fast[(fast.t_s < 140.0) | (fast.t_s > 141.0)]
    write_parquet(folder / "fast.parquet", fast, read_units(folder / "fast.parquet"), provenance("fltst", []))
    with pytest.raises(TetradError) as exc:
        foorea_cmd.main([str(folder), "--start", "100", "--end", "160"])
    assert str(exc.value).endswith(
        "fast.parquet: the segment of channel 'gyro2' holds 1 lost-record gap(s) or change(s) of fast rate; "
        "the longest stretch without one is --start 100.050 --end 139.975 (39.9 s)"
    )
    assert foorea.clean_segment(fast) == (pytest.approx(100.025), pytest.approx(139.975))
    assert foorea_cmd.main([str(folder), "--start", "100.05", "--end", "139.98"]) == 0
    # without --start/--end the longest clean stretch is taken
    assert foorea_cmd.main([str(folder)]) == 0
    csv = pd.read_csv(folder / "foorea-gyro2.csv")
    assert len(csv) >= 1


def test_default_segment_takes_the_longest_clean_stretch_and_says_so(tmp_path, capsys):
    from tetradcore.io import provenance, read_parquet, read_units, write_parquet

    folder = make_flight(tmp_path / "gap2", SynthSpec(duration_s=60.0))
    fast = read_parquet(folder / "fast.parquet")
    fast = fast[(fast.t_s < 140.0) | (fast.t_s > 141.0)]
    write_parquet(folder / "fast.parquet", fast, read_units(folder / "fast.parquet"), provenance("fltst", []))
    assert foorea_cmd.main([str(folder)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == ("foorea: 1 lost-record gap(s) or change(s) of fast rate in the fast data; "
                                   "using the longest stretch without one, --start 100.050 --end 139.975 (39.9 s)")


def test_change_of_fast_rate_is_not_a_uniform_series(tmp_path):
    from tetradcore.io import provenance, read_parquet, read_units, write_parquet

    folder = make_flight(tmp_path / "mixed", SynthSpec(duration_s=60.0))
    fast = read_parquet(folder / "fast.parquet")
    mixed = pd.concat([fast[fast.t_s <= 140.0], fast[fast.t_s > 140.0].iloc[1::2]])   # D = 2 after 140 s
    write_parquet(folder / "fast.parquet", mixed, read_units(folder / "fast.parquet"), provenance("fltst", []))
    with pytest.raises(TetradError, match=r"1 lost-record gap\(s\) or change\(s\) of fast rate; the longest stretch without one is --start 100.050 --end 1[34]\d\.\d+"):
        foorea_cmd.main([str(folder), "--start", "100", "--end", "160"])
    assert foorea_cmd.main([str(folder)]) == 0          # the default segment: the longest uniform stretch
