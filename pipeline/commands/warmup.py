"""``tetrad warmup``: a thin command over :func:`pipeline.warmup.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage

READS = ("nothing: a two-minute flight is simulated into a temporary folder",)
WRITES = ("numba's cache next to each kernel's module (__pycache__/*.nbi, *.nbc)",)


def build_parser() -> StageParser:
    p = StageParser("warmup", reads=READS, writes=WRITES, description=(
        "Compile every numba kernel once into its on-disk cache (make runs this once per venv), by "
        "simulating, decoding and referencing a two-minute flight; then every later process loads "
        "the kernels instead of compiling them."))
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, warm up, print one line per kernel module; the exit code (1: a kernel not cached)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    build_parser().parse_args(argv)
    from pipeline import warmup

    return emit(warmup.run(argv=argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "warmup"))
