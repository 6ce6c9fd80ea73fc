"""The recorder (CPU2) on a synthetic CPU1 output: every slow field, the raw sums, the
parity extrema, DME shifting, observer events, schedule switches and the word budget,
checked after a round trip through tapeformat's writer and reader."""

from types import SimpleNamespace

import numpy as np
import pytest

from navsim import recorder as R
from navsim.timecode import decode_time_code, receiver_tag_cs
from tetradcore.assembly.calibration import Calibration
from tetradcore.units import FT_M, G0_MPS2

ALIGN_S, NAV_S = 60.0, 150.0
UTC_NAV0 = 23 * 3600 + 59 * 60 + 30.0     # navigation starts at 23:59:30 (midnight wrap in the run)


def synthetic_cpu1(rng, align_s=ALIGN_S, nav_s=NAV_S):
    """A CPU1 output with the documented fields: 20-Hz alignment then 40-Hz navigation."""
    na, nn = int(align_s * 20), int(nav_s * 40)
    n = na + nn
    sidx = np.concatenate([8 * (np.arange(na) + 1), 8 * na + 4 * (np.arange(nn) + 1)])
    n_samp = int(sidx[-1])
    t_counts = -align_s + np.arange(n_samp + 1) / 160.0
    t = t_counts[sidx]
    rates = rng.integers(-300, 300, size=8)
    steps = rng.integers(0, 3, size=(n_samp, 8)) + rates[None, :]
    counts = np.vstack([np.zeros((1, 8), np.int64), np.cumsum(steps, axis=0)])
    nav = t > 0
    mode = np.where(nav, 1, 0) | 2 | (1 << 12)
    ang = rng.normal(size=(n, 3)) * 0.3
    c, s = np.cos(ang[:, 2]), np.sin(ang[:, 2])
    mat = np.zeros((n, 3, 3))
    mat[:, 0, 0], mat[:, 0, 1], mat[:, 1, 0], mat[:, 1, 1], mat[:, 2, 2] = c, s, -s, c, 1.0
    gpar = rng.normal(0, 3, n)
    apar = rng.normal(0, 2, n)
    box = lambda x: np.convolve(x, np.ones(10))[:n]  # noqa: E731  sum over the last 10 frames
    return SimpleNamespace(
        t_s=t, mode=mode.astype(np.uint16),
        lat_rad=np.radians(37.4 + 1e-4 * t), lon_rad=np.radians(-122.05 + 2e-4 * t),
        alt_m=300 + 10 * np.sin(t / 7), baro_alt_m=305 + 10 * np.sin(t / 7),
        vn_mps=40 * np.sin(t / 30), ve_mps=40 * np.cos(t / 30), vu_mps=np.sin(t),
        roll_rad=ang[:, 0], pitch_rad=ang[:, 1] / 3, heading_rad=np.mod(t / 50, 2 * np.pi) - np.pi,
        wander_rad=0.01 * np.sin(t / 100), mat_lb=mat,
        rate_b_rad_s=rng.normal(0, 0.2, (n, 3)), f_b_mps2=rng.normal(0, 3, (n, 3)) + [0, 0, -9.8],
        gpar_counts=gpar, apar_counts=apar, gpar10_counts=box(gpar), apar10_counts=box(apar),
        sample_index=sidx,
    ), counts, t_counts


class _Dme(SimpleNamespace):
    def __len__(self):
        return self.t_s.size


def one_per_block_dme(t0, t1):
    """A receiver that reads once per second, at 0.3 s into each second."""
    t = np.arange(np.ceil(t0) + 0.3, t1, 1.0)
    k = np.arange(t.size)
    return _Dme(t_s=t, tag_cs=receiver_tag_cs(t, UTC_NAV0), range_nmi=np.round(10 + (0.37 * k) % 300, 2),
                freq_code=np.array([8, 44, 68, 72, 122, 190])[k % 6], channel=k % 6 + 1)


SCHED = (R.ScheduleEntry(0, R.RAW_SUM_ADDRESSES, 1),
         R.ScheduleEntry(60, (0o121, 0o122, 0o131, 0o132, 0o133, 0o134, 0o135, 0o136, 0o141, 0o142,
                              0o143, 0o144, 0o145, 0o146), 2),
         R.ScheduleEntry(100, (0o101,), 40),
         R.ScheduleEntry(120, (), 40))


@pytest.fixture(scope="module")
def recorded():
    rng = np.random.default_rng(7)
    out, counts, t_counts = synthetic_cpu1(rng)
    dme = one_per_block_dme(-ALIGN_S, NAV_S)
    cal = Calibration(gbias_deg_per_hr=[0.01, -0.02, 0.03, 0.004], gsf=[1e-6, -2e-6, 3e-6, 0])
    info = R.RunInfo(flight="TEST 1", date=19790315, aircraft="UH-1H", run=1,
                     lat0_rad=np.radians(37.4), lon0_rad=np.radians(-122.05), alt0_m=10.0,
                     dme_codes=(8, 44, 68, 72, 122, 190), schedule=SCHED, calibration=cal,
                     failure=R.failure_words("bias", "gyro", 3, 5.0, 90.0))
    marks = [(20.5, 12), (20.7, 13), (75.0, 14)]
    rec = R.record_run(out, counts, t_counts, info, UTC_NAV0, np.random.default_rng(1), dme=dme, marks=marks)
    from tapeformat.reader import read_tape
    from tapeformat.writer import tape_bytes

    image, _ = tape_bytes([rec.run_data()])
    tape = read_tape(image)
    return SimpleNamespace(out=out, counts=counts, t_counts=t_counts, dme=dme, rec=rec, tape=tape, info=info)


def test_structure_and_counters(recorded):
    tape, rec = recorded.tape, recorded.rec
    assert len(tape.runs) == 1 and tape.logical_end
    run = tape.runs[0]
    n_align, n_nav = int(ALIGN_S / 2), int(NAV_S)
    assert len(run) == n_align + n_nav == rec.n_records
    assert tape.counts()["rejected"] == 0
    np.testing.assert_array_equal(run.slow["block"], 1 + np.arange(len(run)))
    nav = (run.slow["mode"] & 1).astype(bool)
    assert not nav[:n_align].any() and nav[n_align:].all()
    # MTIME: 2, 4, ... s in alignment, 1, 2, ... s in navigation
    np.testing.assert_allclose(run.slow["mtime"], np.r_[2.0 * np.arange(1, n_align + 1), np.arange(1, n_nav + 1)])
    # MODE: CPU1's word with "DME on"
    assert np.all(run.slow["mode"] == (recorded.out.mode[rec.frame] | (1 << 13)))


def test_time_code(recorded):
    run = recorded.tape.runs[0]
    utc = decode_time_code(_bcd(run.slow["tc1"]), _bcd(run.slow["tc2"]))   # reader gives HHMM, SSCC
    want = np.mod(UTC_NAV0 + recorded.rec.t_block_s, 86400)
    np.testing.assert_allclose(utc, want, atol=1e-9)
    assert run.slow["tc1"][-1] == 2 and run.slow["tc2"][-1] == 0   # 00:02:00.00, after midnight
    # navigation start = time code - MTIME of any navigation block
    nav = (run.slow["mode"] & 1).astype(bool)
    start = np.mod(utc[nav] - run.slow["mtime"][nav], 86400)
    np.testing.assert_allclose(start, UTC_NAV0, atol=0.01)


def _bcd(v):
    v = np.asarray(v, np.int64)
    return (v // 1000) << 12 | (v // 100 % 10) << 8 | (v // 10 % 10) << 4 | v % 10


def test_slow_values_to_word_resolution(recorded):
    out, rec, run = recorded.out, recorded.rec, recorded.tape.runs[0]
    f = rec.frame
    semi16 = 180 / 2**15
    checks = [
        ("lat", np.degrees(out.lat_rad[f]), 180 / 2**31),
        ("lon", np.degrees(out.lon_rad[f]), 180 / 2**31),
        ("alt", out.alt_m[f] / FT_M, 1.0),
        ("baro", out.baro_alt_m[f] / FT_M, 1.0),
        ("vn", out.vn_mps[f] / FT_M, 2**-3),
        ("ve", out.ve_mps[f] / FT_M, 2**-3),
        ("vup", out.vu_mps[f] / FT_M, 2**-3),
        ("roll", np.degrees(out.roll_rad[f]), semi16),
        ("pitch", np.degrees(out.pitch_rad[f]), semi16),
        ("heading", np.degrees(out.heading_rad[f]), semi16),
        ("wander", np.degrees(out.wander_rad[f]), semi16),
        ("dcm", np.concatenate([out.mat_lb[f, 0], out.mat_lb[f, 1]], axis=1), 2**-30),
    ]
    for name, want, lsb in checks:
        got = run.slow[name]
        err = np.abs(got - want)
        if name == "heading":
            err = np.minimum(err, 360 - err)
        assert err.max() <= lsb / 2 + 1e-9 * max(1, np.abs(want).max()), name
    # DCM third row: cross product of the first two recorded rows
    d = run.slow["dcm"]
    third = np.cross(d[:, :3], d[:, 3:])
    np.testing.assert_allclose(third, out.mat_lb[f, 2], atol=1e-8)


def test_parity_extrema_equal_window_sums(recorded):
    out, rec, run = recorded.out, recorded.rec, recorded.tape.runs[0]
    prev = -1
    for k, fk in enumerate(rec.frame):
        win_g = out.gpar10_counts[prev + 1: fk + 1]
        win_a = out.apar10_counts[prev + 1: fk + 1]
        for key, want in (("gpmax", win_g.max()), ("gpmin", win_g.min()), ("apmax", win_a.max()), ("apmin", win_a.min())):
            assert abs(run.slow[key][k] - want) <= 2**-5 + 1e-12, (key, k)
        prev = fk


def test_raw_sums_equal_counts_mod_2_16(recorded):
    out, run, counts = recorded.out, recorded.tape.runs[0], recorded.counts
    fast = run.fast
    # schedule entry 0 (raw sums at 40 Hz) is in force for navigation blocks 1..60
    in0 = fast.present["gsum1"] & (run.slow["schedix"][fast.row] == 0)
    assert np.count_nonzero(in0) == 60 * 40
    # frame times: navigation frames 1..2400 end at 0.025 k s
    t = fast.mtime_s[in0]
    np.testing.assert_allclose(t, 0.025 * np.arange(1, 2401), atol=1e-9)
    nav0 = int(np.flatnonzero(out.mode & 1)[0])
    fr = nav0 + np.arange(2400)
    for j, name in enumerate(["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", "asum4"]):
        want = np.mod(counts[out.sample_index[fr], j], 2**16)
        np.testing.assert_array_equal(fast.raw[name][in0], want)


def test_schedule_switches_and_other_fast_variables(recorded):
    out, run = recorded.out, recorded.tape.runs[0]
    nav = (run.slow["mode"] & 1).astype(bool)
    mt = run.slow["mtime"][nav]
    six = run.slow["schedix"][nav]
    want = np.searchsorted([0, 60, 100, 120], mt - 1, side="right") - 1
    np.testing.assert_array_equal(six, want)
    assert list(np.unique(run.slow["fastdesc"][nav][mt == 61])) == [(14 << 8) | 2]
    assert list(np.unique(run.slow["fastdesc"][nav][mt == 121])) == [40]
    fast = run.fast
    sel = fast.present["p"]
    assert np.count_nonzero(sel) == 40 * 20
    # frame time -> CPU1 frame: t = 0.025 (j + 1)
    nav0 = int(np.flatnonzero(out.mode & 1)[0])
    fr = nav0 + np.rint(fast.mtime_s[sel] / 0.025).astype(int) - 1
    np.testing.assert_allclose(fast.value("p")[sel], np.degrees(out.rate_b_rad_s[fr, 0]), atol=2**-7)
    np.testing.assert_allclose(fast.value("az")[sel], out.f_b_mps2[fr, 2] / G0_MPS2, atol=2**-11)
    np.testing.assert_allclose(fast.value("vef")[sel], out.ve_mps[fr] / FT_M, atol=2**-4)
    np.testing.assert_allclose(fast.value("gpar")[sel], out.gpar_counts[fr], atol=2**-5)
    # entry 2: GSUM1 once per block, at the block time
    s2 = fast.present["gsum1"] & (run.slow["schedix"][fast.row] == 2)
    assert np.count_nonzero(s2) == 20
    np.testing.assert_allclose(fast.mtime_s[s2], np.arange(101, 121))


def test_dme_shift_and_events(recorded):
    run, rec, dme = recorded.tape.runs[0], recorded.rec, recorded.dme
    nav = (run.slow["mode"] & 1).astype(bool)
    tags = [run.slow[f"dme{k}_tag_cs"] for k in range(3)]
    valid = [run.slow[f"dme{k}_valid"] for k in range(3)]
    rows = np.flatnonzero(nav)[3:]
    # one reading per navigation block: DME0 of block k is DME1 of k+1 and DME2 of k+2
    for k in rows[:-2]:
        assert valid[0][k] and valid[1][k + 1] and valid[2][k + 2]
        assert tags[0][k] == tags[1][k + 1] == tags[2][k + 2]
        assert run.slow["dme0_range_nmi"][k] == run.slow["dme1_range_nmi"][k + 1] == run.slow["dme2_range_nmi"][k + 2]
    # each reading first appears in the first block at or after its time
    for i in range(5, len(dme) - 3, 17):
        k = int(np.searchsorted(rec.t_block_s, dme.t_s[i]))
        j = [s for s in range(3) if valid[s][k] and tags[s][k] == dme.tag_cs[i]]
        assert j and abs(run.slow[f"dme{j[0]}_range_nmi"][k] - dme.range_nmi[i]) < 1e-9
        assert run.slow[f"dme{j[0]}_channel"][k] == dme.channel[i]
        assert run.slow[f"dme{j[0]}_freq_code"][k] == dme.freq_code[i]
    # two readings per 2-s alignment block: the older one is first seen as DME1
    assert valid[1][5] and tags[1][5] != tags[0][5]
    # observer marks: 20.5 s -> block at 21 s, 20.7 s -> the next one, 75 s -> block at 75 s
    ev = run.slow["event"]
    n_align = int(ALIGN_S / 2)
    assert {int(i): int(ev[i]) for i in np.flatnonzero(ev)} == {n_align + 20: 12, n_align + 21: 13, n_align + 74: 14}
    assert np.array_equal(np.flatnonzero(run.rows.mark_before), np.flatnonzero(ev))


def test_header(recorded):
    h, info = recorded.tape.runs[0].header, recorded.info
    assert h["flight"].strip() == "TEST 1" and h["date"] == 19790315 and h["aircraft"].strip() == "UH-1H"
    assert h["run"] == 1 and h["mode0"] == (recorded.out.mode[0] | (1 << 13))
    assert abs(h["lat0"] - 37.4) < 1e-7 and abs(h["lon0"] + 122.05) < 1e-7 and h["alt0"] == 33
    assert list(h["dmechan"]) == [8, 44, 68, 72, 122, 190]
    assert h["nsched"] == 4 and list(h["sched_start_s"]) == [0, 60, 100, 120]
    assert list(h["sched_addr"][1][:14]) == list(SCHED[1].addresses)
    np.testing.assert_allclose(h["gbias"], info.calibration.gbias_deg_per_hr, atol=2**-20)
    np.testing.assert_allclose(h["gsf"], info.calibration.gsf, atol=2**-30)
    np.testing.assert_allclose(np.reshape(h["gaxes"], (4, 3)), info.calibration.gaxes, atol=2**-30)
    assert h["failsel"] == (1 << 8) | 3 and h["failmag"] == 5 * 1024 and h["failt"] == 90.0


def test_gyro_status_cycles_through_gyros(recorded):
    run = recorded.tape.runs[0]
    g = run.slow["gstat"]
    assert g.shape == (len(run), 8)
    assert np.all(g[:, 0] & 0b1111 == 0b1111)              # laser on, PLC locked, dither, intensity
    temp = g[:, 6] / 100.0
    assert np.all((temp > 20) & (temp < 60))
    # each gyro's temperature rises during warm-up (same gyro every fourth block)
    for first in range(4):
        tg = temp[first::4]
        assert tg[-1] > tg[0] + 1.0


def test_budget_refused():
    over = R.ScheduleEntry(0, tuple(range(0o101, 0o105)) + tuple(range(0o111, 0o115))
                           + (0o121, 0o122, 0o131, 0o132, 0o133, 0o134, 0o135, 0o136), 1)
    with pytest.raises(R.RecorderError) as exc:
        R.check_schedule([over])
    assert str(exc.value) == ("fast schedule entry 0 (from 0 s): 16 fast variables at decimation 1 need "
                              "64 + 40*16/1 = 704 words per record, over the recorder's budget of 640 "
                              "(16 words per 25-ms interrupt)")
    # 14 variables at 40 Hz fit exactly: 64 + 560 = 624; 15 do not
    R.check_schedule([R.ScheduleEntry(0, over.addresses[:14], 1)])
    with pytest.raises(R.RecorderError, match="664 words"):
        R.check_schedule([R.ScheduleEntry(0, over.addresses[:15], 1)])
    # and the recorder refuses it when the run is formatted
    rng = np.random.default_rng(3)
    out, counts, t_counts = synthetic_cpu1(rng, 4.0, 2.0)
    info = R.RunInfo(flight="X", date=19790101, aircraft="LAB", run=1, lat0_rad=0.65, lon0_rad=-2.1,
                     alt0_m=0.0, schedule=[R.ScheduleEntry(0, (0o101,), 1), R.ScheduleEntry(1, over.addresses, 1)])
    with pytest.raises(R.RecorderError, match="fast schedule entry 1 .*704 words"):
        R.record_run(out, counts, t_counts, info, 0.0, rng)


@pytest.mark.parametrize("bad, msg", [
    ([R.ScheduleEntry(5, (0o101,), 1)], "first entry must start at 0 s"),
    ([R.ScheduleEntry(0, (0o101,), 3)], "decimation 3 is not one of"),
    ([R.ScheduleEntry(0, (0o177,), 1)], "unknown fast-variable address 177"),
    ([R.ScheduleEntry(0, (), 1), R.ScheduleEntry(0, (), 1)], "start times must increase"),
    ([R.ScheduleEntry(i, (), 1) for i in range(5)], "at most 4"),
])
def test_bad_schedules(bad, msg):
    with pytest.raises(R.RecorderError, match=msg):
        R.check_schedule(bad)


def test_default_schedule():
    s = R.check_schedule(R.DEFAULT_SCHEDULE)
    assert s[0].start_s == 0 and s[0].addresses == R.RAW_SUM_ADDRESSES and s[0].decimation == 1
    assert s[1].start_s == 1200 and s[1].n == 0
    assert s[0].words_per_second == 64 + 320


def test_out_of_range_values_saturate():
    """A diverged navigator or a hard-over failure saturates the words instead of failing."""
    rng = np.random.default_rng(4)
    out, counts, t_counts = synthetic_cpu1(rng, 4.0, 4.0)
    out.vn_mps = np.full(out.t_s.size, 2000.0)           # 6562 ft/s, beyond the s16 word's 4096
    out.alt_m = np.full(out.t_s.size, 20000.0)           # 65617 ft
    out.gpar10_counts = np.full(out.t_s.size, -1e5)
    out.rate_b_rad_s[:] = 20.0                           # 1146 deg/s, beyond the fast word's 512
    info = R.RunInfo(flight="X", date=19790101, aircraft="LAB", run=1, lat0_rad=0.65, lon0_rad=-2.1,
                     alt0_m=0.0, schedule=[R.ScheduleEntry(0, (0o131,), 1)])
    rec = R.record_run(out, counts, t_counts, info, 0.0, rng)
    from tapeformat.reader import read_tape
    from tapeformat.writer import tape_bytes

    run = read_tape(tape_bytes([rec.run_data()])[0]).runs[0]
    assert np.all(run.slow["vn"] == 32767 / 8) and np.all(run.slow["alt"] == 32767)
    assert np.all(run.slow["gpmin"] == -2048) and np.all(run.fast.value("p")[run.fast.present["p"]] == 32767 / 64)
