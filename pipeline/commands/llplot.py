"""``tetrad llplot DIR``: a thin command over :func:`pipeline.llplot.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage

READS = ("DIR/state.parquet", "DIR/dme.parquet (if present)", "DIR/truth.parquet (if present)", "DIR/header.json")
WRITES = ("DIR/plots/llplot.png",)


def build_parser() -> StageParser:
    p = StageParser("llplot", reads=READS, writes=WRITES, description="Ground tracks of the navigator, the DME reference and truth.")
    p.add_argument("dir", help="flight folder holding state.parquet (and dme.parquet, truth.parquet)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse and draw the ground tracks; the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import llplot  # the stage's libraries only once there is work (not for --help)
    return emit(llplot.run(args.dir, argv=argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "llplot"))
