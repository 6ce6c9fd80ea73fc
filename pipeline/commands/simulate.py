"""``tetrad simulate``: fly a plan through the airborne models and write the tape.

A thin command over :func:`navsim.simulate.simulate`.
"""

from __future__ import annotations

import sys

from navsim.plans import builtin_plans
from navsim.simulate import simulate
from navsim.tapefaults import PRESETS
from pipeline.commands.args import StageParser, add_out

#: The defaults of ``tetrad simulate``: make's (``make`` flies seed 1 with typical tape faults).
DEFAULT_SEED = 1
DEFAULT_FAULTS = "typical"

READS = ("PLAN (a built-in plan's TOML or a TOML plan file)",)
WRITES = ("DIR/tape.tap", "DIR/truth.parquet", "DIR/plan.toml (the plan as flown)")


def build_parser() -> StageParser:
    p = StageParser("simulate", reads=READS, writes=WRITES, description=(
        "Fly a flight plan (or a motion-table profile, aircraft LAB) through the truth, sensor, "
        "CPU1, DME and recorder models and write DIR/tape.tap, DIR/truth.parquet and DIR/plan.toml."))
    p.add_argument("plan", metavar="PLAN", help=f"built-in plan name ({', '.join(builtin_plans())}) "
                   "or a TOML plan file")
    add_out(p, required=True, metavar="DIR", help="output folder")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED,
                   help="seed of the simulation (default %(default)s, as make's SEED)")
    p.add_argument("--faults", choices=PRESETS, default=DEFAULT_FAULTS,
                   help="tape faults to inject: none, typical or harsh (default %(default)s, as make's FAULTS)")
    p.add_argument("--progress", action="store_true", help="show a progress bar even when stderr is not a terminal")
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    res = simulate(args.plan, args.out, seed=args.seed, faults=args.faults, progress=args.progress,
                   argv=["tetrad", "simulate", *argv])
    print(res.summary())
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
