"""``tetrad faultstudy``: the off-line parity-residual failure-detection study.

A thin command over :func:`pipeline.faultstudy.run`.
"""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser
from pipeline.faultstudy import DEFAULT_SEED, STAGE, run
from pipeline.faultstudy.detection import HORIZON_FRAMES

READS = ("DIR/fast.parquet (40-Hz raw sums) and DIR/header.json of each DIR",)
WRITES = ("OUT/faultstudy.csv", "OUT/faultstudy.txt", "OUT/plots/faultstudy-*.png")


def build_parser() -> StageParser:
    p = StageParser(STAGE, reads=READS, writes=WRITES, description=(
        "Rerun the navigator's parity-residual failure detection on the recorded 40-Hz raw sums of flight "
        "folders with simulated step-bias failures (report Tables 15 and 16); write OUT/faultstudy.csv, "
        "OUT/faultstudy.txt and OUT/plots/faultstudy-*.png."))
    p.add_argument("dirs", nargs="+", metavar="DIR", help="flight folders (fast.parquet with the raw sums, header.json), one per environment")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--threshold", type=float, default=5.0, metavar="COUNTS", help="detection threshold on the parity sum since onset, counts (default %(default)s)")
    p.add_argument("--cases", type=int, default=80, metavar="N", help="onset frames per level and axis (default %(default)s)")
    p.add_argument("--sensor", choices=("gyro", "accel"), default="gyro", help="sensor kind failed (default %(default)s)")
    p.add_argument("--frames", type=int, default=10, metavar="K", help="frames counted one by one (default %(default)s)")
    p.add_argument("--horizon", type=int, default=HORIZON_FRAMES, metavar="FRAMES", help="frames after onset within which a detection counts (default %(default)s)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, metavar="S", help="seed of the case draws (default %(default)s)")
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    res = run(args.dirs, args.out, threshold_counts=args.threshold, cases=args.cases, sensor=args.sensor, frames=args.frames,
              seed=args.seed, horizon_frames=args.horizon, argv=["tetrad", STAGE, *argv])
    t = res.tables.timing
    per_case = t["detection_s"] / max(1, t["detection_cases"]) * 1e6
    print(f"faultstudy: {len(res.segments)} environment(s), {t['detection_cases']} detection cases "
          f"({per_case:.0f} µs per case), threshold {args.threshold:g} counts")
    print(res.paths["txt"].read_text(encoding="utf-8"), end="")
    print(f"wrote {res.paths['csv']}, {res.paths['txt']} and {sum(1 for k in res.paths if k.startswith('plot'))} figures")
    return res.exit_code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
