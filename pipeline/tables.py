"""The report-style tabulations of FLTST: header summary, performance line, history table.

Pure functions over decoded STATE rows (docs/files.md columns, SI) and the scaled
header (header.json); they return text.  The rows are any mapping of column name to
values, a DataFrame or a dict of numpy arrays (FLTST's, so the stage does not import
pandas): a column is present when ``name in state``, and read as ``np.asarray(state[name])``.  The performance line has the columns of the
flight-test report's Tables 3, 5, 7 and 9:

    date, mode, alignment heading (deg) and duration (min), navigation duration (s),
    flight duration (s), fast (gyro) data recorded (s), final north and east velocity
    errors (ft/s), final velocity error (knots) and its north and east parts (knots),
    final north, east and RSS position errors (n.mi.).

"Final" is at the last observer mark over a surveyed benchmark (landmarks 1-11 of
:mod:`reference.catalog`): the velocity error is the recorded velocity (the aircraft
hovers over the mark), the position error is the recorded position minus the
benchmark's: latitude and longitude differences times the meridian and transverse radii
(plus the benchmark's height) at the benchmark, the usual small-error definition.  A
laboratory run (aircraft ``LAB``) has no marks: its final errors are at the end of
navigation, against the table's surveyed position (the header's initial position) and
zero velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from reference.catalog import landmark, station_by_code
from tetradcore import earth
from tetradcore.units import DEG_RAD, FRAMES_PER_BLOCK, FT_M, FTPS_MPS, KNOT_MPS, NMI_M, SLOW_BLOCK_ALIGN_S

#: Airborne when the altitude is this far above the alignment altitude (flight duration), m.
AIRBORNE_ALT_M = 25.0 * FT_M
#: ... or the horizontal speed exceeds this, m/s.
AIRBORNE_SPEED_MPS = 30.0 * FTPS_MPS
#: the header's aircraft name of a motion-table (laboratory) run
LAB_AIRCRAFT = "LAB"


#: tetradcore.earth's WGS-84 radii, its plain-Python function: one call per mark is not
#: worth loading the JIT (0.3-0.5 s and about 100 MB resident)
_radii = earth.plain("radii_m")


@dataclass
class Performance:
    """The navigation-performance line of one run (report Tables 3, 5, 7, 9)."""

    date: str
    mode: str
    align_heading_deg: float
    align_duration_min: float
    nav_duration_s: float
    flight_duration_s: float
    fast_recorded_s: float
    final_landmark: int | None
    final_t_s: float
    vn_err_ftps: float
    ve_err_ftps: float
    v_err_knots: float
    vn_err_knots: float
    ve_err_knots: float
    dn_err_nmi: float
    de_err_nmi: float
    rss_err_nmi: float
    #: what "final" is: "mark" (last observer mark over a benchmark), "table" (laboratory
    #: run: end of navigation against the table's surveyed position), or "none"
    final_reference: str = "mark"

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in self.__dict__.items()}


#: STATE rows: column name -> values (a DataFrame or a dict of arrays)
Rows = Mapping


def _col(state: Rows, name: str, dtype=None) -> np.ndarray:
    """Column ``name`` of the rows as a numpy array."""
    return np.asarray(state[name], dtype=dtype)


def _has(state: Rows, *names: str) -> bool:
    """The rows have every column of ``names``."""
    return all(name in state for name in names)


def _nav_mask(state: Rows) -> np.ndarray:
    if _has(state, "nav"):
        return _col(state, "nav", bool)
    return _col(state, "t_s", float) >= 0


def final_mark(state: Rows) -> int | None:
    """Row index (positional) of the last observer mark over a surveyed benchmark, or None."""
    if not _has(state, "event"):
        return None
    ev = _col(state, "event")
    nav = _nav_mask(state)
    for i in np.flatnonzero((ev > 0) & nav)[::-1]:
        try:
            lm = landmark(int(ev[i]))
        except KeyError:
            continue
        if lm.surveyed:
            return int(i)
    return None


def _position_error_m(lat_deg, lon_deg, ref_lat_deg, ref_lon_deg, ref_alt_m) -> tuple[float, float]:
    """North and east position error (m) against a reference point: latitude and longitude
    differences times the meridian and transverse radii (plus height) at the reference."""
    lat0 = ref_lat_deg * DEG_RAD
    dlon = (lon_deg - ref_lon_deg + 180.0) % 360.0 - 180.0
    rm, rn = _radii(lat0)
    return (float((lat_deg - ref_lat_deg) * DEG_RAD * (rm + ref_alt_m)),
            float(dlon * DEG_RAD * (rn + ref_alt_m) * np.cos(lat0)))


def lab_final_errors(state: Rows, header: dict | None) -> dict | None:
    """Final errors of a laboratory run (aircraft ``LAB``): the last navigation row against
    the table's surveyed position (the header's initial position) and zero velocity, since
    the table does not move.  None for aircraft, or without the header position."""
    h = header or {}
    if str(h.get("aircraft", "")).strip().upper() != LAB_AIRCRAFT:
        return None
    ref = [h.get(k) for k in ("lat0_deg", "lon0_deg", "alt0_m")]
    if any(v is None or not np.isfinite(float(v)) for v in ref):
        return None
    nav = np.flatnonzero(_nav_mask(state))
    cols = ("lat_deg", "lon_deg", "vn_mps", "ve_mps")
    if not nav.size or not _has(state, *cols):
        return None
    sub = np.column_stack([_col(state, c, float)[nav] for c in cols])
    ok = np.flatnonzero(np.all(np.isfinite(sub), axis=1))
    if not ok.size:
        return None
    lat, lon, vn, ve = (float(v) for v in sub[int(ok[-1])])
    d = _position_error_m(lat, lon, *(float(v) for v in ref))
    return {"landmark": None, "t_s": float(_col(state, "t_s", float)[nav[int(ok[-1])]]), "dn_m": d[0], "de_m": d[1],
            "vn_mps": vn, "ve_mps": ve}


def mark_errors(state: Rows, row: int) -> dict:
    """Velocity and position errors at one observer-mark row (SI and report units)."""
    lm = landmark(int(_col(state, "event")[row]))
    lat, lon = float(_col(state, "lat_deg")[row]), float(_col(state, "lon_deg")[row])
    d = _position_error_m(lat, lon, lm.lat_deg, lm.lon_deg, lm.alt_m)
    vn, ve = float(_col(state, "vn_mps")[row]), float(_col(state, "ve_mps")[row])
    return {
        "landmark": lm.number, "short": lm.short, "t_s": float(_col(state, "t_s")[row]),
        "dn_m": float(d[0]), "de_m": float(d[1]), "vn_mps": vn, "ve_mps": ve,
    }


def performance(state: Rows, header: dict | None, fast_recorded_s: float,
                align_start_t_s: float | None = None) -> Performance:
    """The performance line of one run from its STATE rows.

    Parameters
    ----------
    state : STATE rows (docs/files.md columns).
    header : ``date`` and ``mode0`` are used when present.
    fast_recorded_s : seconds of fast data recorded.
    align_start_t_s : navigation time of the start of alignment (negative); default from
        the alignment rows' ``t_s - mtime_s``.
    """
    h = header or {}
    t = _col(state, "t_s", float)
    nav = _nav_mask(state)
    align = ~nav
    mode = "?"
    if _has(state, "tetrad") and nav.any():
        mode = "Tetrad" if bool(_col(state, "tetrad")[nav][-1]) else "Triad"
    elif "mode0" in h:
        mode = "Tetrad" if int(h["mode0"]) & 2 else "Triad"
    if align.any() and _has(state, "heading_deg"):
        align_heading = float(_col(state, "heading_deg")[align][-1])
    else:
        align_heading = np.nan
    align_start = align_start_t_s
    if align_start is None and align.any():
        mt = _col(state, "mtime_s")[align] if _has(state, "mtime_s") else None
        align_start = float(np.median(t[align] - mt)) if mt is not None else float(t[align][0] - SLOW_BLOCK_ALIGN_S)
    align_min = (0.0 - float(align_start)) / 60.0 if align_start is not None else np.nan
    nav_dur = float(t[nav][-1]) if nav.any() else 0.0
    flight = 0.0
    if nav.any() and _has(state, "alt_m", "vn_mps", "ve_mps"):
        alt = _col(state, "alt_m")
        alt0 = float(alt[align][-1]) if align.any() else float(alt[nav][0])
        speed = np.hypot(_col(state, "vn_mps"), _col(state, "ve_mps"))
        air = nav & ((alt - alt0 > AIRBORNE_ALT_M) | (speed > AIRBORNE_SPEED_MPS))
        if air.any():
            flight = float(t[air][-1] - t[air][0])
    row = final_mark(state)
    nan = np.nan
    final_ref = "mark"
    if row is None:
        e = lab_final_errors(state, h)
        final_ref = "table" if e is not None else "none"
        if e is None:
            e = {"landmark": None, "t_s": nan, "dn_m": nan, "de_m": nan, "vn_mps": nan, "ve_mps": nan}
    else:
        e = mark_errors(state, row)
    vn, ve = e["vn_mps"], e["ve_mps"]
    return Performance(
        date=str(h.get("date", "")), mode=mode, align_heading_deg=align_heading,
        align_duration_min=align_min, nav_duration_s=nav_dur, flight_duration_s=flight,
        fast_recorded_s=float(fast_recorded_s), final_landmark=e["landmark"], final_t_s=e["t_s"],
        vn_err_ftps=vn / FTPS_MPS, ve_err_ftps=ve / FTPS_MPS, v_err_knots=float(np.hypot(vn, ve)) / KNOT_MPS,
        vn_err_knots=vn / KNOT_MPS, ve_err_knots=ve / KNOT_MPS,
        dn_err_nmi=e["dn_m"] / NMI_M, de_err_nmi=e["de_m"] / NMI_M,
        rss_err_nmi=float(np.hypot(e["dn_m"], e["de_m"])) / NMI_M, final_reference=final_ref,
    )


def _f(v, fmt):
    return "—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)


def _heading_0_360(h_deg: float, decimals: int) -> float:
    """A heading in [0, 360) as printed with ``decimals`` (-0.02 is 0.0, not -0.0 or 360.0)."""
    if not math.isfinite(h_deg):
        return h_deg
    h = round(float(h_deg) % 360.0, decimals)
    return 0.0 if h >= 360.0 else h + 0.0


PERF_COLUMNS = (
    ("Flight date", 10), ("Mode", 6), ("Align hdg, deg", 8), ("Align dur, min", 8),
    ("Nav dur, sec", 8), ("Flight dur, sec", 8), ("Gyro data rec, sec", 8),
    ("Final N vel err, ft/s", 8), ("Final E vel err, ft/s", 8), ("Final vel err, knots", 8),
    ("Final N vel err, knots", 8), ("Final E vel err, knots", 8),
    ("Final N pos err, n.mi.", 8), ("Final E pos err, n.mi.", 8), ("Final RSS pos err, n.mi.", 8),
)


def performance_table(p: Performance) -> str:
    """The performance line with a header, one column per report column."""
    vals = [
        p.date, p.mode, _f(_heading_0_360(p.align_heading_deg, 1), ".1f"), _f(p.align_duration_min, ".1f"),
        _f(p.nav_duration_s, ".0f"), _f(p.flight_duration_s, ".0f"), _f(p.fast_recorded_s, ".0f"),
        _f(p.vn_err_ftps, ".3f"), _f(p.ve_err_ftps, ".3f"), _f(p.v_err_knots, ".2f"),
        _f(p.vn_err_knots, ".2f"), _f(p.ve_err_knots, ".2f"),
        _f(p.dn_err_nmi, ".2f"), _f(p.de_err_nmi, ".2f"), _f(p.rss_err_nmi, ".2f"),
    ]
    lines = ["NAVIGATION PERFORMANCE (columns of the report's Tables 3, 5, 7 and 9)"]
    lines += [f"  {name:<26} {val:>12}" for (name, _), val in zip(PERF_COLUMNS, vals)]
    if p.final_reference == "table":
        lines.append(f"  final = end of navigation at t = {p.final_t_s:.0f} s, laboratory run: against the "
                     "table's surveyed position (header) and zero velocity")
    elif p.final_landmark is None:
        lines.append("  (no observer mark over a surveyed benchmark: final errors not available)")
    else:
        lines.append(f"  final = last observer mark over a surveyed benchmark: landmark {p.final_landmark} "
                     f"({landmark(p.final_landmark).name}) at t = {p.final_t_s:.0f} s")
    wide = " | ".join(vals)
    lines += ["", "  as one table row:", "  " + " | ".join(n for n, _ in PERF_COLUMNS), "  " + wide]
    return "\n".join(lines)


def marks_table(state: Rows) -> str:
    """Every observer mark: landmark, time, recorded velocity and position error."""
    if not _has(state, "event"):
        return "OBSERVER MARKS\n  (no event column)"
    event = _col(state, "event")
    rows = np.flatnonzero(event > 0)
    lines = ["OBSERVER MARKS", f"  {'t, s':>8} {'landmark':<12} {'VN, ft/s':>9} {'VE, ft/s':>9} "
             f"{'dN, n.mi.':>10} {'dE, n.mi.':>10} {'RSS, n.mi.':>10}"]
    if rows.size == 0:
        lines.append("  (none)")
    for i in rows:
        try:
            e = mark_errors(state, int(i))
        except KeyError:
            lines.append(f"  {_col(state, 't_s')[i]:8.0f} unknown landmark {int(event[i])}")
            continue
        lm = landmark(e["landmark"])
        note = "" if lm.surveyed else "  (visual landmark, approximate)"
        lines.append(f"  {e['t_s']:8.0f} {lm.short:<12} {e['vn_mps'] / FTPS_MPS:9.2f} {e['ve_mps'] / FTPS_MPS:9.2f} "
                     f"{e['dn_m'] / NMI_M:10.3f} {e['de_m'] / NMI_M:10.3f} {np.hypot(e['dn_m'], e['de_m']) / NMI_M:10.3f}{note}")
    return "\n".join(lines)


def history_rows(t_s: np.ndarray, every_s: float) -> np.ndarray:
    """Positions of the rows :func:`history_table` prints: one every ``every_s`` seconds."""
    t = np.asarray(t_s, dtype=float)
    if t.size == 0:
        return np.zeros(0, np.int64)
    grid = np.arange(np.ceil(t[0] / every_s) * every_s, t[-1] + 1e-9, every_s)
    return np.unique(np.clip(np.searchsorted(t, grid - 1e-6), 0, t.size - 1))


def utc_text(utc) -> str:
    """``HH:MM:SS.ss`` of a UTC time (numpy ``datetime64``, a ``datetime`` or a pandas
    Timestamp; hundredths truncated), "—" for None or NaT."""
    if utc is None:
        return "—"
    if isinstance(utc, np.datetime64):
        return "—" if np.isnat(utc) else np.datetime_as_string(utc, unit="ms")[11:22]
    if utc != utc:                      # pandas' NaT is not equal to itself
        return "—"
    return utc.strftime("%H:%M:%S.%f")[:11]


def history_table(state: Rows, every_s: float, selected: bool = False) -> str:
    """Attitude and range data every ``every_s`` seconds of navigation time (``selected``:
    ``state`` holds only the rows to print, chosen by :func:`history_rows`)."""
    t = _col(state, "t_s", float)
    if t.size == 0:
        return "ATTITUDE AND RANGE DATA\n  (no blocks)"
    idx = np.arange(t.size) if selected else history_rows(t, every_s)
    lines = [f"ATTITUDE AND RANGE DATA every {every_s:g} s",
             f"  {'t, s':>8} {'UTC':>11} {'lat, deg':>10} {'lon, deg':>11} {'alt, ft':>7} {'baro, ft':>8} "
             f"{'VN, ft/s':>8} {'VE, ft/s':>8} {'hdg, deg':>8} {'pitch':>6} {'roll':>6}  DME ranges (ch: n.mi. station)"]

    cols = {c: np.asarray(state[c]) for c in state}
    nan = np.full(t.size, np.nan)

    def col(name, scale=1.0):
        return cols[name].astype(float) * scale if name in cols else nan

    lat, lon = col("lat_deg"), col("lon_deg")
    alt, baro = col("alt_m", 1 / FT_M), col("baro_alt_m", 1 / FT_M)
    vn, ve = col("vn_mps", 1 / FTPS_MPS), col("ve_mps", 1 / FTPS_MPS)
    hdg, pitch, roll = col("heading_deg"), col("pitch_deg"), col("roll_deg")
    utc_col = state["utc"] if _has(state, "utc") else None
    if utc_col is not None and not isinstance(utc_col, np.ndarray):
        utc_col = list(utc_col)         # a frame's column: its own Timestamps (tz-aware)
    # the printed rows' values as Python numbers (formatted as the numpy ones would be)
    if utc_col is None:
        utc_s = ["—"] * idx.size
    elif isinstance(utc_col, np.ndarray) and utc_col.dtype.kind == "M":
        utc_s = ["—" if s == "NaT" else s[11:22] for s in np.datetime_as_string(utc_col[idx], unit="ms").tolist()]
    else:
        utc_s = [utc_text(utc_col[i]) for i in idx]
    t_l, lat, lon, alt, baro, vn, ve, hdg, pitch, roll = (
        v[idx].tolist() for v in (t, lat, lon, alt, baro, vn, ve, hdg, pitch, roll))
    dme_cols = [{f: cols[f"dme{k}_{f}"][idx].tolist() for f in ("valid", "freq_code", "freq_mhz", "channel", "range_m")}
                if f"dme{k}_valid" in cols else None for k in range(3)]
    stations: dict = {}                 # frequency code -> catalog station (a search of the catalog each)
    for r in range(idx.size):
        dme = []
        for d in dme_cols:
            if d is not None and bool(d["valid"][r]):
                code = int(d["freq_code"][r])
                if code not in stations:
                    stations[code] = station_by_code(code)
                st = stations[code]
                name = st.name if st else f"{d['freq_mhz'][r]:.2f} MHz"
                dme.append(f"{int(d['channel'][r])}: {d['range_m'][r] / NMI_M:.2f} {name}")
        lines.append(
            f"  {t_l[r]:8.0f} {utc_s[r]:>11} {lat[r]:10.5f} {lon[r]:11.5f} {alt[r]:7.0f} {baro[r]:8.0f} "
            f"{vn[r]:8.2f} {ve[r]:8.2f} {_heading_0_360(hdg[r], 2):8.2f} {pitch[r]:6.2f} {roll[r]:6.2f}  "
            + "; ".join(dme))
    return "\n".join(lines)


def _reasons(by_reason: dict | None) -> str:
    """" (reason: count; ...)" of rejected records (reasons may hold commas), or ""."""
    if not by_reason:
        return ""
    return " (" + "; ".join(f"{why}: {k}" for why, k in sorted(by_reason.items())) + ")"


def header_summary(header: dict | None, quality: dict) -> str:
    """The header summary and the decode counts."""
    lines = ["HEADER"]
    if not header:
        lines.append("  (no readable header: fast variables unnamed, UTC unknown)")
    else:
        h = header
        lines += [
            f"  flight {h.get('flight', '')!s:<16}  date {h.get('date', '')}  aircraft {h.get('aircraft', '')}  run {h.get('run', '')}",
            f"  mode at power-up: {h.get('mode0_text', '')}",
            f"  initial position {h.get('lat0_deg', float('nan')):.5f} deg, {h.get('lon0_deg', float('nan')):.5f} deg, "
            f"{h.get('alt0_m', float('nan')) / FT_M:.0f} ft",
        ]
        for ch in h.get("dme_channels", []):
            if ch.get("freq_code"):
                lines.append(f"  DME channel {ch['channel']}: {ch['freq_mhz']:.2f} MHz {ch.get('station') or '(no catalog station)'}")
        for s in h.get("schedule", []):
            if s["n"]:
                rate = f"{FRAMES_PER_BLOCK // max(s['d'], 1)} frames/s"
                lines.append(f"  fast schedule {s['index']}: from {s['start_s']} s, N={s['n']} D={s['d']} ({rate}): "
                             + " ".join(s["variables"]))
            else:
                lines.append(f"  fast schedule {s['index']}: from {s['start_s']} s, N=0: no fast data")
        cal = h.get("calibration", {})
        if cal:
            lines.append("  gyro bias comp, deg/hr: " + " ".join(f"{v:.4f}" for v in cal.get("gbias_deg_per_hr", [])))
            lines.append("  accel bias comp, ft/s^2: " + " ".join(f"{v:.6f}" for v in cal.get("abias_ftps2", [])))
            lines.append(f"  count weights: gyro {cal.get('gweight_arcsec', float('nan')):.6f} arcsec, "
                         f"accel {cal.get('aweight_ftps', float('nan')):.6f} ft/s")
        fail = h.get("failure") or {}
        if fail.get("type", "none") != "none":
            lines.append(f"  simulated failure: {fail['type']} on {fail['sensor']} {fail['index']}, "
                         f"magnitude {fail['magnitude']:g} {fail['unit']}, onset {fail['onset_s']:g} s")
    q = quality
    lines += [
        "",
        "DECODE",
        f"  data records used {q.get('records_used', 0)}, repaired {q.get('records_repaired', 0)}, "
        f"rejected {q.get('records_rejected', 0)}" + _reasons(q.get("rejected_by_reason")),
        f"  slow blocks {q.get('blocks', 0)} (alignment {q.get('blocks_align', 0)}, navigation {q.get('blocks_nav', 0)}), "
        f"lost {q.get('blocks_lost', 0)} in {q.get('gaps', 0)} gaps; slow words repaired {q.get('words_repaired', 0)} "
        f"({q.get('bits_repaired', 0)} bits)",
        f"  fast frames {q.get('fast_frames', 0)}; raw-sum spikes repaired {q.get('sum_spikes_repaired', 0)}"
        + (f", garbled frames of flagged records replaced {q['sum_garbled_replaced']}"
           if q.get("sum_garbled_replaced") else "") + "; "
        f"raw-sum gaps bridged {q.get('sum_gaps', 0)}, ambiguous {q.get('sum_gaps_ambiguous', 0)}",
        f"  observer marks {q.get('observer_marks', 0)}; noise records {q.get('noise_records', 0)}; "
        f"logical end of tape {'found' if q.get('logical_end', False) else 'MISSING'}",
        f"  value-suspect navigation rows (one-row spikes, q_value_suspect) {q.get('value_suspect', 0)}; "
        f"blocks with a suspect time {q.get('time_suspect', 0)}",
    ]
    return "\n".join(lines)
