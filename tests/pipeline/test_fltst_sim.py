"""fltst on tapes of `tetrad simulate`: recorder values, sensor counts, faults, final errors vs truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import navsim.simulate as simulate_mod  # noqa: E402
from pipeline.commands import fltst
from reference.catalog import landmark
from tapeformat.layout import SEMI16_DEG, SEMI32_DEG
from tests.support.synthflight import SHORT_PLAN  # noqa: E402
from tetradcore.units import FT_M, FTPS_MPS, NMI_M

SUMS = [f"gsum{i}_counts" for i in range(1, 5)] + [f"asum{i}_counts" for i in range(1, 5)]


def _fly(folder: Path, plan, faults="none", keep=False):
    res = simulate_mod.simulate(plan, folder, seed=4, faults=faults, keep=keep)
    rc = fltst.main([str(folder / "tape.tap"), "-o", str(folder)])
    return res, rc


@pytest.fixture(scope="module")
def short_flights(tmp_path_factory):
    base = tmp_path_factory.mktemp("short")
    plan = base / "plan.toml"
    plan.write_text(SHORT_PLAN)
    out = {}
    for faults in ("none", "typical", "harsh"):
        res, rc = _fly(base / faults, plan, faults, keep=faults == "none")
        out[faults] = (res, rc, pd.read_parquet(base / faults / "state.parquet"),
                       pd.read_parquet(base / faults / "fast.parquet"),
                       json.loads((base / faults / "decode.json").read_text()))
    return out


def test_fault_free_state_equals_recorder_values(short_flights):
    res, rc, st, fa, rep = short_flights["none"]
    assert rc == 0 and rep["run"]["records_rejected"] == 0
    rec = res.internals[0]["recording"]
    s = rec.slow
    assert len(st) == rec.n_records
    np.testing.assert_allclose(st.t_s, rec.t_block_s, atol=0.0101)          # time-code resolution
    np.testing.assert_allclose(st.mtime_s, s["mtime"], atol=2**-7)
    tol = {"lat": SEMI32_DEG / 2, "lon": SEMI32_DEG / 2, "roll": SEMI16_DEG / 2, "pitch": SEMI16_DEG / 2,
           "heading": SEMI16_DEG / 2, "wander": SEMI16_DEG / 2}
    for key, col in (("lat", "lat_deg"), ("lon", "lon_deg"), ("roll", "roll_deg"), ("pitch", "pitch_deg"), ("wander", "wander_deg")):
        np.testing.assert_allclose(st[col], s[key], atol=tol[key] * 1.0001, rtol=0, err_msg=col)
    dh = (st.heading_deg - s["heading"] + 180) % 360 - 180
    assert np.abs(dh).max() <= SEMI16_DEG / 2 * 1.0001
    np.testing.assert_allclose(st.alt_m, np.asarray(s["alt"]) * FT_M, atol=1e-9)
    np.testing.assert_allclose(st.baro_alt_m, np.asarray(s["baro"]) * FT_M, atol=1e-9)
    for key, col in (("vn", "vn_mps"), ("ve", "ve_mps"), ("vup", "vu_mps")):
        np.testing.assert_allclose(st[col] / FTPS_MPS, s[key], atol=2**-4 * 1.0001, err_msg=col)
    dcm = np.asarray(s["dcm"])
    np.testing.assert_allclose(st[["c11", "c12", "c13", "c21", "c22", "c23"]].to_numpy(), dcm, atol=2**-31 * 1.0001)
    for k in range(3):
        v = np.asarray(s[f"dme{k}_valid"], bool)
        np.testing.assert_array_equal(st[f"dme{k}_valid"], v)
        np.testing.assert_allclose(st[f"dme{k}_range_m"][v] / NMI_M, np.asarray(s[f"dme{k}_range_nmi"])[v], atol=0.005 + 1e-9)
        np.testing.assert_array_equal(st[f"dme{k}_tag_cs"][v], np.asarray(s[f"dme{k}_tag_cs"])[v])
    np.testing.assert_array_equal(st["mode"], s["mode"])
    np.testing.assert_array_equal(st.event, s["event"])
    np.testing.assert_array_equal(st[[f"gstat{i}" for i in range(8)]].to_numpy(), s["gstat"])
    # DME receiver tags resolved to navigation time equal the receiver's measurement times
    dme = res.internals[0]["dme"]
    seen = st.dme0_t_s[st.dme0_valid].to_numpy()
    nearest = np.abs(seen[:, None] - np.asarray(dme.t_s)[None, :]).min(axis=1)
    assert nearest.max() <= 0.0101


def test_fault_free_fast_sums_equal_sensor_counts(short_flights):
    res, _, st, fa, _ = short_flights["none"]
    rec = res.internals[0]["recording"]
    counts = np.asarray(res.internals[0]["sensors"].counts)
    sidx = np.asarray(res.internals[0]["cpu1"].sample_index)
    fd = np.asarray(rec.slow["fastdesc"])
    nav = (np.asarray(rec.slow["mode"]) & 1).astype(bool)
    with_fast = np.flatnonzero(nav & ((fd >> 8) > 0))
    d = fd[with_fast] & 0xFF
    assert np.all(d == d[0])
    f = 40 // int(d[0])
    frames = rec.frame[with_fast][:, None] - (f - 1 - np.arange(f))[None, :] * int(d[0])
    expect = counts[sidx[frames.ravel()]]                                   # (frames, 8)
    got = fa[SUMS].to_numpy()
    assert got.shape == expect.shape
    assert (expect.max(axis=0) - expect.min(axis=0)).max() > 20 * 65536      # far beyond 2^16
    np.testing.assert_array_equal(got - got[0], expect - expect[0])
    np.testing.assert_array_equal(got[0], expect[0] % 65536)
    tf = rec.t_block_s[with_fast][:, None] - (f - 1 - np.arange(f))[None, :] * d[0] * 0.025
    np.testing.assert_allclose(fa.t_s, tf.ravel(), atol=0.02)                # nominal frame times (MTIME)


@pytest.mark.parametrize("faults", ["typical", "harsh"])
def test_faulty_tapes_decode_like_the_clean_one(short_flights, faults):
    _, _, cst, cfa, _ = short_flights["none"]
    res, rc, st, fa, rep = short_flights[faults]
    log = res.fault_log
    first = int(cst.block.iloc[0])
    rec_of_row = st.block.to_numpy() - first
    damaged = {r for run, r in log.damaged() if run == 0}
    ok = ~np.isin(rec_of_row, list(damaged))
    c = cst.set_index("block").loc[st.block[ok]]
    for col in ("t_s", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "heading_deg", "c12", "dme0_range_m",
                "dme1_t_s", "gpmax_counts", "event", "mode", "gstat3"):
        assert np.array_equal(st.loc[ok, col].to_numpy(), c[col].to_numpy(), equal_nan=True), col
    assert ok.mean() > 0.98
    # bit-5/12 flips in slow blocks: all repaired (every undamaged block equals the clean one, above)
    assert st.q_words_repaired.sum() > 0
    # raw sums: repaired spikes, bridged gaps; the final unwrapped sums equal the clean tape's
    merged = fa.merge(cfa, on=["block", "frame"], suffixes=("", "_clean"))
    for col in SUMS:
        diff = merged[col].to_numpy() - merged[col + "_clean"].to_numpy()
        base = diff[0]
        assert base % 65536 == 0
        assert np.mean(diff == base) > 0.998, col
        assert diff[-1] == base, col
    assert rep["run"]["fast"]["spikes_repaired"] > 0 and rep["run"]["blocks_lost"] > 0
    # decode.json accounts for every record of the image
    items = [r for r in rep["records"] if r["kind"] in ("record", "error")]
    assert sum(r.get("count", 1) for r in items if r["status"] in ("used", "repaired")) == 1 + len(st)
    assert all(r["reason"] for r in items if r["status"] == "rejected")
    # noise records: the injected ones, plus drive-flagged records cut to noise size (1-17 bytes)
    cut_to_noise = sum(1 for f in log.faults if f.kind == "bad_short" and int(f.detail.split()[0]) <= 17)
    assert sum(r.get("count", 1) for r in rep["run"]["noise_records"]) == log.counts().get("noise", 0) + cut_to_noise
    assert rc == 1                                                          # records were lost: exit 1


def test_default_flight_final_errors_against_truth(tmp_path):
    """fltst.txt's final errors = recorded words minus benchmark, = recorded minus truth at the mark."""
    res, rc = _fly(tmp_path, "triangle", keep=True)
    assert rc == 0
    perf = json.loads((tmp_path / "performance.json").read_text())
    rec = res.internals[0]["recording"]
    traj = res.internals[0]["traj"]
    marks = [(t, n) for t, n in traj.marks if landmark(n).surveyed]
    t_mark, n_mark = marks[-1]
    assert perf["final_landmark"] == n_mark
    i = int(np.argmin(np.abs(rec.t_block_s - t_mark)))
    assert rec.slow["event"][i] == n_mark and perf["final_t_s"] == pytest.approx(rec.t_block_s[i], abs=0.011)
    # the recorded words at that block, quantised as on tape
    lat = np.round(rec.slow["lat"][i] / SEMI32_DEG) * SEMI32_DEG
    lon = np.round(rec.slow["lon"][i] / SEMI32_DEG) * SEMI32_DEG
    vn = np.round(rec.slow["vn"][i] * 8) / 8
    ve = np.round(rec.slow["ve"][i] * 8) / 8
    lm = landmark(n_mark)
    a, e2, phi = 6378137.0, 6.69437999014e-3, np.radians(lm.lat_deg)
    m_r = a * (1 - e2) / (1 - e2 * np.sin(phi) ** 2) ** 1.5 + lm.alt_m
    n_r = a / np.sqrt(1 - e2 * np.sin(phi) ** 2) + lm.alt_m
    dn = np.radians(lat - lm.lat_deg) * m_r
    de = np.radians(lon - lm.lon_deg) * n_r * np.cos(phi)
    assert perf["vn_err_ftps"] == vn and perf["ve_err_ftps"] == ve
    assert perf["dn_err_nmi"] == pytest.approx(dn / NMI_M, abs=1e-9)
    assert perf["de_err_nmi"] == pytest.approx(de / NMI_M, abs=1e-9)
    assert perf["v_err_knots"] == pytest.approx(np.hypot(vn, ve) * FTPS_MPS / (NMI_M / 3600), rel=1e-12)
    # against the truth: the aircraft hovers over the benchmark at the mark
    truth = pd.read_parquet(tmp_path / "truth.parquet")
    tr = truth.iloc[int(np.argmin(np.abs(truth.t_s - rec.t_block_s[i])))]
    assert np.hypot(tr.vn_mps, tr.ve_mps) < 0.1
    dn_truth = np.radians(lat - tr.lat_deg) * m_r
    de_truth = np.radians(lon - tr.lon_deg) * n_r * np.cos(phi)
    assert abs(dn - dn_truth) < 30.0 and abs(de - de_truth) < 30.0            # the hover is within 30 m of the mark
    assert perf["vn_err_ftps"] * FTPS_MPS == pytest.approx(vn * FTPS_MPS - tr.vn_mps + tr.vn_mps)
    assert abs(perf["v_err_knots"] - np.hypot(vn * FTPS_MPS - tr.vn_mps, ve * FTPS_MPS - tr.ve_mps) / (NMI_M / 3600)) < 0.2
    txt = (tmp_path / "fltst.txt").read_text()
    line = [ln for ln in txt.splitlines() if ln.strip().startswith("Final RSS pos err")][0]
    assert float(line.split()[-1]) == pytest.approx(np.hypot(dn, de) / NMI_M, abs=0.005)
