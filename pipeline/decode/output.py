"""The files of one decoded run, written atomically (:mod:`tetradcore.io`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from pipeline.decode.report import DecodeReport
from pipeline.decode.state import Columns
from tetradcore.io import atomic_write_text, write_parquet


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


def write_run(folder: Path, out: RunOutputs) -> RunFiles:
    """Write the files of one run into ``folder`` (created); returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    files = RunFiles(state=folder / "state.parquet", fast=folder / "fast.parquet" if out.fast else None,
                     header=folder / "header.json", decode=folder / "decode.json", listing=folder / "fltst.txt",
                     performance=folder / "performance.json")
    write_parquet(files.state, out.state.values, out.state.units, out.provenance)
    if out.fast:
        write_parquet(files.fast, out.fast.values, out.fast.units, out.provenance)
    elif (folder / "fast.parquet").exists():
        (folder / "fast.parquet").unlink()
    atomic_write_text(files.header, json.dumps(out.header, indent=2) + "\n")
    atomic_write_text(files.decode, out.decode.to_json())
    atomic_write_text(files.listing, out.listing)
    atomic_write_text(files.performance, json.dumps(out.performance, indent=2, default=float) + "\n")
    return files
