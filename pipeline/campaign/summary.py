"""The campaign's summary: ``campaign.parquet`` and ``campaign.txt`` beside the report.

- ``campaign.parquet``: one row per flight and seed: the row's identity (``flight_id``,
  ``year``, ``kind``, ``seed``, ``mode``, ...), ``status`` and ``reason``,
  ``in_report_stats``, every figure of :data:`pipeline.campaign.runner.FIGURES` and, for
  those the report gives, the report's figure as ``report_<name>``; written with
  :func:`tetradcore.io.write_parquet` (units, provenance).
- ``campaign.txt``: the analogs of the report's Tables 3-10 (flight data and tilt-drift
  reductions per year), Tables 11 and 12 (per-year triad/tetrad and four-year means and
  standard deviations of the final position and velocity errors), the program
  statistics with the ratio simulated/report of each, the laboratory Tables 13 and 14,
  and with several seeds the median and 90 % interval of every program statistic, and
  of every year and mode line of Tables 11 and 12, and whether the report's figure lies
  inside it.  Every column is "simulated | report".

Statistics: over the rows the report counts (``in_report_stats``) whose flight did not
fail, the mean and the sample standard deviation (n - 1), as the report's Tables 11 and
12; the report's side is recomputed from the campaign file's report figures of the same
rows.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from tetradcore.io import atomic_write_text, provenance, write_parquet

#: The figures of a flight (its record in the flight folder, a row of the campaign table):
#: name -> (unit, description).  ``report_<name>`` is the report's figure (the campaign file's column).
FIGURES: dict[str, tuple[str, str]] = {
    "mode_flown": ("1", "navigation mode at the end of the run as recorded (Tetrad/Triad)"),
    "align_heading_deg": ("deg", "heading at the end of alignment (FLTST)"),
    "align_duration_min": ("min", "alignment duration (FLTST)"),
    "nav_duration_s": ("s", "navigation duration (FLTST)"),
    "flight_duration_s": ("s", "airborne time (FLTST)"),
    "gyro_data_s": ("s", "seconds of fast (gyro) data recorded (FLTST)"),
    "final_t_s": ("s", "navigation time of the final errors"),
    "final_reference": ("1", "mark: last observer mark over a benchmark; table: end of a laboratory run"),
    "final_north_velocity_error_ft_per_s": ("ft/s", "final north velocity error (against zero)"),
    "final_east_velocity_error_ft_per_s": ("ft/s", "final east velocity error (against zero)"),
    "final_velocity_error_kn": ("kn", "final velocity error, magnitude"),
    "final_north_position_error_nmi": ("nmi", "final north position error (against the surveyed point)"),
    "final_east_position_error_nmi": ("nmi", "final east position error (against the surveyed point)"),
    "final_position_error_nmi": ("nmi", "final position error, radial"),
    "error_growth_kn": ("kn", "apparent navigation error growth (GTONYK tilt-drift fit)"),
    "north_drift_deg_per_hr": ("deg/hr", "north gyro drift rate (GTONYK)"),
    "north_tilt_deg": ("deg", "north tilt (GTONYK)"),
    "east_drift_deg_per_hr": ("deg/hr", "east gyro drift rate (GTONYK)"),
    "east_tilt_deg": ("deg", "east tilt (GTONYK)"),
    "gpmax_counts": ("count", "gyro parity-sum maximum over navigation (slow blocks)"),
    "gpmin_counts": ("count", "gyro parity-sum minimum over navigation (slow blocks)"),
    "apmax_counts": ("count", "accelerometer parity-sum maximum over navigation (slow blocks)"),
    "apmin_counts": ("count", "accelerometer parity-sum minimum over navigation (slow blocks)"),
}
#: The figures that are text, not numbers.
TEXT_FIGURES = ("mode_flown", "final_reference")
#: Identity columns of campaign.parquet, from the record or the campaign row: name -> (unit, source key).
IDENTITY = {
    "flight_id": "1", "name": "1", "seed": "1", "kind": "1", "year": "1", "table": "1", "date": "1",
    "aircraft": "1", "mode": "1", "area": "1", "status": "1", "reason": "1", "in_report_stats": "1",
    "malfunction": "1", "lost_records": "1", "lost_blocks": "1",
}
#: Figures whose report value is a plain column of the campaign file (the flight's data).
ROW_AS_REPORT = ("align_heading_deg", "align_duration_min", "nav_duration_s", "flight_duration_s", "gyro_data_s")
#: The program statistics of the report's headline (Tables 11 and 12, the text): column, label.
PROGRAM_STATS = (
    ("error_growth_kn", "error growth, kn"),
    ("final_position_error_nmi", "final position error, n.mi."),
    ("final_velocity_error_kn", "final velocity error, kn"),
)
#: The report's printed four-year figures (mean, sd) of the program statistics (its summary;
#: Tables 11 and 12 "total"), the acceptance's reference beside the recomputed ones.
REPORT_PROGRAM = {
    "error_growth_kn": (1.96, 1.09),
    "final_position_error_nmi": (2.66, 1.48),
    "final_velocity_error_kn": (5.06, 3.84),
}
#: Tolerance of the acceptance on the program statistics (simulated/report - 1).
TOLERANCE = 0.30
#: Columns of the flight-data tables (3, 5, 7, 9): (figure, heading, format).
DATA_COLUMNS = (
    ("align_duration_min", "align min", ".1f"), ("nav_duration_s", "nav s", ".0f"),
    ("final_north_velocity_error_ft_per_s", "VN ft/s", ".2f"), ("final_east_velocity_error_ft_per_s", "VE ft/s", ".2f"),
    ("final_velocity_error_kn", "V kn", ".2f"), ("final_north_position_error_nmi", "dN nmi", ".2f"),
    ("final_east_position_error_nmi", "dE nmi", ".2f"), ("final_position_error_nmi", "RSS nmi", ".2f"),
)
#: Columns of the reduction tables (4, 6, 8, 10).
REDUCTION_COLUMNS = (
    ("error_growth_kn", "growth kn", ".2f"), ("north_drift_deg_per_hr", "N drift d/h", ".4f"),
    ("north_tilt_deg", "N tilt deg", ".4f"), ("east_drift_deg_per_hr", "E drift d/h", ".4f"),
    ("east_tilt_deg", "E tilt deg", ".4f"), ("gpmax_counts", "GPMAX", ".1f"), ("gpmin_counts", "GPMIN", ".1f"),
    ("apmax_counts", "APMAX", ".1f"), ("apmin_counts", "APMIN", ".1f"),
)
LAB_COLUMNS = (
    ("align_duration_min", "align min", ".1f"), ("nav_duration_s", "nav s", ".0f"),
    ("final_velocity_error_kn", "V kn", ".2f"), ("final_position_error_nmi", "RSS nmi", ".2f"),
    ("north_drift_deg_per_hr", "N drift d/h", ".4f"), ("east_drift_deg_per_hr", "E drift d/h", ".4f"),
)


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def frame(records: list[dict]) -> pd.DataFrame:
    """The campaign table: one row per record, identity, figures and the report's figures."""
    rows = []
    for rec in records:
        row = rec.get("row", {})
        d = {}
        for name in IDENTITY:
            d[name] = rec[name] if name in rec else row.get(name)
        d["seed"] = int(rec["seed"])
        d["year"] = int(row.get("year")) if row.get("year") is not None else -1
        d["table"] = int(row.get("table")) if row.get("table") is not None else -1
        d["in_report_stats"] = bool(row.get("in_report_stats", False))
        # tape records rejected and blocks lost in gaps (bridged by FLTST): counted, not degrading
        d["lost_records"] = int(rec.get("lost_records", 0))
        d["lost_blocks"] = int(rec.get("lost_blocks", 0))
        for name in ("flight_id", "name", "kind", "date", "aircraft", "mode", "area", "status", "reason",
                     "malfunction"):
            d[name] = "" if d[name] is None else str(d[name])
        fig = rec.get("figures", {})
        for name in FIGURES:
            d[name] = ("" if fig.get(name) is None else str(fig[name])) if name in TEXT_FIGURES else _num(fig.get(name))
        for name in FIGURES:
            if name in TEXT_FIGURES:
                continue
            # the report's figure: its campaign-file column (NaN where the report has none)
            d[f"report_{name}"] = _num(row.get(name if name in ROW_AS_REPORT else f"report_{name}"))
        rows.append(d)
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    report_cols = [c for c in df.columns if c.startswith("report_")]
    return df[list(IDENTITY) + list(FIGURES) + sorted(report_cols, key=lambda c: list(FIGURES).index(c[7:]))]


def units_of(df: pd.DataFrame) -> dict[str, str]:
    """The unit of every column of the campaign table."""
    units = dict(IDENTITY)
    for name, (unit, _) in FIGURES.items():
        units[name] = unit
        units[f"report_{name}"] = unit
    return {c: units[c] for c in df.columns}


def program_stats(df: pd.DataFrame, column: str, *, group: dict | None = None) -> tuple[float, float, int, float, float, int]:
    """``(mean, sd, n)`` simulated and report of ``column`` over the counted flights.

    Counted: ``kind == flight``, ``in_report_stats``, status not ``failed``, and the rows
    of ``group`` (column -> value, e.g. year and mode).  sd is the sample standard
    deviation; NaN below two values.
    """
    sel = (df["kind"] == "flight") & df["in_report_stats"] & (df["status"] != "failed")
    for k, v in (group or {}).items():
        sel &= df[k] == v
    out = []
    for col in (column, f"report_{column}"):
        v = df.loc[sel, col].to_numpy(float) if col in df.columns else np.array([])
        v = v[np.isfinite(v)]
        out += [float(v.mean()) if v.size else math.nan, float(v.std(ddof=1)) if v.size > 1 else math.nan, int(v.size)]
    return tuple(out)


def _f(v, fmt: str) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)


def _pair(sim, rep, fmt: str) -> str:
    return f"{_f(sim, fmt)} | {_f(rep, fmt)}"


def _table(df: pd.DataFrame, columns, title: str) -> list[str]:
    head = ["flight", "mode", "status"] + [h for _, h, _ in columns]
    body = []
    for _, r in df.iterrows():
        body.append([r["flight_id"], r["mode"], r["status"]] +
                    [_pair(r[c], r.get(f"report_{c}", math.nan), fmt) for c, _, fmt in columns])
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    lines = [title, "  " + "  ".join(f"{h:>{w}}" for h, w in zip(head, widths))]
    lines += ["  " + "  ".join(f"{c:>{w}}" for c, w in zip(b, widths)) for b in body]
    return lines + [""]


def _ratio(sim: float, rep: float) -> str:
    if not (np.isfinite(sim) and np.isfinite(rep)) or rep == 0:
        return "ratio -"
    r = sim / rep
    return f"ratio {r:.2f} ({'within' if abs(r - 1) <= TOLERANCE else 'OUTSIDE'} {TOLERANCE:.0%})"


def _year_mode_table(df: pd.DataFrame, column: str, title: str, fmt: str) -> list[str]:
    lines = [title, f"  {'year':<6} {'mode':<7} {'n':>3}  {'mean sim | report':>22}  {'sd sim | report':>22}"]
    years = sorted(int(y) for y in df.loc[df["kind"] == "flight", "year"].unique())
    for year in years:
        for mode in ("triad", "tetrad"):
            m, s, n, rm, rs, rn = program_stats(df, column, group={"year": year, "mode": mode})
            if n == 0 and rn == 0:
                continue
            lines.append(f"  {year:<6} {mode:<7} {n:>3}  {_pair(m, rm, fmt):>22}  {_pair(s, rs, fmt):>22}   "
                         f"mean {_ratio(m, rm)}, sd {_ratio(s, rs)}")
    m, s, n, rm, rs, rn = program_stats(df, column)
    lines.append(f"  {'total':<6} {'both':<7} {n:>3}  {_pair(m, rm, fmt):>22}  {_pair(s, rs, fmt):>22}   "
                 f"mean {_ratio(m, rm)}, sd {_ratio(s, rs)}")
    return lines + [""]


def monte_carlo(df: pd.DataFrame, *, group: dict | None = None) -> pd.DataFrame:
    """Per seed, the program statistics; one row per seed (``<column>_mean``, ``_sd``).

    ``group`` (column -> value, e.g. ``{"year": 1977, "mode": "triad"}``) restricts every
    seed's statistics to those rows, as :func:`program_stats` does: a year line of
    Tables 11 and 12 per seed.
    """
    rows = []
    for seed, g in df.groupby("seed"):
        d = {"seed": int(seed)}
        for col, _ in PROGRAM_STATS:
            m, s, n, rm, rs, _ = program_stats(g, col, group=group)
            d.update({f"{col}_mean": m, f"{col}_sd": s, f"report_{col}_mean": rm, f"report_{col}_sd": rs})
        rows.append(d)
    return pd.DataFrame(rows)


def _inside(v: float, lo: float, hi: float) -> str:
    return "-" if not np.isfinite(v) else ("inside" if lo <= v <= hi else "OUTSIDE")


def interval(values) -> tuple[float, float, float] | None:
    """``(5 %, median, 95 %)`` of the finite ``values``; None when there are none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return None if v.size == 0 else tuple(float(x) for x in np.percentile(v, [5, 50, 95]))


def _monte_carlo_year_mode_lines(df: pd.DataFrame) -> list[str]:
    """The Monte Carlo of the year lines of Tables 11 and 12 (and the error growth).

    Per year and mode: over the seeds, the median and 5-95 % interval of the group's mean
    and standard deviation, and whether the report's figure (recomputed from the
    campaign file's rows of the group) lies inside.  A group of two flights has an sd of
    one difference: its interval is wide.
    """
    lines = ["MONTE CARLO by year and mode (Tables 11 and 12, and the error growth): median [5 %, 95 %] "
             "over the seeds of the group's mean and sd; is the report's figure inside?"]
    years = sorted(int(y) for y in df.loc[df["kind"] == "flight", "year"].unique())
    for col, label in PROGRAM_STATS:
        lines.append(f"  {label}")
        for year in years:
            for mode in ("triad", "tetrad"):
                mc = monte_carlo(df, group={"year": year, "mode": mode})
                if not len(mc) or not np.isfinite(mc[f"report_{col}_mean"].to_numpy(float)).any():
                    continue
                parts = []
                for stat in ("mean", "sd"):
                    iv = interval(mc[f"{col}_{stat}"])
                    rep = float(mc[f"report_{col}_{stat}"].iloc[0])
                    if iv is None:
                        parts.append(f"{stat} -")
                        continue
                    lo, med, hi = iv
                    parts.append(f"{stat} {med:5.2f} [{lo:.2f}, {hi:.2f}] report {_f(rep, '.2f')} {_inside(rep, lo, hi)}")
                lines.append(f"    {year} {mode:<6}  " + ";  ".join(parts))
    return lines + [""]


def format_text(df: pd.DataFrame) -> str:
    """campaign.txt (see the module docstring)."""
    lines = ["TETRAD CAMPAIGN: simulated | report, per column", ""]
    counts = df["status"].value_counts().to_dict()
    lines.append(f"{len(df)} flights and laboratory runs ({df['flight_id'].nunique()} rows, "
                 f"{df['seed'].nunique()} seed(s)): " + ", ".join(f"{counts.get(s, 0)} {s}" for s in ("ok", "degraded", "failed")))
    for _, r in df[df["status"] != "ok"].iterrows():
        lines.append(f"  {r['name']}: {r['status']}: {r['reason']}")
    lost = df[(df["lost_records"] > 0) | (df["lost_blocks"] > 0)]
    if len(lost):
        lines.append(f"tape data lost and bridged on {len(lost)} of {len(df)}: {int(lost['lost_records'].sum())} "
                     f"records rejected, {int(lost['lost_blocks'].sum())} blocks lost (columns lost_records, "
                     "lost_blocks): results that left data out, the campaign exits 1")
    lines.append("")
    first = df[df["seed"] == df["seed"].min()]
    flights = first[first["kind"] == "flight"]
    for table in sorted(int(t) for t in flights["table"].unique()):
        g = flights[flights["table"] == table]
        year = int(g["year"].iloc[0])
        lines += _table(g, DATA_COLUMNS, f"TABLE {table} analog: flight data, {year}")
        lines += _table(g, REDUCTION_COLUMNS, f"TABLE {table + 1} analog: tilt-drift reduction, {year}")
    lines += _year_mode_table(first, "final_position_error_nmi", "TABLE 11 analog: final position error, n.mi.", ".2f")
    lines += _year_mode_table(first, "final_velocity_error_kn", "TABLE 12 analog: final velocity error, kn", ".2f")
    lines += _year_mode_table(first, "error_growth_kn", "Error growth (the report's headline), kn", ".2f")
    lines.append("PROGRAM STATISTICS (seed %d; acceptance: within %d %% of the report)" % (int(first["seed"].min()) if len(first) else 1, round(TOLERANCE * 100)))
    for col, label in PROGRAM_STATS:
        m, s, n, rm, rs, rn = program_stats(first, col)
        lines.append(f"  {label:<30} mean {_pair(m, rm, '.2f'):>13} {_ratio(m, rm):<24} "
                     f"sd {_pair(s, rs, '.2f'):>13} {_ratio(s, rs)}  (n = {n} | {rn})")
        pm, ps = REPORT_PROGRAM[col]
        lines.append(f"  {'  against the printed figures':<30} mean {_pair(m, pm, '.2f'):>13} {_ratio(m, pm):<24} "
                     f"sd {_pair(s, ps, '.2f'):>13} {_ratio(s, ps)}")
    lines.append("")
    lab = first[first["kind"] == "lab"]
    for table in sorted(int(t) for t in lab["table"].unique()):
        g = lab[lab["table"] == table]
        lines += _table(g, LAB_COLUMNS, f"TABLE {table} analog: laboratory runs")[:-1]
        counted = g[g["in_report_stats"] & (g["status"] != "failed")]
        for col, label in (("final_velocity_error_kn", "final velocity error, kn"),
                           ("final_position_error_nmi", "final position error, n.mi.")):
            sim, rep = counted[col].to_numpy(float), counted[f"report_{col}"].to_numpy(float)
            sim, rep = sim[np.isfinite(sim)], rep[np.isfinite(rep)]
            if rep.size == 0:
                continue
            sd = (lambda v: float(v.std(ddof=1)) if v.size > 1 else math.nan)
            lines.append(f"  counted runs: {label}: mean {_pair(sim.mean() if sim.size else math.nan, rep.mean(), '.2f')}"
                         f" {_ratio(sim.mean() if sim.size else math.nan, rep.mean())}, sd {_pair(sd(sim), sd(rep), '.2f')}"
                         f"  (n = {sim.size} | {rep.size})")
        lines.append("")
    if df["seed"].nunique() > 1:
        mc = monte_carlo(df)
        lines.append(f"MONTE CARLO over {len(mc)} seeds: median [5 %, 95 %] of each program statistic; "
                     "is the report's figure inside?")
        for col, label in PROGRAM_STATS:
            for stat in ("mean", "sd"):
                v = mc[f"{col}_{stat}"].to_numpy(float)
                v = v[np.isfinite(v)]
                rep = float(mc[f"report_{col}_{stat}"].iloc[0]) if len(mc) else math.nan
                if v.size == 0:
                    lines.append(f"  {label:<30} {stat:<4} -")
                    continue
                lo, med, hi = interval(v)
                printed = REPORT_PROGRAM[col][0 if stat == "mean" else 1]
                lines.append(f"  {label:<30} {stat:<4} {med:7.2f} [{lo:.2f}, {hi:.2f}]  report {_f(rep, '.2f')}: "
                             f"{_inside(rep, lo, hi)}; printed {printed:.2f}: {_inside(printed, lo, hi)}")
        lines.append("")
        lines += _monte_carlo_year_mode_lines(df)
    return "\n".join(lines).rstrip() + "\n"


def write_summary(result, *, plots: bool = True) -> dict[str, Path]:
    """campaign.parquet, campaign.txt and (with ``plots``) plots/ of a campaign result."""
    out = Path(result.out_dir)
    df = frame(result.records)
    paths = {}
    prov = provenance("campaign", None, parameters={
        "flights": int(df["flight_id"].nunique()) if len(df) else 0,
        "seeds": int(df["seed"].nunique()) if len(df) else 0})
    if len(df):
        write_parquet(out / "campaign.parquet", df, units_of(df), prov,
                      descriptions={k: v[1] for k, v in FIGURES.items()})
        paths["parquet"] = out / "campaign.parquet"
        atomic_write_text(out / "campaign.txt", format_text(df))
        paths["text"] = out / "campaign.txt"
        if plots:
            from pipeline.campaign.figures import draw_figures

            paths.update(draw_figures(df, out))
    return paths
