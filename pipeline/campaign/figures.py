"""The campaign's figures (``OUT/plots/``), analogs of the report's Figures 17-21.

Simulated points are filled, the report's hollow, on the same axes, in the report's
units:

- ``fig17-velocity-vs-alignment.png``: final velocity error and the tilt-drift model's
  velocity error (GTONYK's error growth) against alignment time, every usable flight
  (``in_report_stats``) aligned 2 min or more (the report's selection);
- ``fig18-velocity-vs-program.png``: final and modelled velocity errors against the date
  (time into the test program);
- ``fig19-position-vs-program.png``: final and modelled position errors against the date;
  the modelled position error is the error growth times the navigation time;
- ``fig20-static-position.png``: the radial position error of every static laboratory run
  against navigation time (from its state.parquet, against the position at the start of
  navigation), beside the report's straight-line growth of about 1.1 kn for its first
  static acceptance run (April 1977);
- ``fig21-alignment-heading.png``: the computed heading during alignment of the static
  laboratory runs against alignment time (state.parquet's alignment rows, relative to the
  row's alignment heading), with the report's observation that heading settles within
  2 min.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tetradcore.io import savefig_atomic
from tetradcore.units import DEG_RAD, NMI_M

#: The report's Figure 17 selection: flights aligned at least this long, min.
MIN_ALIGN_MIN = 2.0
#: The report's straight-line error growth of its April 1977 static run (Figure 20), kn.
REPORT_STATIC_GROWTH_KN = 1.1
#: The report: heading found within this time of gyrocompassing (Figure 21), min.
REPORT_HEADING_SETTLED_MIN = 2.0

#: Runs named in the legend of Figures 20 and 21 (the others drawn, not named).
MAX_LABELLED = 8

FILES = {
    "fig17": "fig17-velocity-vs-alignment.png",
    "fig18": "fig18-velocity-vs-program.png",
    "fig19": "fig19-position-vs-program.png",
    "fig20": "fig20-static-position.png",
    "fig21": "fig21-alignment-heading.png",
}


def _flights(df: pd.DataFrame) -> pd.DataFrame:
    f = df[(df["kind"] == "flight") & (df["status"] != "failed")].copy()
    f["when"] = pd.to_datetime(f["date"], errors="coerce")
    return f


def _col(df, name):
    return df[name].to_numpy(float) if name in df.columns else np.full(len(df), np.nan)


def _scale(ax, arrays, unit: str) -> str:
    """Linear up to 10, logarithmic above when a few points (malfunction flights) are far
    larger than the rest; the axis label, saying so."""
    allv = np.concatenate([np.asarray(a, float) for a in arrays])
    allv = allv[np.isfinite(allv)]
    if allv.size and allv.max() > 20 * max(float(np.median(allv)), 1e-9):
        ax.set_yscale("symlog", linthresh=10.0, linscale=2.0)
        top = float(allv.max())
        ticks = [0, 2, 4, 6, 8, 10] + [v for v in (20, 50, 100, 200, 500, 1000, 2000, 5000) if v <= 1.5 * top]
        ax.set_yticks(ticks, [f"{v:g}" for v in ticks])     # the linear part labelled too
        return unit + " (log scale above 10)"
    return unit


def _fig17(df, plt):
    # the report's selection: the usable flights (those its statistics count)
    f = _flights(df)
    f = f[f["in_report_stats"].to_numpy(bool)]
    fig, ax = plt.subplots(figsize=(8, 5))
    sim_align = _col(f, "align_duration_min")
    rep_align = f["report_align_duration_min"].to_numpy(float) if "report_align_duration_min" in f else sim_align
    keep = sim_align >= MIN_ALIGN_MIN
    ax.plot(sim_align[keep], _col(f, "final_velocity_error_kn")[keep], "o", color="C0", label="final, simulated")
    ax.plot(rep_align[keep], _col(f, "report_final_velocity_error_kn")[keep], "o", mfc="none", color="C0",
            label="final, report")
    ax.plot(sim_align[keep], _col(f, "error_growth_kn")[keep], "s", color="C1", label="tilt-drift model, simulated")
    ax.plot(rep_align[keep], _col(f, "report_error_growth_kn")[keep], "s", mfc="none", color="C1",
            label="tilt-drift model, report")
    ax.set_xlabel("alignment time, min")
    ax.set_ylabel(_scale(ax, [_col(f, c)[keep] for c in ("final_velocity_error_kn", "report_final_velocity_error_kn",
                                                           "error_growth_kn", "report_error_growth_kn")],
                         "velocity error, knots"))
    ax.set_title(f"Final velocity error vs alignment time (usable flights aligned >= {MIN_ALIGN_MIN:g} min)")
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def _program(df, plt, what: str):
    f = _flights(df).sort_values("when")
    fig, ax = plt.subplots(figsize=(9, 5))
    if what == "velocity":
        final, rep_final = _col(f, "final_velocity_error_kn"), _col(f, "report_final_velocity_error_kn")
        model, rep_model = _col(f, "error_growth_kn"), _col(f, "report_error_growth_kn")
        unit, title = "velocity error, knots", "Velocity errors against time into the program"
    else:
        hours = _col(f, "nav_duration_s") / 3600.0
        final, rep_final = _col(f, "final_position_error_nmi"), _col(f, "report_final_position_error_nmi")
        # the modelled position error at the end: the error growth (kn = n.mi./h) times the hours
        model, rep_model = _col(f, "error_growth_kn") * hours, _col(f, "report_error_growth_kn") * hours
        unit, title = "position error, n.mi.", "Position errors against time into the program"
    when = f["when"].to_numpy()
    ax.plot(when, final, "o", color="C0", label="final, simulated")
    ax.plot(when, rep_final, "o", mfc="none", color="C0", label="final, report")
    ax.plot(when, model, "s", color="C1", label="modelled (tilt-drift), simulated")
    ax.plot(when, rep_model, "s", mfc="none", color="C1", label="modelled (tilt-drift), report")
    ax.set_xlabel("date of the flight")
    ax.set_ylabel(_scale(ax, (final, rep_final, model, rep_model), unit))
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.autofmt_xdate()
    return fig


def _static_runs(df, out: Path):
    from tetradcore.io import read_parquet

    lab = df[(df["kind"] == "lab") & (df["status"] != "failed")]
    for _, r in lab.iterrows():
        path = out / r["name"] / "state.parquet"
        if not path.is_file():
            continue
        try:
            st = read_parquet(path, columns=["t_s", "nav", "lat_deg", "lon_deg", "heading_deg", "vn_mps", "ve_mps"])
        except Exception:  # noqa: BLE001 - a figure skips a folder it cannot read
            continue
        speed = np.hypot(st["vn_mps"].to_numpy(float), st["ve_mps"].to_numpy(float))
        if np.nanmedian(speed) > 15.0:   # a dynamic run is not static
            continue
        yield r, st


def _label(ax, name: str) -> str | None:
    """A run's legend label: its name for the first :data:`MAX_LABELLED` runs, then none."""
    n = len(ax.get_lines())
    if n < MAX_LABELLED:
        return f"{name} (simulated)"
    return "... more simulated runs" if n == MAX_LABELLED else None


def _fig20(df, out, plt):
    from tetradcore.earth import ned_displacement_m

    fig, ax = plt.subplots(figsize=(8, 5))
    t_max = 0.0
    for r, st in _static_runs(df, out):
        nav = st[st["nav"].to_numpy(bool)]
        if len(nav) < 2:
            continue
        lat, lon = nav["lat_deg"].to_numpy(float) * DEG_RAD, nav["lon_deg"].to_numpy(float) * DEG_RAD
        d = ned_displacement_m(lat[0], lon[0], 0.0, lat, lon, np.zeros_like(lat))
        t_h = nav["t_s"].to_numpy(float) / 3600.0
        ax.plot(t_h * 60.0, np.hypot(d[:, 0], d[:, 1]) / NMI_M, lw=1, label=_label(ax, r["name"]))
        t_max = max(t_max, float(t_h[-1]))
    t = np.linspace(0.0, max(t_max, 0.5), 50)
    ax.plot(t * 60.0, REPORT_STATIC_GROWTH_KN * t, "k--",
            label=f"report: straight line of about {REPORT_STATIC_GROWTH_KN:g} kn (April 1977 run)")
    ax.set_xlabel("navigation time, min")
    ax.set_ylabel("position error, n.mi.")
    ax.set_title("Static laboratory runs: position error against time")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _fig21(df, out, plt):
    fig, ax = plt.subplots(figsize=(8, 5))
    for r, st in _static_runs(df, out):
        al = st[~st["nav"].to_numpy(bool)]
        if len(al) < 2:
            continue
        t_min = (al["t_s"].to_numpy(float) - al["t_s"].to_numpy(float)[0]) / 60.0
        ref = float(r["align_heading_deg"]) if np.isfinite(r["align_heading_deg"]) else 0.0
        dh = (al["heading_deg"].to_numpy(float) - ref + 180.0) % 360.0 - 180.0
        ax.plot(t_min, dh, lw=1, label=_label(ax, r["name"]))
    ax.axvline(REPORT_HEADING_SETTLED_MIN, color="k", ls="--",
               label=f"report: heading settled within {REPORT_HEADING_SETTLED_MIN:g} min")
    ax.set_xlabel("alignment time, min")
    ax.set_ylabel("computed heading minus alignment heading, deg")
    ax.set_title("Static laboratory runs: heading during alignment (gyrocompassing)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def draw_figures(df: pd.DataFrame, out_dir) -> dict[str, Path]:
    """Draw the five figures into ``out_dir/plots/``; their paths by name."""
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    first = df[df["seed"] == df["seed"].min()]
    makers = {"fig17": lambda: _fig17(first, plt), "fig18": lambda: _program(first, plt, "velocity"),
              "fig19": lambda: _program(first, plt, "position"), "fig20": lambda: _fig20(first, out, plt),
              "fig21": lambda: _fig21(first, out, plt)}
    paths = {}
    for key, make in makers.items():
        fig = make()
        path = out / "plots" / FILES[key]
        path.parent.mkdir(parents=True, exist_ok=True)
        savefig_atomic(fig, path, dpi=110)
        plt.close(fig)
        paths[key] = path
    return paths


__all__ = ["FILES", "draw_figures"]
