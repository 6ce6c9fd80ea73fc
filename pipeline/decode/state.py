"""STATE of one run (docs/files.md: state.parquet) and its scaled header (header.json)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.decode.times import RunTimes, resolve_dme_tags
from pipeline.suspects import suspect_summary, value_suspects
from reference.catalog import code_to_freq, station_by_code
from tapeformat.layout import (
    FAIL_TYPES,
    FAILSEL_BITS,
    FAST_BY_ADDRESS,
    MODE_BITS,
    failmag_lsb,
    fastdesc_fields,
    unpack_bits,
)
from tetradcore.io import UTC_UNIT
from tetradcore.units import DME_FREQ_BASE_MHZ, DME_FREQ_STEP_MHZ, FT_M, FTPS_MPS, NMI_M


@dataclass
class Columns:
    """Named columns with their units, in insertion order (a parquet file to be)."""

    values: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)

    def put(self, name: str, values, unit: str) -> None:
        """Add (or replace) column ``name`` with its unit."""
        self.values[name] = values
        self.units[name] = unit

    def __bool__(self) -> bool:
        return bool(self.values)


@dataclass
class StateTable:
    """STATE of one run.

    Attributes
    ----------
    columns : the state.parquet columns and units.
    suspects : value-suspect rows for decode.json (:func:`pipeline.suspects.suspect_summary`).
    """

    columns: Columns
    suspects: list


def date_iso(date: int | None) -> str | None:
    """Header DATE (YYYYMMDD) as ISO text, None when absent or not a date."""
    if date is None:
        return None
    y, m, d = int(date) // 10000, int(date) // 100 % 100, int(date) % 100
    if not (1 <= m <= 12 and 1 <= d <= 31 and y > 0):
        return None
    return f"{y:04d}-{m:02d}-{d:02d}"


def _dme_channels(h: dict) -> list[dict]:
    chans = []
    for i, code in enumerate(np.asarray(h["dmechan"]).tolist()):
        st = station_by_code(int(code)) if code else None
        chans.append({"channel": i + 1, "freq_code": int(code), "freq_mhz": code_to_freq(int(code)) if code else None,
                      "station": st.name if st else None})
    return chans


def _schedule(h: dict) -> list[dict]:
    sched = []
    addrs = np.asarray(h["sched_addr"]).reshape(4, -1)
    for k in range(min(int(h["nsched"]), 4)):
        fd = int(np.asarray(h["sched_fastdesc"])[k])
        n, d = (int(v) for v in fastdesc_fields(fd))
        names = []
        for a in addrs[k][:n]:
            var = FAST_BY_ADDRESS.get(int(a))
            names.append(var.name if var else f"addr{int(a):o}")
        sched.append({"index": k, "start_s": int(np.asarray(h["sched_start_s"])[k]), "fastdesc": fd, "n": n, "d": d,
                      "addresses_octal": [f"{int(a):o}" for a in addrs[k][:n]], "variables": names})
    return sched


def _failure(h: dict) -> dict:
    fs = {k: int(v) for k, v in unpack_bits(FAILSEL_BITS, int(h["failsel"])).items()}
    lsb, unit = failmag_lsb(int(h["failsel"]))
    return {"type": FAIL_TYPES.get(fs["type"], "none"), "sensor": "gyro" if fs["gyro"] else "accel" if fs["accel"] else None,
            "index": fs["gyro"] or fs["accel"], "magnitude": float(h["failmag"]) * lsb, "unit": unit,
            "onset_s": float(h["failt"]), "failsel": int(h["failsel"])}


def _calibration(h: dict) -> dict:
    return {
        "gbias_deg_per_hr": np.asarray(h["gbias"], float).tolist(),
        "abias_ftps2": np.asarray(h["abias"], float).tolist(),
        "gsf": np.asarray(h["gsf"], float).tolist(),
        "asf": np.asarray(h["asf"], float).tolist(),
        "gaxes": np.asarray(h["gaxes"], float).reshape(4, 3).tolist(),
        "aaxes": np.asarray(h["aaxes"], float).reshape(4, 3).tolist(),
        "gweight_arcsec": float(h["gweight"]),
        "aweight_ftps": float(h["aweight"]),
    }


def scaled_header(h: dict | None, run_number: int) -> dict:
    """header.json content: the header in SI / named units (``{"run", "header": None}`` without one)."""
    if h is None:
        return {"run": run_number, "header": None}
    mode0 = int(h["mode0"])
    mb = {k: int(v) for k, v in unpack_bits(MODE_BITS, mode0).items()}
    return {
        "flight": str(h["flight"]).rstrip(), "date": date_iso(h.get("date")), "date_raw": int(h["date"]),
        "aircraft": str(h["aircraft"]).rstrip(), "run": int(h["run"]), "version": int(h["version"]),
        "mode0": mode0, "mode0_bits": mb,
        "mode0_text": ("tetrad" if mb["tetrad"] else "triad")
        + (f", gyro {mb['excluded_gyro']} excluded" if mb["excluded_gyro"] else "")
        + (f", accelerometer {mb['excluded_accel']} excluded" if mb["excluded_accel"] else ""),
        "lat0_deg": float(h["lat0"]), "lon0_deg": float(h["lon0"]), "alt0_m": float(h["alt0"]) * FT_M,
        "dme_channels": _dme_channels(h), "nsched": int(h["nsched"]), "schedule": _schedule(h),
        "calibration": _calibration(h), "failure": _failure(h),
        "units": {"calibration": "tape specification units: deg/hr, ft/s^2, 1, arcsec, ft/s (tetradcore.assembly.calibration.Calibration)"},
    }


def _utc(times: RunTimes, date: str | None, n: int) -> np.ndarray:
    """UTC of each block, ``datetime64[ms]`` (NaT without a date or a valid time code); the
    column's unit ``"UTC"`` makes it a tz-aware UTC timestamp in the parquet file
    (:data:`tetradcore.io.UTC_UNIT`)."""
    if date is not None:
        base = np.datetime64(date, "ms")
        utc = base + (np.round(times.cs_unw).astype(np.int64) * 10).astype("timedelta64[ms]")
        utc = np.where(times.cs_valid, utc, np.datetime64("NaT"))
    else:
        utc = np.full(n, np.datetime64("NaT"), dtype="datetime64[ms]")
    return utc.astype("datetime64[ms]")


def _put_navigation(c: Columns, s: dict, n: int) -> None:
    """Position, velocity, attitude and direction cosines, SI."""
    c.put("mtime_s", np.asarray(s["mtime"], float), "s")
    c.put("lat_deg", np.asarray(s["lat"], float), "deg")
    c.put("lon_deg", np.asarray(s["lon"], float), "deg")
    c.put("alt_m", np.asarray(s["alt"], float) * FT_M, "m")
    c.put("baro_alt_m", np.asarray(s["baro"], float) * FT_M, "m")
    c.put("vn_mps", np.asarray(s["vn"], float) * FTPS_MPS, "m/s")
    c.put("ve_mps", np.asarray(s["ve"], float) * FTPS_MPS, "m/s")
    c.put("vu_mps", np.asarray(s["vup"], float) * FTPS_MPS, "m/s")
    c.put("roll_deg", np.asarray(s["roll"], float), "deg")
    c.put("pitch_deg", np.asarray(s["pitch"], float), "deg")
    c.put("heading_deg", np.asarray(s["heading"], float), "deg")
    c.put("wander_deg", np.asarray(s["wander"], float), "deg")
    dcm = np.asarray(s["dcm"], float).reshape(n, 6)
    r3 = np.cross(dcm[:, :3], dcm[:, 3:])
    for i, name in enumerate(("c11", "c12", "c13", "c21", "c22", "c23")):
        c.put(name, dcm[:, i], "1")
    for i, name in enumerate(("c31", "c32", "c33")):
        c.put(name, r3[:, i], "1")


def _put_dme(c: Columns, s: dict, times: RunTimes) -> None:
    """The three DME readings of each block; NaN / 0 where not valid."""
    for k in range(3):
        valid = np.asarray(s[f"dme{k}_valid"], bool)
        code = np.asarray(s[f"dme{k}_freq_code"], np.int64)
        tag = np.asarray(s[f"dme{k}_tag_cs"], np.int64)
        c.put(f"dme{k}_valid", valid, "bool")
        c.put(f"dme{k}_range_m", np.where(valid, np.asarray(s[f"dme{k}_range_nmi"], float) * NMI_M, np.nan), "m")
        c.put(f"dme{k}_freq_mhz", np.where(valid, np.round(DME_FREQ_BASE_MHZ + DME_FREQ_STEP_MHZ * code, 2), np.nan), "MHz")
        c.put(f"dme{k}_freq_code", np.where(valid, code, 0), "1")
        c.put(f"dme{k}_channel", np.where(valid, np.asarray(s[f"dme{k}_channel"], np.int64), 0), "1")
        c.put(f"dme{k}_tag_cs", np.where(valid, tag, 0), "0.01 s")
        t_dme = resolve_dme_tags(tag, times.cs_unw, times.t_s)
        c.put(f"dme{k}_t_s", np.where(valid, t_dme, np.nan), "s")


def state_columns(run, times: RunTimes, block_unw: np.ndarray, date: str | None) -> Columns:
    """STATE columns and units (docs/files.md) of a run or a piece of one, all but
    ``q_value_suspect`` (which needs the neighbouring rows: :class:`SuspectStream`).

    Parameters
    ----------
    run : a run of :func:`tapeformat.reader.read_tape`, or a piece of
        :func:`tapeformat.reader.read_tape_chunks`.
    times : the rows' resolved times (:func:`pipeline.decode.times.resolve_times`,
        :meth:`~pipeline.decode.times.RunTimes.rows` for a piece).
    block_unw : the rows' unwrapped block counter.
    date : ISO flight date of the header (None: ``utc`` is NaT).
    """
    s = run.slow
    rows = run.rows
    n = len(rows)
    c = Columns()
    c.put("t_s", times.t_s, "s")
    c.put("utc", _utc(times, date, n), UTC_UNIT)
    c.put("block", block_unw, "1")
    mode = np.asarray(s["mode"], dtype=np.int64)
    c.put("mode", mode, "1")
    for name, v in unpack_bits(MODE_BITS, mode).items():
        if name in ("excluded_gyro", "excluded_accel"):
            c.put(name, v.astype(np.int64), "1")
        else:
            c.put(name, v.astype(bool), "bool")
    _put_navigation(c, s, n)
    _put_dme(c, s, times)
    for name in ("gpmax", "gpmin", "apmax", "apmin"):
        c.put(f"{name}_counts", np.asarray(s[name], float), "count")
    fd = np.asarray(s["fastdesc"], np.int64)
    fast_n, fast_d = fastdesc_fields(fd)
    c.put("fastdesc", fd, "1")
    c.put("fast_n", fast_n, "1")
    c.put("fast_d", fast_d, "1")
    c.put("schedix", np.asarray(s["schedix"], np.int64), "1")
    c.put("event", np.asarray(s["event"], np.int64), "1")
    c.put("mark", np.asarray(rows.mark_before, bool), "bool")
    c.put("gstat_gyro", (np.asarray(s["block"], np.int64) % 4) + 1, "1")
    gst = np.asarray(s["gstat"], np.int64).reshape(n, 8)
    for i in range(8):
        c.put(f"gstat{i}", gst[:, i], "1")
    c.put("q_words_repaired", np.asarray(rows.words_repaired, np.int64), "1")
    c.put("q_bits_repaired", np.asarray(rows.bits_repaired, np.int64), "1")
    c.put("q_block_gap", np.asarray(rows.block_gap, np.int64), "1")
    c.put("q_bad_record", np.asarray(rows.bad_record, bool), "bool")
    c.put("q_time_suspect", np.asarray(times.time_suspect, bool), "bool")
    return c


def build_state(run, times: RunTimes, block_unw: np.ndarray, date: str | None) -> StateTable:
    """STATE columns and units (docs/files.md) of one whole run, and its value-suspect rows.

    Parameters
    ----------
    run : a run of :func:`tapeformat.reader.read_tape`.
    times : the run's resolved times (:func:`pipeline.decode.times.resolve_times`).
    block_unw : unwrapped block counter.
    date : ISO flight date of the header (None: ``utc`` is NaT).

    Returns
    -------
    StateTable
    """
    c = state_columns(run, times, block_unw, date)
    ss = SuspectStream()
    done = ss.add(c) + ss.finish()
    return StateTable(columns=done[0] if done else c, suspects=ss.listing)


#: the STATE columns :func:`pipeline.suspects.value_suspects` tests (and the time)
SUSPECT_COLUMNS = ("t_s", "lat_deg", "lon_deg", "alt_m", "baro_alt_m", "vn_mps", "ve_mps", "vu_mps", "roll_deg",
                   "pitch_deg", "heading_deg", "wander_deg", "c11", "c12", "c13", "c21", "c22", "c23")
#: navigation rows on each side that decide whether a row is a one-row spike (its
#: steps in and out, and at an end of the run the next step too)
SUSPECT_REACH = 2


class SuspectStream:
    """``q_value_suspect`` of STATE pieces in order, exactly as over the whole run.

    :func:`pipeline.suspects.value_suspects` judges a navigation row by the navigation
    rows up to :data:`SUSPECT_REACH` on each side; so a piece is held until the pieces
    after it bring that many navigation rows (or the run ends), and is judged with the
    last navigation rows before it as context.  :meth:`add` takes a piece's columns
    (:func:`state_columns`) and returns the pieces finished, ``q_value_suspect``
    added; :meth:`finish` returns the rest; :attr:`listing` is decode.json's list.
    """

    def __init__(self):
        self.held: list[Columns] = []
        self.rows_done = 0
        self.ctx: dict[str, np.ndarray] = {}
        self.listing: list = []

    def add(self, c: Columns) -> list[Columns]:
        self.held.append(c)
        out = []
        while self.held and self._nav_after(0) >= SUSPECT_REACH:
            out.append(self._judge())
        return out

    def finish(self) -> list[Columns]:
        out = []
        while self.held:
            out.append(self._judge())
        return out

    def _nav_after(self, k: int) -> int:
        return sum(int(np.count_nonzero(h.values["nav"])) for h in self.held[k + 1:])

    def _judge(self) -> Columns:
        """Judge the first piece held, with the context before and the held pieces after."""
        first = self.held[0]
        nav_cols = [{k: np.asarray(h.values[k])[np.asarray(h.values["nav"], bool)] for k in SUSPECT_COLUMNS}
                    for h in self.held]
        m_ctx = self.ctx["t_s"].size if self.ctx else 0
        window = {k: np.concatenate(([self.ctx[k]] if self.ctx else []) + [nc[k] for nc in nav_cols])
                  for k in SUSPECT_COLUMNS}
        nav = np.asarray(first.values["nav"], bool)
        n_nav = int(np.count_nonzero(nav))
        fields = {k: v[m_ctx:m_ctx + n_nav] for k, v in value_suspects(window).items()}
        block = np.asarray(first.values["block"])
        mask, listing = suspect_summary(first.values["t_s"], block, nav, fields)
        for item in listing:
            item["row"] += self.rows_done
        self.listing += listing
        first.put("q_value_suspect", mask, "bool")
        self.ctx = {k: np.concatenate(([self.ctx[k]] if self.ctx else []) + [nav_cols[0][k]])[-SUSPECT_REACH:]
                    for k in SUSPECT_COLUMNS}
        self.rows_done += nav.size
        self.held.pop(0)
        return first
