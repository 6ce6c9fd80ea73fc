"""fltst on tapes written by tapeformat's writer: values, time, files, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from pipeline.cli import main as cli
from pipeline.commands import fltst
from pipeline.flightdir import calibration_from_header
from reference.catalog import landmark
from tapeformat.layout import fastdesc_word
from tapeformat.writer import RunData, write_tape
from tests.support.fltst_tapes import GSUMS, RunSpec, make_run, write_run_tape
from tetradcore.errors import TetradError
from tetradcore.io import read_provenance, read_units
from tetradcore.units import FT_M, FTPS_MPS, NMI_M

STATE_DOC_COLUMNS = [
    "t_s", "utc", "block", "mode", "nav", "tetrad", "gyro_fail_detected", "accel_fail_detected",
    "sim_gyro_fail", "sim_accel_fail", "baro_stab", "dme_on", "excluded_gyro", "excluded_accel", "mtime_s",
    "lat_deg", "lon_deg", "alt_m", "baro_alt_m", "vn_mps", "ve_mps", "vu_mps", "roll_deg", "pitch_deg",
    "heading_deg", "wander_deg", "c11", "c12", "c13", "c21", "c22", "c23", "c31", "c32", "c33",
    *[f"dme{k}_{p}" for k in range(3) for p in ("valid", "range_m", "freq_mhz", "freq_code", "channel", "tag_cs", "t_s")],
    "gpmax_counts", "gpmin_counts", "apmax_counts", "apmin_counts", "fastdesc", "fast_n", "fast_d", "schedix",
    "event", "gstat_gyro", *[f"gstat{i}" for i in range(8)],
    "q_words_repaired", "q_bits_repaired", "q_block_gap", "q_bad_record",
]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    d = tmp_path_factory.mktemp("clean")
    _, (exp,) = write_run_tape(d / "tape.tap")
    rc = fltst.main([str(d / "tape.tap"), "-o", str(d)])
    return d, exp, rc


def test_clean_tape_state_equals_written_values(clean):
    d, exp, rc = clean
    assert rc == 0
    st = pd.read_parquet(d / "state.parquet")
    s = exp["slow"]
    assert list(st.columns[:1]) == ["t_s"] and set(STATE_DOC_COLUMNS) <= set(st.columns)
    assert len(st) == exp["t_s"].size
    np.testing.assert_array_equal(st.t_s, exp["t_s"])                 # time code - nav start, exact here
    np.testing.assert_array_equal(st.nav, exp["nav"])
    np.testing.assert_array_equal(st.block, 65500 + np.arange(len(st)))  # unwrapped through 65535 -> 0
    np.testing.assert_array_equal(st.lat_deg, s["lat"])
    np.testing.assert_array_equal(st.lon_deg, s["lon"])
    np.testing.assert_allclose(st.alt_m, s["alt"] * FT_M, rtol=0, atol=1e-9)
    np.testing.assert_allclose(st.baro_alt_m, s["baro"] * FT_M, rtol=0, atol=1e-9)
    for col, key in (("vn_mps", "vn"), ("ve_mps", "ve"), ("vu_mps", "vup")):
        np.testing.assert_allclose(st[col], s[key] * FTPS_MPS, rtol=0, atol=1e-12)
    for col, key in (("roll_deg", "roll"), ("pitch_deg", "pitch"), ("heading_deg", "heading"), ("wander_deg", "wander")):
        np.testing.assert_array_equal(st[col], s[key])
    dcm = s["dcm"]
    np.testing.assert_array_equal(st[["c11", "c12", "c13", "c21", "c22", "c23"]].to_numpy(), dcm)
    np.testing.assert_allclose(st[["c31", "c32", "c33"]].to_numpy(), np.cross(dcm[:, :3], dcm[:, 3:]), atol=1e-15)
    for k in range(3):
        v = s[f"dme{k}_valid"]
        np.testing.assert_array_equal(st[f"dme{k}_valid"], v)
        np.testing.assert_allclose(st[f"dme{k}_range_m"][v], s[f"dme{k}_range_nmi"][v] * NMI_M, rtol=1e-12)
        assert st[f"dme{k}_range_m"][~v].isna().all()
        np.testing.assert_array_equal(st[f"dme{k}_channel"], s[f"dme{k}_channel"])
        np.testing.assert_array_equal(st[f"dme{k}_tag_cs"], s[f"dme{k}_tag_cs"])
        freq = 108.0 + 0.05 * s[f"dme{k}_freq_code"][v]
        np.testing.assert_allclose(st[f"dme{k}_freq_mhz"][v], freq, atol=1e-9)
        # receiver tag -> navigation time: the reading was taken 0.3 s before block t - k
        np.testing.assert_allclose(st[f"dme{k}_t_s"][v], exp["t_s"][v] - k - 0.3, atol=1e-9)
    for name in ("gpmax", "gpmin", "apmax", "apmin"):
        np.testing.assert_array_equal(st[f"{name}_counts"], s[name])
    np.testing.assert_array_equal(st[[f"gstat{i}" for i in range(8)]].to_numpy(), s["gstat"])
    np.testing.assert_array_equal(st.gstat_gyro, (s["block"] % 4) + 1)
    assert st.tetrad.all() and st.baro_stab[st.nav].all() and not st.baro_stab[~st.nav].any()
    assert st.event[st.event > 0].tolist() == [4, 1] and st.mark.sum() == 2
    assert (st.q_words_repaired == 0).all() and (st.q_block_gap == 0).all()
    utc = st.utc.iloc[len(st) - 1]
    assert str(utc.tz) == "UTC" and utc == pd.Timestamp("1979-03-15 12:30:00", tz="UTC") + pd.Timedelta(seconds=exp["t_s"][-1])


def test_clean_tape_fast_sums_exact_beyond_2_16(clean):
    d, exp, _ = clean
    fa = pd.read_parquet(d / "fast.parquet")
    hf = exp["has_fast"]
    counts = exp["counts"][hf].reshape(-1, 8)
    np.testing.assert_allclose(fa.t_s, exp["frame_t"][hf].ravel(), atol=1e-9)
    cols = [f"gsum{i}_counts" for i in range(1, 5)] + [f"asum{i}_counts" for i in range(1, 5)]
    got = fa[cols].to_numpy()
    assert got.dtype == np.int64
    assert (counts[-1] - counts[0]).max() > 10 * 65536                    # really beyond one wrap
    np.testing.assert_array_equal(got - got[0], counts - counts[0])
    np.testing.assert_array_equal(got[0], counts[0] % 65536)
    np.testing.assert_allclose(fa.p_deg_s, exp["values"]["p"][hf].ravel(), atol=1e-12)
    assert (fa.q_sums_repaired == 0).all() and not fa.q_wrap_ambiguous.any()


def test_parquet_units_provenance_and_header(clean):
    d, _, _ = clean
    for name in ("state.parquet", "fast.parquet"):
        table = pq.read_table(d / name)                                     # pyarrow
        assert table.schema.names[0] == "t_s"
        units = read_units(d / name)
        assert all(units[c] for c in table.schema.names)
        prov = read_provenance(d / name)
        assert prov["stage"] == "fltst" and len(prov["inputs"]["tape"]["sha256"]) == 64
        assert prov["quality"]["records_rejected"] == 0 and prov["parameters"]["run"] == 1
    u = read_units(d / "state.parquet")
    assert (u["t_s"], u["lat_deg"], u["alt_m"], u["vn_mps"], u["dme0_range_m"], u["utc"]) == ("s", "deg", "m", "m/s", "m", "UTC")
    assert read_units(d / "fast.parquet")["gsum1_counts"] == "count"
    h = json.loads((d / "header.json").read_text())
    assert h["flight"] == "SYN-7" and h["date"] == "1979-03-15" and h["aircraft"] == "UH-1H"
    assert h["schedule"][0]["variables"][:2] == ["gsum1", "gsum2"] and h["schedule"][0]["d"] == 1
    assert h["calibration"]["gbias_deg_per_hr"][1] == pytest.approx(-0.02, abs=2**-20)
    assert h["dme_channels"][0]["freq_mhz"] == pytest.approx(117.5)
    assert h["alt0_m"] == pytest.approx(150 * FT_M)

    assert calibration_from_header(h).gweight_arcsec == pytest.approx(1.57, abs=1e-7)


def test_decode_json_accounts_for_every_record(clean):
    d, exp, _ = clean
    rep = json.loads((d / "decode.json").read_text())
    recs = rep["records"]
    data = [r for r in recs if r["kind"] == "record"]
    assert sum(r.get("count", 1) for r in data) == 1 + exp["t_s"].size     # header + every block
    # clean: the header, then one range of used blocks between marks
    assert len(data) == 1 + 1 + len(rep["run"]["observer_marks"]) and all(r["count"] > 1 for r in data[1:])
    assert all(r["status"] == "used" for r in data)
    offsets = [r["offset"] for r in recs]
    assert offsets == sorted(offsets) and offsets[0] == 0
    assert rep["run"]["blocks_lost"] == 0 and rep["run"]["time"]["align_start_t_s"] == exp["align_start_t_s"]
    assert [m["event"] for m in rep["run"]["observer_marks"]] == [4, 1]


def test_fltst_txt_tables(clean):
    d, exp, _ = clean
    txt = (d / "fltst.txt").read_text()
    assert "NAVIGATION PERFORMANCE" in txt and "ATTITUDE AND RANGE DATA every 60 s" in txt
    perf = json.loads((d / "performance.json").read_text())
    st = pd.read_parquet(d / "state.parquet")
    row = st[st.event == 1].iloc[-1]                                       # last mark: Moffett A

    lm = landmark(1)
    assert perf["final_landmark"] == 1
    assert perf["vn_err_ftps"] == pytest.approx(row.vn_mps / FTPS_MPS)
    assert perf["v_err_knots"] == pytest.approx(np.hypot(row.vn_mps, row.ve_mps) / (1852 / 3600))
    # position error: latitude/longitude differences times the WGS-84 radii at the benchmark
    a, e2, phi = 6378137.0, 6.69437999014e-3, np.radians(lm.lat_deg)
    m_r = a * (1 - e2) / (1 - e2 * np.sin(phi) ** 2) ** 1.5 + lm.alt_m
    n_r = a / np.sqrt(1 - e2 * np.sin(phi) ** 2) + lm.alt_m
    dn = np.radians(row.lat_deg - lm.lat_deg) * m_r
    de = np.radians(row.lon_deg - lm.lon_deg) * n_r * np.cos(phi)
    assert perf["dn_err_nmi"] == pytest.approx(dn / NMI_M, rel=1e-9)
    assert perf["de_err_nmi"] == pytest.approx(de / NMI_M, rel=1e-9)
    assert perf["rss_err_nmi"] == pytest.approx(np.hypot(perf["dn_err_nmi"], perf["de_err_nmi"]))
    assert perf["mode"] == "Tetrad" and perf["align_duration_min"] == pytest.approx(-exp["align_start_t_s"] / 60)
    assert perf["nav_duration_s"] == exp["t_s"][-1] and perf["fast_recorded_s"] == exp["has_fast"].sum()
    line = [ln for ln in txt.splitlines() if ln.strip().startswith("Final RSS pos err")][0]
    assert float(line.split()[-1]) == pytest.approx(perf["rss_err_nmi"], abs=0.005)
    hist = txt.split("ATTITUDE AND RANGE DATA")[1].splitlines()[2:]
    times = [float(ln.split()[0]) for ln in hist if ln.strip()]
    assert times == [1.0, 60.0, 120.0, 180.0, 240.0]                          # first block at or after each multiple


def test_midnight_wrap_and_two_runs(tmp_path):
    specs = (RunSpec(nav_start_utc_s=23 * 3600 + 59 * 60, n_nav=180, marks={100.0: 2}),
             RunSpec(run=2, nav_start_utc_s=2 * 3600, n_nav=60, marks={30.0: 3}, decimation=2))
    write_run_tape(tmp_path / "t.tap", specs)
    assert fltst.main([str(tmp_path / "t.tap"), "-o", str(tmp_path), "--run", "all"]) == 0
    st = pd.read_parquet(tmp_path / "run1" / "state.parquet")
    assert np.all(np.diff(st.t_s[st.nav]) == 1.0) and st.t_s.iloc[-1] == 180.0
    assert st.utc.iloc[-1] == pd.Timestamp("1979-03-16 00:02:00", tz="UTC")
    # DME tags of readings taken before midnight, seen after: resolved across the wrap
    np.testing.assert_allclose(st.dme0_t_s[st.dme0_valid], st.t_s[st.dme0_valid] - 0.3, atol=1e-9)
    st2 = pd.read_parquet(tmp_path / "run2" / "state.parquet")
    fa2 = pd.read_parquet(tmp_path / "run2" / "fast.parquet")
    assert len(st2) == 80 and len(fa2) == 60 * 20 and np.allclose(np.diff(fa2.t_s), 0.05)
    assert json.loads((tmp_path / "run2" / "header.json").read_text())["run"] == 2


def test_not_a_tape_exit_2(tmp_path, capsys):

    junk = tmp_path / "junk.tap"
    junk.write_bytes(b"PK\x03\x04 this is a zip file, not a tape" * 10)
    with pytest.raises(TetradError, match=r"junk.tap: byte 0: not a Tetrad tape"):
        fltst.main([str(junk), "-o", str(tmp_path)])
    empty = tmp_path / "empty.tap"
    empty.write_bytes(b"")
    with pytest.raises(TetradError, match="empty.tap: byte 0: empty file"):
        fltst.main([str(empty)])
    assert cli(["fltst", str(tmp_path / "missing.tap")]) == 2
    assert "missing.tap: no such file" in capsys.readouterr().err
    assert cli(["fltst", str(tmp_path)]) == 2
    write_run_tape(tmp_path / "ok.tap")
    with pytest.raises(TetradError, match=r"ok.tap: no run 3 \(the tape holds 1 run\)"):
        fltst.main([str(tmp_path / "ok.tap"), "--run", "3"])
    assert not (tmp_path / "state.parquet").exists()


def test_interrupted_write_leaves_no_state(tmp_path, monkeypatch):
    write_run_tape(tmp_path / "t.tap")

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", boom)
    with pytest.raises(KeyboardInterrupt):
        fltst.main([str(tmp_path / "t.tap"), "-o", str(tmp_path / "out")])
    assert not (tmp_path / "out" / "state.parquet").exists()
    assert not list((tmp_path / "out").glob(".*.tmp*"))


def test_undecodable_header_still_decodes_the_data(tmp_path, capsys):
    write_run_tape(tmp_path / "t.tap")
    image = bytearray((tmp_path / "t.tap").read_bytes())
    image[4] ^= 0x01                                  # MAGIC, a bit other than 5 and 12: beyond repair
    (tmp_path / "t.tap").write_bytes(bytes(image))
    assert fltst.main([str(tmp_path / "t.tap"), "-o", str(tmp_path / "o")]) == 1
    assert "no readable header" in capsys.readouterr().err
    h = json.loads((tmp_path / "o" / "header.json").read_text())
    assert h["header"] is None and h["run"] == 1
    st = pd.read_parquet(tmp_path / "o" / "state.parquet")
    assert len(st) == 260 and st.utc.isna().all() and st.t_s.iloc[-1] == 240.0
    fa = pd.read_parquet(tmp_path / "o" / "fast.parquet")
    assert "word0_raw" in fa.columns and "gsum1_counts" not in fa.columns   # unnamed without the schedule
    (tmp_path / "file").write_text("x")
    with pytest.raises(TetradError, match="exists and is not a folder"):
        fltst.main([str(tmp_path / "t.tap"), "-o", str(tmp_path / "file")])


def test_time_code_or_mtime_error_is_outvoted_by_the_neighbours(tmp_path):


    header, slow, fast, marks, exp = make_run(RunSpec())
    i_tc, i_mt = 100, 150
    slow["tc2"] = slow["tc2"].copy()
    slow["tc2"][i_tc] = (slow["tc2"][i_tc] + 300) % 6000          # time code 3 s off (valid BCD)
    slow["mtime"] = slow["mtime"].copy()
    slow["mtime"][i_mt] += 5.0                                     # MTIME 5 s off
    write_tape(tmp_path / "t.tap", [RunData(header=header, slow=slow, fast=fast, marks=marks)])
    assert fltst.main([str(tmp_path / "t.tap"), "-o", str(tmp_path)]) == 0
    st = pd.read_parquet(tmp_path / "state.parquet")
    np.testing.assert_array_equal(st.t_s, exp["t_s"])
    assert np.flatnonzero(st.q_time_suspect).tolist() == [i_tc, i_mt]
    fa = pd.read_parquet(tmp_path / "fast.parquet")
    np.testing.assert_allclose(fa.t_s, exp["frame_t"][exp["has_fast"]].ravel(), atol=1e-9)   # frames follow their block


def test_schedule_change_decimation_and_variable_set(tmp_path):
    """Schedule 0 (4 gyro sums + P at 40 Hz) then schedule 1 (GSUM1, ASUM1 at 20 Hz) from 120 s."""


    a = RunSpec(addresses=GSUMS + (0o131,), decimation=1)
    b = RunSpec(addresses=(0o101, 0o111), decimation=2)
    ha, sa, fa_w, marks, ea = make_run(a)
    _, sb, fb_w, _, eb = make_run(b)
    late = ea["t_s"] > 120
    slow = dict(sa)
    slow["fastdesc"] = np.where(late, sb["fastdesc"], sa["fastdesc"])
    slow["schedix"] = np.where(late & ea["nav"], 1, 0)
    fast = fa_w.copy()
    fast[late] = 0
    fast[late, : fb_w.shape[1]] = fb_w[late]
    ha["nsched"] = 2
    ha["sched_start_s"] = [0, 120, 0, 0]
    ha["sched_fastdesc"] = [fastdesc_word(5, 1), fastdesc_word(2, 2), 0, 0]
    addr = np.array(ha["sched_addr"])
    addr[1, :2] = b.addresses
    ha["sched_addr"] = addr
    write_tape(tmp_path / "t.tap", [RunData(header=ha, slow=slow, fast=fast, marks=marks)])
    assert fltst.main([str(tmp_path / "t.tap"), "-o", str(tmp_path)]) == 0
    fa = pd.read_parquet(tmp_path / "fast.parquet")
    early = ea["has_fast"] & ~late
    n_early, n_late = early.sum() * 40, (eb["has_fast"] & late).sum() * 20
    assert len(fa) == n_early + n_late
    g1 = np.concatenate([ea["counts"][early][:, :, 0].ravel(), eb["counts"][late & eb["has_fast"]][:, :, 0].ravel()])
    got = fa.gsum1_counts.to_numpy()
    np.testing.assert_array_equal(got - got[0], g1 - g1[0])                  # continuous across the change
    assert fa.gsum2_counts.isna().sum() == n_late and fa.asum1_counts.isna().sum() == n_early
    a1 = eb["counts"][late & eb["has_fast"]][:, :, 4].ravel()
    got = fa.asum1_counts.dropna().to_numpy().astype(np.int64)
    np.testing.assert_array_equal(got - got[0], a1 - a1[0])
    assert fa.p_deg_s.isna().sum() == n_late
    assert np.allclose(np.diff(fa.t_s[fa.t_s > 121]), 0.05)
    h = json.loads((tmp_path / "header.json").read_text())
    assert [s["variables"] for s in h["schedule"]] == [["gsum1", "gsum2", "gsum3", "gsum4", "p"], ["gsum1", "asum1"]]
