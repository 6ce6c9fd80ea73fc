"""The files of one decoded run, written atomically (:mod:`tetradcore.io`): STATE and
FAST as parquet row groups while the run is decoded (:class:`RunStreams`), the rest
when it is done (:func:`finish_run`); :func:`write_run` writes a whole run at once."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from pipeline.decode.report import DecodeReport
from pipeline.decode.state import Columns
from pipeline.flightdir import flight_id
from tetradcore.io import ParquetStream, atomic_write_text


@dataclass(frozen=True)
class RunFiles:
    """The files written for one run (``fast`` None when the run has no fast frames)."""

    state: Path
    fast: Path | None
    header: Path
    decode: Path
    listing: Path
    performance: Path

    @property
    def paths(self) -> list[Path]:
        """Every file written, in writing order."""
        return [p for p in (self.state, self.fast, self.header, self.decode, self.listing, self.performance) if p]


@dataclass(frozen=True)
class RunOutputs:
    """The content of one run's files.

    Attributes
    ----------
    state, fast : state.parquet and fast.parquet columns (``fast`` empty: no file, and a
        stale one is removed).
    header : header.json content.
    decode : decode.json content.
    listing : fltst.txt text.
    performance : performance.json content.
    provenance : provenance record of both parquet files.
    """

    state: Columns
    fast: Columns
    header: dict
    decode: DecodeReport
    listing: str
    performance: dict
    provenance: dict


class RunStreams:
    """state.parquet and fast.parquet of one run, written row group by row group
    (:class:`tetradcore.io.ParquetStream`); nothing appears under the final names until
    :func:`finish_run`.  ``has_fast`` False: the run has no fast frames, no fast.parquet
    is written and a stale one is removed."""

    def __init__(self, folder: Path, has_fast: bool):
        self.folder = folder
        self.has_fast = has_fast
        self._state: ParquetStream | None = None
        self._fast: ParquetStream | None = None
        self._empty_state: Columns | None = None

    def state(self, c: Columns) -> None:
        """Append STATE rows (a piece with no row is kept only for the columns of an empty run)."""
        if not len(next(iter(c.values.values()), ())):
            self._empty_state = self._empty_state or c
            return
        if self._state is None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._state = ParquetStream(self.folder / "state.parquet", c.units)
        self._state.write(c.values)

    def fast(self, c: Columns) -> None:
        """Append FAST rows."""
        if self._fast is None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._fast = ParquetStream(self.folder / "fast.parquet", c.units)
        self._fast.write(c.values)

    def close(self, prov: dict) -> tuple[Path, Path | None]:
        """Rename both files into place with the provenance; returns their paths."""
        if self._state is None:
            self.state_empty()
        self._state.close(prov)
        fast = None
        if self._fast is not None:
            self._fast.close(prov)
            fast = self.folder / "fast.parquet"
        elif (self.folder / "fast.parquet").exists():
            (self.folder / "fast.parquet").unlink()
        return self.folder / "state.parquet", fast

    def state_empty(self) -> None:
        """The STATE file of a run without rows: its columns, no row."""
        c = self._empty_state
        if c is None:
            raise ValueError(f"{self.folder}: no STATE columns to write")
        self.folder.mkdir(parents=True, exist_ok=True)
        self._state = ParquetStream(self.folder / "state.parquet", c.units)
        self._state.write(c.values)

    def abort(self) -> None:
        for w in (self._state, self._fast):
            if w is not None:
                w.abort()


def finish_run(streams: RunStreams, *, header: dict, decode: DecodeReport, listing: str, performance: dict,
               provenance: dict) -> RunFiles:
    """Close a run's parquet streams and write its other files; returns their paths."""
    state, fast = streams.close(provenance)
    folder = streams.folder
    files = RunFiles(state=state, fast=fast, header=folder / "header.json", decode=folder / "decode.json",
                     listing=folder / "fltst.txt", performance=folder / "performance.json")
    atomic_write_text(files.header, json.dumps(header, indent=2) + "\n")
    atomic_write_text(files.decode, decode.to_json())
    atomic_write_text(files.listing, listing)
    performance = {"flight_id": flight_id(header, folder.resolve().name), **performance}
    atomic_write_text(files.performance, json.dumps(performance, indent=2, default=float) + "\n")
    return files


def write_run(folder: Path, out: RunOutputs) -> RunFiles:
    """Write the files of one whole run into ``folder`` (created); returns their paths."""
    streams = RunStreams(folder, has_fast=bool(out.fast))
    streams.state(out.state)
    if out.fast:
        streams.fast(out.fast)
    return finish_run(streams, header=out.header, decode=out.decode, listing=out.listing,
                      performance=out.performance, provenance=out.provenance)
