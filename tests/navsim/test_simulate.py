"""`tetrad simulate` end to end on a short plan (2-min alignment, ~8-min flight, a
tetrad and a triad run): the tape decoded with tapeformat's reader against CPU1, the
sensor counts, the DME receiver and the plan; determinism; faults; the LAB variant."""

import io
import json
from contextlib import redirect_stderr, redirect_stdout
from types import SimpleNamespace

import numpy as np
import pyarrow.parquet as pq
import pytest

from navsim.simulate import simulate
from pipeline.cli import main as cli_main
from pipeline.commands.simulate import main
from reference.readings import DEFAULT_ERRORS
from tapeformat.reader import read_tape
from tetradcore.units import FT_M, NMI_M

PLAN = """
name = "short"
date = "1979-08-14"
start_utc = "23:55:00"
aircraft = "UH-1H"
flight = "SHORT-TEST"
start = "MOFFETT-A"

[alignment]
duration_s = 120
heading_deg = 60

[[runs]]
mode = "tetrad"

[[runs]]
mode = "triad"

[[fast]]
start_s = 0
decimation = 1
variables = ["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", "asum4"]

[[fast]]
start_s = 240
decimation = 4
variables = ["gpar", "apar", "p", "q", "r"]

[[fast]]
start_s = 360
decimation = 40
variables = ["gsum1"]

[[legs]]
type = "ground"
duration_s = 10

[[legs]]
type = "takeoff"
hover_ft = 10

[[legs]]
type = "cruise"
lat_deg = 37.44
lon_deg = -122.02
speed_kt = 70
altitude_ft = 800

[[legs]]
type = "cruise"
to = "MOFFETT-D"
speed_kt = 70
altitude_ft = 600
mark = true

[[legs]]
type = "turn360"
at = "MOFFETT-D"
direction = "right"
rate_deg_s = 4.0

[[legs]]
type = "land"
at = "MOFFETT-A"
approach_kt = 50
duration_s = 20
"""

LAB_PLAN = """
name = "lab-short"
date = "1980-03-12"
start_utc = "18:30:00"
aircraft = "LAB"
flight = "LAB-SHORT"
start = "MOFFETT-A"
start_offset_m = [-380.0, -820.0]

[alignment]
duration_s = 60
rotor = false

[[legs]]
type = "static"
duration_s = 20

[[legs]]
type = "sine"
axes = ["pitch"]
freq_hz = 0.1
amplitude_deg = 5.0
duration_s = 40
"""


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    plan = d / "short.toml"
    plan.write_text(PLAN)
    res = simulate(str(plan), d / "clean", seed=5, faults="none", keep=True)
    tape = read_tape(d / "clean" / "tape.tap")
    return SimpleNamespace(dir=d, plan=plan, res=res, tape=tape)


def test_files_truth_and_plan_copy(sim):
    out = sim.dir / "clean"
    assert (out / "plan.toml").read_text() == PLAN
    t = pq.read_table(out / "truth.parquet")
    assert t.column_names == ["t_s", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vu_mps",
                              "roll_deg", "pitch_deg", "heading_deg", "run"]
    assert {f.name: f.metadata[b"unit"].decode() for f in t.schema}["vn_mps"] == "m/s"
    prov = json.loads(t.schema.metadata[b"tetrad"])
    assert prov["stage"] == "simulate" and prov["parameters"]["seed"] == 5
    errs = prov["quality"]["true_errors"]
    assert [e["run"] for e in errs] == [1, 2] and errs[0]["sensor_errors"] and errs[0]["dme_station_bias_m"]
    run = t.column("run").to_numpy()
    assert set(run) == {1, 2}
    # truth at 40 Hz from the start of alignment (t = -120 s) for each run
    t_s = t.column("t_s").to_numpy()[run == 1]
    assert t_s[0] == -120.0 and np.allclose(np.diff(t_s), 0.025)


def test_runs_headers_and_counters(sim):
    tape, res = sim.tape, sim.res
    assert tape.logical_end and len(tape.runs) == 2 and tape.counts()["rejected"] == 0
    for k, (run, internal) in enumerate(zip(tape.runs, res.internals), start=1):
        rec, out = internal["recording"], internal["cpu1"]
        h = run.header
        assert h["run"] == k and h["flight"].strip() == "SHORT-TEST" and h["aircraft"].strip() == "UH-1H"
        assert (h["mode0"] >> 1) & 1 == (1 if k == 1 else 0)          # tetrad, then triad
        assert h["nsched"] == 3 and list(h["sched_start_s"][:3]) == [0, 240, 360]
        assert all(h["dmechan"] > 0)
        assert len(run) == rec.n_records
        np.testing.assert_array_equal(run.slow["block"], 1 + np.arange(len(run)))
        nav = (run.slow["mode"] & 1).astype(bool)
        assert np.count_nonzero(~nav) == 60 and not nav[:60].any()   # 120 s of 2-s alignment blocks
        np.testing.assert_array_equal(run.slow["mode"], np.asarray(out.mode)[rec.frame] | (1 << 13))
        # schedule switches where the plan put them: entry i governs blocks after its start
        mt = run.slow["mtime"][nav]
        np.testing.assert_array_equal(run.slow["schedix"][nav], np.searchsorted([0, 240, 360], mt - 1, "right") - 1)
    # run 2 powered up after midnight: date advanced, time code continues from 00:xx
    assert tape.runs[0].header["date"] == 19790814 and tape.runs[1].header["date"] == 19790815
    assert tape.runs[0].slow["tc1"][0] == 2355 and tape.runs[0].slow["tc1"][-1] < 100


def test_slow_block_equals_cpu1(sim):
    semi16, semi32 = 180 / 2**15, 180 / 2**31
    for run, internal in zip(sim.tape.runs, sim.res.internals):
        out, f = internal["cpu1"], internal["recording"].frame
        checks = [
            ("lat", np.degrees(out.lat_rad[f]), semi32), ("lon", np.degrees(out.lon_rad[f]), semi32),
            ("alt", out.alt_m[f] / FT_M, 1.0), ("baro", out.baro_alt_m[f] / FT_M, 1.0),
            ("vn", out.vn_mps[f] / FT_M, 2**-3), ("ve", out.ve_mps[f] / FT_M, 2**-3),
            ("vup", out.vu_mps[f] / FT_M, 2**-3),
            ("roll", np.degrees(out.roll_rad[f]), semi16), ("pitch", np.degrees(out.pitch_rad[f]), semi16),
            ("heading", np.degrees(np.nan_to_num(out.heading_rad[f])), semi16),
            ("wander", np.degrees(out.wander_rad[f]), semi16),
            ("dcm", np.concatenate([out.mat_lb[f, 0], out.mat_lb[f, 1]], axis=1), 2**-30),
        ]
        for name, want, lsb in checks:
            err = np.abs(run.slow[name] - want)
            if name in ("heading", "wander", "roll", "lon"):
                err = np.minimum(err, 360 - err)
            assert err.max() <= lsb / 2 * (1 + 1e-6) + 1e-9, name


def test_raw_sums_equal_counts(sim):
    for run, internal in zip(sim.tape.runs, sim.res.internals):
        out, counts = internal["cpu1"], internal["sensors"].counts
        fast = run.fast
        sel = fast.present["gsum2"]                        # schedule entry 0: 0-240 s at 40 Hz
        assert np.count_nonzero(sel) == 240 * 40
        nav0 = int(np.flatnonzero(np.asarray(out.mode) & 1)[0])
        fr = nav0 + np.rint(fast.mtime_s[sel] / 0.025).astype(int) - 1
        for j, name in enumerate(["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", "asum4"]):
            np.testing.assert_array_equal(fast.raw[name][sel], np.mod(counts[out.sample_index[fr], j], 2**16))
        # the later once-per-block GSUM1 (entry 2) continues the same running sum
        late = fast.present["gsum1"] & (run.slow["schedix"][fast.row] == 2)
        fr = nav0 + np.rint(fast.mtime_s[late] / 0.025).astype(int) - 1
        np.testing.assert_array_equal(fast.raw["gsum1"][late], np.mod(counts[out.sample_index[fr], 0], 2**16))


def test_parity_extrema(sim):
    for run, internal in zip(sim.tape.runs, sim.res.internals):
        out, frames = internal["cpu1"], internal["recording"].frame
        starts = np.r_[0, frames[:-1] + 1]
        for key, src, fn in (("gpmax", out.gpar10_counts, np.max), ("gpmin", out.gpar10_counts, np.min),
                             ("apmax", out.apar10_counts, np.max), ("apmin", out.apar10_counts, np.min)):
            want = np.array([fn(np.nan_to_num(src[a:b + 1])) for a, b in zip(starts, frames)])
            want = np.clip(want, -2048, 2047.9375)
            np.testing.assert_allclose(run.slow[key], want, atol=2**-5 + 1e-12, err_msg=key)


def test_observer_events_where_the_plan_put_them(sim):
    for run, internal in zip(sim.tape.runs, sim.res.internals):
        traj, rec = internal["traj"], internal["recording"]
        marks = sorted(set((float(t), int(n)) for t, n in traj.marks))
        assert [n for _, n in marks] == [3, 1]             # over Moffett D, landing on Moffett A
        ev = run.slow["event"]
        got = np.flatnonzero(ev)
        want = [int(np.searchsorted(rec.t_block_s, t - 1e-9)) for t, _ in marks]
        assert list(got) == want and list(ev[got]) == [3, 1]
        assert list(np.flatnonzero(run.rows.mark_before)) == want
        # the mark lies within the second before its block
        assert all(0 <= rec.t_block_s[k] - t < 1.0 for k, (t, _) in zip(want, marks))


def test_dme_readings_shift_and_match_truth(sim):
    n_shift = 0
    for run, internal in zip(sim.tape.runs, sim.res.internals):
        dme, rec = internal["dme"], internal["recording"]
        n_by = np.searchsorted(dme.t_s, rec.t_block_s, side="right")
        for s in range(3):
            j = n_by - 1 - s
            ok = j >= 0
            np.testing.assert_array_equal(run.slow[f"dme{s}_valid"], ok)
            jj = j[ok]
            np.testing.assert_array_equal(run.slow[f"dme{s}_tag_cs"][ok], dme.tag_cs[jj])
            np.testing.assert_array_equal(run.slow[f"dme{s}_channel"][ok], dme.channel[jj])
            np.testing.assert_array_equal(run.slow[f"dme{s}_freq_code"][ok], dme.freq_code[jj])
            np.testing.assert_allclose(run.slow[f"dme{s}_range_nmi"][ok], dme.range_nmi[jj], atol=1e-9)
        # where one reading arrives per block it is DME0, DME1, DME2 in consecutive blocks
        new = np.diff(np.r_[0, n_by])
        for k in np.flatnonzero((new[:-2] == 1) & (new[1:-1] == 1) & (new[2:] == 1)):
            tag = run.slow["dme0_tag_cs"][k]
            assert run.slow["dme1_tag_cs"][k + 1] == tag and run.slow["dme2_tag_cs"][k + 2] == tag
            n_shift += 1
        # recorded ranges: true slant range within resolution + 5 sigma (bias and noise)
        dme0 = run.slow["dme0_valid"]
        j = (n_by - 1)[dme0]
        good = ~dme.false_lock[j]
        err = np.abs(run.slow["dme0_range_nmi"][dme0][good] * NMI_M - dme.true_range_m[j][good])
        assert err.max() < 0.005 * NMI_M + 5 * np.hypot(DEFAULT_ERRORS.noise_sigma_m, DEFAULT_ERRORS.bias_sigma_m)
    assert n_shift > 50


def test_same_seed_same_tape_other_seed_other_tape(sim):
    a = simulate(str(sim.plan), sim.dir / "t1", seed=11, faults="typical")
    b = simulate(str(sim.plan), sim.dir / "t2", seed=11, faults="typical")
    c = simulate(str(sim.plan), sim.dir / "t3", seed=12, faults="typical")
    ta, tb, tc = ((sim.dir / d / "tape.tap").read_bytes() for d in ("t1", "t2", "t3"))
    assert ta == tb and ta != tc
    assert a.faults == b.faults and a.faults.get("lost_records", 0) + a.faults.get("flipped_words", 0) > 0
    # a typical tape still reads: every record not damaged by a fault is used
    tape = read_tape(sim.dir / "t1" / "tape.tap")
    c = tape.counts()
    assert tape.logical_end and c["used"] + c["repaired"] >= sum(r.records for r in a.runs) + 2 - 3 * (
        a.faults.get("lost_records", 0) + a.faults.get("bad_records_byte_errors", 0)
        + a.faults.get("bad_records_short", 0) + a.faults.get("other_bit_errors", 0))


def test_cli_summary_progress_and_lab(sim, tmp_path):
    plan = tmp_path / "lab.toml"
    plan.write_text(LAB_PLAN)
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        assert main([str(plan), "-o", str(tmp_path / "lab"), "--faults", "harsh"]) == 0
    text = out.getvalue()
    assert "run 1 (tetrad" in text and "alignment 60 s" in text and "truncated at byte" in text
    assert err.getvalue() == ""                    # no progress bar when stderr is not a terminal
    tape = read_tape(tmp_path / "lab" / "tape.tap")
    assert not tape.logical_end                    # harsh: the image ends inside a record
    run = tape.runs[0]
    assert run.header["aircraft"].strip() == "LAB" and list(run.header["dmechan"]) == [0] * 6
    assert not run.slow["dme0_valid"].any() and not np.any(run.slow["mode"] & (1 << 13))
    # default schedule (the plan has none): the eight raw sums at 40 Hz
    assert run.header["nsched"] == 2 and list(run.header["sched_start_s"][:2]) == [0, 1200]
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err):
        assert main([str(plan), "-o", str(tmp_path / "lab2"), "--progress"]) == 0
    assert "%" in err.getvalue() or "step" in err.getvalue()


@pytest.mark.parametrize("args, msg", [
    (["no-such-plan", "-o", "X"], "no such plan file"),
    (["triangle", "-o", "X", "--faults", "awful"], "invalid choice"),
    (["OVER", "-o", "X"], "704"),
])
def test_user_errors_one_line(tmp_path, args, msg):
    over = tmp_path / "over.toml"
    over.write_text(PLAN.replace('variables = ["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", "asum4"]',
                                 'variables = ["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", '
                                 '"asum4", "gpar", "apar", "p", "q", "r", "ax", "ay", "az"]'))
    args = [str(over) if a == "OVER" else str(tmp_path / a) if a == "X" else a for a in args]
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        assert cli_main(["simulate", *args]) == 2
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and msg in lines[0] and "Traceback" not in err.getvalue()


def test_first_order_filter_is_lfilter_bit_for_bit():
    """The barometric error's Gauss-Markov recursion gives scipy.signal.lfilter's bits
    (the simulator no longer imports scipy.signal for it)."""
    from scipy.signal import lfilter

    from navsim.simulate import first_order_filter

    rng = np.random.default_rng(3)
    for phi in (np.exp(-1.0 / 600.0), 0.5, -0.3, 0.0):
        w = rng.normal(0.0, 3.0, 5000)
        np.testing.assert_array_equal(first_order_filter(w, phi), lfilter([1.0], [1.0, -phi], w))
