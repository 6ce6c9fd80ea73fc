"""Shared file I/O for the stages: parquet with units and provenance, atomic writes.

Every file a stage writes goes to a unique temporary name in its folder first
(:mod:`tetradcore.atomic`) and is renamed into place with :func:`os.replace`, so an
interrupted stage never leaves a half-written output and two stages writing into one
folder at once never collide.

Parquet files are written with page checksums and read with their verification, so a
file damaged after it was written is a one-line :class:`TetradError` naming it, never
silently wrong numbers.

Parquet conventions (docs/files.md): time column first, flat scalar columns, the
unit of each column in its field metadata (key ``unit``), and one schema-metadata
key ``tetrad`` holding JSON provenance: stage, software version, argv, input
SHA-256, parameters, quality counts and the unit map ``units`` (column -> unit).
A second schema-metadata key, ``PANDAS_ATTRS`` (pandas' own convention), holds
``{"units": ..., "tetrad": ...}``, so ``pandas.read_parquet(path).attrs["units"]``
works without this module; :func:`read_parquet` sets the same two ``attrs``.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from tetradcore.atomic import atomic_write_bytes as _atomic_write_bytes
from tetradcore.atomic import tmp_path_for
from tetradcore.errors import TetradError

if TYPE_CHECKING:                   # pandas is imported only to make a DataFrame (frame_with_units)
    import pandas as pd

PROVENANCE_KEY = b"tetrad"
#: The schema-metadata key pandas (>= 2.1) restores ``DataFrame.attrs`` from in ``read_parquet``.
PANDAS_ATTRS_KEY = b"PANDAS_ATTRS"
#: how every parquet file is written: zstd, page checksums, and no dictionary pages (the
#: columns are measurements, seldom repeated; zstd compresses the few flag columns as
#: well, and the files come out smaller and a third faster to write); the encoding of
#: each column by its type: :data:`ENCODINGS`, :func:`write_options`
WRITE_OPTIONS = {"compression": "zstd", "write_page_checksum": True, "use_dictionary": False}
#: column encodings by arrow type (others plain): integers (counters, raw sums, codes)
#: as deltas, bit-packed; floats split into byte streams (the exponent bytes compress).
#: On the default flight's state and fast files: written in 26 ms instead of 41 ms,
#: read a third faster, fast.parquet half the size (standard parquet encodings, which
#: pandas, pyarrow and any parquet reader read).
ENCODINGS = ((pa.types.is_integer, "DELTA_BINARY_PACKED"), (pa.types.is_floating, "BYTE_STREAM_SPLIT"))


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 of a file, streamed in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def provenance(
    stage: str,
    argv: Sequence[str] | None,
    inputs: Mapping[str, str | os.PathLike] | None = None,
    parameters: Mapping[str, Any] | None = None,
    quality: Mapping[str, Any] | None = None,
) -> dict:
    """The provenance record of one stage's output."""
    from tetradcore import __version__

    return {
        "stage": stage,
        "version": __version__,
        "argv": list(argv or []),
        "inputs": {name: {"path": str(p), "sha256": sha256_file(p)} for name, p in (inputs or {}).items()},
        "parameters": _jsonable(dict(parameters or {})),
        "quality": _jsonable(dict(quality or {})),
    }


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write bytes atomically, creating the folder if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(path, data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(_jsonable(obj), indent=2, allow_nan=True) + "\n")


def _is_frame(obj) -> bool:
    """``obj`` is a pandas DataFrame (without importing pandas: when no module has, it is not one)."""
    pd_mod = sys.modules.get("pandas")
    return pd_mod is not None and isinstance(obj, pd_mod.DataFrame)


#: the unit of a UTC timestamp column: a numpy ``datetime64`` column with it is written as
#: a timezone-aware arrow timestamp (``timestamp[unit, tz=UTC]``), as pandas writes a
#: tz-aware column, so the file reads back as UTC times with or without pandas
UTC_UNIT = "UTC"


def _numpy_arrow(values: np.ndarray, tz: str | None = None) -> pa.Array | None:
    """A 1-D numpy array of numbers, booleans or ``datetime64`` as an arrow array built
    from its buffers (None for any other array).

    The same array ``pa.array`` makes (NaN stays NaN, NaT is null, booleans bit-packed),
    without it: ``pa.array`` asks pandas whether its input is a pandas object, which
    imports pandas (0.5-0.8 s of CPU) in a stage that never uses it.
    """
    kind = values.dtype.kind
    if values.ndim != 1 or kind not in "fiubM" or not values.dtype.isnative:
        return None
    n = values.size
    if kind == "b":
        bits = pa.py_buffer(np.packbits(values, bitorder="little"))
        return pa.Array.from_buffers(pa.bool_(), n, [None, bits])
    data = np.ascontiguousarray(values)
    if kind == "M":
        unit = np.datetime_data(values.dtype)[0]
        if unit not in ("s", "ms", "us", "ns"):
            return None
        nat = np.isnat(data)
        valid = pa.py_buffer(np.packbits(~nat, bitorder="little")) if nat.any() else None
        return pa.Array.from_buffers(pa.timestamp(unit, tz=tz), n, [valid, pa.py_buffer(data.view(np.int64))],
                                     null_count=int(nat.sum()))
    return pa.Array.from_buffers(pa.from_numpy_dtype(data.dtype), n, [None, pa.py_buffer(data)])


def _arrow_array(values, unit: str) -> pa.Array:
    """One column as an arrow array (numpy ``datetime64`` of unit :data:`UTC_UNIT`: tz-aware)."""
    if isinstance(values, np.ndarray):
        arr = _numpy_arrow(values, tz="UTC" if unit == UTC_UNIT else None)
        if arr is not None:
            return arr
    return pa.array(values)


def _arrow_table(columns: Mapping[str, np.ndarray] | pd.DataFrame, units: Mapping[str, str],
                 prov: Mapping[str, Any] | None, descriptions: Mapping[str, str] | None = None) -> pa.Table:
    """Flat columns as an arrow table: the unit (and description) of each column in its
    field metadata, the provenance (``None``: none) as schema metadata."""
    if _is_frame(columns):
        columns = {c: columns[c].to_numpy() for c in columns.columns}
    fields, arrays = [], []
    for name, values in columns.items():
        if name not in units:
            raise ValueError(f"column {name!r} has no unit")
        arr = _arrow_array(values, units[name])
        meta = {b"unit": units[name].encode()}
        if descriptions and name in descriptions:
            meta[b"description"] = descriptions[name].encode()
        fields.append(pa.field(name, arr.type, metadata=meta))
        arrays.append(arr)
    meta = None if prov is None else schema_metadata(prov, {f.name: units[f.name] for f in fields})
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))


def write_options(schema: pa.Schema) -> dict:
    """The parquet writer's options for a table of ``schema``: :data:`WRITE_OPTIONS` and
    each column's encoding (:data:`ENCODINGS`)."""
    encoding = {}
    for f in schema:
        for test, name in ENCODINGS:
            if test(f.type):
                encoding[f.name] = name
                break
    return {**WRITE_OPTIONS, "column_encoding": encoding} if encoding else dict(WRITE_OPTIONS)


def _write_table_atomic(path: Path, table: pa.Table) -> None:
    """One table to ``path`` (:data:`WRITE_OPTIONS`), unique temporary name, rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_path_for(path)
    try:
        pq.write_table(table, tmp, **write_options(table.schema))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_parquet(
    path: str | os.PathLike,
    columns: Mapping[str, np.ndarray] | pd.DataFrame,
    units: Mapping[str, str],
    prov: Mapping[str, Any],
    descriptions: Mapping[str, str] | None = None,
) -> None:
    """Write flat columns to parquet atomically with units and provenance.

    Parameters
    ----------
    path : path of the file to write.
    columns : column name -> 1-D array (or a DataFrame), time column first.
    units : column name -> unit string ("s", "m", "deg", "1", "count", ...);
        every column must have one.
    prov : provenance record, see :func:`provenance`.
    descriptions : optional column name -> one-line description.
    """
    _write_table_atomic(Path(path), _arrow_table(columns, units, prov, descriptions))


class ParquetStream:
    """A parquet file written row group by row group, in bounded memory.

    The same file as :func:`write_parquet` (units in the field metadata, zstd, page
    checksums, a unique temporary name renamed into place only by :meth:`close`), for
    tables too long to hold at once: :meth:`write` adds the next rows (one row group
    or more), :meth:`close` writes the provenance (:func:`schema_metadata`), known only
    at the end (quality counts), and renames the file into place; :meth:`abort` (or leaving a ``with``
    block by an exception) removes the temporary files and leaves any earlier file
    under the final name untouched.

    The provenance lives in the arrow schema, which parquet stores before the first row
    group can be flushed, so a file of several row groups is written twice: the row
    groups go to a first temporary file as they come, and :meth:`close` copies them,
    one row group at a time (page checksums verified), into a second one under the
    final schema.  The first rows are held back until a second :meth:`write`, so a file
    of one row group is written once, exactly as :func:`write_parquet` writes it.
    Memory: one row group (the largest ``write``), whatever the file's length.

    When the provenance is known before the rows (``prov`` given to the constructor, e.g.
    the simulator's truth table), the file is written once, row group by row group, and
    :meth:`close` takes no provenance.

    Parameters
    ----------
    path : the final path.
    units, descriptions : as for :func:`write_parquet`; every write has the same columns,
        in the same order, with the same types (a mismatch is a ``ValueError`` naming the column).
    prov : the provenance, when it is known at the start (see above).
    """

    def __init__(self, path: str | os.PathLike, units: Mapping[str, str],
                 descriptions: Mapping[str, str] | None = None, prov: Mapping[str, Any] | None = None):
        self.path = Path(path)
        self.units = dict(units)
        self.descriptions = dict(descriptions or {})
        self._prov = None if prov is None else dict(prov)
        self.rows = 0
        self.row_groups = 0
        self._held: pa.Table | None = None
        self._writer: pq.ParquetWriter | None = None
        self._tmp: Path | None = None
        self._schema: pa.Schema | None = None

    def __enter__(self) -> "ParquetStream":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def _check(self, table: pa.Table) -> None:
        """The first row group fixes the columns and types; later ones must match them."""
        if self._schema is None:
            self._schema = table.schema
            return
        got = [(f.name, f.type) for f in table.schema]
        want = [(f.name, f.type) for f in self._schema]
        if got != want:
            k = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), min(len(got), len(want)))
            name, typ = got[k] if k < len(got) else ("(none)", "-")
            first = f"{want[k][0]!r} ({want[k][1]})" if k < len(want) else "no column"
            raise ValueError(f"{self.path}: row group {self.row_groups + 1}, column {k + 1}: {name!r} ({typ}) "
                             f"where the first row group has {first}")

    def write(self, columns: Mapping[str, np.ndarray] | pd.DataFrame) -> None:
        """Append rows (every column of the file, equal lengths)."""
        table = _arrow_table(columns, self.units, None, self.descriptions)
        self._check(table)
        self.rows += table.num_rows
        self.row_groups += 1
        if self._prov is not None:          # provenance known: one pass, no copy
            if self._writer is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._tmp = tmp_path_for(self.path)
                meta = schema_metadata(self._prov, self._field_units())
                self._writer = pq.ParquetWriter(self._tmp, table.schema.with_metadata(meta),
                                               **write_options(table.schema))
            self._writer.write_table(table)
            return
        if self._writer is None and self._held is None:
            self._held = table
            return
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = tmp_path_for(self.path)
            self._writer = pq.ParquetWriter(self._tmp, self._held.schema, **write_options(self._held.schema))
            self._writer.write_table(self._held)
            self._held = None
        self._writer.write_table(table)

    def close(self, prov: Mapping[str, Any] | None = None) -> None:
        """Write the provenance (unless given to the constructor) and rename the file into place."""
        if self._prov is not None:
            if prov is not None:
                raise ValueError(f"{self.path}: provenance given twice")
            if self._writer is None:
                raise ValueError(f"{self.path}: no rows written")
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.path)
            self._tmp = None
            return
        if prov is None:
            raise ValueError(f"{self.path}: close() needs the provenance")
        meta = schema_metadata(prov, self._field_units())
        if self._writer is None:
            if self._held is None:
                raise ValueError(f"{self.path}: no rows written")
            table, self._held = self._held.replace_schema_metadata(meta), None
            _write_table_atomic(self.path, table)
            return
        self._writer.close()
        self._writer = None
        first, self._tmp = self._tmp, None
        final = tmp_path_for(self.path)
        try:
            src = pq.ParquetFile(first, page_checksum_verification=True)
            with pq.ParquetWriter(final, src.schema_arrow.with_metadata(meta), **write_options(src.schema_arrow)) as out:
                for i in range(src.num_row_groups):
                    out.write_table(src.read_row_group(i).replace_schema_metadata(meta))
            os.replace(final, self.path)
        finally:
            for p in (first, final):
                if p.exists():
                    p.unlink()

    def _field_units(self) -> dict[str, str]:
        """Column -> unit of the columns written, in order (the provenance's unit map)."""
        return {f.name: self.units[f.name] for f in self._schema} if self._schema is not None else {}

    def abort(self) -> None:
        """Drop what was written (no file under the final name is created or changed)."""
        self._held = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._tmp is not None and self._tmp.exists():
            self._tmp.unlink()
        self._tmp = None


def schema_metadata(prov: Mapping[str, Any], units: Mapping[str, str]) -> dict[bytes, bytes]:
    """The schema metadata of a parquet file: the provenance with its unit map, and pandas' attrs.

    Parameters
    ----------
    prov : provenance record, see :func:`provenance`.
    units : column name -> unit of the columns written, in order.

    Returns
    -------
    dict
        ``{b"tetrad": provenance JSON with "units", b"PANDAS_ATTRS": {"units", "tetrad"} JSON}``.
    """
    record = _jsonable({**dict(prov), "units": dict(units)})
    return {PROVENANCE_KEY: json.dumps(record).encode(),
            PANDAS_ATTRS_KEY: json.dumps({"units": record["units"], "tetrad": record}).encode()}


def read_provenance(path: str | os.PathLike) -> dict:
    """The ``tetrad`` provenance record of a parquet file."""
    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(PROVENANCE_KEY)
    return json.loads(raw) if raw else {}


def read_units(path: str | os.PathLike) -> dict[str, str]:
    """Column name -> unit, from a parquet file's field metadata."""
    schema = pq.read_schema(path)
    return {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}


def _one_line(exc: BaseException) -> str:
    """``Type: message`` of an exception on one line (pyarrow's messages can run over several)."""
    return f"{exc.__class__.__name__}: {' '.join(str(exc).split())}"


def _checked_columns(path: Path, required: Sequence[str], columns: Sequence[str] | None) -> list[str] | None:
    """The columns of ``columns`` the file has (None: all), after checking that ``path``
    exists, is parquet and has every ``required`` column (:class:`TetradError` otherwise)."""
    if not path.exists():
        raise TetradError(f"{path}: no such file (run the stage that writes it first)")
    try:
        schema = pq.read_schema(path)
    except Exception as exc:  # pyarrow raises several types for a non-parquet file
        raise TetradError(f"{path}: not a parquet file ({_one_line(exc)})") from None
    missing = [c for c in required if c not in schema.names]
    if missing:
        raise TetradError(f"{path}: missing column {missing[0]!r}" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    return None if columns is None else [c for c in columns if c in schema.names]


def read_parquet(path: str | os.PathLike, required: Sequence[str] = (), columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Read a stage's parquet file, or raise :class:`TetradError` naming file and problem."""
    path = Path(path)
    cols = _checked_columns(path, required, columns)
    try:
        table = pq.read_table(path, columns=cols, page_checksum_verification=True)
    except (OSError, pa.ArrowException) as exc:   # a page checksum that fails, a body that cannot be read
        raise TetradError(f"{path}: corrupt parquet file ({_one_line(exc)})") from None
    return frame_with_units(table)


def open_parquet(path: str | os.PathLike, required: Sequence[str] = ()) -> pq.ParquetFile:
    """A stage's parquet file opened for reading by row group (its metadata, statistics
    and row groups; pages read through it are checksum-verified), after the checks of
    :func:`read_parquet`; a :class:`TetradError` naming the file and the problem otherwise.
    Close it (``with``) when done."""
    path = Path(path)
    _checked_columns(path, required, None)
    try:
        return pq.ParquetFile(path, page_checksum_verification=True)
    except (OSError, pa.ArrowException) as exc:
        raise TetradError(f"{path}: corrupt parquet file ({_one_line(exc)})") from None


def iter_parquet_row_groups(path: str | os.PathLike, required: Sequence[str] = (),
                            columns: Sequence[str] | None = None) -> Iterator[pa.Table]:
    """A stage's parquet file one row group at a time, in bounded memory.

    The checks, verification and messages of :func:`read_parquet` (the columns the file
    lacks are left out of ``columns``); a row group that cannot be read is a
    :class:`TetradError` naming the file and the row group (1-based). The tables
    concatenated and given to :func:`frame_with_units` are ``read_parquet(path, required,
    columns)``; memory is one row group of the columns asked for, whatever the file's
    length. Arrow tables, not frames: a reader that keeps a few rows of each group works
    on their columns as arrays (a DataFrame copies its ``attrs``, the provenance, at
    every selection).

    Yields
    ------
    pyarrow.Table
        The rows of one row group, with the file's schema metadata.
    """
    path = Path(path)
    cols = _checked_columns(path, required, columns)
    pf = open_parquet(path)
    with pf:
        for i in range(pf.num_row_groups):
            try:
                table = pf.read_row_group(i, columns=cols)
            except (OSError, pa.ArrowException) as exc:
                raise TetradError(f"{path}: row group {i + 1} of {pf.num_row_groups}: corrupt parquet file "
                                  f"({_one_line(exc)})") from None
            yield table


def frame_with_units(table: pa.Table) -> pd.DataFrame:
    """A pyarrow table as a DataFrame with ``attrs["units"]`` (column -> unit) and ``attrs["tetrad"]``.

    The units come from the field metadata (every tetrad parquet file has it, also those
    written before the unit map joined the provenance); the provenance from the schema.
    """
    df = table.to_pandas()
    raw = (table.schema.metadata or {}).get(PROVENANCE_KEY)
    df.attrs["tetrad"] = json.loads(raw) if raw else {}
    df.attrs["units"] = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
    return df


#: zlib level of the PNG figures (Pillow's default is 6): the same pixels, encoded in
#: two thirds of the time (65 ms instead of 105 ms for a 1100 x 1474 figure), 14 % larger.
PNG_COMPRESS_LEVEL = 3


def savefig_atomic(fig, path: str | os.PathLike, **kwargs) -> None:
    """Save a matplotlib figure atomically (PNG by default; a ``.png`` at
    :data:`PNG_COMPRESS_LEVEL` unless ``pil_kwargs`` says otherwise)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_path_for(path, suffix=path.suffix)
    if path.suffix.lower() == ".png" and "format" not in kwargs:
        kwargs = {**kwargs, "pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL, **kwargs.get("pil_kwargs", {})}}
    try:
        fig.savefig(tmp, **kwargs)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
