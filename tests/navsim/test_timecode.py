"""Time-code generator: BCD HHMM / SSCC words from navigation time, midnight wrap."""

import datetime as dt

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from navsim import timecode as tc
from tapeformat.layout import SLOW
from tapeformat.words import bcd_decode, bcd_encode


def test_known_words():
    # navigation starts at 17:42:05.00 UTC; 1234.56 s later it is 18:02:39.56
    nav0 = tc.parse_utc("17:42:05")
    tc1, tc2 = tc.time_code_words(np.array([0.0, 1234.56]), nav0)
    assert [hex(w) for w in tc1] == ["0x1742", "0x1802"]
    assert [hex(w) for w in tc2] == ["0x500", "0x3956"]


def test_alignment_negative_time():
    # start of alignment at 08:00:00, 300 s of alignment: navigation starts at 08:05:00
    nav0 = tc.utc_nav0_s("08:00:00", -300.0)
    assert nav0 == 8 * 3600 + 300
    tc1, tc2 = tc.time_code_words(np.array([-300.0, -0.01]), nav0)
    assert list(tc1) == [0x0800, 0x0804] and list(tc2) == [0x0000, 0x5999]


def test_midnight_wrap():
    nav0 = tc.parse_utc("23:59:58")
    t = np.array([1.99, 2.0, 2.01, 3601.5])  # 00:59:59.50
    tc1, tc2 = tc.time_code_words(t, nav0)
    assert list(tc1) == [0x2359, 0x0000, 0x0000, 0x0059]
    assert list(tc2) == [0x5999, 0x0000, 0x0001, 0x5950]
    # the receiver tag wraps with the day too
    assert list(tc.receiver_tag_cs(t, nav0)) == [(8639999) % 65536, 0, 1, 359950 % 65536]


def test_truncation_not_fooled_by_roundoff():
    # 0.07 s is not exact in binary; the code must still show .07 and not .06
    nav0 = tc.parse_utc("12:00:00")
    t = np.arange(0, 1, 0.01)
    _, tc2 = tc.time_code_words(t, nav0)
    assert list(tc.decode_time_code(np.full(100, 0x1200), tc2) - 12 * 3600) == pytest.approx(list(t), abs=1e-9)


@given(st.integers(0, tc.CS_PER_DAY - 1), st.floats(-86400.0, 86400.0, allow_nan=False))
def test_round_trip(cs, t):
    nav0 = cs / 100.0
    tc1, tc2 = tc.time_code_words(np.array([t]), nav0)
    # every nibble is a decimal digit, hours < 24, minutes and seconds < 60
    for w in (int(tc1[0]), int(tc2[0])):
        assert all(((w >> s) & 15) <= 9 for s in (0, 4, 8, 12))
    assert int(tc1[0]) >> 8 < 0x24 and int(tc1[0]) & 0xFF < 0x60 and int(tc2[0]) >> 8 < 0x60
    got = tc.decode_time_code(tc1, tc2)[0]
    want = np.floor((t + nav0) * 100 + 1e-6) / 100 % 86400
    assert got == pytest.approx(want, abs=1e-9)


def test_parse_and_types():
    assert tc.utc_seconds_of_day(dt.time(1, 2, 3)) == 3723.0
    assert tc.utc_seconds_of_day("01:02") == 3720.0
    with pytest.raises(ValueError, match="25:00"):
        tc.parse_utc("25:00")
    with pytest.raises(ValueError, match="noon"):
        tc.parse_utc("noon")


@given(st.integers(0, tc.CS_PER_DAY - 1), st.floats(-86400.0, 86400.0, allow_nan=False))
def test_words_are_tapeformat_bcd_of_the_digits(cs, t):
    """TC1/TC2 are tapeformat.words' BCD of HHMM/SSCC, and decode back through it."""
    nav0 = cs / 100.0
    tt = np.array([t, t + 0.37])
    hhmm, sscc = tc.time_code_digits(tt, nav0)
    tc1, tc2 = tc.time_code_words(tt, nav0)
    assert tc1.dtype == np.uint16 and tc2.dtype == np.uint16
    assert list(tc1) == list(bcd_encode(hhmm, 4)) and list(tc2) == list(bcd_encode(sscc, 4))
    for w, digits in ((tc1, hhmm), (tc2, sscc)):
        v, ok = bcd_decode(w, 4)
        assert list(v) == list(digits) and ok.all()
    # the slow-block layout writes the same words from the digits
    data = SLOW.encode_data({"tc1": hhmm, "tc2": sscc}, n=2)
    assert list(data[:, SLOW.by_name["tc1"].word]) == list(tc1)
    assert list(data[:, SLOW.by_name["tc2"].word]) == list(tc2)
