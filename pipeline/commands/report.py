"""``tetrad report DIR``: a thin command over :func:`pipeline.report.run`."""

from __future__ import annotations

import sys

from pipeline import report
from pipeline.commands.args import StageParser, emit, run_stage

READS = ("DIR/state.parquet", "DIR/truth.parquet, DIR/residuals.parquet (if present)",
         "DIR/header.json, DIR/decode.json, DIR/fltst.txt, DIR/performance.json",
         "DIR/dmetoo.txt, DIR/tiltdrift*.json, DIR/gtonyk.txt", "DIR/plots/*.png")
WRITES = ("DIR/report.html (self-contained: plots embedded, BokehJS inlined; no network needed)",)


def build_parser() -> StageParser:
    p = StageParser(report.STAGE, reads=READS, writes=WRITES, description=(
        "Write one self-contained page, DIR/report.html, for a flight folder: the header, decode "
        "quality, the performance line, DMETOO and GTONYK results, every plot, and interactive time "
        "series of STATE (zoom, pan, hover). Open it in any browser; no server."))
    p.add_argument("dir", metavar="DIR", help="flight folder (state.parquet and the other stages' products)")
    p.add_argument("--max-points", type=int, default=report.MAX_POINTS, metavar="N",
                   help="points per interactive series at most (default %(default)s)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, write the page, print its path (and one line per missing product); the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    return emit(report.run(args.dir, max_points=args.max_points, argv=argv), stderr_first=True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], report.STAGE))
