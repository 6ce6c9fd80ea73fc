"""``tetrad simulate``: fly a plan through the airborne models and write the tape.

A thin command over :func:`navsim.simulate.simulate`.
"""

from __future__ import annotations

import sys

from navsim.plans import builtin_plans
from navsim.simulate import simulate
from navsim.tapefaults import PRESETS
from pipeline.commands.args import StageParser


def build_parser() -> StageParser:
    p = StageParser("simulate", description=(
        "Fly a flight plan (or a motion-table profile, aircraft LAB) through the truth, sensor, "
        "CPU1, DME and recorder models and write DIR/tape.tap, DIR/truth.parquet and DIR/plan.toml."))
    p.add_argument("plan", metavar="PLAN", help=f"built-in plan name ({', '.join(builtin_plans())}) "
                   "or a TOML plan file")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulation (default 0)")
    p.add_argument("--faults", choices=PRESETS, default="none",
                   help="tape faults to inject: none (default), typical or harsh")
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
