"""``tetrad gtonyk DIR``: a thin command over :func:`pipeline.gtonyk.run`."""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, emit, run_stage
from pipeline.options import GTONYK_EVERY_S, GTONYK_MODELS, GTONYK_MODES, GTONYK_REFERENCES

STAGE = "gtonyk"

READS = ("DIR/residuals.parquet (--reference dme)", "DIR/state.parquet",
         "DIR/truth.parquet (--reference truth)", "DIR/header.json")
WRITES = ("DIR/tiltdrift.json", "DIR/gtonyk.txt", "DIR/plots/gtonyk.png",
          "DIR/tiltdrift-truth.json, DIR/gtonyk-truth.txt, DIR/plots/gtonyk-truth.png (--reference truth)")


def build_parser() -> StageParser:
    p = StageParser(STAGE, reads=READS, writes=WRITES, description="Fit the tilt-drift error model (report Appendix A) to the "
                    "navigator's errors of one flight folder; write tiltdrift.json, gtonyk.txt "
                    "and plots/gtonyk.png (tiltdrift-truth.json, gtonyk-truth.txt and "
                    "plots/gtonyk-truth.png with --reference truth).")
    p.add_argument("dir", metavar="DIR", help="flight folder (residuals.parquet, state.parquet)")
    p.add_argument("--every", type=float, default=GTONYK_EVERY_S, metavar="S",
                   help="sampling interval of the errors, s (default 60, so that samples are "
                        "close to uncorrelated)")
    p.add_argument("--mode", choices=GTONYK_MODES, default="position",
                   help="fit position errors (flights), velocity errors (static laboratory runs: "
                        "the recorded velocity is the error), or both (default position)")
    p.add_argument("--model", choices=GTONYK_MODELS, default="classical",
                   help="classical tilt-drift model (the report's apparent drift and error "
                        "growth); extended: error-state model at rest with Earth-rate coupling "
                        "(laboratory runs); physical: the navigator's error equations along the "
                        "flight, whose drift rates estimate the gyro drift (flights); the last two "
                        "are compared with the classical fit in the outputs")
    p.add_argument("--weighted", action="store_true",
                   help="weighted least squares with DMETOO's sigma_n_m/sigma_e_m (position mode)")
    p.add_argument("--reference", choices=GTONYK_REFERENCES, default="dme",
                   help="position reference of position mode: dme = DMETOO's residuals.parquet "
                        "(default); truth = STATE minus truth.parquet (simulated runs: the true "
                        "error); static = STATE minus the position at the start of navigation "
                        "(laboratory runs at rest)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, fit, print the warnings (stderr) and the one-line summary; the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from pipeline import gtonyk  # the stage's libraries only once there is work (not for --help)
    result = gtonyk.run(args.dir, every_s=args.every, mode=args.mode, model=args.model,
                        weighted=args.weighted, reference=args.reference, argv=argv)
    return emit(result, stderr_first=True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], STAGE))
