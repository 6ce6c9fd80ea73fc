"""``tetrad foorea DIR``: a thin command over :func:`pipeline.foorea.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage
from pipeline.options import FOOREA_CHANNEL, FOOREA_RESOLUTION_HZ

READS = ("DIR/fast.parquet (40-Hz raw sums)", "DIR/header.json (calibration)")
WRITES = ("DIR/plots/foorea-<channel>.png", "DIR/foorea-<channel>.csv (the peaks)",
          "DIR/plots/foorea-allan.png, DIR/foorea-allan.csv (--allan)")


def build_parser() -> StageParser:
    p = StageParser("foorea", reads=READS, writes=WRITES, description="Power spectrum (and Allan deviation) of a FAST channel.")
    p.add_argument("dir", help="flight folder (fast.parquet, header.json)")
    p.add_argument("--channel", default=FOOREA_CHANNEL, help="gyro1-4, accel1-4, roll/pitch/yaw/skew-gyro, or a fast column (default %(default)s: the pitch gyro)")
    p.add_argument("--start", type=float, default=None, help="segment start, s of navigation")
    p.add_argument("--end", type=float, default=None, help="segment end, s of navigation")
    p.add_argument("--resolution", type=float, default=FOOREA_RESOLUTION_HZ, help="frequency resolution, Hz (Welch segment = 1/resolution s; default %(default)s)")
    p.add_argument("--peaks", type=int, default=6, help="number of peaks to find and label (default %(default)s)")
    p.add_argument("--fmin", type=float, default=None, help="ignore peaks below this frequency, Hz (default two resolution bins)")
    p.add_argument("--allan", action="store_true", help="also the Allan deviation of each gyro over the segment (a static segment)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, compute the spectrum (and Allan deviation), print the peaks; the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import foorea  # the stage's libraries only once there is work (not for --help)
    result = foorea.run(args.dir, channel=args.channel, start_s=args.start, end_s=args.end,
                        resolution_hz=args.resolution, peaks=args.peaks, fmin_hz=args.fmin, allan=args.allan,
                        argv=argv)
    return emit(result)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "foorea"))
