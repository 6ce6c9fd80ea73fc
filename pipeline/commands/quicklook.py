"""``tetrad quicklook TAPE``: a thin command over :func:`pipeline.quicklook.run`."""

from __future__ import annotations

import sys

from pipeline import quicklook
from pipeline.commands.args import StageParser, emit, plain, run_stage

READS = ("TAPE (SIMH tape image)",)
WRITES = ("nothing: the quick look prints to stdout",)


def build_parser() -> StageParser:
    p = StageParser("quicklook", reads=READS, writes=WRITES,
                    description=plain(" ".join(quicklook.__doc__.split("\n\n")[:2])))
    p.add_argument("tape", help="SIMH tape image (*.tap)")
    p.add_argument("--every", type=int, default=1, metavar="N", help="tabulate every N-th block (default 1)")
    p.add_argument("--run", type=int, default=None, metavar="N",
                   help="only run N (its position on the tape, from 1)")
    p.add_argument("--limit", type=int, default=None, metavar="N",
                   help="at most N table lines (or dumped records) per run")
    p.add_argument("--hex", action="store_true", help="dump records as byte offset + hex words")
    p.add_argument("--decoded", action="store_true",
                   help="with --hex: words after complement and bit repair (default: raw as on tape)")
    p.add_argument("--past-logical-end", action="store_true",
                   help="read on after the logical end of tape (two tape marks), as tape recovery does")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the quick look; returns the exit status (see :mod:`pipeline.quicklook`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    result = quicklook.run(a.tape, every=a.every, run_number=a.run, limit=a.limit, hex_dump=a.hex,
                           decoded=a.decoded, past_logical_end=a.past_logical_end, argv=argv)
    return emit(result)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], "quicklook"))
