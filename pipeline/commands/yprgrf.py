"""``tetrad yprgrf DIR``: a thin command over :func:`pipeline.yprgrf.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, add_out, emit, run_stage

READS = ("DIR/state.parquet", "DIR/truth.parquet (if present)", "DIR/header.json")
WRITES = ("DIR/plots/yprgrf.png (or -o PNG)",)


def build_parser() -> StageParser:
    p = StageParser("yprgrf", reads=READS, writes=WRITES, description="Plot north and east velocity, altitude, yaw, pitch and roll "
                    "of a flight folder against navigation time (report Figures 23-24); write "
                    "plots/yprgrf.png.")
    p.add_argument("dir", metavar="DIR", help="flight folder (state.parquet; truth.parquet if present)")
    p.add_argument("--start", type=float, default=None, metavar="S", help="first navigation time, s")
    p.add_argument("--end", type=float, default=None, metavar="S", help="last navigation time, s")
    p.add_argument("--no-truth", action="store_true", help="do not overlay truth.parquet")
    add_out(p, default=None, metavar="PNG", aliases=("--output",), help="output image (default DIR/plots/yprgrf.png)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, plot, print ``wrote PNG`` (and a warning for missing columns); the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import yprgrf  # the stage's libraries only once there is work (not for --help)
    result = yprgrf.run(args.dir, start_s=args.start, end_s=args.end, overlay_truth=not args.no_truth,
                        output=args.out, argv=argv)
    return emit(result)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "yprgrf"))
