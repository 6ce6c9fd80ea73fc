"""Catalogs of the position-reference system: DME stations, landmarks, sites.

The data live in ``reference/data/*.csv`` (one source of truth, loaded once).  Names
and numbers are those of the report (Table 1, Table 2) and of the docs/format.md section 8.

Examples
--------
>>> from reference.catalog import landmark, station_by_freq
>>> landmark("MOFFETT-A").number
1
>>> station_by_freq(117.6).name
'Moffett Field'
"""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass
from importlib import resources

from tetradcore.units import DME_FREQ_BASE_MHZ, DME_FREQ_STEP_MHZ, FT_M


@dataclass(frozen=True)
class Station:
    """A DME/TACAN ground station (report Table 1)."""

    name: str
    lat_deg: float
    lon_deg: float
    alt_m: float
    freq_mhz: float
    table_range_nmi: float     #: tabulated range from the Crows Landing TACAN
    table_bearing_deg: float   #: tabulated bearing from the Crows Landing TACAN
    acquisition_alt_m: float   #: tabulated line-of-sight acquisition altitude at Crows Landing

    @property
    def freq_code(self) -> int:
        """Frequency code as recorded on tape: (f - 108.00 MHz) / 0.05 MHz."""
        return freq_to_code(self.freq_mhz)


@dataclass(frozen=True)
class Landmark:
    """A position landmark, numbered as the EVENT word of the docs/format.md (section 8)."""

    number: int
    name: str
    short: str
    lat_deg: float
    lon_deg: float
    alt_m: float
    kind: str                  #: "benchmark" (surveyed) or "reservoir" (visual, approximate)

    @property
    def surveyed(self) -> bool:
        return self.kind == "benchmark"


@dataclass(frozen=True)
class Site:
    name: str
    lat_deg: float
    lon_deg: float
    alt_m: float
    note: str


def freq_to_code(freq_mhz: float) -> int:
    """DME frequency code of the tape specification: (f − 108.00) / 0.05, rounded."""
    return int(round((freq_mhz - DME_FREQ_BASE_MHZ) / DME_FREQ_STEP_MHZ))


def code_to_freq(code: int) -> float:
    """Inverse of :func:`freq_to_code`, in MHz."""
    return round(DME_FREQ_BASE_MHZ + DME_FREQ_STEP_MHZ * code, 2)


def _rows(filename: str):
    text = resources.files("reference").joinpath("data", filename).read_text()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    return list(csv.DictReader(lines))


def _dms(text: str) -> float:
    parts = text.split()
    sign = -1.0 if parts[0].startswith("-") else 1.0
    d, m, s = (abs(float(p)) for p in parts)
    return sign * (d + m / 60.0 + s / 3600.0)


@functools.cache
def stations() -> tuple[Station, ...]:
    """The fourteen DME stations of the report's Table 1."""
    return tuple(
        Station(
            name=r["name"],
            lat_deg=float(r["lat_deg"]),
            lon_deg=float(r["lon_deg"]),
            alt_m=float(r["alt_ft"]) * FT_M,
            freq_mhz=float(r["freq_mhz"]),
            table_range_nmi=float(r["table_range_nmi"]),
            table_bearing_deg=float(r["table_bearing_deg"]),
            acquisition_alt_m=float(r["acquisition_alt_ft"]) * FT_M,
        )
        for r in _rows("dme_stations.csv")
    )


@functools.cache
def landmarks() -> tuple[Landmark, ...]:
    """Landmarks 1-14 of the docs/format.md section 8."""
    return tuple(
        Landmark(
            number=int(r["number"]),
            name=r["name"],
            short=r["short"],
            lat_deg=_dms(r["lat_dms"]),
            lon_deg=_dms(r["lon_dms"]),
            alt_m=float(r["elev_ft"]) * FT_M,
            kind=r["kind"],
        )
        for r in _rows("landmarks.csv")
    )


@functools.cache
def sites() -> tuple[Site, ...]:
    return tuple(
        Site(r["name"], float(r["lat_deg"]), float(r["lon_deg"]), float(r["alt_ft"]) * FT_M, r["note"])
        for r in _rows("sites.csv")
    )


def _norm(s: str) -> str:
    return "".join(ch for ch in s.upper() if ch.isalnum())


def landmark(key: int | str) -> Landmark:
    """A landmark by number, short name or full name (case and punctuation ignored).

    Raises
    ------
    KeyError
        With a message listing the known short names.
    """
    for lm in landmarks():
        if isinstance(key, int) or (isinstance(key, str) and key.isdigit()):
            if lm.number == int(key):
                return lm
        elif _norm(key) in (_norm(lm.short), _norm(lm.name)):
            return lm
    known = ", ".join(lm.short for lm in landmarks())
    raise KeyError(f"unknown landmark {key!r} (known: {known})")


def station(name: str) -> Station:
    """A DME station by name (case and punctuation ignored)."""
    for st in stations():
        if _norm(st.name) == _norm(name):
            return st
    raise KeyError(f"unknown DME station {name!r} (known: {', '.join(s.name for s in stations())})")


def station_by_code(code: int) -> Station | None:
    """The station recorded with frequency code ``code``, or None if no station has it."""
    for st in stations():
        if st.freq_code == code:
            return st
    return None


def station_by_freq(freq_mhz: float) -> Station | None:
    return station_by_code(freq_to_code(freq_mhz))


def site(name: str) -> Site:
    for s in sites():
        if _norm(s.name) == _norm(name):
            return s
    raise KeyError(f"unknown site {name!r}")
