"""Declarative word layouts of the tape specification: header, slow block, DME reading, fast variables.

Each layout is ONE table (:data:`HEADER_FIELDS`, :data:`SLOW_FIELDS`,
:data:`DME_PARTS`, :data:`FAST_VARS`); the same table drives encoding and decoding
(:class:`Layout`).  Values are in the tape specification's own units, as the ``unit`` column states
(deg, ft, ft/s, s, counts, g, deg/s); the ground stage ``fltst`` converts to SI.

Field types (``Field.type``):

========== ===== ==================================================================
type       words meaning
========== ===== ==================================================================
``u16``    1     unsigned word
``s16``    1     signed (two's complement) word
``bits``   1     raw word of bit fields (MODE, FASTDESC, FAILSEL); see ``*_BITS``
``wrap16`` 1     unsigned word that wraps: encoding takes any integer, mod 2^16
``u32``    2     unsigned, most significant word first
``s32``    2     signed, most significant word first
``semi16`` 1     signed semicircle, 180/2^15 deg; encoding wraps into [-180, 180)
``semi32`` 2     s32 semicircle, 180/2^31 deg; encoding wraps into [-180, 180)
``bcd``    1     four BCD digits -> integer 0..9999 (e.g. TC1 ``1234`` = 12:34)
``bcd8``   2     eight BCD digits over two words -> integer (DATE ``19790315``)
``ascii``  n     2n characters, first in the high byte, space padded -> str
``dme``    3     one DME reading (:data:`DME_PARTS`) -> ``<name>_range_nmi``,
                 ``<name>_freq_code``, ``<name>_channel``, ``<name>_tag_cs``,
                 ``<name>_valid``
========== ===== ==================================================================

Decoded integer fields with scale 1 are ``int64``; scaled fields are ``float64``
(value = raw x scale); ascii fields are ``str`` arrays; ``*_valid`` is ``bool``.
Array fields (``shape``) decode to ``(n, *shape)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from tapeformat import protect as _protect
from tapeformat import words as _w
from tapeformat.errors import TapeFormatError

# ----------------------------------------------------------------------------- constants
HEADER_WORDS = 256          #: header record, words (224 data + 32 repair)
HEADER_DATA_WORDS = 224
SLOW_WORDS = 64             #: slow block, words (56 data + 8 repair)
SLOW_DATA_WORDS = 56
SYNC = 0x5555               #: SYNC word of a slow block
MAGIC = "TETRAD"            #: header MAGIC
ICD_VERSION = 1             #: header VERSION written by this library
N_SCHED = 4                 #: schedule entries in a header
SCHED_WORDS = 20            #: words per schedule entry
SCHED_ADDRS = 16            #: fast-variable addresses per schedule entry
MAX_FAST_N = 16             #: most fast variables per frame
DECIMATIONS = (1, 2, 4, 5, 8, 10, 20, 40)   #: allowed FASTDESC decimations D
NOISE_MAX_BYTES = 17        #: noise records are 1-17 bytes (docs/format.md section 7)

SEMI16_DEG = 180.0 / 2**15  #: LSB of a 16-bit semicircle, deg
SEMI32_DEG = 180.0 / 2**31  #: LSB of a 32-bit semicircle, deg

_TYPE_WORDS = {
    "u16": 1, "s16": 1, "bits": 1, "wrap16": 1, "u32": 2, "s32": 2,
    "semi16": 1, "semi32": 2, "bcd": 1, "bcd8": 2, "dme": 3,
}
_INT_RANGE = {
    "u16": (0, 2**16 - 1), "bits": (0, 2**16 - 1), "s16": (-(2**15), 2**15 - 1),
    "u32": (0, 2**32 - 1), "s32": (-(2**31), 2**31 - 1),
}


@dataclass(frozen=True)
class Field:
    """One row of a layout table.

    Attributes
    ----------
    name : str
        Decoded key (the tape specification name, lower case).
    word : int
        Data-word index of the first word of the first element.
    type : str
        Field type (module docstring).
    shape : tuple
        Element array shape; ``()`` for a scalar field.
    strides : tuple or None
        Words between consecutive elements along each axis of ``shape``; default
        contiguous elements.
    scale : float
        Value per raw count (LSB), in ``unit``.
    unit : str
        Unit of the decoded value.
    nwords : int
        Words per element for ``ascii`` (ignored otherwise).
    const : object
        A value this field must have (SYNC, MAGIC, VERSION): filled in on encoding
        when not given, checked on decoding.
    doc : str
        Short description.
    """

    name: str
    word: int
    type: str
    shape: tuple = ()
    strides: tuple | None = None
    scale: float = 1.0
    unit: str = "1"
    nwords: int = 0
    const: object = None
    doc: str = ""
    index: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        width = self.width
        shape = tuple(self.shape)
        strides = self.strides
        if strides is None:
            strides, acc = [], width
            for dim in reversed(shape):
                strides.insert(0, acc)
                acc *= dim
        base = np.full(shape, self.word, dtype=np.int64)
        for ax, (dim, st) in enumerate(zip(shape, strides)):
            sh = [1] * len(shape)
            sh[ax] = dim
            base = base + (np.arange(dim) * st).reshape(sh)
        object.__setattr__(self, "index", base[..., None] + np.arange(width))

    @property
    def width(self) -> int:
        """Words per element."""
        return self.nwords if self.type == "ascii" else _TYPE_WORDS[self.type]

    @property
    def scaled(self) -> bool:
        return self.scale != 1.0 or self.type in ("semi16", "semi32")

    @property
    def last_word(self) -> int:
        return int(self.index.max())


@dataclass(frozen=True)
class Part:
    """One sub-field of a packed reading: bit slices ``(word, lsb, nbits)`` joined
    most significant first, read as ``kind`` (``uint``, ``bcd``, ``flag``)."""

    name: str
    slices: tuple
    kind: str = "uint"
    scale: float = 1.0
    unit: str = "1"
    doc: str = ""

    @property
    def nbits(self) -> int:
        return sum(s[2] for s in self.slices)


# ------------------------------------------------------------------ header (section 4)
_SEMI32 = dict(type="semi32", scale=SEMI32_DEG, unit="deg")

HEADER_FIELDS: tuple[Field, ...] = (
    Field("magic", 0, "ascii", nwords=3, const=MAGIC, doc="ASCII TETRAD"),
    Field("version", 3, "u16", const=ICD_VERSION, doc="tape specification version"),
    Field("flight", 4, "ascii", nwords=8, doc="flight identifier, 16 characters"),
    Field("date", 12, "bcd8", doc="BCD YYYYMMDD"),
    Field("aircraft", 14, "ascii", nwords=4, doc="aircraft, 8 characters"),
    Field("run", 18, "u16", doc="run number on this tape, from 1"),
    Field("mode0", 19, "bits", doc="MODE word at power-up (MODE_BITS)"),
    Field("lat0", 20, **_SEMI32, doc="initial latitude"),
    Field("lon0", 22, **_SEMI32, doc="initial longitude"),
    Field("alt0", 24, "s16", unit="ft", doc="initial altitude"),
    Field("dmechan", 25, "u16", shape=(6,), doc="DME channel frequency codes (0 unused)"),
    Field("nsched", 31, "u16", doc="fast schedule entries in use, 0-4"),
    Field("sched_start_s", 32, "u16", shape=(N_SCHED,), strides=(SCHED_WORDS,), unit="s",
          doc="schedule entry start, seconds of navigation"),
    Field("sched_fastdesc", 33, "bits", shape=(N_SCHED,), strides=(SCHED_WORDS,),
          doc="schedule entry FASTDESC (FASTDESC_BITS)"),
    Field("sched_addr", 34, "u16", shape=(N_SCHED, SCHED_ADDRS), strides=(SCHED_WORDS, 1),
          doc="fast-variable addresses (FAST_VARS; 0 unused)"),
    Field("gbias", 112, "s32", shape=(4,), scale=2.0**-20, unit="deg/hr",
          doc="gyro bias compensation"),
    Field("abias", 120, "s32", shape=(4,), scale=2.0**-20, unit="ft/s^2",
          doc="accelerometer bias compensation"),
    Field("gsf", 128, "s32", shape=(4,), scale=2.0**-30, doc="gyro scale-factor correction"),
    Field("asf", 136, "s32", shape=(4,), scale=2.0**-30, doc="accelerometer scale-factor correction"),
    Field("gaxes", 144, "s32", shape=(12,), scale=2.0**-30,
          doc="gyro input axes, 4 x (x, y, z) in the Tetrad frame"),
    Field("aaxes", 168, "s32", shape=(12,), scale=2.0**-30, doc="accelerometer input axes"),
    Field("gweight", 192, "s32", scale=2.0**-24, unit="arcsec", doc="gyro count weight"),
    Field("aweight", 194, "s32", scale=2.0**-30, unit="ft/s", doc="accelerometer count weight"),
    Field("failsel", 196, "bits", doc="simulated failure selection (FAILSEL_BITS)"),
    Field("failmag", 197, "s32", unit="raw",
          doc="failure magnitude, raw: LSB depends on FAILSEL type (failmag_lsb)"),
    Field("failt", 199, "u32", scale=2.0**-6, unit="s", doc="failure onset, seconds of navigation"),
)

# -------------------------------------------------------------- DME reading (section 5)
DME_PARTS: tuple[Part, ...] = (
    Part("range_nmi", ((1, 12, 4), (0, 0, 16)), "bcd", scale=0.01, unit="nmi",
         doc="slant range, BCD hundreds (word b) then tens..hundredths (word a)"),
    Part("freq_code", ((1, 4, 8),), doc="frequency code, (f_MHz - 108.00)/0.05"),
    Part("channel", ((1, 1, 3),), doc="receiver channel 1-6"),
    Part("valid", ((1, 0, 1),), "flag", doc="1 = reading present (all words 0 when empty)"),
    Part("tag_cs", ((2, 0, 16),), unit="cs", doc="time tag, UTC s of day x 100 mod 65536"),
)

# --------------------------------------------------------------- slow block (section 5)
SLOW_FIELDS: tuple[Field, ...] = (
    Field("sync", 0, "u16", const=SYNC, doc="0x5555"),
    Field("block", 1, "wrap16", doc="block counter mod 2^16"),
    Field("mode", 2, "bits", doc="MODE (MODE_BITS)"),
    Field("tc1", 3, "bcd", doc="time code BCD HHMM (UTC)"),
    Field("tc2", 4, "bcd", doc="time code BCD SSCC (seconds, hundredths)"),
    Field("mtime", 5, "u32", scale=2.0**-6, unit="s", doc="time since current mode began"),
    Field("lat", 7, **_SEMI32, doc="latitude"),
    Field("lon", 9, **_SEMI32, doc="longitude"),
    Field("alt", 11, "s16", unit="ft", doc="system (baro-inertial) altitude"),
    Field("vn", 12, "s16", scale=2.0**-3, unit="ft/s", doc="north velocity"),
    Field("ve", 13, "s16", scale=2.0**-3, unit="ft/s", doc="east velocity"),
    Field("vup", 14, "s16", scale=2.0**-3, unit="ft/s", doc="vertical velocity, up"),
    Field("roll", 15, "semi16", scale=SEMI16_DEG, unit="deg"),
    Field("pitch", 16, "semi16", scale=SEMI16_DEG, unit="deg"),
    Field("heading", 17, "semi16", scale=SEMI16_DEG, unit="deg", doc="true heading"),
    Field("wander", 18, "semi16", scale=SEMI16_DEG, unit="deg", doc="wander angle"),
    Field("baro", 19, "s16", unit="ft", doc="barometric altitude"),
    Field("dcm", 20, "s32", shape=(6,), scale=2.0**-30,
          doc="c11 c12 c13 c21 c22 c23 of the level-to-body DCM"),
    Field("dme0", 32, "dme", doc="newest DME reading"),
    Field("dme1", 35, "dme", doc="the reading before"),
    Field("dme2", 38, "dme", doc="the one before that"),
    Field("gpmax", 41, "s16", scale=2.0**-4, unit="counts", doc="largest 10-frame gyro parity sum"),
    Field("gpmin", 42, "s16", scale=2.0**-4, unit="counts", doc="smallest 10-frame gyro parity sum"),
    Field("apmax", 43, "s16", scale=2.0**-4, unit="counts", doc="accelerometer parity, largest"),
    Field("apmin", 44, "s16", scale=2.0**-4, unit="counts", doc="accelerometer parity, smallest"),
    Field("fastdesc", 45, "bits", doc="FASTDESC (FASTDESC_BITS): N and D"),
    Field("schedix", 46, "u16", doc="header schedule entry in force, 0-3"),
    Field("event", 47, "u16", doc="landmark number after an observer mark, else 0"),
    Field("gstat", 48, "u16", shape=(8,), doc="status words of gyro (BLOCK mod 4) + 1"),
)


# ---------------------------------------------------------- fast variables (section 6)
@dataclass(frozen=True)
class FastVar:
    """One fast variable: octal address, name, word type, scale, unit, group.

    ``group`` names the variables that one source fills in address order (``gsum``
    GSUM1..4, ``rate`` P Q R, ...); :func:`fast_addresses` lists a group.
    """

    address: int
    name: str
    type: str
    scale: float = 1.0
    unit: str = "1"
    doc: str = ""
    group: str = ""


def _fv(addr, name, typ, scale=1.0, unit="1", doc="", group=None):
    return FastVar(addr, name, typ, scale, unit, doc, name if group is None else group)


FAST_VARS: tuple[FastVar, ...] = (
    *(_fv(0o101 + i, f"gsum{i + 1}", "wrap16", unit="counts", doc="gyro raw count sum mod 2^16",
          group="gsum") for i in range(4)),
    *(_fv(0o111 + i, f"asum{i + 1}", "wrap16", unit="counts",
          doc="accelerometer raw count sum mod 2^16", group="asum") for i in range(4)),
    _fv(0o121, "gpar", "s16", 2.0**-4, "counts", "gyro parity residual of this frame"),
    _fv(0o122, "apar", "s16", 2.0**-4, "counts", "accelerometer parity residual"),
    _fv(0o131, "p", "s16", 2.0**-6, "deg/s", "body roll rate", "rate"),
    _fv(0o132, "q", "s16", 2.0**-6, "deg/s", "body pitch rate", "rate"),
    _fv(0o133, "r", "s16", 2.0**-6, "deg/s", "body yaw rate", "rate"),
    _fv(0o134, "ax", "s16", 2.0**-10, "g", "body specific force x", "force"),
    _fv(0o135, "ay", "s16", 2.0**-10, "g", "body specific force y", "force"),
    _fv(0o136, "az", "s16", 2.0**-10, "g", "body specific force z", "force"),
    _fv(0o141, "rollf", "semi16", SEMI16_DEG, "deg", group="attitude"),
    _fv(0o142, "pitchf", "semi16", SEMI16_DEG, "deg", group="attitude"),
    _fv(0o143, "headingf", "semi16", SEMI16_DEG, "deg", group="attitude"),
    _fv(0o144, "vnf", "s16", 2.0**-3, "ft/s", group="velocity"),
    _fv(0o145, "vef", "s16", 2.0**-3, "ft/s", group="velocity"),
    _fv(0o146, "vupf", "s16", 2.0**-3, "ft/s", group="velocity"),
)
FAST_BY_ADDRESS: dict[int, FastVar] = {v.address: v for v in FAST_VARS}
FAST_BY_NAME: dict[str, FastVar] = {v.name: v for v in FAST_VARS}
FAST_GROUPS: tuple[str, ...] = tuple(dict.fromkeys(v.group for v in FAST_VARS))


def fast_addresses(group: str) -> tuple[int, ...]:
    """Octal addresses of the fast variables of ``group`` (:data:`FAST_GROUPS`), in
    address order; e.g. ``fast_addresses("gsum")`` = 0o101..0o104."""
    out = tuple(v.address for v in FAST_VARS if v.group == group)
    if not out:
        raise TapeFormatError(f"unknown fast-variable group {group!r}; known: {', '.join(FAST_GROUPS)}")
    return out

# -------------------------------------------------------------------- bit-field words
#: MODE word (slow word 2, header MODE0): (name, lsb, nbits)
MODE_BITS: tuple[tuple[str, int, int], ...] = (
    ("nav", 0, 1), ("tetrad", 1, 1), ("gyro_fail_detected", 2, 1),
    ("accel_fail_detected", 3, 1), ("excluded_gyro", 4, 3), ("excluded_accel", 7, 3),
    ("sim_gyro_fail", 10, 1), ("sim_accel_fail", 11, 1), ("baro_stab", 12, 1),
    ("dme_on", 13, 1),
)
#: FASTDESC: N fast variables per frame (bits 15-8), decimation D (bits 7-0)
FASTDESC_BITS: tuple[tuple[str, int, int], ...] = (("d", 0, 8), ("n", 8, 8))
#: FAILSEL: gyro 1-4 (bits 0-2), accelerometer 1-4 (bits 3-5), type (bits 8-11)
FAILSEL_BITS: tuple[tuple[str, int, int], ...] = (("gyro", 0, 3), ("accel", 3, 3), ("type", 8, 4))
FAIL_TYPES = {0: "none", 1: "bias", 2: "scale", 3: "open", 4: "hardover"}

#: FAILMAG LSB by (type, sensor): (scale, unit)
FAILMAG_LSB = {
    ("bias", "gyro"): (2.0**-10, "deg/hr"),
    ("bias", "accel"): (2.0**-16, "ft/s^2"),
    ("scale", "gyro"): (2.0**-30, "1"),
    ("scale", "accel"): (2.0**-30, "1"),
    ("hardover", "gyro"): (1.0, "counts/frame"),
    ("hardover", "accel"): (1.0, "counts/frame"),
    ("open", "gyro"): (1.0, "raw"),
    ("open", "accel"): (1.0, "raw"),
}


def unpack_bits(table, word) -> dict[str, np.ndarray]:
    """Split bit-field words (array) into named int64 arrays (``table`` = ``*_BITS``)."""
    w = np.asarray(word, dtype=np.int64)
    return {name: (w >> lsb) & ((1 << nb) - 1) for name, lsb, nb in table}


def pack_bits(table, **values) -> np.ndarray:
    """Named bit-field values (arrays or scalars) -> int64 word; unknown names or
    values that do not fit raise :class:`TapeFormatError`."""
    known = {name: (lsb, nb) for name, lsb, nb in table}
    out = np.int64(0)
    for name, v in values.items():
        if name not in known:
            raise TapeFormatError(f"unknown bit field {name!r}; known: {', '.join(known)}")
        lsb, nb = known[name]
        v = np.asarray(v, dtype=np.int64)
        if v.size and (v.min() < 0 or v.max() >= 1 << nb):
            raise TapeFormatError(f"bit field {name}: value does not fit {nb} bits")
        out = out | (v << lsb)
    return out


def fastdesc_word(n: int, d: int) -> int:
    """FASTDESC for N variables per frame and decimation D (validated)."""
    if d not in DECIMATIONS:
        raise TapeFormatError(f"FASTDESC decimation {d} is not one of {DECIMATIONS}")
    if not 0 <= n <= MAX_FAST_N:
        raise TapeFormatError(f"FASTDESC N={n} is outside 0-{MAX_FAST_N}")
    return (n << 8) | d


def bit_field(table, name: str, word) -> np.ndarray:
    """One named bit field of word(s) (int64 array), through its ``*_BITS`` table."""
    for field_name, lsb, nb in table:
        if field_name == name:
            return (np.asarray(word, dtype=np.int64) >> lsb) & ((1 << nb) - 1)
    raise TapeFormatError(f"unknown bit field {name!r}; known: {', '.join(f for f, _, _ in table)}")


def mode_nav(mode_word) -> np.ndarray:
    """MODE word(s) -> bool: navigating (True) or aligning (False), the MODE ``nav`` bit."""
    return bit_field(MODE_BITS, "nav", mode_word).astype(bool)


def fastdesc_fields(fastdesc_word_) -> tuple[np.ndarray, np.ndarray]:
    """FASTDESC word(s) -> (N fast variables per frame, decimation D), int64 arrays."""
    f = unpack_bits(FASTDESC_BITS, fastdesc_word_)
    return f["n"], f["d"]


def failmag_lsb(failsel: int) -> tuple[float, str]:
    """(LSB, unit) of FAILMAG for a FAILSEL word (1.0, 'raw' when no failure)."""
    f = unpack_bits(FAILSEL_BITS, failsel)
    kind = FAIL_TYPES.get(int(f["type"]), "none")
    sensor = "gyro" if int(f["gyro"]) else "accel" if int(f["accel"]) else None
    return FAILMAG_LSB.get((kind, sensor), (1.0, "raw"))


# ------------------------------------------------------------------------------ engine
def _raw_int(f_type: str, raw: np.ndarray) -> np.ndarray:
    """Gathered words ``(..., width)`` -> integer raw value ``(...)`` (int64)."""
    if f_type in ("u16", "bits", "wrap16", "bcd"):
        return raw[..., 0].astype(np.int64)
    if f_type in ("s16", "semi16"):
        return _w.to_signed16(raw[..., 0])
    if f_type in ("u32", "bcd8"):
        return _w.join32(raw[..., 0], raw[..., 1], signed=False)
    if f_type in ("s32", "semi32"):
        return _w.join32(raw[..., 0], raw[..., 1], signed=True)
    raise TapeFormatError(f"no integer form for type {f_type}")


def _all_but_first(a: np.ndarray) -> np.ndarray:
    """All over every axis but the first (record) axis."""
    return a.all(axis=tuple(range(1, a.ndim))) if a.ndim > 1 else a


def _decode_parts(parts, raw: np.ndarray, prefix: str, out: dict, ok: np.ndarray):
    r = raw.astype(np.int64)
    for p in parts:
        v = np.zeros(r.shape[:-1], dtype=np.int64)
        for wi, lsb, nb in p.slices:
            v = (v << nb) | ((r[..., wi] >> lsb) & ((1 << nb) - 1))
        if p.kind == "bcd":
            v, good = _w.bcd_decode(v, p.nbits // 4)
            ok &= _all_but_first(good)
        key = f"{prefix}_{p.name}"
        if p.kind == "flag":
            out[key] = v.astype(bool)
        elif p.scale != 1.0:
            out[key] = v * p.scale
        else:
            out[key] = v


def _encode_parts(parts, values: Mapping, prefix: str, n: int, used: set) -> np.ndarray:
    words = np.zeros((n, 3), dtype=np.int64)
    valid_key = f"{prefix}_valid"
    for p in parts:
        key = f"{prefix}_{p.name}"
        used.add(key)
        if p.kind == "flag":
            v = np.broadcast_to(np.asarray(values.get(key, False), dtype=bool), (n,)).astype(np.int64)
        else:
            v = _to_raw(values.get(key, 0), p.scale, key, n, ())
            if p.kind == "bcd":
                v = _w.bcd_encode(v, p.nbits // 4, key)
            elif v.size and (v.min() < 0 or v.max() >= 1 << p.nbits):
                raise TapeFormatError(f"{key}: value outside 0..{(1 << p.nbits) - 1}")
        shift = p.nbits
        for wi, lsb, nb in p.slices:
            shift -= nb
            words[:, wi] |= ((v >> shift) & ((1 << nb) - 1)) << lsb
    valid = np.broadcast_to(np.asarray(values.get(valid_key, False), dtype=bool), (n,))
    words[~valid] = 0
    return words


def _to_raw(value, scale: float, name: str, n: int, shape: tuple) -> np.ndarray:
    """Value (scalar, per-element or per-record array) -> int64 raw ``(n, *shape)``."""
    v = np.asarray(value)
    if v.dtype.kind in "USO":
        raise TapeFormatError(f"{name}: expected a number, got {v.ravel()[:1]!r}")
    if v.ndim == 0 or v.shape == tuple(shape):
        v = np.broadcast_to(v, (n,) + tuple(shape))
    elif v.ndim == len(shape) + 1 and v.shape[1:] == tuple(shape) and v.shape[0] in (1, n):
        v = np.broadcast_to(v, (n,) + tuple(shape))
    else:
        raise TapeFormatError(f"{name}: shape {v.shape} does not fit {n} records of shape {shape}")
    if v.dtype.kind in "iub" and scale == 1.0:
        return v.astype(np.int64)
    vf = v.astype(np.float64)
    if vf.size and not np.all(np.isfinite(vf)):
        raise TapeFormatError(f"{name}: non-finite value")
    if scale == 1.0 and vf.size and not np.all(vf == np.rint(vf)):
        raise TapeFormatError(f"{name}: integer field given a fraction ({vf[vf != np.rint(vf)][0]!r})")
    raw = np.rint(vf / scale)
    if raw.size and np.max(np.abs(raw)) >= 2.0**62:
        raise TapeFormatError(f"{name}: value out of range")
    return raw.astype(np.int64)


class Layout:
    """A word layout (one table) with its encoder and decoder.

    Parameters
    ----------
    name : str
        ``header`` or ``slow``.
    fields : tuple of Field
    data_words : int
        Data words (7k); the block adds k repair words (docs/format.md section 3).
    """

    def __init__(self, name: str, fields: tuple[Field, ...], data_words: int):
        self.name = name
        self.fields = fields
        self.data_words = data_words
        self.repair_words = data_words // 7
        self.words = data_words + self.repair_words
        self.by_name = {f.name: f for f in fields}
        covered = np.zeros(data_words, dtype=int)
        for f in fields:
            covered[f.index.ravel()] += 1
        if covered.max() > 1:
            raise AssertionError(f"{name}: overlapping fields at words {np.flatnonzero(covered > 1)}")
        self.spare = np.flatnonzero(covered == 0)

    # -- names
    def keys(self) -> list[str]:
        """Decoded keys in table order (DME fields expand into their parts)."""
        out = []
        for f in self.fields:
            if f.type == "dme":
                out += [f"{f.name}_{p.name}" for p in DME_PARTS]
            else:
                out.append(f.name)
        return out

    def units(self) -> dict[str, str]:
        """Unit of every decoded key."""
        out = {}
        for f in self.fields:
            if f.type == "dme":
                out.update({f"{f.name}_{p.name}": p.unit for p in DME_PARTS})
            else:
                out[f.name] = f.unit
        return out

    # -- decoding
    def decode_data(self, data: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Decode repaired data words.

        Parameters
        ----------
        data : (n, data_words) uint16
            True (complemented back) and repaired data words.

        Returns
        -------
        values : dict
            One array per key (``keys()``), first axis = record.
        ok : (n,) bool
            False where a BCD digit exceeds 9 or a constant field (SYNC, MAGIC,
            VERSION) has the wrong value.
        """
        d = np.asarray(data, dtype=np.uint16)
        if d.ndim == 1:
            d = d[None, :]
        n = d.shape[0]
        ok = np.ones(n, dtype=bool)
        out: dict[str, np.ndarray] = {}
        for f in self.fields:
            raw = d[:, f.index]  # (n, *shape, width)
            if f.type == "ascii":
                v = _w.ascii_decode(raw.reshape(n, f.width))
            elif f.type == "dme":
                _decode_parts(DME_PARTS, raw, f.name, out, ok)
                continue
            else:
                v = _raw_int(f.type, raw)
                if f.type in ("bcd", "bcd8"):
                    v, good = _w.bcd_decode(v, 4 * f.width)
                    ok &= _all_but_first(good)
                if f.scaled:
                    v = v * f.scale
            if f.const is not None:
                ok &= v == f.const
            out[f.name] = v
        return out, ok

    def decode(self, block: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
        """Repair then decode whole protected blocks ``(n, words)``.

        Returns ``(values, ok, words_repaired, bits_repaired)``.
        """
        data, wr, br = _protect.repair(block)
        values, ok = self.decode_data(data)
        return values, ok, wr, br

    # -- encoding
    def encode_data(self, values: Mapping, n: int | None = None) -> np.ndarray:
        """Values -> ``(n, data_words)`` uint16 data words.

        Missing keys are written as 0 (constant fields as their constant); unknown
        keys and values outside a field's range raise :class:`TapeFormatError`.
        Scalars and per-element arrays broadcast over the ``n`` records.
        """
        if n is None:
            n = _infer_n(values, self)
        used: set[str] = set()
        data = np.zeros((n, self.data_words), dtype=np.uint16)
        for f in self.fields:
            if f.type == "dme":
                w = _encode_parts(DME_PARTS, values, f.name, n, used)
                data[:, f.index.ravel()] = w.astype(np.uint16)
                continue
            used.add(f.name)
            val = values.get(f.name, f.const if f.const is not None else 0)
            if f.type == "ascii":
                if n > 1 and isinstance(val, str):
                    val = [val] * n
                w = _w.ascii_encode(val, f.width, f.name)
                if w.shape[0] != n:
                    raise TapeFormatError(f"{f.name}: {w.shape[0]} strings for {n} records")
                data[:, f.index.ravel()] = w
                continue
            raw = _to_raw(val, f.scale if f.scaled else 1.0, f.name, n, f.shape)
            words = self._raw_to_words(f, raw)
            data[:, f.index.reshape(-1)] = words.reshape(n, -1)
        unknown = set(values) - used
        if unknown:
            raise TapeFormatError(f"{self.name}: unknown field(s) {', '.join(sorted(unknown))}")
        return data

    def encode(self, values: Mapping, n: int | None = None) -> np.ndarray:
        """Values -> ``(n, words)`` protected blocks (data + repair words)."""
        return _protect.protect(self.encode_data(values, n))

    @staticmethod
    def _raw_to_words(f: Field, raw: np.ndarray) -> np.ndarray:
        t = f.type
        if t in ("semi16",):
            raw = ((raw + 2**15) % 2**16) - 2**15
        elif t in ("semi32",):
            raw = ((raw + 2**31) % 2**32) - 2**31
        elif t == "wrap16":
            raw = raw % 2**16
        elif t == "bcd":
            raw = _w.bcd_encode(raw, 4, f.name)
        elif t == "bcd8":
            raw = _w.bcd_encode(raw, 8, f.name)
        else:
            lo, hi = _INT_RANGE[t]
            if raw.size and (raw.min() < lo or raw.max() > hi):
                bad = raw[(raw < lo) | (raw > hi)].ravel()[0]
                unit = f" {f.unit}" if f.unit != "1" else ""
                raise TapeFormatError(
                    f"{f.name}: value {float(bad * (f.scale if f.scaled else 1)):g}{unit} outside "
                    f"the {t} range [{lo * f.scale:g}, {hi * f.scale:g}]")
        if f.width == 1:
            return (raw & 0xFFFF).astype(np.uint16)[..., None]
        hi_w, lo_w = _w.split32(raw)
        return np.stack([hi_w, lo_w], axis=-1)


def _infer_n(values: Mapping, layout: Layout) -> int:
    n = 1
    for k, v in values.items():
        f = layout.by_name.get(k)
        if f is None or f.type == "ascii":
            if f is not None and not isinstance(v, str):
                n = max(n, len(v))
            elif f is None:  # dme part
                a = np.asarray(v)
                if a.ndim >= 1:
                    n = max(n, a.shape[0])
            continue
        a = np.asarray(v)
        if a.ndim > len(f.shape):
            n = max(n, a.shape[0])
    return n


HEADER = Layout("header", HEADER_FIELDS, HEADER_DATA_WORDS)
SLOW = Layout("slow", SLOW_FIELDS, SLOW_DATA_WORDS)
assert HEADER.words == HEADER_WORDS and SLOW.words == SLOW_WORDS


def sanitize_header(values: dict) -> list[str]:
    """Bring a decoded header's counts back into their range of docs/format.md section 4; the one rule for every
    reader of a header (quicklook, fltst through :func:`tapeformat.read_tape`).

    NSCHED above :data:`N_SCHED` (a bit error the repair words cannot see, since it is
    not in bit 5 or 12) is taken as :data:`N_SCHED`: the four schedule entries are
    always on tape.  ``values`` is changed in place; returns one line per problem.
    """
    problems = []
    n = int(values["nsched"])
    if n > N_SCHED:
        values["nsched"] = N_SCHED
        problems.append(f"header NSCHED reads {n}, above {N_SCHED} (bit error?): taken as {N_SCHED}")
    return problems


def decode_fast(address: int, raw: np.ndarray) -> np.ndarray:
    """Fast words (uint16) of one variable -> values in its unit (int64 for sums)."""
    v = FAST_BY_ADDRESS.get(int(address))
    if v is None:
        return np.asarray(raw, dtype=np.int64)
    if v.type == "wrap16":
        return np.asarray(raw, dtype=np.int64)
    return _w.to_signed16(raw) * v.scale


def encode_fast(address: int, values) -> np.ndarray:
    """Values of one fast variable -> uint16 words (sums wrap mod 2^16; others checked)."""
    v = FAST_BY_ADDRESS.get(int(address))
    if v is None:
        raise TapeFormatError(f"unknown fast-variable address {int(address):o} (octal)")
    f = Field(v.name, 0, v.type, scale=v.scale, unit=v.unit)
    a = np.asarray(values)
    raw = _to_raw(a.reshape(-1), f.scale if f.scaled else 1.0, v.name, a.size, ())
    return Layout._raw_to_words(f, raw)[..., 0].reshape(a.shape)
