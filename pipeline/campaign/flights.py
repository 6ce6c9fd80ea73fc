"""Every row of the campaign becomes a flight plan (``navsim.plans``).

:func:`plan_toml` builds the TOML text of the row's plan and :func:`plan_for` parses it
with :func:`navsim.plans.parse_plan`, so a campaign plan is validated by the one plan
parser and the text written to ``OUT/<flight_id>/plan.toml`` is the plan that flew.

How a row becomes a flight (docs/campaign.md, "How a row becomes a flight"):

* **Route** from the row's ``area`` (:data:`AREAS`): a start landmark, an outbound
  transit, a *work pattern* (the area's landmarks with a 360° turn over each, as the
  crews circled every landmark) repeated as often as the row's flight duration allows,
  an inbound transit and a landing on a landmark.  Waypoints are landmarks and DME
  stations of report Tables 1 and 2 (``reference.catalog``) or points between them.
* **Durations**: the alignment duration and heading of the row; the airborne time is the
  row's flight duration (``FLIGHT_FRACTION`` of the navigation when the report has none);
  the cruise speed and the number of work patterns are chosen so the airborne part lasts
  that long; the ground time before take-off and after landing makes up the rest of the
  navigation.  The estimate is then checked by flying the truth trajectory once
  (``navsim.truth.build.build_trajectory``, a fraction of a second) and the time on the
  ground after landing corrected, so the navigation lasts the row's ``nav_duration_s``
  to within the truth's 0.5-s knot spacing.
* **Aircraft, mode, date** of the row; start time of day :func:`start_utc`.
* **Calibration per year** (:func:`sensor_errors_for`): the laser-gyro bias
  compensations of report Table 18 (1977 values for the UH-1B year, 1978-80 values after
  the remounting), and from 1979 on the erratic skew accelerometer
  (:data:`ERRATIC_SKEW_ACCEL`) that made the program fly triad.
* **Malfunctions** (:data:`MALFUNCTIONS`) reproduced as hardware faults of the plan
  (``[[sensor_errors.faults]]``) or adverse alignment conditions.
* **Laboratory rows** (aircraft ``LAB``) are motion-table plans at the row's heading:
  static, or a 10-20-Hz stepped sweep for Table 14's "10-40-Hz motion" (the plan format
  limits the table to 20 Hz).

This module builds plans only; it imports no pipeline stage.
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
from dataclasses import dataclass

import numpy as np

from navsim.plans import MAX_SPEED_KT, Plan, parse_plan
from reference import catalog
from reference.campaign import CampaignRow
from tetradcore.errors import TetradError
from tetradcore.units import DEG_RAD

NMI_M = 1852.0
#: Airborne fraction of the navigation for rows without a flight duration (the median of
#: the 1977 rows that print both, 0.86).
FLIGHT_FRACTION = 0.86
MIN_GROUND_S = 60.0              #: least time on the ground after landing
PRE_TAKEOFF_S = (30.0, 300.0)    #: time on the skids before take-off: half the ground time, within these
TRANSIT_KT = 85.0                #: transit speed (UH-1 cruise)
WORK_KT = 70.0                   #: nominal speed of the work pattern between landmarks
MIN_KT = 40.0                    #: slowest cruise a plan uses
FASTEST_KT = 110.0               #: fastest cruise a plan uses (below navsim.plans.MAX_SPEED_KT)
TURN_RATE_DEG_S = 3.0            #: rate of the 360° turns over the landmarks (standard rate)
TAKEOFF_HOVER_S = 20.0           #: hover after take-off
#: Fixed airborne overheads of the time estimate, s: take-off (lift to the hover) and
#: the landing (glide slope, let-down) beyond the cruise distance.
TAKEOFF_S, LANDING_S = 58.0, 90.0
#: DME coverage: every waypoint is within this range of at least DME_MIN_STATIONS of
#: the Table 1 stations (line of sight at the route altitudes).
DME_RANGE_NMI, DME_MIN_STATIONS = 60.0, 3
FIRST_START_UTC_S = 16 * 3600.0  #: first take-off of a day, UTC (08:00 PST)
DAY_SPACING_S = 2.5 * 3600.0     #: between the flights of one day (F77-0728a, b, c)
LAB_FIRST_UTC_S = 15 * 3600.0    #: first laboratory run of a day
LAB_SPACING_S = 3600.0           #: between the runs of Table 13 (one an hour)
LAB_OFFSET_M = (-380.0, -820.0)  #: the Ames motion-simulator laboratory from Moffett A
VIBRATION_SWEEP_HZ = (10.0, 20.0, 1.0)   #: Table 14's 10-40-Hz motion, within the table's 20-Hz limit
VIBRATION_AMPLITUDE_DEG = 0.05
SPEED_FIT_ITERATIONS = 3          #: flights of the truth to fit the route's time
APPROACH_NMI = 1.5               #: last cruise point short of the landing landmark
APPROACH_ALT_FT = 1000.0         #: altitude of that point
APPROACH_KT = 50.0               #: approach speed of the land leg

#: Laser-gyro bias compensations, deg/hr, gyros x, y, z, skew (report Table 18): the 1977
#: values (the unusually large x compensation before the remounting) and those used from
#: 1978 to the end of the program.
GYRO_BIAS_COMP_DEG_PER_HR = {
    "1977": (0.16198, -0.0615, 0.0556, 0.0195),
    "1978-80": (-0.003, -0.0844, 0.1024, 0.0195),
}
#: The erratic skew accelerometer of 1979-80 (text of the 1979 and 1980 sections: not
#: functioning properly, an erratic bias that could not be calibrated, left out by flying
#: triad): bias jumps at random times, rms level ft/s², from this date on.
ERRATIC_SKEW_ACCEL = {"from": _dt.date(1979, 1, 1), "magnitude": 0.01, "rate_per_hr": 3.0}


@dataclass(frozen=True)
class Waypoint:
    """A point of a route: a landmark (``to``), a DME station, or latitude/longitude."""

    to: str = ""
    station: str = ""
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    turn: bool = False           #: a 360° turn over the point after reaching it

    def position_deg(self) -> tuple[float, float]:
        if self.to:
            lm = catalog.landmark(self.to)
            return lm.lat_deg, lm.lon_deg
        if self.station:
            st = catalog.station(self.station)
            return st.lat_deg, st.lon_deg
        return self.lat_deg, self.lon_deg

    def target(self) -> dict:
        """The TOML keys of a leg flying to (or turning at) the point."""
        if self.to:
            return {"to": self.to}
        if self.station:
            return {"station": self.station}
        return {"lat_deg": self.lat_deg, "lon_deg": self.lon_deg}


def _lm(name, turn=False):
    return Waypoint(to=name, turn=turn)


def _st(name):
    """A DME station overflown (a plan turns only over landmarks)."""
    return Waypoint(station=name)


def _pt(lat, lon):
    return Waypoint(lat_deg=lat, lon_deg=lon)


@dataclass(frozen=True)
class Area:
    """A route template: where a row of that area starts, flies and lands."""

    key: str
    description: str
    start: str = "MOFFETT-A"
    out: tuple[Waypoint, ...] = ()
    work: tuple[Waypoint, ...] = ()
    back: tuple[Waypoint, ...] = ()
    land: str = "MOFFETT-A"
    altitude_ft: float = 2000.0
    lab: str = ""                 #: motion-table profile ("static", "vibration") for LAB areas


_DIABLO = _pt(37.40, -121.40)     # over the Diablo Range between the bay and Crows Landing
_SUNOL = _pt(37.55, -121.80)      # Sunol / Livermore gap, on the way to Stockton
#: Crows Landing: turns over two benchmarks with outlying points between them (the
#: benchmarks are 1-2 km apart, closer than a cruise at 70 kn can steer between).
_CROWS_WORK = (_lm("CROWS-MTR", True), _pt(37.48, -121.00), _lm("CROWS-R", True), _pt(37.32, -121.22))

#: The areas of the campaign file (Tables 3, 5 and 6 name them; 1979-80 rows fly the
#: program's most common route, the reservoirs triangle).  Stockton has no surveyed
#: landmark (the plan format starts and lands on landmarks), so the 1977 7/28 flights
#: "Ames-Stockton", "Stockton-Crows", "Stockton-Moffett" overfly the Stockton DME and
#: start or land at Crows Landing: Moffett -> Stockton -> Crows, Crows -> Stockton ->
#: Crows, Crows -> Stockton -> Moffett.
AREAS: dict[str, Area] = {a.key: a for a in (
    Area("south-bay", "Moffett -> San Jose DME -> Calaveras -> south bay -> Moffett",
         out=(_st("San Jose"),), work=(_lm("CALAVERAS", True), _pt(37.33, -121.80), _pt(37.30, -121.98)),
         back=(_st("Moffett Field"),), altitude_ft=2000.0),
    Area("moffett-area", "local patterns around Moffett Field, turns over benchmark D",
         work=(_pt(37.45, -122.05), _pt(37.45, -121.98), _pt(37.39, -121.98), _lm("MOFFETT-D", True)),
         back=(_pt(37.45, -122.02),), altitude_ft=1500.0),
    Area("ames-stockton", "Moffett -> Stockton DME -> Crows Landing",
         out=(_st("Stockton"),), land="CROWS-AP", altitude_ft=3000.0),
    Area("stockton-crows", "Crows Landing -> Stockton DME -> Crows Landing landmarks",
         start="CROWS-AP", out=(_st("Stockton"),), work=_CROWS_WORK, land="CROWS-N", altitude_ft=1500.0),
    Area("stockton-moffett", "Crows Landing -> Stockton DME -> Sunol -> Moffett",
         start="CROWS-N", out=(_st("Stockton"),), back=(_SUNOL, _st("Moffett Field")), altitude_ft=3000.0),
    Area("moffett-crows", "Moffett -> over the Diablo Range -> Crows Landing landmarks",
         out=(_st("San Jose"), _DIABLO), work=_CROWS_WORK, land="CROWS-AP", altitude_ft=4500.0),
    Area("crows-moffett", "Crows Landing landmarks -> over the Diablo Range -> Moffett",
         start="CROWS-AP", work=_CROWS_WORK[1:] + _CROWS_WORK[:1], back=(_DIABLO, _st("San Jose"), _st("Moffett Field")),
         altitude_ft=4500.0),
    Area("to-crows", "Moffett -> over the Diablo Range -> Crows Landing (turns over the landmarks)",
         out=(_st("San Jose"), _DIABLO), work=_CROWS_WORK, land="CROWS-AP", altitude_ft=4500.0),
    Area("triangle", "Moffett -> Calaveras -> San Antonio -> Del Valle (360 at each) -> Moffett DME -> Moffett",
         work=(_lm("CALAVERAS", True), _lm("SAN-ANTONIO", True), _lm("DEL-VALLE", True)),
         back=(_st("Moffett Field"),), altitude_ft=3500.0),
    Area("lab-static", "motion table at rest at the row's heading", lab="static"),
    Area("lab-heading-change", "motion table at rest (the plan format aligns at rest: the "
         "heading change during alignment is not reproduced)", lab="static"),
    Area("lab-vibration", "motion table, 10-20-Hz stepped pitch sweep (Table 14's 10-40-Hz motion "
         "within the table's 20-Hz limit)", lab="vibration"),
)}


# ------------------------------------------------------------------- malfunctions
#: Malfunction keys of the campaign file and what the plan does for each (docs/campaign.md).
#: Faults are ``[[sensor_errors.faults]]`` tables; ``alignment`` overrides the alignment;
#: ``onset_before_end_s`` sets the faults' onset that long before the navigation ends.
MALFUNCTIONS: dict[str, dict] = {
    # 1978 11/17, 12/7: the radar reference was invalid, so the report's large final
    # errors were measured against a bad reference; the text suspects electrical
    # interference and alignments in gusty wind for the poor 1978 triad flights: a gusty
    # alignment (0.3 deg rms rocking, 0.2 m/s^2), the part of that the plan can express.
    "invalid-radar": {
        "alignment": {"gust_deg": 0.3, "gust_mps2": 0.2},
    },
    # 1980 5/15 "malfunction": error growth > 15 kn, 29.6 n.mi. and 39.7 kn at the end of
    # 1.5 h.  A steady level-gyro drift eps gives a position error growing as R eps t
    # and a velocity error oscillating up to 2 R eps: 29.6 n.mi. in 5457 s is
    # eps = 0.32 deg/hr, and 2 R eps = 39 kn matches the final velocity too: an x-gyro bias
    # step of 0.35 deg/hr from the start of the navigation.
    "gyro-bias-step": {
        "faults": [{"kind": "bias", "sensor": "gyro", "index": 1, "onset_s": 0.0, "magnitude": 0.35}],
    },
    # 1980 5/21: a velocity jump at 600 s: an x accelerometer hard-over of 100 counts per
    # frame for 10 frames (0.25 s) = 10 ft/s along the sensor.
    "velocity-jump": {
        "faults": [{"kind": "hardover", "sensor": "accel", "index": 1, "onset_s": 600.0,
                    "end_s": 600.25, "magnitude": 100.0}],
    },
    # 1980 5/29: navigation lost, 2649 kn and 89 n.mi. at the end: a velocity growing
    # about linearly to 2649 kn covers 89 n.mi. in 2 x 89 / 2649 h = 4 min, so the failure
    # came minutes before the end; gyro parity 1422 counts: the skew gyro hard over
    # (500 counts per frame) for the last ``onset_before_end_s`` of the navigation.
    "failed-skew-gyro": {
        "onset_before_end_s": 300.0,
        "faults": [{"kind": "hardover", "sensor": "gyro", "index": 4, "onset_s": 0.0,
                    "magnitude": 500.0}],
    },
}


# --------------------------------------------------------------------- helpers
def _row_error(row: CampaignRow, column: str, problem: str) -> TetradError:
    where = f"{row.source or 'campaign'}: row {row.line}" if row.line else (row.source or "campaign")
    return TetradError(f"{where}: column {column}: {problem}")


def area_of(row: CampaignRow) -> Area:
    """The row's :class:`Area`; TetradError naming the file, row and column if unknown."""
    area = AREAS.get(row.area)
    if area is None:
        raise _row_error(row, "area", f"unknown area {row.area!r} (known: {', '.join(AREAS)})")
    if (row.aircraft == "LAB") != bool(area.lab):
        what = "a laboratory area" if area.lab else "a flight area"
        raise _row_error(row, "area", f"{row.area!r} is {what}, the row's aircraft is {row.aircraft}")
    return area


def _distance_nmi(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Great-circle distance on the sphere of mean radius (route sizing only)."""
    la1, lo1, la2, lo2 = (x * DEG_RAD for x in (*a, *b))
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2
    return 2 * 6371000.0 * math.asin(math.sqrt(h)) / NMI_M


def _path_nmi(points: list[tuple[float, float]]) -> float:
    return sum(_distance_nmi(p, q) for p, q in zip(points, points[1:]))


def start_utc(row: CampaignRow) -> str:
    """A plausible UTC start (power-up) for the row: the day's first flight at
    :data:`FIRST_START_UTC_S`, later flights of the day (id suffix b, c, ...)
    :data:`DAY_SPACING_S` apart; laboratory runs (suffix -1, -2, ...) an hour apart from
    :data:`LAB_FIRST_UTC_S`, moved earlier when needed so the run ends before midnight."""
    tail = row.flight_id.rsplit("-", 1)[-1]
    if tail.isdigit() and len(tail) < 4:          # L77-1207-3: run 3 of the day
        k = int(tail) - 1
    else:                                         # F77-0728b: second flight of the day
        k = ord(tail[-1]) - ord("a") if tail[-1].isalpha() else 0
    first, spacing = (LAB_FIRST_UTC_S, LAB_SPACING_S) if row.kind == "lab" else (FIRST_START_UTC_S, DAY_SPACING_S)
    t = first + spacing * k
    total = 60.0 * _align_min(row) + row.nav_duration_s + 600.0
    t = max(0.0, min(t, 86400.0 - total))
    t = math.floor(t / 60.0) * 60.0
    return f"{int(t // 3600):02d}:{int(t % 3600 // 60):02d}:00"


def _align_min(row: CampaignRow) -> float:
    """The row's alignment duration; 5 min (the preset of the later program) when blank."""
    return row.align_duration_min if math.isfinite(row.align_duration_min) else 5.0


def _heading_deg(row: CampaignRow) -> float:
    """The row's alignment heading; 0 when the report has none (1977 6/9, 6/10: 'X')."""
    return row.align_heading_deg if math.isfinite(row.align_heading_deg) else 0.0


def era(row: CampaignRow) -> str:
    """Calibration era of Table 18: ``1977`` (UH-1B year, before the remounting) or ``1978-80``."""
    return "1977" if row.year < 1978 else "1978-80"


def sensor_errors_for(row: CampaignRow) -> dict:
    """The ``[sensor_errors]`` table of the row: its year's calibration and its malfunction.

    Returns a dict of override keys (``gyro_bias_cal_deg_per_hr``) and ``faults`` (a list
    of fault tables): the erratic skew accelerometer from :data:`ERRATIC_SKEW_ACCEL`'s
    date on, the row's malfunction faults (:data:`MALFUNCTIONS`).
    """
    out: dict = {"gyro_bias_cal_deg_per_hr": list(GYRO_BIAS_COMP_DEG_PER_HR[era(row)])}
    faults = []
    if row.date >= ERRATIC_SKEW_ACCEL["from"]:
        faults.append({"kind": "erratic", "sensor": "accel", "index": 4, "onset_s": 0.0,
                       "magnitude": ERRATIC_SKEW_ACCEL["magnitude"],
                       "rate_per_hr": ERRATIC_SKEW_ACCEL["rate_per_hr"]})
    mal = _malfunction(row)
    for f in mal.get("faults", []):
        f = dict(f)
        if "onset_before_end_s" in mal:         # a failure timed from the end of the navigation
            f["onset_s"] = max(row.nav_duration_s - mal["onset_before_end_s"], 0.0)
        faults.append(f)
    if faults:
        out["faults"] = faults
    return out


def _malfunction(row: CampaignRow) -> dict:
    if not row.malfunction:
        return {}
    m = MALFUNCTIONS.get(row.malfunction)
    if m is None:
        raise _row_error(row, "malfunction",
                         f"unknown malfunction {row.malfunction!r} (known: {', '.join(MALFUNCTIONS)})")
    return m


# ------------------------------------------------------------------- route sizing
def _airborne_s(row: CampaignRow) -> float:
    """Airborne time the route must last: the row's flight duration, or
    :data:`FLIGHT_FRACTION` of the navigation when there is none; at most the navigation
    less :data:`MIN_GROUND_S` and the least pre-take-off wait."""
    t = row.flight_duration_s if math.isfinite(row.flight_duration_s) else FLIGHT_FRACTION * row.nav_duration_s
    return min(t, row.nav_duration_s - MIN_GROUND_S - PRE_TAKEOFF_S[0])


def _route(area: Area, n_work: int) -> list[Waypoint]:
    """The waypoints flown: out, ``n_work`` work patterns, back, and an approach point
    :data:`APPROACH_NMI` short of the landing landmark (the land leg flies the last of
    the way at its approach speed)."""
    pts = list(area.out) + list(area.work) * n_work + list(area.back)
    start = catalog.landmark(area.start)
    last = pts[-1].position_deg() if pts else (start.lat_deg, start.lon_deg)
    pts.append(_approach_point(last, area.land))
    return pts


def _approach_point(prev_deg: tuple[float, float], land: str) -> Waypoint:
    """The point :data:`APPROACH_NMI` from landmark ``land`` towards ``prev_deg``
    (flat-earth offset: a few km)."""
    lm = catalog.landmark(land)
    d = _distance_nmi(prev_deg, (lm.lat_deg, lm.lon_deg))
    f = APPROACH_NMI / d if d > APPROACH_NMI else 1.0
    return _pt(round(lm.lat_deg + f * (prev_deg[0] - lm.lat_deg), 5),
               round(lm.lon_deg + f * (prev_deg[1] - lm.lon_deg), 5))


def _fit_route(area: Area, airborne_s: float, speed_scale: float = 1.0) -> tuple[int, float, float]:
    """``(n_work, transit_kt, work_kt)``: how many work patterns, at what speeds, make
    the airborne time ``airborne_s``: distances over speeds, plus the turns and the
    take-off and landing overheads; ``speed_scale`` corrects the speeds for what the
    estimate leaves out (accelerations, the pursuit steering's curves)."""
    start = catalog.landmark(area.start)
    p0 = (start.lat_deg, start.lon_deg)
    transit = [p0] + [w.position_deg() for w in area.out]
    d_out = _path_nmi(transit)
    last_out = transit[-1]
    loop = [w.position_deg() for w in area.work]
    land = catalog.landmark(area.land)
    d_back = _path_nmi([loop[-1] if loop else last_out] + [w.position_deg() for w in area.back]
                       + [(land.lat_deg, land.lon_deg)])
    d_in = _distance_nmi(last_out, loop[0]) if loop else 0.0
    d_loop = _path_nmi(loop + loop[:1]) if loop else 0.0
    turns_fixed = sum(w.turn for w in area.out + area.back)
    turns_loop = sum(w.turn for w in area.work)
    turn_s = 360.0 / TURN_RATE_DEG_S
    fixed_s = TAKEOFF_S + TAKEOFF_HOVER_S + LANDING_S + turns_fixed * turn_s
    best = None
    for n in (range(1, 40) if loop else (0,)):
        d_work = d_in + (n * d_loop - (_distance_nmi(loop[-1], loop[0]) if loop else 0.0))
        t_left = airborne_s - fixed_s - n * turns_loop * turn_s
        if t_left <= 0:
            break
        d_transit = d_out + d_back
        # transit at TRANSIT_KT scaled with the work speed so both fit the time left
        scale = (d_transit / TRANSIT_KT + d_work / WORK_KT) * 3600.0 / t_left * speed_scale
        v_t, v_w = TRANSIT_KT * scale, WORK_KT * scale
        v_t, v_w = min(max(v_t, MIN_KT), FASTEST_KT), min(max(v_w, MIN_KT), FASTEST_KT)
        cost = abs(math.log(scale))
        if best is None or cost < best[0]:
            best = (cost, n, v_t, v_w)
    if best is None:                      # no time for a single pattern: fly it once, fast
        return (1 if loop else 0), FASTEST_KT, FASTEST_KT
    return best[1], best[2], best[3]


# ----------------------------------------------------------------------- the plan
def _flight_doc(row: CampaignRow, area: Area, speed_scale: float) -> dict:
    """The plan document of a flight row, its ground time after landing estimated."""
    airborne = _airborne_s(row)
    ground = row.nav_duration_s - airborne
    pre = min(max(ground / 2.0, PRE_TAKEOFF_S[0]), PRE_TAKEOFF_S[1])
    n_work, v_t, v_w = _fit_route(area, airborne, speed_scale)
    alt = area.altitude_ft
    legs: list[dict] = [{"type": "ground", "duration_s": round(pre, 1)},
                        {"type": "takeoff"},
                        {"type": "hover", "duration_s": TAKEOFF_HOVER_S}]
    work_ids = set(range(len(area.out), len(area.out) + n_work * len(area.work)))
    route = _route(area, n_work)
    for k, w in enumerate(route):
        speed = v_w if k in work_ids else v_t
        last = k == len(route) - 1               # the approach point: down to 1000 ft
        leg = {"type": "cruise", **w.target(), "speed_kt": round(min(speed, MAX_SPEED_KT), 1),
               "altitude_ft": min(alt, APPROACH_ALT_FT) if last else alt}
        if w.to:
            leg["mark"] = True
        legs.append(leg)
        if w.turn:
            legs.append({"type": "turn360", "at": w.to, "direction": "right" if k % 2 else "left",
                         "rate_deg_s": TURN_RATE_DEG_S})
    ground_after_s = max(ground - pre, MIN_GROUND_S)
    legs.append({"type": "land", "at": area.land, "approach_kt": APPROACH_KT,
                 "duration_s": round(max(ground_after_s, 0.0), 1)})
    return _common_doc(row, area, legs)


def _lab_doc(row: CampaignRow, area: Area) -> dict:
    nav = row.nav_duration_s
    if area.lab == "vibration":
        f0, f1, df = VIBRATION_SWEEP_HZ
        n = int(round((f1 - f0) / df)) + 1
        legs = [{"type": "sweep", "axes": ["pitch"], "f_start_hz": f0, "f_stop_hz": f1, "step_hz": df,
                 "dwell_s": round(nav / n, 3), "amplitude_deg": VIBRATION_AMPLITUDE_DEG}]
    else:
        legs = [{"type": "static", "duration_s": nav}]
    doc = _common_doc(row, area, legs)
    doc["start_offset_m"] = list(LAB_OFFSET_M)
    doc["alignment"]["rotor"] = False
    return doc


def _common_doc(row: CampaignRow, area: Area, legs: list[dict]) -> dict:
    alignment = {"duration_s": round(60.0 * _align_min(row), 1), "heading_deg": _heading_deg(row)}
    if row.aircraft != "LAB":
        alignment["rotor"] = True
    mal = _malfunction(row)
    alignment.update(mal.get("alignment", {}))
    doc = {
        "name": row.flight_id,
        "description": f"{row.flight_id} (report Table {row.table}): {area.description}",
        "date": row.date.isoformat(),
        "start_utc": start_utc(row),
        "aircraft": row.aircraft,
        "flight": row.flight_id,
        "start": area.start,
        "alignment": alignment,
        "runs": [{"mode": row.mode}],
        "sensor_errors": sensor_errors_for(row),
        "legs": legs,
    }
    return doc


def _doc_for(row: CampaignRow) -> dict:
    area = area_of(row)
    if area.lab:
        return _lab_doc(row, area)
    # fly the truth and correct the time on the ground after landing; when the route
    # took longer than the ground time can absorb, speed up and fly again
    scale = 1.0
    airborne = _airborne_s(row)
    for _ in range(SPEED_FIT_ITERATIONS):
        doc = _flight_doc(row, area, scale)
        nav_s = _truth_nav_s(doc, row)
        land = doc["legs"][-1]
        after = land["duration_s"] + row.nav_duration_s - nav_s
        if after >= MIN_GROUND_S / 2:
            break
        flown = airborne + (nav_s - row.nav_duration_s)
        scale *= flown / airborne
    land["duration_s"] = round(max(after, 0.0), 1)
    return doc


def _truth_nav_s(doc: dict, row: CampaignRow) -> float:
    from navsim.truth.build import build_trajectory

    plan = parse_plan(tomllib.loads(dump_toml(doc)), f"{row.flight_id}/plan.toml", name=row.flight_id)
    return float(build_trajectory(plan, np.random.default_rng(0)).t_end_s)


def plan_toml(row: CampaignRow) -> str:
    """The row's flight plan as TOML text (the format of docs/navsim.md)."""
    head = (f"# {row.flight_id}: generated by pipeline.campaign.flights from the campaign file\n"
            f"# ({row.source or 'campaign'}, row {row.line}; report Table {row.table}).\n")
    return head + dump_toml(_doc_for(row))


def plan_for(row: CampaignRow, *, source: str = "") -> Plan:
    """The row's flight plan, parsed and validated by :func:`navsim.plans.parse_plan`.

    Raises
    ------
    TetradError
        An unknown area or malfunction (naming the campaign file, row and column), or
        a plan the parser refuses.
    """
    text = plan_toml(row)
    return parse_plan(tomllib.loads(text), source or f"{row.flight_id}/plan.toml", name=row.flight_id)


def route_points_deg(plan: Plan) -> list[tuple[float, float]]:
    """Start and leg targets of a flight plan, degrees (for coverage checks)."""
    pts = [(plan.start_lat_rad / DEG_RAD, plan.start_lon_rad / DEG_RAD)]
    pts += [(leg.target[0] / DEG_RAD, leg.target[1] / DEG_RAD) for leg in plan.legs if leg.target is not None]
    return pts


def dme_stations_in_range(lat_deg: float, lon_deg: float) -> int:
    """How many Table 1 stations lie within :data:`DME_RANGE_NMI` of a point."""
    return sum(_distance_nmi((lat_deg, lon_deg), (s.lat_deg, s.lon_deg)) <= DME_RANGE_NMI
               for s in catalog.stations())


# ------------------------------------------------------------------------ TOML out
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"not a finite number: {v!r}")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def dump_toml(doc: dict, prefix: str = "") -> str:
    """TOML text of a plan document: scalars and arrays of scalars, tables, arrays of
    tables (the subset plans use; a round trip through ``tomllib`` gives ``doc``)."""
    scalars, tables, arrays = [], [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            scalars.append(f"{k} = {_toml_value(v)}")
    out = "\n".join(scalars) + ("\n" if scalars else "")
    for k, v in tables:
        name = f"{prefix}{k}"
        out += f"\n[{name}]\n" + dump_toml(v, prefix=f"{name}.")
    for k, items in arrays:
        name = f"{prefix}{k}"
        for item in items:
            out += f"\n[[{name}]]\n" + dump_toml(item, prefix=f"{name}.")
    return out


