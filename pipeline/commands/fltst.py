"""``tetrad fltst TAPE -o DIR``: decode a flight tape into STATE and FAST, tabulate performance.

A thin command over :func:`pipeline.fltst.run`: one summary line per run decoded, on
stdout, or on stderr when the run lost data.  Exit status: 0 clean; 1 a run decoded but
lost data (see decode.json); 2 the input is not a tape (file, byte offset and problem named).
"""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, add_out
from pipeline.options import FLTST_EVERY_S

READS = ("TAPE (SIMH tape image)",)
WRITES = ("DIR/state.parquet", "DIR/fast.parquet", "DIR/header.json", "DIR/decode.json", "DIR/fltst.txt",
          "DIR/performance.json", "(--run all: DIR/run<N>/ with these files, one per run)")


def build_parser() -> StageParser:
    p = StageParser("fltst", reads=READS, writes=WRITES, description="Decode a Tetrad flight tape (SIMH image, tape specification) into "
                    "state.parquet, fast.parquet, header.json, decode.json and fltst.txt.")
    p.add_argument("tape", metavar="TAPE", help="SIMH tape image (*.tap)")
    add_out(p, metavar="DIR", default=None, aliases=("--output",), help="output folder (default: the tape's folder)")
    p.add_argument("--run", default="1", metavar="N|all",
                   help="run on the tape, counted from 1 (default 1); 'all': one sub-folder run<N> per run")
    p.add_argument("--every", type=float, default=FLTST_EVERY_S, metavar="S",
                   help="interval of the attitude and range tabulation, s of navigation (default 60)")
    p.add_argument("--no-repair", action="store_true", help="do not repair raw-sum spikes (unwrap only)")
    p.add_argument("--past-logical-end", action="store_true",
                   help="read on after the logical end of tape (two tape marks), as tape recovery does")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, decode, print one line per run; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import fltst  # the stage's libraries only once there is work (not for --help)
    res = fltst.run(args.tape, args.out, run=args.run, every_s=args.every, repair=not args.no_repair,
                     past_logical_end=args.past_logical_end, argv=argv)
    for r in res.runs:
        print(r.line, file=sys.stderr if r.degraded else sys.stdout)
    return res.exit_code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
