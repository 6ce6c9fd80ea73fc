"""``tetrad fltst TAPE -o DIR``: decode a flight tape into STATE and FAST, tabulate performance.

The first ground program of the report's Figure 22.  For the selected run (``--run N``,
default 1; ``--run all`` writes ``DIR/run<N>/`` per run) it writes

- ``state.parquet``: one row per slow block (docs/files.md), SI units;
- ``fast.parquet``: one row per fast frame; raw sums repaired (bit-5/12 spikes) and
  unwrapped to int64 counts, continuous across lost records (:mod:`pipeline.fastrepair`);
- ``header.json``: the run's header, scaled;
- ``decode.json``: every item of the tape with byte offset, status and reason, words
  and bits repaired; the run's lost blocks and gaps, noise records, raw-sum repairs
  and unwrap decisions;
- ``fltst.txt``: header summary, the navigation-performance line in the columns of the
  report's Tables 3, 5, 7 and 9, observer marks, and attitude and range data every
  ``--every`` seconds (:mod:`pipeline.tables`).

Time (docs/format.md section 5): the UTC seconds of day of a block is its time code, unwrapped at
midnight; navigation start is the median over navigation blocks of time code minus
MTIME; ``t_s`` is time code minus navigation start (so 0.01-s resolution, and equal to
MTIME in navigation when the time code and MTIME agree).  A block whose time code disagrees with its MTIME by more than
:data:`TIME_TOLERANCE_S` gets the time that agrees with its neighbours (and is counted).

Exit status: 0 clean; 1 the run decoded but lost data (rejected records, missing
blocks, no header, no logical end of tape, an ambiguous raw-sum gap): a summary goes
to stderr; 2 the input is not a tape (file, byte offset and problem named).
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
from pathlib import Path

import numpy as np

from pipeline import fastrepair
from pipeline.suspects import suspect_summary, value_suspects
from pipeline import tables
from pipeline.commands.args import StageParser
from tetradcore.errors import EXIT_DEGRADED, TetradError
from tetradcore.io import atomic_write_text, provenance, sha256_file, write_parquet
from tetradcore.units import FT_M, FTPS_MPS, NAV_FRAME_S, NMI_M, SLOW_BLOCK_ALIGN_S

log = logging.getLogger(__name__)

STAGE = "fltst"
CS_PER_DAY = 8_640_000             #: hundredths of a second per day (time-code modulus)
TAG_MODULUS = 65536                #: DME receiver time tag modulus, hundredths
TIME_TOLERANCE_S = 0.05            #: time code vs MTIME agreement, s
DME_MAX_AGE_S = 60.0               #: a DME reading is at most this old at its block (midnight rule)
MAX_ANG_ACCEL_DEG_S2 = 10.0        #: unseen angular acceleration allowed inside a raw-sum gap
MAX_JERK_FTPS3 = 32.174            #: unseen change of specific force inside a gap (1 g per second)
SUM_NAMES = tuple(f"gsum{i}" for i in range(1, 5)) + tuple(f"asum{i}" for i in range(1, 5))

#: fast variable unit (tapeformat.layout.FAST_VARS) -> (column suffix, SI unit, factor)
_FAST_UNITS = {
    "counts": ("_counts", "count", 1.0),
    "deg/s": ("_deg_s", "deg/s", 1.0),
    "g": ("_g", "g", 1.0),
    "deg": ("_deg", "deg", 1.0),
    "ft/s": ("_mps", "m/s", FTPS_MPS),
}


def build_parser() -> StageParser:
    p = StageParser(STAGE, description="Decode a Tetrad flight tape (SIMH image, tape specification) into "
                    "state.parquet, fast.parquet, header.json, decode.json and fltst.txt.")
    p.add_argument("tape", metavar="TAPE", help="SIMH tape image (*.tap)")
    p.add_argument("-o", "--output", metavar="DIR", default=None,
                   help="output folder (default: the tape's folder)")
    p.add_argument("--run", default="1", metavar="N|all",
                   help="run on the tape, counted from 1 (default 1); 'all': one sub-folder run<N> per run")
    p.add_argument("--every", type=float, default=60.0, metavar="S",
                   help="interval of the attitude and range tabulation, s of navigation (default 60)")
    p.add_argument("--no-repair", action="store_true", help="do not repair raw-sum spikes (unwrap only)")
    return p


# ------------------------------------------------------------------------------ helpers

def _is_not_tape(path: Path, tape) -> str | None:
    """Why the image is not a Tetrad tape (None when it is one)."""
    if tape.size == 0 and len(tape.records) <= 1:
        return "byte 0: empty file, not a tape image"
    if any(run.header is not None or len(run) for run in tape.runs):
        return None
    r = tape.records
    for i in range(len(r)):
        if r.kind[i] in ("record", "error") and r.status[i] == "rejected":
            note = f" ({r.note[i]})" if r.note[i] else ""
            return f"byte {int(r.offset[i])}: not a Tetrad tape: {r.reason[i]}{note}"
    return "byte 0: not a Tetrad tape: no header or data record"


def _unwrap_day(cs: np.ndarray) -> np.ndarray:
    """Time of day (hundredths) made continuous across midnight."""
    if cs.size < 2:
        return cs.astype(np.int64)
    d = np.diff(cs)
    wraps = np.concatenate([[0], np.cumsum((d < -CS_PER_DAY // 2).astype(np.int64) - (d > CS_PER_DAY // 2))])
    return cs.astype(np.int64) + wraps * CS_PER_DAY


def _date_iso(date: int | None) -> str | None:
    if date is None:
        return None
    y, m, d = int(date) // 10000, int(date) // 100 % 100, int(date) % 100
    if not (1 <= m <= 12 and 1 <= d <= 31 and y > 0):
        return None
    return f"{y:04d}-{m:02d}-{d:02d}"


def _scaled_header(h: dict | None, run_number: int) -> dict:
    """header.json content: the header in SI / named units."""
    from reference.catalog import code_to_freq, station_by_code
    from tapeformat.layout import FAIL_TYPES, FAILSEL_BITS, FAST_BY_ADDRESS, MODE_BITS, failmag_lsb, unpack_bits

    if h is None:
        return {"run": run_number, "header": None}
    mode0 = int(h["mode0"])
    mb = {k: int(v) for k, v in unpack_bits(MODE_BITS, mode0).items()}
    chans = []
    for i, code in enumerate(np.asarray(h["dmechan"]).tolist()):
        st = station_by_code(int(code)) if code else None
        chans.append({"channel": i + 1, "freq_code": int(code), "freq_mhz": code_to_freq(int(code)) if code else None,
                      "station": st.name if st else None})
    sched = []
    addrs = np.asarray(h["sched_addr"]).reshape(4, -1)
    for k in range(min(int(h["nsched"]), 4)):
        fd = int(np.asarray(h["sched_fastdesc"])[k])
        n, d = fd >> 8, fd & 0xFF
        names = []
        for a in addrs[k][:n]:
            var = FAST_BY_ADDRESS.get(int(a))
            names.append(var.name if var else f"addr{int(a):o}")
        sched.append({"index": k, "start_s": int(np.asarray(h["sched_start_s"])[k]), "fastdesc": fd, "n": n, "d": d,
                      "addresses_octal": [f"{int(a):o}" for a in addrs[k][:n]], "variables": names})
    fs = {k: int(v) for k, v in unpack_bits(FAILSEL_BITS, int(h["failsel"])).items()}
    ftype = FAIL_TYPES.get(fs["type"], "none")
    lsb, unit = failmag_lsb(int(h["failsel"]))
    failure = {"type": ftype, "sensor": "gyro" if fs["gyro"] else "accel" if fs["accel"] else None,
               "index": fs["gyro"] or fs["accel"], "magnitude": float(h["failmag"]) * lsb, "unit": unit,
               "onset_s": float(h["failt"]), "failsel": int(h["failsel"])}
    cal = {
        "gbias_deg_per_hr": np.asarray(h["gbias"], float).tolist(),
        "abias_ftps2": np.asarray(h["abias"], float).tolist(),
        "gsf": np.asarray(h["gsf"], float).tolist(),
        "asf": np.asarray(h["asf"], float).tolist(),
        "gaxes": np.asarray(h["gaxes"], float).reshape(4, 3).tolist(),
        "aaxes": np.asarray(h["aaxes"], float).reshape(4, 3).tolist(),
        "gweight_arcsec": float(h["gweight"]),
        "aweight_ftps": float(h["aweight"]),
    }
    return {
        "flight": str(h["flight"]).rstrip(), "date": _date_iso(h.get("date")), "date_raw": int(h["date"]),
        "aircraft": str(h["aircraft"]).rstrip(), "run": int(h["run"]), "version": int(h["version"]),
        "mode0": mode0, "mode0_bits": mb,
        "mode0_text": ("tetrad" if mb["tetrad"] else "triad")
        + (f", gyro {mb['excluded_gyro']} excluded" if mb["excluded_gyro"] else "")
        + (f", accelerometer {mb['excluded_accel']} excluded" if mb["excluded_accel"] else ""),
        "lat0_deg": float(h["lat0"]), "lon0_deg": float(h["lon0"]), "alt0_m": float(h["alt0"]) * FT_M,
        "dme_channels": chans, "nsched": int(h["nsched"]), "schedule": sched,
        "calibration": cal, "failure": failure,
        "units": {"calibration": "tape specification units: deg/hr, ft/s^2, 1, arcsec, ft/s (tetradcore.assembly.calibration.Calibration)"},
    }


# ------------------------------------------------------------------------------ time

def resolve_times(slow: dict, block_unw: np.ndarray) -> dict:
    """Navigation time of every block from its time code and MTIME (docs/format.md section 5).

    Returns a dict: ``t_s``, ``cs_unw`` (time of day in hundredths, continuous),
    ``nav_start_cs`` (on the same scale), ``align_start_t_s``, ``time_suspect``
    (bool per block), ``nav_known``.
    """
    tc1 = np.asarray(slow["tc1"], dtype=np.int64)
    tc2 = np.asarray(slow["tc2"], dtype=np.int64)
    mt = np.asarray(slow["mtime"], dtype=float)
    nav = (np.asarray(slow["mode"], dtype=np.int64) & 1).astype(bool)
    cs = ((tc1 // 100) * 3600 + (tc1 % 100) * 60) * 100 + tc2
    valid = (tc1 // 100 < 24) & (tc1 % 100 < 60) & (tc2 < 6000)
    cs_unw = _unwrap_day(np.where(valid, cs, 0)).astype(float)
    start_of = lambda m: float(np.median(cs_unw[m] - 100.0 * mt[m])) if m.any() else None  # noqa: E731
    nav_start = start_of(nav & valid)
    nav_known = nav_start is not None
    align = ~nav
    align_start_cs = start_of(align & valid)
    if nav_start is None:
        # no navigation block: navigation would have begun one block after the last alignment block
        last = cs_unw[align & valid].max() if (align & valid).any() else 0.0
        nav_start = last + 100.0 * SLOW_BLOCK_ALIGN_S
    t_tc = (cs_unw - nav_start) / 100.0
    t_mt = np.where(nav, mt, mt + ((align_start_cs - nav_start) / 100.0 if align_start_cs is not None else np.nan))
    agree = valid & (np.abs(t_tc - t_mt) <= TIME_TOLERANCE_S)
    t_s = t_tc.copy()
    suspect = ~agree
    if suspect.any():
        good = np.flatnonzero(agree)
        if good.size >= 2:
            pred = np.interp(block_unw[suspect], block_unw[good], t_tc[good])
        else:
            pred = np.full(int(suspect.sum()), np.nan)
        cand = np.stack([np.where(valid[suspect], t_tc[suspect], np.nan), t_mt[suspect]], axis=1)
        pick = np.nanargmin(np.abs(np.nan_to_num(cand, nan=np.inf) - pred[:, None]), axis=1) if good.size >= 2 else np.ones(int(suspect.sum()), int)
        chosen = cand[np.arange(cand.shape[0]), pick]
        chosen = np.where(np.isfinite(chosen), chosen, pred)
        t_s[suspect] = chosen
    align_start_t_s = (align_start_cs - nav_start) / 100.0 if align_start_cs is not None else None
    return {"t_s": t_s, "cs_unw": cs_unw, "nav_start_cs": nav_start, "align_start_t_s": align_start_t_s,
            "time_suspect": suspect, "nav_known": nav_known, "cs_valid": valid}


def resolve_dme_tags(tag_cs: np.ndarray, block_cs_unw: np.ndarray, block_t_s: np.ndarray) -> np.ndarray:
    """Navigation time of DME receiver tags (UTC s of day × 100 mod 65536) seen in blocks.

    The tag is resolved to the candidate nearest the block's own time of day; in the
    first 655 s after midnight, a candidate on the previous day is taken when it is
    the one within :data:`DME_MAX_AGE_S` before the block.
    """
    tag = np.asarray(tag_cs, dtype=np.int64)
    day = np.mod(block_cs_unw, CS_PER_DAY).astype(np.int64)
    d1 = np.mod(tag - day + TAG_MODULUS // 2, TAG_MODULUS) - TAG_MODULUS // 2
    d2 = np.mod(tag - (day + CS_PER_DAY) + TAG_MODULUS // 2, TAG_MODULUS) - TAG_MODULUS // 2
    near = lambda d: (d <= 100) & (d >= -100 * DME_MAX_AGE_S)  # noqa: E731
    use2 = (day < TAG_MODULUS) & ~near(d1) & near(d2)
    d = np.where(use2, d2, d1)
    return block_t_s + d / 100.0


# ------------------------------------------------------------------------------ state

def build_state(run, times: dict, block_unw: np.ndarray, date_iso: str | None) -> tuple[dict, dict, list]:
    """STATE columns and units (docs/files.md) of one run, and the value-suspect rows
    (:func:`suspect_summary`: row, block, t_s, fields) for decode.json."""
    from tapeformat.layout import MODE_BITS, unpack_bits
    from tetradcore.units import DME_FREQ_BASE_MHZ, DME_FREQ_STEP_MHZ

    s = run.slow
    rows = run.rows
    n = len(rows)
    cols: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}

    def put(name, values, unit):
        cols[name] = values
        units[name] = unit

    put("t_s", times["t_s"], "s")
    if date_iso is not None:
        base = np.datetime64(date_iso, "ms")
        utc = base + (np.round(times["cs_unw"]).astype(np.int64) * 10).astype("timedelta64[ms]")
        utc = np.where(times["cs_valid"], utc, np.datetime64("NaT"))
    else:
        utc = np.full(n, np.datetime64("NaT"), dtype="datetime64[ms]")
    import pandas as pd

    put("utc", pd.DatetimeIndex(utc.astype("datetime64[ms]")).tz_localize("UTC"), "UTC")
    put("block", block_unw, "1")
    mode = np.asarray(s["mode"], dtype=np.int64)
    put("mode", mode, "1")
    for name, v in unpack_bits(MODE_BITS, mode).items():
        if name in ("excluded_gyro", "excluded_accel"):
            put(name, v.astype(np.int64), "1")
        else:
            put(name, v.astype(bool), "bool")
    put("mtime_s", np.asarray(s["mtime"], float), "s")
    put("lat_deg", np.asarray(s["lat"], float), "deg")
    put("lon_deg", np.asarray(s["lon"], float), "deg")
    put("alt_m", np.asarray(s["alt"], float) * FT_M, "m")
    put("baro_alt_m", np.asarray(s["baro"], float) * FT_M, "m")
    put("vn_mps", np.asarray(s["vn"], float) * FTPS_MPS, "m/s")
    put("ve_mps", np.asarray(s["ve"], float) * FTPS_MPS, "m/s")
    put("vu_mps", np.asarray(s["vup"], float) * FTPS_MPS, "m/s")
    put("roll_deg", np.asarray(s["roll"], float), "deg")
    put("pitch_deg", np.asarray(s["pitch"], float), "deg")
    put("heading_deg", np.asarray(s["heading"], float), "deg")
    put("wander_deg", np.asarray(s["wander"], float), "deg")
    dcm = np.asarray(s["dcm"], float).reshape(n, 6)
    r1, r2 = dcm[:, :3], dcm[:, 3:]
    r3 = np.cross(r1, r2)
    for i, name in enumerate(("c11", "c12", "c13", "c21", "c22", "c23")):
        put(name, dcm[:, i], "1")
    for i, name in enumerate(("c31", "c32", "c33")):
        put(name, r3[:, i], "1")
    for k in range(3):
        valid = np.asarray(s[f"dme{k}_valid"], bool)
        code = np.asarray(s[f"dme{k}_freq_code"], np.int64)
        tag = np.asarray(s[f"dme{k}_tag_cs"], np.int64)
        put(f"dme{k}_valid", valid, "bool")
        put(f"dme{k}_range_m", np.where(valid, np.asarray(s[f"dme{k}_range_nmi"], float) * NMI_M, np.nan), "m")
        put(f"dme{k}_freq_mhz", np.where(valid, np.round(DME_FREQ_BASE_MHZ + DME_FREQ_STEP_MHZ * code, 2), np.nan), "MHz")
        put(f"dme{k}_freq_code", np.where(valid, code, 0), "1")
        put(f"dme{k}_channel", np.where(valid, np.asarray(s[f"dme{k}_channel"], np.int64), 0), "1")
        put(f"dme{k}_tag_cs", np.where(valid, tag, 0), "0.01 s")
        t_dme = resolve_dme_tags(tag, times["cs_unw"], times["t_s"])
        put(f"dme{k}_t_s", np.where(valid, t_dme, np.nan), "s")
    for name in ("gpmax", "gpmin", "apmax", "apmin"):
        put(f"{name}_counts", np.asarray(s[name], float), "count")
    fd = np.asarray(s["fastdesc"], np.int64)
    put("fastdesc", fd, "1")
    put("fast_n", fd >> 8, "1")
    put("fast_d", fd & 0xFF, "1")
    put("schedix", np.asarray(s["schedix"], np.int64), "1")
    put("event", np.asarray(s["event"], np.int64), "1")
    put("mark", np.asarray(rows.mark_before, bool), "bool")
    put("gstat_gyro", (np.asarray(s["block"], np.int64) % 4) + 1, "1")
    gst = np.asarray(s["gstat"], np.int64).reshape(n, 8)
    for i in range(8):
        put(f"gstat{i}", gst[:, i], "1")
    put("q_words_repaired", np.asarray(rows.words_repaired, np.int64), "1")
    put("q_bits_repaired", np.asarray(rows.bits_repaired, np.int64), "1")
    put("q_block_gap", np.asarray(rows.block_gap, np.int64), "1")
    put("q_bad_record", np.asarray(rows.bad_record, bool), "bool")
    put("q_time_suspect", np.asarray(times["time_suspect"], bool), "bool")
    nav = np.asarray(cols["nav"], bool)
    fields = value_suspects({k: np.asarray(v)[nav] for k, v in cols.items() if k != "utc"})
    mask, listing = suspect_summary(cols["t_s"], block_unw, nav, fields)
    put("q_value_suspect", mask, "bool")
    return cols, units, listing


# ------------------------------------------------------------------------------ fast

def _sum_segments(row: np.ndarray, frame: np.ndarray, block_unw: np.ndarray, fast_d: np.ndarray,
                  frames_per_row: np.ndarray) -> np.ndarray:
    """Segment starts of a series of frames (one variable, where present).

    Consecutive frames belong to one uniformly spaced segment when they are adjacent
    frames of one record, or the last frame of a record and the first of the next
    block with the same decimation.
    """
    n = row.size
    start = np.ones(n, dtype=bool)
    if n > 1:
        r0, r1 = row[:-1], row[1:]
        same = (r1 == r0) & (frame[1:] == frame[:-1] + 1)
        nxt = ((block_unw[r1] - block_unw[r0]) == 1) & (frame[1:] == 0) & (frame[:-1] == frames_per_row[r0] - 1) \
            & (fast_d[r1] == fast_d[r0])
        start[1:] = ~(same | nxt)
    return start


#: A frame of a drive-flagged record (docs/format.md section 7.3: random byte errors) whose raw sum departs
#: from the cubic through its four neighbours by more than this many local scales, and
#: by at least GARBLE_MIN_COUNTS, is a garbled word: it is replaced by that cubic.
GARBLE_SIGMAS = 12.0
GARBLE_MIN_COUNTS = 64.0
GARBLE_SCALE_FRAMES = 401          #: running window of the local scale (median |residual|), frames
GARBLE_PASSES = 16                 #: passes (two garbled frames in a row converge over several)


def _cubic_residual(c: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """c[i] minus the cubic through c[i-2], c[i-1], c[i+1], c[i+2]; NaN where ``ok`` (the
    five frames in one uniform segment) does not hold."""
    r = np.full(c.size, np.nan)
    if c.size >= 5:
        i = np.arange(2, c.size - 2)
        pred = (-c[i - 2] + 4.0 * c[i - 1] + 4.0 * c[i + 1] - c[i + 2]) / 6.0
        r[i] = c[i] - pred
    r[~ok] = np.nan
    return r


def repair_flagged_garbles(counts: np.ndarray, seg_start: np.ndarray, flagged: np.ndarray) -> np.ndarray:
    """Replace garbled raw-sum frames of drive-flagged records; returns the replaced mask.

    Bit repair and the spike repair only know bit 5/12 flips; a flagged record's random
    bytes can land in the fast words with any value (a one-frame spike of thousands of
    counts in a running sum).  Only frames of flagged records are candidates, each needs
    two neighbours on each side in its uniform segment, and the largest departure within
    two frames is replaced first.  ``counts`` (int64) is modified in place.
    """
    import pandas as pd

    n = counts.size
    done = np.zeros(n, bool)
    if n < 5 or not flagged.any():
        return done
    seg_id = np.cumsum(seg_start)
    ok = np.zeros(n, bool)
    ok[2:-2] = (seg_id[:-4] == seg_id[4:])             # frames i-2 .. i+2 in one segment
    cand = ok & flagged
    if not cand.any():
        return done
    c = counts.astype(float)
    for _ in range(GARBLE_PASSES):
        r = _cubic_residual(c, ok)
        a = np.abs(r)
        scale = pd.Series(np.where(flagged, np.nan, a)).rolling(
            GARBLE_SCALE_FRAMES, center=True, min_periods=20).median().to_numpy()
        scale = np.where(np.isfinite(scale), scale, np.nanmedian(a[~flagged]) if (~flagged & ok).any() else 1.0)
        limit = np.maximum(GARBLE_MIN_COUNTS, GARBLE_SIGMAS * np.maximum(scale, 1.0))
        a_pad = np.pad(np.nan_to_num(a, nan=0.0), 2)
        local_max = a_pad[2:-2] >= np.max(np.stack([a_pad[k:k + n] for k in (0, 1, 3, 4)]), axis=0)
        # a frame already replaced is refined while its neighbour (a second garbled frame
        # in a row, replaced from a garbled cubic) still moves it
        hit = cand & local_max & ((a > limit) | (done & (a > 0.5)))
        if not hit.any():
            break
        i = np.flatnonzero(hit)
        c[i] = np.round(c[i] - r[i])
        done[i] = True
    counts[done] = c[done].astype(np.int64)
    return done


def _repair_groups(f, row, frame, t, block_unw, fast_d, frames_per_row, header, repair) -> dict:
    """Raw sums repaired with the parity of their group (fastrepair.unwrap_group), by name.

    A group (GSUM1..4 or ASUM1..4) is used when its four sums are recorded at the same
    frames; otherwise its sums are left to the per-sum repair.
    """
    from tetradcore.assembly.calibration import NOMINAL_AXES

    out = {}
    for kind, axes, sf in (("gsum", "gaxes", "gsf"), ("asum", "aaxes", "asf")):
        names = [f"{kind}{j}" for j in range(1, 5)]
        if not all(n in f.present for n in names):
            continue
        present = np.asarray(f.present[names[0]], bool)
        if not all(np.array_equal(np.asarray(f.present[n], bool), present) for n in names[1:]):
            continue
        idx = np.flatnonzero(present)
        seg = _sum_segments(row[idx], frame[idx], block_unw, fast_d, frames_per_row)
        w = fastrepair.parity_weights(header[axes], header[sf]) if header else fastrepair.parity_weights(NOMINAL_AXES)
        raw = np.stack([np.asarray(f.raw[n])[idx] for n in names], 1)
        res = fastrepair.unwrap_group(raw, t[idx], w, seg, repair=repair, max_accel_counts_s2=_max_accel(kind, header))
        out.update(zip(names, res))
    return out


def build_fast(run, block_unw: np.ndarray, repair: bool = True, block_t_s: np.ndarray | None = None) -> tuple[dict, dict, dict]:
    """FAST columns, units, and the repair/unwrap report of one run.

    Frame times are the reader's nominal ones (MTIME - (F-1-i)·D·0.025 s), moved with
    their block when the block's resolved time ``block_t_s`` differs from its MTIME (a
    corrupted MTIME outvoted by the time code).
    """
    from tapeformat.layout import FAST_BY_NAME

    f = run.fast
    nfr = len(f)
    cols: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    report = {"frames": int(nfr), "variables": {}, "spikes_repaired": 0, "gaps": 0, "gaps_ambiguous": 0}
    if nfr == 0:
        return cols, units, report
    row = np.asarray(f.row, np.int64)
    frame = np.asarray(f.frame, np.int64)
    t = np.asarray(f.mtime_s, float)
    if block_t_s is not None:
        shift = np.asarray(block_t_s, float) - np.asarray(run.slow["mtime"], float)
        t = t + np.where(np.abs(shift[row]) > TIME_TOLERANCE_S, shift[row], 0.0)
    cols["t_s"], units["t_s"] = t, "s"
    cols["block"], units["block"] = block_unw[row], "1"
    cols["frame"], units["frame"] = frame, "1"
    fd = np.asarray(run.slow["fastdesc"], np.int64)
    fast_d = np.maximum(fd & 0xFF, 1)
    frames_per_row = np.asarray(run.rows.fast_frames, np.int64)
    q_rep = np.zeros(nfr, np.int64)
    q_amb = np.zeros(nfr, bool)
    gap_before = np.zeros(nfr, np.int64)
    first_of_row = frame == 0
    gap_before[first_of_row] = np.asarray(run.rows.block_gap, np.int64)[row[first_of_row]]
    grouped = _repair_groups(f, row, frame, t, block_unw, fast_d, frames_per_row, run.header, repair)
    for name in f.names:
        present = np.asarray(f.present[name], bool)
        var = FAST_BY_NAME.get(name)
        if var is None:
            col = f"{name}_raw"
            vals = np.where(present, f.raw[name].astype(np.int64), 0)
            cols[col], units[col] = _masked_int(vals, present), "1"
            continue
        suffix, unit, factor = _FAST_UNITS.get(var.unit, ("_" + var.unit.replace("/", "_"), var.unit, 1.0))
        col = f"{name}{suffix}"
        if var.type == "wrap16":
            idx = np.flatnonzero(present)
            raw = f.raw[name][idx]
            seg = _sum_segments(row[idx], frame[idx], block_unw, fast_d, frames_per_row)
            res = grouped.get(name) or fastrepair.unwrap_sum(raw, t[idx], seg, repair=repair,
                                                             max_accel_counts_s2=_max_accel(name, run.header))
            out = np.zeros(nfr, np.int64)
            counts = np.asarray(res.counts, np.int64).copy()
            garbled = (repair_flagged_garbles(counts, seg, np.asarray(run.rows.bad_record, bool)[row[idx]])
                       if repair else np.zeros(idx.size, bool))
            out[idx] = counts
            cols[col], units[col] = _masked_int(out, present), unit
            rep = np.flatnonzero(res.flip_mask)
            q_rep[idx[rep]] += 1
            q_rep[idx[garbled]] += 1
            amb = idx[res.gap_ambiguous]
            q_amb[amb] = True
            report["variables"][name] = {
                "column": col, "frames": int(idx.size), "spikes_repaired": int(rep.size),
                "spikes": [{"t_s": float(t[idx[i]]), "block": int(block_unw[row[idx[i]]]), "frame": int(frame[idx[i]]),
                            "mask": int(res.flip_mask[i])} for i in rep],
                "gaps": [dict(g.as_dict(), t_s=float(t[idx[g.index]]), block=int(block_unw[row[idx[g.index]]]))
                         for g in res.gaps if g.dt_s > 1.5 * NAV_FRAME_S * fast_d[row[idx[g.index]]]],
                "ambiguous_gaps": int(res.n_ambiguous),
                "garbled_replaced": [{"t_s": float(t[idx[i]]), "block": int(block_unw[row[idx[i]]]),
                                      "frame": int(frame[idx[i]])} for i in np.flatnonzero(garbled)],
            }
            report["spikes_repaired"] += int(rep.size)
            report["garbled_replaced"] = report.get("garbled_replaced", 0) + int(garbled.sum())
            report["gaps"] += len(report["variables"][name]["gaps"])
            report["gaps_ambiguous"] += int(res.n_ambiguous)
        else:
            vals = f.value(name) * factor
            cols[col], units[col] = vals, unit
    cols["q_sums_repaired"], units["q_sums_repaired"] = q_rep, "1"
    cols["q_block_gap"], units["q_block_gap"] = gap_before, "1"
    cols["q_wrap_ambiguous"], units["q_wrap_ambiguous"] = q_amb, "bool"
    cols["q_bad_record"], units["q_bad_record"] = np.asarray(run.rows.bad_record, bool)[row], "bool"
    return cols, units, report


def _max_accel(name: str, header: dict | None) -> float:
    """Largest plausible change of a raw sum's count rate inside a gap, counts/s^2."""
    from tetradcore.units import ACCEL_COUNT_FTPS, GYRO_COUNT_ARCSEC

    if name.startswith("gsum"):
        w = float(header["gweight"]) if header and header.get("gweight") else GYRO_COUNT_ARCSEC
        return MAX_ANG_ACCEL_DEG_S2 * 3600.0 / w
    w = float(header["aweight"]) if header and header.get("aweight") else ACCEL_COUNT_FTPS
    return MAX_JERK_FTPS3 / w


def _masked_int(values: np.ndarray, present: np.ndarray):
    """int64 values with nulls where the variable was not recorded."""
    import pyarrow as pa

    if present.all():
        return values.astype(np.int64)
    return pa.array(values.astype(np.int64), mask=~present)


# ------------------------------------------------------------------------------ decode.json

_REC_KEYS = ("offset", "kind", "length", "bad", "status", "reason", "run", "row", "words_repaired", "bits_repaired", "note")


def _records_json(tape) -> str:
    r = tape.records
    cols = [r.offset.tolist(), r.kind.tolist(), r.length.tolist(), r.bad.tolist(), r.status.tolist(),
            r.reason.tolist(), (r.run + 1).tolist(), r.row.tolist(), r.words_repaired.tolist(),
            r.bits_repaired.tolist(), r.note.tolist()]
    dumps = json.dumps
    lines = [dumps(dict(zip(_REC_KEYS, vals))) for vals in zip(*cols)]
    return "[\n    " + ",\n    ".join(lines) + "\n  ]"


def decode_report(tape, run, block_unw: np.ndarray, times: dict, fast_report: dict) -> dict:
    """The ``run`` part of decode.json (docs/files.md)."""
    r = tape.records
    mine = r.run == run.index
    isrec = (r.kind == "record") | (r.kind == "error")
    gaps = []
    gap = np.asarray(run.rows.block_gap, np.int64)
    for i in np.flatnonzero(gap > 0):
        gaps.append({"before_row": int(i), "block_before": int(block_unw[i - 1]), "block_after": int(block_unw[i]),
                     "blocks_lost": int(gap[i]), "t_s_before": float(times["t_s"][i - 1]), "t_s_after": float(times["t_s"][i])})
    rej = mine & isrec & (r.status == "rejected")
    reasons = {}
    for reason in r.reason[rej]:
        reasons[str(reason)] = reasons.get(str(reason), 0) + 1
    noise = np.flatnonzero(mine & (r.reason == "noise record"))
    return {
        "run": run.index + 1,
        "header": {"offset": int(run.header_offset), "status": run.header_status, "reason": run.header_reason},
        "rows": len(run),
        "records_in_run": int(np.count_nonzero(mine & isrec)),
        "records_used": int(np.count_nonzero(mine & isrec & (r.status == "used"))),
        "records_repaired": int(np.count_nonzero(mine & isrec & (r.status == "repaired"))),
        "records_rejected": int(np.count_nonzero(rej)),
        "rejected_by_reason": reasons,
        "words_repaired": int(np.sum(run.rows.words_repaired)),
        "bits_repaired": int(np.sum(run.rows.bits_repaired)),
        "blocks_lost": int(gap.sum()), "gaps": gaps,
        "noise_records": [{"offset": int(r.offset[i]), "length": int(r.length[i])} for i in noise],
        "observer_marks": [{"offset": int(o), "row": int(w), "event": int(run.slow["event"][w]) if w >= 0 else None}
                           for o, w in np.asarray(run.marks).reshape(-1, 2)],
        "time": {"nav_start_utc_s_of_day": (times["nav_start_cs"] % CS_PER_DAY) / 100.0,
                 "nav_start_known": bool(times["nav_known"]),
                 "align_start_t_s": times["align_start_t_s"],
                 "blocks_time_suspect": int(np.count_nonzero(times["time_suspect"]))},
        "fast": fast_report,
        "notes": list(run.notes),
    }


# ------------------------------------------------------------------------------ main

def reduce_run(tape, run, tape_path: Path, out: Path, argv, every_s: float, repair: bool, tape_sha: str) -> tuple[bool, str]:
    """Write the five outputs of one run; returns (lost_data, summary)."""
    out.mkdir(parents=True, exist_ok=True)
    n = len(run)
    blk = np.asarray(run.slow["block"], np.int64)
    block_unw = blk[0] + np.concatenate([[0], np.cumsum(1 + np.asarray(run.rows.block_gap, np.int64)[1:])]) if n else blk
    hjson = _scaled_header(run.header, run.index + 1)
    times = resolve_times(run.slow, block_unw) if n else {"t_s": np.zeros(0), "cs_unw": np.zeros(0), "nav_start_cs": 0.0,
                                                            "align_start_t_s": None, "time_suspect": np.zeros(0, bool),
                                                            "nav_known": False, "cs_valid": np.zeros(0, bool)}
    hjson["nav_start_utc"] = None
    if hjson.get("date") and times["nav_known"]:
        ns = np.datetime64(hjson["date"], "ms") + np.timedelta64(int(round(times["nav_start_cs"] * 10)), "ms")
        hjson["nav_start_utc"] = str(ns) + "Z"
    hjson["align_start_t_s"] = times["align_start_t_s"]
    scols, sunits, suspects = build_state(run, times, block_unw, hjson.get("date"))
    fcols, funits, frep = build_fast(run, block_unw, repair=repair, block_t_s=times["t_s"])
    drep = decode_report(tape, run, block_unw, times, frep)
    drep["value_suspect"] = {"rows": len(suspects), "list": suspects}
    c = tape.counts()
    nav = scols["nav"] if n else np.zeros(0, bool)
    quality = {
        "records_used": drep["records_used"], "records_repaired": drep["records_repaired"],
        "records_rejected": drep["records_rejected"], "rejected_by_reason": drep["rejected_by_reason"],
        "blocks": n, "blocks_nav": int(np.count_nonzero(nav)), "blocks_align": int(n - np.count_nonzero(nav)),
        "blocks_lost": drep["blocks_lost"], "gaps": len(drep["gaps"]),
        "words_repaired": drep["words_repaired"], "bits_repaired": drep["bits_repaired"],
        "fast_frames": frep["frames"], "sum_spikes_repaired": frep["spikes_repaired"],
        "sum_garbled_replaced": frep.get("garbled_replaced", 0),
        "sum_gaps": frep["gaps"], "sum_gaps_ambiguous": frep["gaps_ambiguous"],
        "observer_marks": len(drep["observer_marks"]), "noise_records": len(drep["noise_records"]),
        "logical_end": bool(tape.logical_end), "time_suspect": drep["time"]["blocks_time_suspect"],
        "value_suspect": len(suspects),
    }
    params = {"run": run.index + 1, "every_s": every_s, "repair": repair}
    prov = provenance(STAGE, argv, None, params, quality)
    prov["inputs"] = {"tape": {"path": str(tape_path), "sha256": tape_sha}}
    write_parquet(out / "state.parquet", scols, sunits, prov)
    if fcols:
        write_parquet(out / "fast.parquet", fcols, funits, prov)
    elif (out / "fast.parquet").exists():
        (out / "fast.parquet").unlink()
    atomic_write_text(out / "header.json", json.dumps(hjson, indent=2) + "\n")
    head = {"tape": {"path": str(tape_path), "sha256": tape_sha, "size": int(tape.size),
                     "logical_end": bool(tape.logical_end), "end_of_medium": bool(tape.end_of_medium),
                     "runs": len(tape.runs), "counts": c},
            "run": drep}
    text = json.dumps(head, indent=2)
    text = text[: text.rstrip().rfind("}")].rstrip() + ',\n  "records": ' + _records_json(tape) + "\n}\n"
    atomic_write_text(out / "decode.json", text)
    # tables
    import pandas as pd

    state = pd.DataFrame({k: v for k, v in scols.items()})
    fast_s = float(np.count_nonzero(np.asarray(run.rows.fast_frames) > 0))
    perf_header = {"date": hjson.get("date") or "", "mode0": hjson.get("mode0", 0)}
    perf_header.update({k: hjson.get(k) for k in ("aircraft", "lat0_deg", "lon0_deg", "alt0_m")})
    perf = tables.performance(state, perf_header, fast_s, align_start_t_s=times["align_start_t_s"])
    txt = [f"TETRAD FLTST  {tape_path.name}  run {run.index + 1} of {len(tape.runs)}", "",
           tables.header_summary(hjson if run.header is not None else None, quality), "",
           tables.performance_table(perf), "", tables.marks_table(state), "",
           tables.history_table(state, every_s), ""]
    atomic_write_text(out / "fltst.txt", "\n".join(txt))
    hjson_perf = perf.as_dict()
    atomic_write_text(out / "performance.json", json.dumps(hjson_perf, indent=2, default=float) + "\n")
    lost = []
    if drep["records_rejected"] - len(drep["noise_records"]):
        lost.append(f"{drep['records_rejected'] - len(drep['noise_records'])} records rejected")
    if drep["blocks_lost"]:
        lost.append(f"{drep['blocks_lost']} blocks lost in {len(drep['gaps'])} gaps")
    if run.header is None:
        lost.append("no readable header")
    if not tape.logical_end:
        lost.append("no logical end of tape (image cut short?)")
    if frep["gaps_ambiguous"]:
        lost.append(f"{frep['gaps_ambiguous']} raw-sum gaps with an ambiguous wrap count")
    summary = (f"run {run.index + 1}: {n} blocks, {frep['frames']} fast frames, {drep['words_repaired']} slow words "
               f"and {frep['spikes_repaired']} raw-sum spikes repaired")
    if lost:
        summary += "; LOST DATA: " + ", ".join(lost) + f" (see {out / 'decode.json'})"
    return bool(lost), summary


def main(argv: list[str] | None = None) -> int:
    from tapeformat.errors import TapeFormatError
    from tapeformat.reader import read_tape

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    path = Path(args.tape)
    if not path.exists():
        raise TetradError(f"{path}: no such file")
    if path.is_dir():
        raise TetradError(f"{path}: is a directory, not a tape image")
    if not (math.isfinite(args.every) and args.every > 0):
        raise TetradError(f"--every {args.every:g}: must be a positive number of seconds")
    try:
        tape = read_tape(str(path))
    except TapeFormatError as exc:
        raise TetradError(f"{path}: {exc}") from None
    problem = _is_not_tape(path, tape)
    if problem:
        raise TetradError(f"{path}: {problem}")
    nruns = len(tape.runs)
    out = Path(args.output) if args.output else path.parent
    if out.exists() and not out.is_dir():
        raise TetradError(f"{out}: exists and is not a folder (-o names the output folder)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TetradError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK):
        raise TetradError(f"{out}: output folder is not writable")
    if args.run == "all":
        selected = list(range(nruns))
    else:
        try:
            k = int(args.run)
        except ValueError:
            raise TetradError(f"--run {args.run!r}: expected a run number or 'all'") from None
        if not 1 <= k <= nruns:
            raise TetradError(f"{path}: no run {k} (the tape holds {nruns} run{'s' if nruns != 1 else ''})")
        selected = [k - 1]
    sha = sha256_file(path)
    any_lost = False
    for i in selected:
        folder = out / f"run{i + 1}" if args.run == "all" else out
        lost, summary = reduce_run(tape, tape.runs[i], path, folder, argv, args.every, not args.no_repair, sha)
        any_lost |= lost
        print(f"tetrad fltst: {summary}", file=sys.stderr if lost else sys.stdout)
    return EXIT_DEGRADED if any_lost else 0
