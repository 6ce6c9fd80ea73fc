"""Layouts: every header and slow-block field round-trips over its whole range; the
words land where the tape specification puts them; misuse raises TapeFormatError."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tapeformat import HEADER, SLOW, TapeFormatError
from tapeformat.layout import (
    DME_PARTS,
    FAILSEL_BITS,
    FAST_BY_ADDRESS,
    FAST_GROUPS,
    FAST_VARS,
    HEADER_FIELDS,
    MODE_BITS,
    SEMI16_DEG,
    SEMI32_DEG,
    SLOW_FIELDS,
    bit_field,
    decode_fast,
    encode_fast,
    fast_addresses,
    fastdesc_fields,
    fastdesc_word,
    mode_nav,
    pack_bits,
    unpack_bits,
)
from tapeformat.protect import repair
from tapeformat.words import ascii_decode, ascii_encode, bcd_decode, bcd_encode

N = 3  # records per example
RANGES = {
    "u16": (0, 2**16 - 1), "bits": (0, 2**16 - 1), "wrap16": (0, 2**16 - 1),
    "s16": (-(2**15), 2**15 - 1), "semi16": (-(2**15), 2**15 - 1),
    "u32": (0, 2**32 - 1), "s32": (-(2**31), 2**31 - 1), "semi32": (-(2**31), 2**31 - 1),
    "bcd": (0, 9999), "bcd8": (0, 99999999),
}
PRINTABLE = st.characters(min_codepoint=0x20, max_codepoint=0x7E)


def _ints(lo, hi, shape):
    size = int(np.prod(shape)) if shape else 1
    return st.lists(st.one_of(st.sampled_from([lo, hi]), st.integers(lo, hi)),
                    min_size=size, max_size=size).map(lambda xs: np.array(xs, dtype=np.int64).reshape(shape))


def layout_values(fields):
    """Strategy: a dict of values for N records over each field's whole range, and the
    expected decoded values."""
    parts = {}
    for f in fields:
        if f.const is not None:
            continue
        if f.type == "ascii":
            txt = st.text(PRINTABLE, max_size=2 * f.width).map(lambda s: s.rstrip(" "))
            parts[f.name] = st.lists(txt, min_size=N, max_size=N)
        elif f.type == "dme":
            parts[f.name] = st.tuples(
                st.lists(st.booleans(), min_size=N, max_size=N),
                _ints(0, 99999, (N,)), _ints(0, 255, (N,)), _ints(0, 7, (N,)), _ints(0, 65535, (N,)))
        else:
            lo, hi = RANGES[f.type]
            parts[f.name] = _ints(lo, hi, (N,) + tuple(f.shape))
    return st.fixed_dictionaries(parts)


def _to_values(fields, raw):
    values, expect = {}, {}
    for f in fields:
        if f.const is not None:
            expect[f.name] = np.full(N, f.const) if not isinstance(f.const, str) else np.array([f.const] * N)
            continue
        r = raw[f.name]
        if f.type == "ascii":
            values[f.name] = r
            expect[f.name] = np.array(r, dtype=str)
        elif f.type == "dme":
            valid, rng_, freq, ch, tag = r
            valid = np.array(valid)
            for key, v in (("range_nmi", rng_ * 0.01), ("freq_code", freq), ("channel", ch), ("tag_cs", tag)):
                values[f"{f.name}_{key}"] = v
                expect[f"{f.name}_{key}"] = np.where(valid, v, 0)
            values[f"{f.name}_valid"] = valid
            expect[f"{f.name}_valid"] = valid
        else:
            v = r * f.scale if f.scaled else r
            values[f.name] = v
            expect[f.name] = v
    return values, expect


def _check_roundtrip(layout, raw):
    values, expect = _to_values(layout.fields, raw)
    block = layout.encode(values, N)
    assert block.shape == (N, layout.words)
    got, ok, wr, br = layout.decode(block)
    assert ok.all()
    assert set(got) == set(layout.keys())
    assert not wr.any() and not br.any()
    for k, e in expect.items():
        g = got[k]
        if g.dtype.kind == "U":
            assert list(g) == list(e), k
        else:
            np.testing.assert_array_equal(g, e, err_msg=k)
    # and encoding the decoded values gives the same words back
    again = {k: v for k, v in got.items() if k not in ("sync", "magic", "version")}
    np.testing.assert_array_equal(layout.encode(again, N), block)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout_values(SLOW_FIELDS))
def test_slow_fields_round_trip_whole_range(raw):
    _check_roundtrip(SLOW, raw)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout_values(HEADER_FIELDS))
def test_header_fields_round_trip_whole_range(raw):
    _check_roundtrip(HEADER, raw)


@settings(max_examples=60, deadline=None)
@given(st.integers(-(2**15), 2**15 - 1), st.sampled_from([v.address for v in FAST_VARS]))
def test_fast_variables_round_trip(raw, address):
    var = next(v for v in FAST_VARS if v.address == address)
    value = raw % 65536 if var.type == "wrap16" else raw * var.scale
    w = encode_fast(address, np.array([value]))
    assert decode_fast(address, w)[0] == value


def test_words_where_the_icd_puts_them():
    """Hand-checked words (tape specification sections 4 and 5), independent of the tables."""
    v = {"block": 0x1234, "lat": 90.0, "lon": -180.0, "vn": -0.125, "roll": -180.0, "mtime": 1.5,
         "tc1": 2359, "tc2": 5999, "dcm": [2**-30, 0, 0, 0, 0, -1.0],
         "dme1_valid": True, "dme1_range_nmi": 123.45, "dme1_freq_code": 0xAB, "dme1_channel": 5,
         "dme1_tag_cs": 0xBEEF, "fastdesc": fastdesc_word(8, 5), "gstat": [0] * 7 + [0xFFFF]}
    d, _, _ = repair(SLOW.encode(v))
    d = d[0]
    assert d[0] == 0x5555 and d[1] == 0x1234
    assert (d[3], d[4]) == (0x2359, 0x5999)
    assert (d[5], d[6]) == (0, 96)                       # 1.5 s at LSB 2^-6 s
    assert (d[7], d[8]) == (0x4000, 0)                   # +90 deg = 2^30 semicircle32
    assert (d[9], d[10]) == (0x8000, 0)                  # -180 deg
    assert d[12] == 0xFFFF                               # -1 at 2^-3 ft/s
    assert d[15] == 0x8000                               # -180 deg semicircle16
    assert (d[20], d[21]) == (0, 1) and (d[30], d[31]) == (0xC000, 0)
    assert (d[35], d[36], d[37]) == (0x2345, 0x1000 | 0xAB << 4 | 5 << 1 | 1, 0xBEEF)
    assert d[45] == 0x0805 and d[55] == 0xFFFF
    h, _, _ = repair(HEADER.encode({"flight": "AB", "date": 19790315, "run": 2, "alt0": -1}))
    h = h[0]
    assert list(h[:4]) == [0x5445, 0x5452, 0x4144, 1]     # "TETRAD", version 1
    assert h[4] == 0x4142 and h[5] == 0x2020             # "AB" then spaces
    assert (h[12], h[13], h[18], h[24]) == (0x1979, 0x0315, 2, 0xFFFF)


def test_semicircles_wrap_and_scales():
    assert SEMI16_DEG == 180 / 2**15 and SEMI32_DEG == 180 / 2**31
    got, *_ = SLOW.decode(SLOW.encode({"heading": [180.0, 359.0, -181.0], "lat": [180.0, 0, 0]}, 3))
    np.testing.assert_allclose(got["heading"], [-180.0, -1.0, 179.0], atol=SEMI16_DEG)
    assert got["lat"][0] == -180.0


@pytest.mark.parametrize("values, message", [
    ({"vn": 4096.0}, "vn: value 4096 ft/s outside the s16 range"),
    ({"alt": 40000}, "alt: value 40000 ft outside the s16 range"),
    ({"block": 1.5}, "block: integer field given a fraction"),
    ({"tc1": 10000}, "tc1: 10000 does not fit 4 BCD digits"),
    ({"vn": float("nan")}, "vn: non-finite value"),
    ({"velocity": 1.0}, "slow: unknown field(s) velocity"),
    ({"dme0_valid": True, "dme0_channel": 8}, "dme0_channel: value outside 0..7"),
    ({"dcm": [1, 2, 3]}, "dcm: shape (3,) does not fit"),
])
def test_encoding_misuse_raises(values, message):
    with pytest.raises(TapeFormatError, match=message.replace("(", r"\(").replace(")", r"\)")):
        SLOW.encode(values)


def test_header_text_misuse():
    with pytest.raises(TapeFormatError, match="longer than 8 characters"):
        HEADER.encode({"aircraft": "UH-1H-LONGER"})
    with pytest.raises(TapeFormatError, match="not printable ASCII"):
        HEADER.encode({"flight": "Flug\u00fc"})
    with pytest.raises(TapeFormatError, match="decimation 3"):
        fastdesc_word(4, 3)


def test_word_helpers():
    v, ok = bcd_decode(np.array([0x1979, 0x12AF]))
    assert list(v) == [1979, 1200 + 10 * 10 + 15] and list(ok) == [True, False]
    assert int(bcd_encode(np.array(4711))) == 0x4711
    assert ascii_decode(ascii_encode(["AB C", ""], 3)).tolist() == ["AB C", ""]


def test_dme_parts_cover_three_words_once():
    bits = np.zeros((3, 16), int)
    for p in DME_PARTS:
        for w, lsb, nb in p.slices:
            bits[w, lsb:lsb + nb] += 1
    assert (bits == 1).all()


def test_bit_field_helpers_on_hand_packed_words():
    """mode_nav, fastdesc_fields, bit_field and unpack_bits read the fields of words
    packed by hand from the tape specification's bit positions."""
    # MODE: navigate, tetrad, gyro failure detected, gyro 3 and accelerometer 2
    # excluded, simulated gyro failure, baro on, DME on
    mode = 1 | 1 << 1 | 1 << 2 | 3 << 4 | 2 << 7 | 1 << 10 | 1 << 12 | 1 << 13
    words = np.array([mode, mode & ~1, 0, 1], np.int64)
    assert mode_nav(words).tolist() == [True, False, False, True]
    assert mode_nav(words).dtype == bool
    assert bit_field(MODE_BITS, "excluded_gyro", words).tolist() == [3, 3, 0, 0]
    assert bit_field(MODE_BITS, "excluded_accel", mode) == 2
    f = unpack_bits(MODE_BITS, mode)
    assert {k: int(v) for k, v in f.items()} == {
        "nav": 1, "tetrad": 1, "gyro_fail_detected": 1, "accel_fail_detected": 0,
        "excluded_gyro": 3, "excluded_accel": 2, "sim_gyro_fail": 1, "sim_accel_fail": 0,
        "baro_stab": 1, "dme_on": 1}
    assert int(pack_bits(MODE_BITS, **{k: int(v) for k, v in f.items()})) == mode
    # FASTDESC: N in bits 15-8, D in bits 7-0
    fd = np.array([(8 << 8) | 1, (16 << 8) | 40, 0x0028, (3 << 8) | 5])
    n, d = fastdesc_fields(fd)
    assert n.tolist() == [8, 16, 0, 3] and d.tolist() == [1, 40, 40, 5]
    assert fastdesc_fields(fastdesc_word(12, 8)) == (12, 8) and fastdesc_word(12, 8) == 0x0C08
    # FAILSEL: accelerometer 3, hard-over
    sel = (3 << 3) | (4 << 8)
    assert bit_field(FAILSEL_BITS, "accel", sel) == 3 and bit_field(FAILSEL_BITS, "gyro", sel) == 0
    assert bit_field(FAILSEL_BITS, "type", sel) == 4
    with pytest.raises(TapeFormatError, match="unknown bit field 'navv'"):
        bit_field(MODE_BITS, "navv", mode)


def test_fast_address_groups_follow_the_table():
    assert fast_addresses("gsum") == (0o101, 0o102, 0o103, 0o104)
    assert fast_addresses("asum") == (0o111, 0o112, 0o113, 0o114)
    assert fast_addresses("rate") == (0o131, 0o132, 0o133)
    assert fast_addresses("force") == (0o134, 0o135, 0o136)
    assert fast_addresses("attitude") == (0o141, 0o142, 0o143)
    assert fast_addresses("velocity") == (0o144, 0o145, 0o146)
    assert fast_addresses("gpar") == (0o121,) and fast_addresses("apar") == (0o122,)
    assert sorted(a for g in FAST_GROUPS for a in fast_addresses(g)) == sorted(
        v.address for v in FAST_VARS)
    assert [FAST_BY_ADDRESS[a].name for a in fast_addresses("velocity")] == ["vnf", "vef", "vupf"]
    with pytest.raises(TapeFormatError, match="unknown fast-variable group 'speed'"):
        fast_addresses("speed")
