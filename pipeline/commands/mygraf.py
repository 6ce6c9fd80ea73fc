"""``tetrad mygraf DIR``: a thin command over :func:`pipeline.mygraf.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage
from pipeline.options import MYGRAF_THRESHOLD_COUNTS, MYGRAF_WINDOW_FRAMES

READS = ("DIR/fast.parquet (40-Hz raw sums)", "DIR/header.json (calibration)", "DIR/state.parquet (if present)")
WRITES = ("DIR/parity.parquet", "DIR/plots/mygraf-gyro.png", "DIR/plots/mygraf-accel.png", "DIR/plots/mygraf-parity.png")


def build_parser() -> StageParser:
    p = StageParser("mygraf", reads=READS, writes=WRITES, description="Raw sensor increments and parity residuals from a flight folder's FAST data.")
    p.add_argument("dir", help="flight folder (fast.parquet, header.json; state.parquet optional)")
    p.add_argument("--start", type=float, default=None, help="segment start, s of navigation")
    p.add_argument("--end", type=float, default=None, help="segment end, s of navigation")
    p.add_argument("--threshold", type=float, default=MYGRAF_THRESHOLD_COUNTS, help="parity-sum detection threshold, counts (default %(default)s)")
    p.add_argument("--window", type=int, default=MYGRAF_WINDOW_FRAMES, help="parity-sum window, frames (default %(default)s)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, plot and tabulate the parity; print the window sums' first crossings; the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import mygraf  # the stage's libraries only once there is work (not for --help)
    result = mygraf.run(args.dir, start_s=args.start, end_s=args.end, threshold_counts=args.threshold,
                        window_frames=args.window, argv=argv)
    return emit(result)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "mygraf"))
