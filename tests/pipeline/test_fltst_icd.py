"""fltst on a tape written by a separate, minimal encoder written from docs/format.md alone.

Nothing here comes from tapeformat: the tape specification, not the library, is the reference.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pandas as pd
import pytest

from pipeline.commands import fltst

# ------------------------------------------------------------- a minimal tape specification encoder
P = [0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11, 13, 14, 15]       # docs/format.md section 3


def s32(v):
    v = int(v) & 0xFFFFFFFF
    return [v >> 16, v & 0xFFFF]


def semi16(deg):
    return int(round(deg * 2**15 / 180.0)) & 0xFFFF


def semi32(deg):
    return s32(round(deg * 2**31 / 180.0))


def sword(v):
    return int(v) & 0xFFFF


def bcd(n, digits=4):
    out = 0
    for i in range(digits):
        out |= ((n // 10**i) % 10) << (4 * i)
    return out


def ascii_words(text, nwords):
    b = text.ljust(2 * nwords).encode("ascii")
    return [(b[2 * i] << 8) | b[2 * i + 1] for i in range(nwords)]


def protect(data):
    """7k data words -> 8k words with k repair words (docs/format.md section 3)."""
    assert len(data) % 7 == 0
    rep = []
    for r in range(len(data) // 7):
        w = 0
        for j in range(7):
            d = data[7 * r + j]
            w |= ((d >> 5) & 1) << P[2 * j]
            w |= ((d >> 12) & 1) << P[2 * j + 1]
        rep.append(w)
    return list(data) + rep


def to_bytes(words):
    return b"".join(struct.pack(">H", (~w) & 0xFFFF) for w in words)      # complemented, big-endian


def simh_record(payload, bad=False):
    n = len(payload)
    lw = struct.pack("<I", n | (0x80000000 if bad else 0))
    return lw + payload + (b"\x00" if n % 2 else b"") + lw


TM = struct.pack("<I", 0)
EOM = struct.pack("<I", 0xFFFFFFFF)
GAP = struct.pack("<I", 0xFFFFFFFE)


def header_words(sched):
    d = [0] * 224
    d[0:3] = ascii_words("TETRAD", 3)
    d[3] = 1
    d[4:12] = ascii_words("SPEC-REF-01", 8)
    d[12], d[13] = bcd(1980), bcd(612)
    d[14:18] = ascii_words("UH-1H", 4)
    d[18] = 1
    d[19] = 0b0000000000000000                  # triad at power-up
    d[20:22], d[22:24] = semi32(37.4158), semi32(-122.0547)
    d[24] = sword(13)
    d[25:31] = [190, 192, 0, 0, 0, 0]           # 117.50, 117.60 MHz
    d[31] = 1
    d[32] = 0                                   # schedule 0 from t = 0
    n, dec, addrs = sched
    d[33] = (n << 8) | dec
    for j, a in enumerate(addrs):
        d[34 + j] = a
    for i in range(4):
        d[112 + 2 * i:114 + 2 * i] = s32(round([0.0125, -0.5, 0.25, 0.0][i] * 2**20))
    d[192:194] = s32(round(1.57 * 2**24))
    d[194:196] = s32(round(0.01 * 2**30))
    for g in range(4):
        axis = [1.0, 0, 0] if g == 0 else [0, 1.0, 0] if g == 1 else [0, 0, 1.0] if g == 2 else [3**-0.5] * 3
        for c in range(3):
            d[144 + 6 * g + 2 * c:146 + 6 * g + 2 * c] = s32(round(axis[c] * 2**30))
    d[196] = (1 << 8) | 2                       # bias step on gyro 2
    d[197:199] = s32(round(0.75 * 2**10))       # 0.75 deg/hr
    d[199:201] = s32(300 * 64)                  # onset 300 s
    return protect(d)


def dme_words(range_nmi, code, channel, tag_cs):
    hundredths = int(round(range_nmi * 100))
    a = bcd(hundredths % 10000)
    b = (bcd(hundredths // 10000, 1) << 12) | (code << 4) | (channel << 1) | 1
    return [a, b, (tag_cs % 8_640_000) % 65536]                 # UTC s of day x 100, mod 65536


def slow_words(blk, nav, utc_cs, mtime_s, vals, fastdesc=0, event=0):
    d = [0] * 56
    d[0] = 0x5555
    d[1] = blk % 65536
    d[2] = (1 if nav else 0) | (1 << 13)
    s = (utc_cs // 100) % 86400
    d[3] = bcd((s // 3600) * 100 + (s // 60) % 60)
    d[4] = bcd((s % 60) * 100 + utc_cs % 100)
    d[5:7] = s32(int(round(mtime_s * 64)))
    d[7:9], d[9:11] = semi32(vals["lat"]), semi32(vals["lon"])
    d[11] = sword(vals["alt_ft"])
    d[12], d[13], d[14] = (sword(round(vals[k] * 8)) for k in ("vn", "ve", "vu"))
    d[15], d[16], d[17], d[18] = (semi16(vals[k]) for k in ("roll", "pitch", "heading", "wander"))
    d[19] = sword(vals["baro_ft"])
    for i, c in enumerate(vals["dcm"]):
        d[20 + 2 * i:22 + 2 * i] = s32(round(c * 2**30))
    d[32:35] = dme_words(*vals["dme0"]) if vals.get("dme0") else [0, 0, 0]
    d[41], d[42] = sword(round(2.5 * 16)), sword(round(-1.25 * 16))
    d[45] = fastdesc
    d[47] = event
    d[48:56] = [blk * 8 + i for i in range(8)]
    return protect(d)


# ------------------------------------------------------------------------- the tape
NAV0_CS = (23 * 3600 + 59 * 60 + 50) * 100          # navigation starts at 23:59:50.00 UTC
SCHED = (3, 4, [0o101, 0o113, 0o131])              # N = 3, D = 4: 10 frames a second


def vals_at(t):
    return {
        "lat": 37.4158 + 1e-4 * t, "lon": -122.0547 - 2e-4 * t, "alt_ft": 13 + 5 * t, "baro_ft": 20 + 5 * t,
        "vn": -12.375 + 0.5 * t, "ve": 250.0, "vu": -0.125,
        "roll": -35.0 + t, "pitch": 2.5, "heading": 179.5 + 0.25 * t, "wander": -90.0,
        "dcm": [0.5, -0.25, -0.75, 0.125, 0.875, -0.0625],
        "dme0": (123.45 + 0.01 * t, 190, 1, NAV0_CS + int(t * 100) - 40) if t > 0 else None,
    }


def gsum(t):
    return np.floor(t * 40000.0 + 1e4 * np.sin(t)).astype(np.int64) + 65000      # wraps every ~1.6 s


def asum(t):
    return np.floor(t * 3217.4).astype(np.int64)


def build_tape(path, flip_word=None):
    out = [simh_record(to_bytes(header_words(SCHED))), TM]
    n_align, n_nav = 5, 12
    for i in range(n_align):
        t = -2.0 * (n_align - i)
        utc = NAV0_CS + int(round(t * 100))
        out.append(simh_record(to_bytes(slow_words(65533 + i, False, utc, 2.0 * (i + 1), vals_at(t)))))
    out.append(GAP)                                               # an erase gap: skipped
    out.append(simh_record(b"\x01\x02\x03"))                       # a 3-byte noise record (odd: padded)
    n, dec, addrs = SCHED
    f = 40 // dec
    for i in range(n_nav):
        t = 1.0 + i
        utc = NAV0_CS + int(round(t * 100))
        words = slow_words(65533 + n_align + i, True, utc, t, vals_at(t), (n << 8) | dec, event=3 if i == 8 else 0)
        if flip_word is not None and i == 2:
            words[flip_word] ^= 1 << 12                            # repaired from the repair words
        tf = t - (f - 1 - np.arange(f)) * dec * 0.025
        frames = np.column_stack([gsum(tf) % 65536, asum(tf) % 65536, np.round(10 * np.cos(tf) * 64).astype(int) & 0xFFFF])
        if i == 8:
            out.append(TM)                                         # observer mark
        out.append(simh_record(to_bytes(words + frames.ravel().tolist()), bad=(i == 5)))
    out += [TM, TM, EOM]
    path.write_bytes(b"".join(out))
    return n_align, n_nav


@pytest.fixture(scope="module")
def decoded(tmp_path_factory):
    d = tmp_path_factory.mktemp("icd")
    n_align, n_nav = build_tape(d / "ref.tap", flip_word=11)
    rc = fltst.main([str(d / "ref.tap"), "-o", str(d)])
    return d, rc, n_align, n_nav


def test_icd_tape_slow_values(decoded):
    d, rc, n_align, n_nav = decoded
    assert rc == 0                                                  # noise and a flagged-but-clean record lose nothing
    st = pd.read_parquet(d / "state.parquet")
    assert len(st) == n_align + n_nav
    nav = st[st.nav]
    t = nav.t_s.to_numpy()
    np.testing.assert_array_equal(t, 1.0 + np.arange(n_nav))
    np.testing.assert_array_equal(st.t_s[~st.nav], -2.0 * (n_align - np.arange(n_align)))
    np.testing.assert_array_equal(st.block, 65533 + np.arange(len(st)))
    exp = [vals_at(x) for x in t]
    lsb32 = 180 / 2**31
    np.testing.assert_allclose(nav.lat_deg, [v["lat"] for v in exp], atol=lsb32 / 2 + 1e-12)
    np.testing.assert_allclose(nav.lon_deg, [v["lon"] for v in exp], atol=lsb32 / 2 + 1e-12)
    np.testing.assert_allclose(nav.alt_m, [v["alt_ft"] * 0.3048 for v in exp], atol=1e-9)   # block 2 repaired
    np.testing.assert_allclose(nav.vn_mps, [v["vn"] * 0.3048 for v in exp], atol=1e-12)
    np.testing.assert_allclose(nav.ve_mps, 250 * 0.3048)
    np.testing.assert_allclose(nav.vu_mps, -0.125 * 0.3048)
    np.testing.assert_allclose(nav.roll_deg, [v["roll"] for v in exp], atol=180 / 2**16)
    np.testing.assert_allclose(nav.heading_deg, [((v["heading"] + 180) % 360) - 180 for v in exp], atol=180 / 2**16)
    np.testing.assert_allclose(nav.wander_deg, -90.0)
    np.testing.assert_allclose(nav[["c11", "c12", "c13", "c21", "c22", "c23"]].iloc[0], [0.5, -0.25, -0.75, 0.125, 0.875, -0.0625])
    np.testing.assert_allclose(nav.c33.iloc[0], 0.5 * 0.875 + 0.25 * 0.125)
    assert st.q_words_repaired.tolist().count(1) == 1 and st.q_words_repaired.sum() == 1
    assert st.q_bad_record.sum() == 1 and st.q_bad_record[st.nav].iloc[5]
    np.testing.assert_allclose(nav.gpmax_counts, 2.5)
    np.testing.assert_allclose(nav.gpmin_counts, -1.25)
    assert (nav.dme_on).all() and not nav.tetrad.any()
    assert nav.event.tolist().count(3) == 1 and nav.mark.iloc[8]
    np.testing.assert_array_equal(st.gstat0, (65533 + np.arange(len(st))) % 65536 * 8 % 65536)


def test_icd_tape_time_and_dme(decoded):
    d, _, n_align, n_nav = decoded
    st = pd.read_parquet(d / "state.parquet")
    nav = st[st.nav]
    # 23:59:50 + t: across midnight into the next day
    assert st.utc.iloc[n_align] == pd.Timestamp("1980-06-12 23:59:51", tz="UTC")
    assert st.utc.iloc[-1] == pd.Timestamp("1980-06-13 00:00:02", tz="UTC")
    v = nav.dme0_valid.to_numpy()
    assert v.all()
    np.testing.assert_allclose(nav.dme0_range_m, (123.45 + 0.01 * nav.t_s) * 1852.0, atol=1e-6)
    np.testing.assert_allclose(nav.dme0_freq_mhz, 117.5)
    np.testing.assert_array_equal(nav.dme0_channel, 1)
    # tagged 0.40 s before each block, across midnight too
    np.testing.assert_allclose(nav.dme0_t_s, nav.t_s - 0.40, atol=1e-9)


def test_icd_tape_header_and_fast(decoded):
    d, _, _, n_nav = decoded
    h = json.loads((d / "header.json").read_text())
    assert (h["flight"], h["date"], h["aircraft"], h["run"]) == ("SPEC-REF-01", "1980-06-12", "UH-1H", 1)
    assert h["mode0_text"] == "triad"
    assert h["lat0_deg"] == pytest.approx(37.4158, abs=180 / 2**32) and h["alt0_m"] == pytest.approx(13 * 0.3048)
    assert [c["freq_mhz"] for c in h["dme_channels"][:2]] == [117.5, 117.6]
    assert h["schedule"] == [{"index": 0, "start_s": 0, "fastdesc": (3 << 8) | 4, "n": 3, "d": 4,
                              "addresses_octal": ["101", "113", "131"], "variables": ["gsum1", "asum3", "p"]}]
    assert h["calibration"]["gbias_deg_per_hr"] == pytest.approx([0.0125, -0.5, 0.25, 0.0], abs=2**-21)
    assert h["calibration"]["gweight_arcsec"] == pytest.approx(1.57, abs=2**-24)
    assert h["failure"] == {"type": "bias", "sensor": "gyro", "index": 2, "magnitude": 0.75, "unit": "deg/hr",
                            "onset_s": 300.0, "failsel": (1 << 8) | 2}
    fa = pd.read_parquet(d / "fast.parquet")
    assert list(fa.columns[:2]) == ["t_s", "block"]
    assert len(fa) == n_nav * 10
    tf = (1.0 + np.arange(n_nav))[:, None] - (9 - np.arange(10))[None, :] * 0.1
    np.testing.assert_allclose(fa.t_s, tf.ravel(), atol=1e-9)
    g = gsum(tf.ravel())
    a = asum(tf.ravel())
    np.testing.assert_array_equal(fa.gsum1_counts - fa.gsum1_counts[0], g - g[0])      # 40000 counts/s, D = 4
    np.testing.assert_array_equal(fa.asum3_counts - fa.asum3_counts[0], a - a[0])
    np.testing.assert_allclose(fa.p_deg_s, np.round(10 * np.cos(tf.ravel()) * 64) / 64)
    rep = json.loads((d / "decode.json").read_text())
    kinds = [(r["kind"], r["status"], r["reason"]) for r in rep["records"]]
    assert ("record", "rejected", "noise record") in kinds
    assert sum(k[0] == "gap" for k in kinds) == 1
    assert [(r["offset"], r.get("count", 1)) for r in rep["run"]["noise_records"]] == [
        (r["offset"], r.get("count", 1)) for r in rep["records"] if r["reason"] == "noise record"]
