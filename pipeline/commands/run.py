"""``tetrad run DIR``: a thin command over :func:`pipeline.chain.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage

READS = ("DIR/tape.tap", "DIR/truth.parquet (if present)")
WRITES = ("everything make's demo writes: DIR/quicklook.txt and the files of fltst, dmetoo, yprgrf, llplot, "
          "gtonyk, mygraf, foorea and report (see their help)",)


def build_parser() -> StageParser:
    p = StageParser("run", reads=READS, writes=WRITES, description=(
        "Run every stage after the simulation over one flight folder, in one process, with make's "
        "options (quicklook, fltst, dmetoo, yprgrf, llplot, gtonyk, mygraf, foorea, report; a "
        "laboratory run leaves out the DME stages): the imports are paid once."))
    p.add_argument("dir", metavar="DIR", help="flight folder holding tape.tap (tetrad simulate PLAN -o DIR)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, run the chain, print what each stage said and one line per stage; the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import chain  # the stage's libraries only once there is work (not for --help)
    return emit(chain.run(args.dir, argv=argv), stderr_first=True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "run"))
