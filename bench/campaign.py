"""Benchmark of the campaign engine: the whole program on 2 workers, the speed-up against 1.

    python bench/campaign.py [--rows real|proxy] [--workers 2,1] [--subset N] [--out DIR]

``--rows real`` (the default when ``reference.campaign`` is installed): every row of the
packaged campaign file (34 flights and the laboratory runs of Tables 13 and 14).
``--rows proxy``: the same numbers of flights and laboratory runs flown on the built-in
plans (flights cycling moffett-local, triangle and enroute-crows, 1.1-2 h; laboratory
runs on lab-static and the motion-table profiles), for a tree without the campaign file.

Per worker count, in a fresh folder (nothing reused): wall-clock time, the CPU seconds
of every flight (the machine is shared: wall time alone says little), the cost per
flight hour (seconds per hour of navigation simulated and reduced), the share of each
stage (is DMETOO the dominant one?) and the speed-up of 2 workers over 1.  ``--subset N``
runs only every N-th row (for every worker count: the speed-up is measured on the same
rows), and extrapolates the whole program from the subset's cost per row of each kind
(said so in the output).  The target: the whole program on 2 workers in under 5 minutes
on the 2-core machine.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Counts of the report: flights of Tables 3, 5, 7 and 9; laboratory runs of Tables 13 and 14.
N_FLIGHTS, N_LAB_STATIC, N_LAB_DYNAMIC = 34, 35, 6
PROXY_FLIGHTS = ("moffett-local", "triangle", "enroute-crows")
PROXY_LAB_DYNAMIC = ("lab-sine-0.1hz", "lab-sine-2hz", "lab-sweep")


@dataclass(frozen=True)
class ProxyRow:
    """A campaign row of the proxy program (the fields the engine reads)."""

    flight_id: str
    kind: str
    plan: str
    year: int = 1979
    table: int = 7
    date: str = "1979-06-01"
    mode: str = "tetrad"
    in_report_stats: bool = True


def proxy_rows() -> list[ProxyRow]:
    rows = [ProxyRow(f"F79-P{i:02d}", "flight", PROXY_FLIGHTS[i % len(PROXY_FLIGHTS)]) for i in range(N_FLIGHTS)]
    rows += [ProxyRow(f"L77-P{i:02d}", "lab", "lab-static", table=13, year=1977) for i in range(N_LAB_STATIC)]
    rows += [ProxyRow(f"L80-P{i:02d}", "lab", PROXY_LAB_DYNAMIC[i % len(PROXY_LAB_DYNAMIC)], table=14, year=1980)
             for i in range(N_LAB_DYNAMIC)]
    return rows


def proxy_plan_toml(row: ProxyRow) -> str:
    from navsim.plans import plan_source

    return plan_source(row.plan)[0]


def measure(rows, plan_toml, workers: int, out: Path) -> dict:
    from pipeline.campaign.runner import run_campaign

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    res = run_campaign(rows, out, workers=workers, plan_toml=plan_toml, progress=True, summary=False)
    wall = time.perf_counter() - t0
    cpu = sum(r.get("cpu_s", 0.0) for r in res.records)
    nav_h = sum((r["figures"].get("nav_duration_s") or 0.0) for r in res.records) / 3600.0
    stages: dict[str, float] = {}
    for r in res.records:
        # CPU seconds per stage (wall seconds of records made before they were kept)
        for s, v in (r.get("cpu_timings_s") or r.get("timings_s", {})).items():
            stages[s] = stages.get(s, 0.0) + v
    status = {s: sum(r["status"] == s for r in res.records) for s in ("ok", "degraded", "failed")}
    by_kind = {k: sum(r.get("cpu_s", 0.0) for r in res.records if r["kind"] == k) for k in ("flight", "lab")}
    # the median flight's CPU per hour of navigation: without the first task of each worker
    # (its imports and compiled-code loads), which a small subset would extrapolate
    per_h = {k: float(np.median([r["cpu_s"] / (r["figures"]["nav_duration_s"] / 3600.0) for r in res.records
                                 if r["kind"] == k and (r["figures"].get("nav_duration_s") or 0) > 0] or [np.nan]))
             for k in ("flight", "lab")}
    return {"workers": workers, "wall_s": wall, "cpu_s": cpu, "nav_h": nav_h, "stages": stages,
            "status": status, "n": len(res.records), "by_kind": by_kind, "median_cpu_per_h": per_h}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    try:
        import reference.campaign  # noqa: F401
        default_rows = "real"
    except ImportError:
        default_rows = "proxy"
    p.add_argument("--rows", choices=("real", "proxy"), default=default_rows)
    p.add_argument("--workers", default="2,1", help="worker counts to measure, comma-separated (default 2,1)")
    p.add_argument("--subset", type=int, default=1, help="run every N-th row only (and extrapolate)")
    p.add_argument("--out", default=None, help="scratch folder (default: a temporary one, removed)")
    a = p.parse_args(argv)
    if a.rows == "real":
        from pipeline.campaign.flights import plan_toml
        from reference.campaign import load_campaign

        rows = load_campaign()
    else:
        rows, plan_toml = proxy_rows(), proxy_plan_toml
        print(f"rows: PROXY program ({N_FLIGHTS} flights on {', '.join(PROXY_FLIGHTS)}; "
              f"{N_LAB_STATIC + N_LAB_DYNAMIC} laboratory runs on built-in lab plans)")
    counts = [int(w) for w in a.workers.split(",")]
    scratch = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    results = []
    try:
        sel = rows if a.subset <= 1 else rows[::a.subset]
        for w in counts:
            r = measure(sel, plan_toml, w, scratch / f"w{w}")
            r["subset"] = len(sel) != len(rows)
            results.append(r)
            st = ", ".join(f"{s} {v:.0f} s ({v / max(sum(r['stages'].values()), 1e-9):.0%})"
                           for s, v in sorted(r["stages"].items(), key=lambda kv: -kv[1]))
            print(f"{w} worker(s): {r['n']} flights{' (subset)' if r['subset'] else ''}, {r['nav_h']:.1f} h of "
                  f"navigation: wall {r['wall_s']:.0f} s ({r['wall_s'] / 60:.1f} min), CPU of the flights "
                  f"{r['cpu_s']:.0f} s; per flight hour: wall {r['wall_s'] / max(r['nav_h'], 1e-9):.1f} s, "
                  f"CPU {r['cpu_s'] / max(r['nav_h'], 1e-9):.1f} s; status {r['status']}")
            print(f"  stage CPU time (summed over the flights, in the workers): {st}")
            print(f"  median CPU per hour of navigation: flights {r['median_cpu_per_h']['flight']:.1f} s, "
                  f"laboratory runs {r['median_cpu_per_h']['lab']:.1f} s")
            if r["subset"]:
                full = {k: sum(x.kind == k for x in rows) for k in ("flight", "lab")}
                part = {k: sum(x.kind == k for x in sel) for k in ("flight", "lab")}
                scale = sum(full[k] * r["by_kind"][k] / max(part[k], 1) for k in full) / max(sum(r["by_kind"].values()), 1e-9)
                print(f"  extrapolated to the whole program ({len(rows)} rows, from this subset's CPU per row of "
                      f"each kind): wall {r['wall_s'] * scale:.0f} s ({r['wall_s'] * scale / 60:.1f} min), "
                      f"CPU {r['cpu_s'] * scale:.0f} s; on two idle cores at least {r['cpu_s'] * scale / 2:.0f} s")
    finally:
        if not a.out:
            shutil.rmtree(scratch, ignore_errors=True)
    if len(results) > 1:
        base = results[0]
        for r in results[1:]:
            print(f"speed-up of {base['workers']} workers over {r['workers']}: {r['wall_s'] / base['wall_s']:.2f}x "
                  f"(wall; CPU of the flights {base['cpu_s']:.0f} s vs {r['cpu_s']:.0f} s)")
    target = results[0]["wall_s"] < 300 if results and results[0]["workers"] == 2 and not results[0]["subset"] else None
    if target is not None:
        print(f"target (whole program on 2 workers under 5 min): {'met' if target else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
