"""tapeformat: the Tetrad flight-tape format (specified in docs/format.md) in code.

Shared by the airborne simulation (which writes tapes) and the ground stages (which
read them).  Depends on numpy only.  docs/format.md describes the format and every
choice made where the tape specification left room.

Layers (one module each)
------------------------
``tapeformat.simh``     SIMH record layer: :func:`iter_items` streams a file or bytes
                        into :class:`Item` s (record, mark, eom, gap, error, end) with
                        byte offsets and statuses; :func:`serialize` writes items.
``tapeformat.words``    complement, big-endian words, s32/u32, BCD, ASCII.
``tapeformat.protect``  protected blocks and bit repair (docs/format.md section 3):
                        ``protect(data) -> block``, ``repair(block) -> (data,
                        words_repaired, bits_repaired)``.
``tapeformat.layout``   the declarative tables :data:`HEADER_FIELDS`,
                        :data:`SLOW_FIELDS`, :data:`DME_PARTS`, :data:`FAST_VARS` and
                        the :class:`Layout` engine: ``HEADER`` / ``SLOW`` with
                        ``encode(values, n=None) -> (n, words) uint16`` and
                        ``decode(block) -> (values, ok, words_repaired, bits_repaired)``;
                        ``MODE_BITS`` / ``FASTDESC_BITS`` / ``FAILSEL_BITS`` with
                        ``unpack_bits`` / ``pack_bits`` / ``bit_field``;
                        ``mode_nav(mode)``, ``fastdesc_fields(fd) -> (n, d)``,
                        ``fastdesc_word(n, d)``; ``fast_addresses(group)`` (the
                        addresses of a group of :data:`FAST_VARS`, e.g. ``"gsum"``).
                        Every reader and writer of a bit field goes through these.
``tapeformat.reader``   :func:`read_tape` -> :class:`Tape` (runs, per-record statuses);
                        :func:`read_tape_chunks` (the same in bounded memory).
``tapeformat.writer``   :class:`RunData`, :func:`build_items`, :func:`write_tape`,
                        :func:`pack_fast` (the inverse of the reader).
``tapeformat.faults``   :class:`FaultRates`, :func:`inject_faults` (seeded, logged).
``tapeformat.synth``    a small synthetic two-run tape (``python -m tapeformat.synth OUT``).

Values are in the tape specification's units (deg, ft, ft/s, s, counts, g, deg/s), as each table
row's ``unit`` says; the ground stage ``fltst`` converts to SI.

Reading
-------
>>> tape = read_tape("tape.tap")            # path, bytes, or binary file object
>>> run = tape.runs[0]
>>> run.header["flight"], run.header["lat0"]            # scalars (None if no header)
>>> run.slow["lat"], run.slow["dme0_range_nmi"]         # arrays, one per used block
>>> run.rows.offset, run.rows.words_repaired, run.rows.bad_record, run.rows.mark_before
>>> run.fast.names, run.fast.row, run.fast.frame, run.fast.mtime_s
>>> run.fast.raw["gsum1"], run.fast.present["gsum1"], run.fast.value("p")
>>> tape.records.status, tape.records.reason, tape.records.offset   # every item
>>> tape.counts()                                       # {'used': ..., 'repaired': ...}
>>> tape.past_end_records, tape.past_end_offset, tape.continuations   # data past the logical end
>>> read_tape("tape.tap", past_logical_end=True)        # read on, as tape recovery does
>>> chunks = read_tape_chunks("big.tap", records=16384)  # bounded memory
>>> for piece in chunks: piece.index, piece.first_row, piece.slow["lat"]
>>> chunks.tape.records                                 # after the loop: statuses, run summaries

Record statuses: ``used`` (decoded, nothing changed), ``repaired`` (bit repair changed
at least one bit), ``rejected`` (``reason`` says why: ``bad record``, ``noise
record``, ``short record``, ``sync failure``, ``undecodable header``, ``length
mismatch``, ``bad descriptor``, ``implausible content``, ``block counter inconsistent``,
``truncated``, ``oversize record``, ``corrupt length word``, ``reserved length word``,
``truncated length word``, ``after logical end``); tape marks have status ``mark`` (reason
``header mark``, ``observer mark``, ``end of tape``).  Corrupt data never raises;
:class:`TapeFormatError` is raised only for misuse (bad values to encode, unknown
field names, a directory or unreadable path).

Writing
-------
>>> run = RunData(header={...}, slow={...arrays of n...}, fast=words_n_by_L, marks=[i, ...])
>>> log = write_tape("tape.tap", [run], faults=FaultRates(flip=1e-3), rng=np.random.default_rng(1))
"""

from __future__ import annotations

from tapeformat.errors import TapeFormatError
from tapeformat.layout import (
    DME_PARTS,
    FAILSEL_BITS,
    FAST_BY_ADDRESS,
    FAST_BY_NAME,
    FAST_GROUPS,
    FAST_VARS,
    FASTDESC_BITS,
    HEADER,
    HEADER_FIELDS,
    MODE_BITS,
    SLOW,
    SLOW_FIELDS,
    bit_field,
    fast_addresses,
    fastdesc_fields,
    fastdesc_word,
    mode_nav,
    pack_bits,
    unpack_bits,
)

__all__ = [
    "TapeFormatError", "HEADER", "SLOW", "HEADER_FIELDS", "SLOW_FIELDS", "DME_PARTS",
    "FAST_VARS", "FAST_BY_ADDRESS", "FAST_BY_NAME", "MODE_BITS", "FASTDESC_BITS",
    "FAILSEL_BITS", "FAST_GROUPS", "bit_field", "fast_addresses", "fastdesc_fields",
    "fastdesc_word", "mode_nav", "pack_bits", "unpack_bits",
]

#: names re-exported from the reading and writing modules, imported on first use (PEP 562):
#: a stage that reads a tape does not import the writer and the fault injector
_LAZY_EXPORTS = {
    "tapeformat.faults": ("Fault", "FaultLog", "FaultRates", "inject_faults"),
    "tapeformat.reader": ("FastData", "RecordTable", "Rows", "Run", "Tape", "TapeChunks", "read_tape",
                          "read_tape_chunks"),
    "tapeformat.simh": ("Item", "iter_items", "serialize"),
    "tapeformat.writer": ("RunData", "build_items", "pack_fast", "tape_bytes", "write_tape"),
}
_SOURCE = {name: module for module, names in _LAZY_EXPORTS.items() for name in names}
__all__ += list(_SOURCE)


def __getattr__(name: str):
    """A re-exported name of :data:`_LAZY_EXPORTS`, from its module (imported now)."""
    module = _SOURCE.get(name)
    if module is None:
        raise AttributeError(f"module 'tapeformat' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_SOURCE))
