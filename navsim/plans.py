"""Flight plans: TOML files describing a flight or a motion-table profile.

A plan names where the aircraft starts, how it aligns, and the legs it flies; it also
carries what later pieces need (run modes, the fast-recording schedule, a simulated
failure, sensor-error overrides).  The format is documented in docs/navsim.md.

:func:`load_plan` takes a built-in name or a path.  The built-in plans are the TOML
files of the package folder ``navsim/plans/`` (:func:`builtin_plans` lists them, the
default ``triangle`` first): a file dropped there is a new built-in plan.  Any problem
raises :class:`PlanError`, one line naming the file, the place (leg number and type, or
table) and the problem.

Examples
--------
>>> p = load_plan("triangle")
>>> p.aircraft, p.legs[0].type
('UH-1H', 'ground')
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from navsim.sensors import SensorErrors, parse_fault
from navsim.timecode import parse_utc
from reference import catalog
from tapeformat.layout import DECIMATIONS, FAST_BY_NAME, MAX_FAST_N, N_SCHED
from tetradcore.earth import radii_m
from tetradcore.errors import TetradError
from tetradcore.units import DEG_RAD, FRAMES_PER_BLOCK, FT_M, KNOT_MPS, WORDS_PER_SECOND

DEFAULT_PLAN = "triangle"        #: the default flight
PLAN_SUFFIX = ".toml"            #: file suffix of a plan
AIRCRAFT = ("UH-1H", "UH-1B", "LAB")
FLIGHT_LEGS = ("ground", "takeoff", "hover", "climb", "descend", "cruise", "turn360", "land")
LAB_LEGS = ("static", "sine", "sweep")
TABLE_LIMIT_DEG = 15.0          #: motion-table gimbal limit, each axis (report appendix D)
MAX_ALT_FT = 10000.0            #: highest altitude a plan may ask for
MAX_SPEED_KT = 120.0            #: UH-1H cruise limit used for validation
MAX_PLAN_BYTES = 1 << 20        #: a plan file larger than this is refused (plans are a few kB)
MAX_NESTING = 16                #: deepest nesting of arrays / inline tables a plan may use
MAX_KEY_PARTS = 8               #: most parts of a dotted key or table name
MAX_RUNS = 16                   #: most runs one tape may hold ([[runs]])

#: Largest value of a sensor-error parameter, by the ending of its name (its unit): far
#: beyond any real instrument, so a typing slip such as ``gyro_arw = 1e300`` is refused.
SENSOR_ERROR_LIMITS = (
    ("_deg_per_hr", 1000.0), ("_deg_per_rthr", 10.0), ("_ug_per_rthz", 1e5), ("_ug", 1e5),
    ("_ppm", 1e5), ("_arcsec", 3600.0), ("_tau_s", 1e7), ("_jitter_s", 0.01), ("_skew_s", 0.01),
    ("warmup_s", 86400.0), ("_count_ftps", 1.0), ("_hz", 5000.0), ("_residual", 1.0),
)
#: Default 2/rev linear vibration at the sensor assembly, g per axis: the UH-1B
#: installation of 1977 shook the accelerometers harder (docs/navsim.md, "Parity residual")
LINEAR_G_BY_AIRCRAFT = {"UH-1H": 0.08, "UH-1B": 0.2, "LAB": 0.0}
RUN_MODES = ("tetrad", "triad")
FAIL_KINDS = ("bias", "scale", "open", "hardover")
FAULT_KINDS = ("bias", "scale", "open", "hardover", "erratic")


class PlanError(TetradError):
    """A bad flight plan: one line naming the file, the place and the problem."""


@dataclass
class Alignment:
    """Ground alignment before navigation (CPU1 runs it at 20 Hz)."""

    duration_s: float = 300.0
    heading_rad: float = 0.0
    rotor: bool = True            #: rotor turning (2/rev vibration on the skids)
    gust_deg: float = 0.01        #: rms rocking of the airframe by gusts on the skids, deg
    gust_mps2: float = 0.01       #: rms linear gust acceleration on the skids, m/s²


@dataclass
class Vibration:
    """Rotor-induced vibration: 2/rev at ``rotor_hz`` on all axes, weaker 4/rev."""

    rotor_hz: float = 10.5        #: 2/rev frequency, Hz
    angular_deg_s: float = 0.5    #: 2/rev angular-rate amplitude per axis in flight, deg/s (strong: report Fig. 30)
    linear_g: float = 0.08        #: 2/rev linear-acceleration amplitude per axis in flight, g
    four_per_rev: float = 0.3     #: 4/rev amplitude relative to 2/rev
    ground_ratio: float = 0.4     #: amplitude on the ground with the rotor turning, relative


@dataclass
class Turbulence:
    """Seeded turbulence: sums of random-phase sinusoids (analytic)."""

    attitude_deg: float = 0.25    #: rms attitude disturbance per axis in flight, deg
    linear_mps2: float = 0.25     #: rms linear acceleration per axis in flight, m/s²
    components: int = 6           #: sinusoids (shared frequencies, per-axis phases)
    band_hz: tuple[float, float] = (0.05, 1.5)
    break_hz: float = 0.2         #: attitude response rolls off above this frequency, Hz


@dataclass
class Leg:
    """One leg of a plan; ``params`` holds the validated SI values of its keys."""

    index: int                    #: 1-based, as in error messages
    type: str
    params: dict[str, Any]
    target: tuple[float, float, float] | None = None   #: lat_rad, lon_rad, alt_m of a point
    landmark: int | None = None   #: landmark number of the target (docs/format.md section 8)
    mark: bool = False            #: observer mark over the target


@dataclass
class Run:
    mode: str = "tetrad"


@dataclass
class FastEntry:
    """One fast-recording schedule entry (tape specification header SCHED)."""

    start_s: float
    decimation: int
    variables: list[str]


@dataclass
class SimFailure:
    """The failure CPU1 simulates in software (tape specification FAILSEL/FAILMAG/FAILT).

    ``magnitude``: bias step deg/hr (gyro) or ft/s² (accelerometer); scale-factor step
    dimensionless; hard-over counts per 40-Hz frame.
    """

    kind: str
    sensor: str
    index: int
    magnitude: float
    onset_s: float


@dataclass
class Plan:
    """A parsed, validated flight plan."""

    name: str
    source: str
    aircraft: str
    date: _dt.date
    start_utc: str                #: UTC time of day at the start of the run (alignment)
    flight_id: str
    start_lat_rad: float
    start_lon_rad: float
    start_alt_m: float            #: ground elevation at the start point
    start_landmark: int | None
    alignment: Alignment
    legs: list[Leg]
    description: str = ""
    vibration: Vibration = field(default_factory=Vibration)
    turbulence: Turbulence = field(default_factory=Turbulence)
    runs: list[Run] = field(default_factory=lambda: [Run()])
    fast: list[FastEntry] = field(default_factory=list)
    failure: SimFailure | None = None
    sensor_errors: dict[str, Any] = field(default_factory=dict)
    sensor_faults: list[dict[str, Any]] = field(default_factory=list)
    raw: dict = field(default_factory=dict)

    @property
    def start_utc_s(self) -> float:
        """UTC seconds of day at the start of the run (power-up, start of alignment)."""
        return parse_utc(self.start_utc)


# ----------------------------------------------------------------------------- parsing
class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def err(self, where: str, problem: str) -> PlanError:
        return PlanError(f"{self.source}: {where}: {problem}")


def _num(ctx, where, tab, key, default=None, *, lo=None, hi=None, positive=False,
         nonneg=False, required=False):
    if key not in tab:
        if required:
            raise ctx.err(where, f"missing '{key}'")
        return default
    v = tab[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ctx.err(where, f"'{key}' must be a number, got {v!r}")
    v = float(v)
    if positive and v <= 0:
        raise ctx.err(where, f"'{key}' must be positive, got {v:g}")
    if nonneg and v < 0:
        raise ctx.err(where, f"'{key}' must not be negative, got {v:g}")
    if lo is not None and v < lo:
        raise ctx.err(where, f"'{key}' = {v:g} is below {lo:g}")
    if hi is not None and v > hi:
        raise ctx.err(where, f"'{key}' = {v:g} is above {hi:g}")
    return v


def _check_keys(ctx, where, tab, allowed):
    extra = sorted(set(tab) - set(allowed))
    if extra:
        raise ctx.err(where, f"unknown key '{extra[0]}' (allowed: {', '.join(sorted(allowed))})")


def _landmark(ctx, where, key):
    try:
        return catalog.landmark(key)
    except KeyError:
        known = ", ".join(lm.short for lm in catalog.landmarks())
        raise ctx.err(where, f"unknown landmark {key!r} (known: {known})") from None


def _point(ctx, where, tab, name_key):
    """A target: landmark (name/number), DME station, or lat_deg/lon_deg."""
    if name_key in tab:
        lm = _landmark(ctx, where, tab[name_key])
        return (lm.lat_deg * DEG_RAD, lm.lon_deg * DEG_RAD, lm.alt_m), lm.number
    if "station" in tab:
        try:
            st = catalog.station(str(tab["station"]))
        except KeyError:
            raise ctx.err(where, f"unknown DME station {tab['station']!r}") from None
        return (st.lat_deg * DEG_RAD, st.lon_deg * DEG_RAD, st.alt_m), None
    if "lat_deg" in tab or "lon_deg" in tab:
        lat = _num(ctx, where, tab, "lat_deg", required=True, lo=-89.0, hi=89.0)
        lon = _num(ctx, where, tab, "lon_deg", required=True, lo=-180.0, hi=360.0)
        elev = _num(ctx, where, tab, "elev_ft", 0.0) * FT_M
        return (lat * DEG_RAD, lon * DEG_RAD, elev), None
    raise ctx.err(where, f"needs a target: '{name_key}' (landmark), 'station' or lat_deg/lon_deg")


_COMMON = {"type", "note"}
_LEG_KEYS = {
    "ground": {"duration_s"},
    "takeoff": {"hover_ft", "rate_fpm"},
    "hover": {"duration_s"},
    "climb": {"altitude_ft", "rate_fpm"},
    "descend": {"altitude_ft", "rate_fpm"},
    "cruise": {"to", "station", "lat_deg", "lon_deg", "elev_ft", "speed_kt", "altitude_ft",
               "rate_fpm", "mark"},
    "turn360": {"at", "direction", "rate_deg_s", "mark"},
    "land": {"at", "station", "lat_deg", "lon_deg", "elev_ft", "approach_kt", "mark", "duration_s"},
    "static": {"duration_s"},
    "sine": {"axes", "freq_hz", "amplitude_deg", "duration_s"},
    "sweep": {"axes", "f_start_hz", "f_stop_hz", "step_hz", "dwell_s", "amplitude_deg",
              "rate_limit_deg_s"},
}


def _parse_leg(ctx, i, tab, lab: bool) -> Leg:
    if not isinstance(tab, dict):
        raise ctx.err(f"leg {i}", "must be a table ([[legs]])")
    typ = tab.get("type")
    allowed = LAB_LEGS if lab else FLIGHT_LEGS
    if typ not in _LEG_KEYS:
        raise ctx.err(f"leg {i}", f"unknown leg type {typ!r} (allowed: {', '.join(allowed)})")
    where = f"leg {i} ({typ})"
    if typ not in allowed:
        what = "the motion table (aircraft LAB)" if lab else "aircraft other than LAB"
        raise ctx.err(where, f"leg type not available for {what} (allowed: {', '.join(allowed)})")
    _check_keys(ctx, where, tab, _LEG_KEYS[typ] | _COMMON)
    P: dict[str, Any] = {}
    leg = Leg(i, typ, P)
    if "mark" in tab:
        if not isinstance(tab["mark"], bool):
            raise ctx.err(where, f"'mark' must be true or false, got {tab['mark']!r}")
        leg.mark = tab["mark"]
    if typ in ("ground", "hover", "static"):
        P["duration_s"] = _num(ctx, where, tab, "duration_s", required=True, positive=True)
    elif typ == "takeoff":
        P["hover_m"] = _num(ctx, where, tab, "hover_ft", 10.0, positive=True, hi=100.0) * FT_M
        P["rate_mps"] = _num(ctx, where, tab, "rate_fpm", 300.0, positive=True, hi=3000.0) * FT_M / 60
    elif typ in ("climb", "descend"):
        P["alt_m"] = _num(ctx, where, tab, "altitude_ft", required=True, nonneg=True, hi=MAX_ALT_FT) * FT_M
        P["rate_mps"] = _num(ctx, where, tab, "rate_fpm", 800.0, positive=True, hi=3000.0) * FT_M / 60
    elif typ == "cruise":
        leg.target, leg.landmark = _point(ctx, where, tab, "to")
        P["speed_mps"] = _num(ctx, where, tab, "speed_kt", required=True, positive=True,
                              hi=MAX_SPEED_KT) * KNOT_MPS
        if "altitude_ft" in tab:
            P["alt_m"] = _num(ctx, where, tab, "altitude_ft", nonneg=True, hi=MAX_ALT_FT) * FT_M
        P["rate_mps"] = _num(ctx, where, tab, "rate_fpm", 800.0, positive=True, hi=3000.0) * FT_M / 60
    elif typ == "turn360":
        leg.target, leg.landmark = _point(ctx, where, tab, "at")
        d = tab.get("direction", "right")
        if d not in ("left", "right"):
            raise ctx.err(where, f"'direction' must be 'left' or 'right', got {d!r}")
        P["sign"] = 1.0 if d == "right" else -1.0
        P["rate_rad_s"] = _num(ctx, where, tab, "rate_deg_s", 3.0, positive=True, hi=10.0) * DEG_RAD
        leg.mark = tab.get("mark", True)
    elif typ == "land":
        leg.target, leg.landmark = _point(ctx, where, tab, "at")
        P["approach_mps"] = _num(ctx, where, tab, "approach_kt", 60.0, positive=True,
                                 hi=MAX_SPEED_KT) * KNOT_MPS
        P["duration_s"] = _num(ctx, where, tab, "duration_s", 30.0, nonneg=True)
        leg.mark = tab.get("mark", True)
    elif typ == "sine":
        P["axes"] = _axes(ctx, where, tab)
        P["freq_hz"] = _num(ctx, where, tab, "freq_hz", required=True, positive=True, hi=20.0)
        P["amplitude_rad"] = _amplitude(ctx, where, tab) * DEG_RAD
        P["duration_s"] = _num(ctx, where, tab, "duration_s", required=True, positive=True)
    elif typ == "sweep":
        P["axes"] = _axes(ctx, where, tab)
        f0 = _num(ctx, where, tab, "f_start_hz", 1.0, positive=True, hi=20.0)
        f1 = _num(ctx, where, tab, "f_stop_hz", 10.0, positive=True, hi=20.0)
        if f1 < f0:
            raise ctx.err(where, f"'f_stop_hz' ({f1:g}) is below 'f_start_hz' ({f0:g})")
        P["f_start_hz"], P["f_stop_hz"] = f0, f1
        P["step_hz"] = _num(ctx, where, tab, "step_hz", 1.0, positive=True)
        P["dwell_s"] = _num(ctx, where, tab, "dwell_s", 20.0, positive=True)
        P["amplitude_rad"] = _amplitude(ctx, where, tab) * DEG_RAD
        P["rate_limit_rad_s"] = _num(ctx, where, tab, "rate_limit_deg_s", 20.0, positive=True) * DEG_RAD
    return leg


def _axes(ctx, where, tab):
    axes = tab.get("axes", ["pitch"])
    if isinstance(axes, str):
        axes = [axes]
    if not axes or any(a not in ("roll", "pitch", "yaw") for a in axes) or len(set(axes)) != len(axes):
        raise ctx.err(where, f"'axes' must list distinct axes from roll, pitch, yaw, got {axes!r}")
    return list(axes)


def _amplitude(ctx, where, tab):
    a = _num(ctx, where, tab, "amplitude_deg", required=True, positive=True)
    if a > TABLE_LIMIT_DEG:
        raise ctx.err(where, f"amplitude {a:g} deg exceeds the motion table's ±{TABLE_LIMIT_DEG:g} deg limit")
    return a


def _parse_date(ctx, v):
    if isinstance(v, _dt.date) and not isinstance(v, _dt.datetime):
        return v
    try:
        return _dt.date.fromisoformat(str(v))
    except ValueError:
        raise ctx.err("date", f"not a date (YYYY-MM-DD): {v!r}") from None


def parse_plan(doc: dict, source: str, name: str | None = None) -> Plan:
    """Validate a TOML document (already parsed) into a :class:`Plan`."""
    ctx = _Ctx(source)
    top = {"name", "description", "date", "start_utc", "aircraft", "flight", "start",
           "start_offset_m", "alignment", "vibration", "turbulence", "legs", "runs", "fast",
           "failure", "sensor_errors"}
    _check_keys(ctx, "top level", doc, top)
    aircraft = doc.get("aircraft", "UH-1H")
    if aircraft not in AIRCRAFT:
        raise ctx.err("aircraft", f"unknown aircraft {aircraft!r} (allowed: {', '.join(AIRCRAFT)})")
    lab = aircraft == "LAB"
    date = _parse_date(ctx, doc.get("date", "1979-06-01"))
    start_utc = str(doc.get("start_utc", "17:00:00"))
    try:
        parse_utc(start_utc)
    except ValueError as e:
        raise ctx.err("start_utc", str(e)) from None
    pname = str(doc.get("name", name or Path(source).stem))
    flight_id = str(doc.get("flight", pname.upper()))
    if len(flight_id) > 16:
        raise ctx.err("flight", f"identifier longer than 16 characters: {flight_id!r}")
    if "start" not in doc:
        raise ctx.err("start", "missing 'start' (a landmark name or number)")
    lm = _landmark(ctx, "start", doc["start"])
    lat0, lon0, alt0 = lm.lat_deg * DEG_RAD, lm.lon_deg * DEG_RAD, lm.alt_m
    start_lm: int | None = lm.number
    if "start_offset_m" in doc:
        off = doc["start_offset_m"]
        if (not isinstance(off, list) or len(off) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in off)):
            raise ctx.err("start_offset_m", f"must be [north_m, east_m], got {off!r}")
        if max(abs(off[0]), abs(off[1])) > 20000:
            raise ctx.err("start_offset_m", "offset larger than 20 km")
        rm, rn = radii_m(lat0)
        lat0, lon0 = lat0 + off[0] / (rm + alt0), lon0 + off[1] / ((rn + alt0) * math.cos(lat0))
        start_lm = None

    al = doc.get("alignment", {})
    _check_keys(ctx, "[alignment]", al, {"duration_s", "heading_deg", "rotor", "gust_deg", "gust_mps2"})
    alignment = Alignment(
        duration_s=_num(ctx, "[alignment]", al, "duration_s", 300.0, positive=True, hi=3600.0),
        heading_rad=_num(ctx, "[alignment]", al, "heading_deg", 0.0, lo=-360.0, hi=360.0) * DEG_RAD,
        rotor=bool(al.get("rotor", not lab)),
        gust_deg=_num(ctx, "[alignment]", al, "gust_deg", 0.0 if lab else 0.01, nonneg=True, hi=2.0),
        gust_mps2=_num(ctx, "[alignment]", al, "gust_mps2", 0.0 if lab else 0.01, nonneg=True, hi=2.0),
    )
    if "rotor" in al and not isinstance(al["rotor"], bool):
        raise ctx.err("[alignment]", "'rotor' must be true or false")
    if lab and alignment.rotor:
        raise ctx.err("[alignment]", "the motion table has no rotor ('rotor' must be false)")

    vib = doc.get("vibration", {})
    _check_keys(ctx, "[vibration]", vib, {"rotor_hz", "angular_deg_s", "linear_g", "four_per_rev", "ground_ratio"})
    vibration = Vibration(
        rotor_hz=_num(ctx, "[vibration]", vib, "rotor_hz", 10.5, positive=True, hi=40.0),
        angular_deg_s=_num(ctx, "[vibration]", vib, "angular_deg_s", 0.0 if lab else Vibration.angular_deg_s, nonneg=True, hi=10.0),
        linear_g=_num(ctx, "[vibration]", vib, "linear_g", 0.0 if lab else LINEAR_G_BY_AIRCRAFT[aircraft],
                      nonneg=True, hi=2.0),
        four_per_rev=_num(ctx, "[vibration]", vib, "four_per_rev", 0.3, nonneg=True, hi=2.0),
        ground_ratio=_num(ctx, "[vibration]", vib, "ground_ratio", 0.4, nonneg=True, hi=2.0),
    )
    tu = doc.get("turbulence", {})
    _check_keys(ctx, "[turbulence]", tu, {"attitude_deg", "linear_mps2", "components", "band_hz", "break_hz"})
    band = tu.get("band_hz", [0.05, 1.5])
    if (not isinstance(band, list) or len(band) != 2 or not all(isinstance(b, (int, float)) for b in band)
            or not 0 < band[0] < band[1] <= 5.0):
        raise ctx.err("[turbulence]", f"'band_hz' must be [low, high] with 0 < low < high <= 5, got {band!r}")
    ncomp = tu.get("components", 6)
    if not isinstance(ncomp, int) or isinstance(ncomp, bool) or not 0 <= ncomp <= 32:
        raise ctx.err("[turbulence]", f"'components' must be an integer 0-32, got {ncomp!r}")
    turbulence = Turbulence(
        attitude_deg=_num(ctx, "[turbulence]", tu, "attitude_deg", 0.0 if lab else Turbulence.attitude_deg, nonneg=True, hi=10.0),
        linear_mps2=_num(ctx, "[turbulence]", tu, "linear_mps2", 0.0 if lab else 0.25, nonneg=True, hi=10.0),
        components=ncomp, band_hz=(float(band[0]), float(band[1])),
        break_hz=_num(ctx, "[turbulence]", tu, "break_hz", Turbulence.break_hz, positive=True, hi=5.0))

    legs_doc = doc.get("legs", [])
    if not isinstance(legs_doc, list) or not legs_doc:
        raise ctx.err("legs", "a plan needs at least one [[legs]] entry")
    legs = [_parse_leg(ctx, i + 1, t, lab) for i, t in enumerate(legs_doc)]

    runs_doc = doc.get("runs", [{"mode": "tetrad"}])
    if not isinstance(runs_doc, list) or not runs_doc:
        raise ctx.err("runs", "must be a non-empty array of tables ([[runs]])")
    if len(runs_doc) > MAX_RUNS:
        raise ctx.err("runs", f"{len(runs_doc)} runs: a tape holds at most {MAX_RUNS}")
    runs = []
    for k, r in enumerate(runs_doc):
        where = f"run {k + 1}"
        if not isinstance(r, dict):
            raise ctx.err(where, "must be a table")
        _check_keys(ctx, where, r, {"mode"})
        m = r.get("mode", "tetrad")
        if m not in RUN_MODES:
            raise ctx.err(where, f"mode must be 'tetrad' or 'triad', got {m!r}")
        runs.append(Run(m))

    fast = _parse_fast(ctx, doc.get("fast", []))
    failure = _parse_failure(ctx, doc.get("failure"))
    errs, faults = _parse_sensor_errors(ctx, doc.get("sensor_errors", {}))
    return Plan(name=pname, source=source, aircraft=aircraft, date=date, start_utc=start_utc,
                flight_id=flight_id, start_lat_rad=lat0, start_lon_rad=lon0, start_alt_m=alt0,
                start_landmark=start_lm, alignment=alignment, legs=legs,
                description=str(doc.get("description", "")), vibration=vibration,
                turbulence=turbulence, runs=runs, fast=fast, failure=failure,
                sensor_errors=errs, sensor_faults=faults, raw=doc)


def _parse_fast(ctx, fast_doc):
    if not isinstance(fast_doc, list):
        raise ctx.err("fast", "must be an array of tables ([[fast]])")
    if len(fast_doc) > N_SCHED:
        raise ctx.err("fast", f"{len(fast_doc)} schedule entries; the header holds at most {N_SCHED}")
    out, prev = [], -1.0
    for k, e in enumerate(fast_doc):
        where = f"fast entry {k + 1}"
        if not isinstance(e, dict):
            raise ctx.err(where, "must be a table")
        _check_keys(ctx, where, e, {"start_s", "decimation", "variables"})
        start = _num(ctx, where, e, "start_s", 0.0, nonneg=True, hi=65535.0)
        if start <= prev:
            raise ctx.err(where, "start times must increase")
        prev = start
        d = e.get("decimation", 4)
        if d not in DECIMATIONS:
            raise ctx.err(where, f"decimation {d!r} not one of {', '.join(map(str, DECIMATIONS))}")
        names = e.get("variables", [])
        if not isinstance(names, list) or not 1 <= len(names) <= MAX_FAST_N:
            raise ctx.err(where, f"'variables' must list 1-{MAX_FAST_N} fast variables")
        for v in names:
            if str(v).lower() not in FAST_BY_NAME:
                raise ctx.err(where, f"unknown fast variable {v!r} (known: {', '.join(FAST_BY_NAME)})")
        words = 64 + FRAMES_PER_BLOCK * len(names) // d
        if words > WORDS_PER_SECOND:
            raise ctx.err(where, f"{len(names)} variables at decimation {d} need {words} words/s "
                                 f"(limit {WORDS_PER_SECOND})")
        out.append(FastEntry(start, int(d), [str(v).lower() for v in names]))
    return out


def _parse_failure(ctx, f):
    if f is None:
        return None
    where = "[failure]"
    if not isinstance(f, dict):
        raise ctx.err(where, "must be a table")
    _check_keys(ctx, where, f, {"kind", "sensor", "index", "magnitude", "onset_s"})
    kind = f.get("kind")
    if kind not in FAIL_KINDS:
        raise ctx.err(where, f"kind must be one of {', '.join(FAIL_KINDS)}, got {kind!r}")
    sensor = f.get("sensor")
    if sensor not in ("gyro", "accel"):
        raise ctx.err(where, f"sensor must be 'gyro' or 'accel', got {sensor!r}")
    idx = f.get("index")
    if idx not in (1, 2, 3, 4):
        raise ctx.err(where, f"index must be 1-4, got {idx!r}")
    mag = _num(ctx, where, f, "magnitude", 0.0 if kind == "open" else None, required=kind != "open")
    onset = _num(ctx, where, f, "onset_s", required=True, nonneg=True)
    return SimFailure(kind, sensor, int(idx), mag, onset)


def _parse_sensor_errors(ctx, tab):
    where = "[sensor_errors]"
    if not isinstance(tab, dict):
        raise ctx.err(where, "must be a table")
    tab = dict(tab)
    faults_doc = tab.pop("faults", [])
    known = SensorErrors.override_keys()
    out = {}
    for k, v in tab.items():
        if k not in known:
            raise ctx.err(where, f"unknown sensor-error parameter '{k}' (known: {', '.join(sorted(known))})")
        vals = v if isinstance(v, list) else [v]
        if (len(vals) not in (1, 4) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                              and math.isfinite(x) for x in vals)):
            raise ctx.err(where, f"'{k}' must be a number or a list of 4 numbers, got {v!r}")
        if known[k] and any(x < 0 for x in vals):
            raise ctx.err(where, f"'{k}' must not be negative")
        limit = next((lim for end, lim in SENSOR_ERROR_LIMITS if k.endswith(end)), None)
        if limit is not None and any(abs(x) > limit for x in vals):
            raise ctx.err(where, f"'{k}' = {v!r} is out of range (at most {limit:g} in magnitude)")
        out[k] = v
    faults = []
    if not isinstance(faults_doc, list):
        raise ctx.err(where, "'faults' must be an array of tables")
    for k, fd in enumerate(faults_doc):
        try:
            faults.append(parse_fault(fd))
        except ValueError as e:
            raise ctx.err(f"sensor fault {k + 1}", str(e)) from None
    return out, faults


def plans_folder() -> Traversable:
    """The package folder of the built-in plans (``navsim/plans/``)."""
    return resources.files("navsim").joinpath("plans")


def builtin_plans() -> tuple[str, ...]:
    """Names of the built-in plans: the stems of the TOML files in :func:`plans_folder`,
    the default plan (:data:`DEFAULT_PLAN`) first, then the others sorted by name."""
    names = sorted(e.name[: -len(PLAN_SUFFIX)] for e in plans_folder().iterdir()
                   if e.is_file() and e.name.endswith(PLAN_SUFFIX))
    return tuple(sorted(names, key=lambda n: n != DEFAULT_PLAN))


def plan_source(name_or_path: str | Path) -> tuple[str, str]:
    """``(TOML text, source name)`` of a built-in plan (by name) or a plan file (by path).

    The source name is ``NAME.toml`` for a built-in plan, the path otherwise.

    Raises
    ------
    PlanError
        Neither a built-in plan nor an existing file.
    """
    s = str(name_or_path)
    builtin = builtin_plans()
    if s in builtin:
        source = f"{s}{PLAN_SUFFIX}"
        return plans_folder().joinpath(source).read_text(), source
    p = Path(s)
    if not p.is_file():
        raise PlanError(f"{s}: no such plan file (built-in plans: {', '.join(builtin)})")
    size = p.stat().st_size
    if size > MAX_PLAN_BYTES:
        raise PlanError(f"{s}: {size} bytes: too large for a flight plan (at most {MAX_PLAN_BYTES})")
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PlanError(f"{s}: byte {exc.start}: not UTF-8 text ({exc.reason})") from None
    return text, str(p)


def check_structure(text: str, source: str) -> None:
    """Refuse, before parsing, a TOML text nested deeper than :data:`MAX_NESTING` or with
    dotted keys of more than :data:`MAX_KEY_PARTS` parts (the parser would recurse or
    build them without bound).  Strings and comments are skipped; one pass, linear."""
    depth, line, parts = 0, 1, 1
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "\"'":
            q3 = text[i:i + 3] == c * 3
            end = text.find(c * 3, i + 3) if q3 else i + 1
            while not q3 and end < n and text[end] != c and text[end] != "\n":
                end += 2 if (c == '"' and text[end] == "\\") else 1
            if end < 0:
                end = n
            line += text.count("\n", i, end)
            i = end + (3 if q3 else 1)
            continue
        if c == "#":
            nl = text.find("\n", i)
            i = n if nl < 0 else nl
            continue
        if c in "[{":
            depth += 1
            if depth > MAX_NESTING:
                raise PlanError(f"{source}: line {line}: nested deeper than {MAX_NESTING} levels")
        elif c in "]}":
            depth = max(depth - 1, 0)
        elif c == "\n":
            line, parts = line + 1, 1
        elif c == "=":
            parts = 1
        elif c == ".":
            parts += 1
            if parts > MAX_KEY_PARTS and not text[i - 1:i].isdigit():
                raise PlanError(f"{source}: line {line}: a dotted key of more than {MAX_KEY_PARTS} parts")
        i += 1


def load_plan(name_or_path: str | Path) -> Plan:
    """Load a built-in plan by name or a TOML plan file by path.

    Raises
    ------
    PlanError
        For a missing file, bad TOML or an invalid plan (one line: file, place, problem).
    """
    text, source = plan_source(name_or_path)
    check_structure(text, source)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise PlanError(f"{source}: not valid TOML: {e}") from None
    return parse_plan(doc, source, name=Path(source).stem)
