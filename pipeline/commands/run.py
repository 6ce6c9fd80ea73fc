"""``tetrad run DIR``: a thin command over :func:`pipeline.chain.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage

READS = ("DIR/tape.tap", "DIR/truth.parquet (if present)")
WRITES = ("everything make's demo writes: DIR/quicklook.txt and the files of fltst, dmetoo, yprgrf, llplot, "
          "gtonyk, mygraf, foorea and report (see their help)",)


def _jobs(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n}: must be at least 1")
    return n


def build_parser() -> StageParser:
    p = StageParser("run", reads=READS, writes=WRITES, description=(
        "Run every stage after the simulation over one flight folder with make's options "
        "(quicklook, fltst, dmetoo, yprgrf, llplot, gtonyk, mygraf, foorea, report; a laboratory run "
        "leaves out the DME stages): the imports are paid once, independent stages run side by side "
        "(--jobs), and a stage whose outputs are newer than its inputs is not run again (up to date)."))
    p.add_argument("dir", metavar="DIR", help="flight folder holding tape.tap (tetrad simulate PLAN -o DIR)")
    p.add_argument("-j", "--jobs", type=_jobs, default=None, metavar="N",
                   help="stages run at once at most, each in a forked process (default 2, or the core count "
                        "if smaller; 1: one after the other in this process)")
    p.add_argument("--force", action="store_true", help="run every stage, even those up to date")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, run the chain, print what each stage said and one line per stage; the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import chain  # the stage's libraries only once there is work (not for --help)
    return emit(chain.run(args.dir, jobs=args.jobs, force=args.force, argv=argv), stderr_first=True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "run"))
