"""``tetrad campaign [CAMPAIGN] -o OUT``: the whole test program, flight by flight, on dask.

A thin command over :func:`pipeline.campaign.runner.run_campaign`: loads the campaign
file (:func:`reference.campaign.load_campaign`; default the packaged one), selects the
rows (``--flights``, :func:`reference.campaign.select`), runs them and prints the
summary's program statistics.  Exit 0 when every flight is ok and no tape lost data, 1
when any flight is degraded or failed or lost tape records (bridged; campaign.txt says
which), 2 on bad input or an unreachable scheduler.
"""

from __future__ import annotations

import sys

from pipeline.commands.args import StageParser, run_stage
from tetradcore.errors import TetradError

STAGE = "campaign"
READS = ("CAMPAIGN (default: the packaged campaign file, reference/data/campaign.csv)",)
WRITES = ("OUT/<flight-id>[-s<seed>]/: plan.toml, campaign-flight.json and the stages' files of a flight folder",
          "OUT/campaign.parquet", "OUT/campaign.txt", "OUT/plots/fig17-*.png ... fig21-*.png")


def build_parser() -> StageParser:
    p = StageParser(STAGE, reads=READS, writes=WRITES, description=(
        "Simulate and reduce every selected row of a campaign file (simulate, fltst, dmetoo, gtonyk; "
        "laboratory rows without DME) into OUT/<flight-id>/ flight folders on dask.distributed, "
        "resumably; write OUT/campaign.parquet, OUT/campaign.txt and OUT/plots/ beside the report."))
    p.add_argument("campaign", metavar="CAMPAIGN", nargs="?", default=None,
                   help="campaign file (default: the packaged 1977-80 program, reference/data/campaign.csv)")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="campaign folder")
    p.add_argument("--flights", metavar="SELECTION", default=None,
                   help="comma-separated flight ids, years, kinds (flight, lab) or patterns (F79-*); default all")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="seeds per row (Monte Carlo; default 1)")
    p.add_argument("--workers", type=int, default=2, metavar="N",
                   help="worker processes of the local dask cluster (default 2; 0: serially in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="address of an existing dask scheduler (tcp://host:8786) instead of a local cluster")
    p.add_argument("--faults", default="typical", metavar="PRESET",
                   help="tape faults of the simulations: none, typical (default) or harsh")
    p.add_argument("--plots", action="store_true",
                   help="also draw every flight's plots (dmetoo, gtonyk, yprgrf, llplot, mygraf)")
    p.add_argument("--progress", action="store_true", help="show a progress bar even when stderr is not a terminal")
    return p


def load_rows(path, selection):
    """The selected rows of the campaign file (the campaign-data loader, imported here)."""
    try:
        from reference.campaign import load_campaign, select
    except ImportError as exc:  # the campaign-data branch not merged in this tree
        raise TetradError(f"the campaign file loader is not installed ({exc})") from None
    return select(load_campaign(path), selection)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    rows = load_rows(args.campaign, args.flights)
    import logging

    # dask's scheduler and nannies log every start and stop (and the slow shutdown of a
    # worker): the command keeps stderr for the progress bar and the flights' problems
    logging.getLogger("distributed").setLevel(logging.ERROR)
    from pipeline.campaign.runner import run_campaign

    result = run_campaign(rows, args.out, seeds=args.seeds, workers=args.workers, scheduler=args.scheduler,
                          plots=args.plots, progress=True if args.progress else None, faults=args.faults)
    lines = [f"campaign: {len(result.records)} flights in {result.out_dir} ({len(result.redone)} run, "
             f"{len(result.reused)} up to date) in {result.wall_s:.0f} s"]
    for rec in result.records:
        if rec["status"] != "ok":
            lines.append(f"  {rec['name']}: {rec['status']}: {rec['reason']}")
    lost = result.lost_data
    if lost:
        lines.append(f"  tape data lost and bridged on {len(lost)} of {len(result.records)} flights "
                     f"({sum(r.get('lost_records', 0) for r in lost)} records rejected, "
                     f"{sum(r.get('lost_blocks', 0) for r in lost)} blocks lost): exit 1, results left data out")
    text = result.paths.get("text")
    if text is not None:
        body = text.read_text().splitlines()
        start = next((i for i, ln in enumerate(body) if ln.startswith("PROGRAM STATISTICS")), None)
        if start is not None:
            end = next((i for i in range(start, len(body)) if not body[i].strip()), len(body))
            lines += body[start:end]
        lines.append(f"  summary: {text}, {result.paths.get('parquet')}, {result.out_dir / 'plots'}")
    print("\n".join(lines))
    return result.exit_code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], STAGE))
