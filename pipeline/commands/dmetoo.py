"""``tetrad dmetoo DIR``: a thin command over :func:`pipeline.dmetoo.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage
from pipeline.options import DMETOO_METHODS, DMETOO_WINDOW_S

STAGE = "dmetoo"

READS = ("DIR/state.parquet (DME ranges, navigator position)", "DIR/header.json (DME stations)")
WRITES = ("DIR/dme.parquet", "DIR/residuals.parquet", "DIR/dmetoo.txt", "DIR/plots/dmetoo.png",
          "DIR/dme-epoch.parquet, DIR/residuals-epoch.parquet, DIR/dmetoo-epoch.txt, DIR/plots/dmetoo-epoch.png "
          "(--method epoch)")


def build_parser() -> StageParser:
    p = StageParser(STAGE, reads=READS, writes=WRITES, description="DME reference trajectory and navigator position errors (residuals).")
    p.add_argument("dir", help="flight folder holding state.parquet")
    p.add_argument("--method", choices=DMETOO_METHODS, default="smooth",
                   help="smoothed reference (default) or independent epoch fixes")
    p.add_argument("--window", type=float, default=DMETOO_WINDOW_S, metavar="S",
                   help="epoch fixes: use the ranges of the last S seconds (default %(default)s)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, run the stage (one stderr line when there is no usable DME reading); the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import dmetoo  # the stage's libraries only once there is work (not for --help)
    return emit(dmetoo.run(args.dir, method=args.method, window_s=args.window, argv=argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], STAGE))
