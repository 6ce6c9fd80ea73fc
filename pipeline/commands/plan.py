"""``tetrad plan show PLAN [-o PNG]``: a flight plan's legs, durations and route, without simulating.

The nominal trajectory comes from the simulator's own guidance model
(:func:`navsim.truth.build.build_trajectory`, a second or two), not from a full
simulation: no sensors, no navigator, no tape.  It is sampled every
:data:`SAMPLE_S` seconds; a leg's distance is the sum of the great-circle steps along
it (flat-Earth steps on the local radii, exact enough at a 2-s spacing), its duration
the time the guidance model takes to fly it.

The table has one line per leg (the alignment is leg 0): start and duration in
minutes of navigation time, distance in n.mi., altitude at the end of the leg in ft,
mean ground speed in knots.  The totals: the navigation time (end of alignment to the
end of the last leg, which is what the plan files' comments quote), the time airborne,
the distance, the highest altitude and the highest ground speed.  ``-o PNG`` draws the
route map (the landmarks and DME stations the plan names, labelled) and the altitude
profile against minutes of navigation time.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.commands.args import StageParser, add_out, run_stage
from tetradcore.units import FT_M, KNOT_MPS, NMI_M

STAGE = "plan"
ACTIONS = ("show",)
SAMPLE_S = 2.0                 #: sampling step of the nominal trajectory, s
AIRBORNE_M = 1.0               #: height above the start point that counts as airborne, m
#: The seed of the nominal trajectory's turbulence and rotor phases (make's SEED); they
#: move the flown path by metres, not the durations.
PLAN_SEED = 1

READS = ("PLAN (a built-in plan name or a TOML plan file)",)
WRITES = ("PNG with -o: route map and altitude profile (nothing else; no simulation)",)


@dataclass
class LegRow:
    """One line of the plan table (SI inside; the table converts)."""

    leg: int
    type: str
    target: str
    t_start_s: float
    t_end_s: float
    distance_m: float
    alt_end_m: float

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s

    @property
    def speed_mps(self) -> float:
        return self.distance_m / self.duration_s if self.duration_s > 0 else 0.0


@dataclass
class PlanView:
    """A plan's nominal trajectory, leg by leg.

    Attributes
    ----------
    plan : the loaded :class:`navsim.plans.Plan`.
    rows : one :class:`LegRow` per leg, the alignment first (leg 0).
    t_s, lat_deg, lon_deg, alt_m, speed_mps : the trajectory every :data:`SAMPLE_S` s.
    """

    plan: object
    rows: list[LegRow]
    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    speed_mps: np.ndarray

    @property
    def navigation_s(self) -> float:
        """From the end of the alignment (t = 0) to the end of the last leg."""
        return self.rows[-1].t_end_s - max(0.0, self.rows[0].t_end_s) if len(self.rows) > 1 else 0.0

    @property
    def airborne_s(self) -> float:
        """Time more than :data:`AIRBORNE_M` above the start point."""
        up = self.alt_m - self.alt_m[0] > AIRBORNE_M
        return float(np.count_nonzero(up) * SAMPLE_S)

    @property
    def distance_m(self) -> float:
        return float(sum(r.distance_m for r in self.rows))


def _step_m(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """Horizontal distance between successive samples, m (local radii; exact to <1e-6 at 2 s)."""
    from tetradcore.earth import radii_m

    lat = np.radians(lat_deg)
    rm, rn = radii_m(0.5 * (lat[1:] + lat[:-1]))
    dn = np.diff(lat) * rm
    de = np.diff(np.radians(lon_deg)) * rn * np.cos(0.5 * (lat[1:] + lat[:-1]))
    return np.hypot(dn, de)


def _target_name(plan, leg) -> str:
    """The landmark or station a leg flies to (its ``to``, ``at`` or ``station`` key), its
    ``lat_deg lon_deg``, or ``""``."""
    raw_legs = plan.raw.get("legs", [])
    tab = raw_legs[leg.index - 1] if 0 < leg.index <= len(raw_legs) else {}
    name = next((str(tab[k]) for k in ("to", "at", "station") if tab.get(k)), "")
    if not name and "lat_deg" in tab and "lon_deg" in tab:
        name = f"{float(tab['lat_deg']):.3f} {float(tab['lon_deg']):.3f}"
    return name


def view_plan(name_or_path: str) -> PlanView:
    """Load a plan and fly its nominal trajectory (no simulation); :class:`PlanView`.

    Raises
    ------
    navsim.plans.PlanError : the plan cannot be loaded or flown (one line).
    """
    from navsim.plans import load_plan
    from navsim.truth.build import build_trajectory

    plan = load_plan(name_or_path)
    traj = build_trajectory(plan, np.random.default_rng(PLAN_SEED))
    seg = traj.segments
    t0, t1 = seg[0]["t_start_s"], seg[-1]["t_end_s"]
    t = np.append(np.arange(t0, t1, SAMPLE_S), t1)
    s = traj.sample(t)
    lat_deg, lon_deg, alt_m = np.degrees(s.lat_rad), np.degrees(s.lon_rad), np.asarray(s.alt_m, float)
    step = _step_m(lat_deg, lon_deg)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    speed = np.concatenate([[0.0], step / np.diff(t)])
    legs = {leg.index: leg for leg in plan.legs}
    rows = []
    for g in seg:
        a, b = np.searchsorted(t, [g["t_start_s"], g["t_end_s"]])
        b = min(b, t.size - 1)
        leg = legs.get(g["leg"])
        rows.append(LegRow(leg=int(g["leg"]), type=g["type"], target=_target_name(plan, leg) if leg else "",
                           t_start_s=float(g["t_start_s"]), t_end_s=float(g["t_end_s"]),
                           distance_m=float(cum[b] - cum[a]), alt_end_m=float(alt_m[b])))
    return PlanView(plan=plan, rows=rows, t_s=t, lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m, speed_mps=speed)


def plan_table(view: PlanView) -> str:
    """The text ``tetrad plan show`` prints: header, one line per leg, totals."""
    p = view.plan
    lines = [f"plan {p.name} ({p.source}): {p.aircraft}, flight {p.flight_id}, {p.date.isoformat()}, "
             f"start{'' if p.start_landmark is None else f' landmark {p.start_landmark}'} "
             f"{np.degrees(p.start_lat_rad):.5f} deg, {np.degrees(p.start_lon_rad):.5f} deg".rstrip()]
    if p.description:
        lines.append(f"  {p.description}")
    lines.append("")
    head = f"{'leg':>3}  {'type':<10} {'to/at':<16} {'start, min':>10} {'dur, min':>9} {'dist, n.mi.':>11} " \
           f"{'alt end, ft':>11} {'speed, kt':>9}"
    lines += [head, "-" * len(head)]
    for r in view.rows:
        lines.append(f"{r.leg:>3}  {r.type:<10} {r.target[:16]:<16} {r.t_start_s / 60:>10.1f} {r.duration_s / 60:>9.1f} "
                     f"{r.distance_m / NMI_M:>11.1f} {r.alt_end_m / FT_M:>11.0f} {r.speed_mps / KNOT_MPS:>9.0f}")
    lines += ["",
              f"navigation time {view.navigation_s / 3600:.2f} h ({view.navigation_s / 60:.1f} min, after "
              f"{view.rows[0].duration_s / 60:.1f} min of alignment); airborne {view.airborne_s / 3600:.2f} h",
              f"distance {view.distance_m / NMI_M:.1f} n.mi.; highest altitude {view.alt_m.max() / FT_M:.0f} ft; "
              f"highest ground speed {view.speed_mps.max() / KNOT_MPS:.0f} kt"]
    return "\n".join(lines)


def _named_points(plan):
    """(label, lat_deg, lon_deg, kind) of the landmarks and stations the plan names."""
    from reference import catalog

    seen, out = set(), []
    for leg in plan.raw.get("legs", []):
        for key, kind in (("to", "landmark"), ("at", "landmark"), ("station", "station")):
            name = leg.get(key)
            if not name or (kind, name) in seen:
                continue
            seen.add((kind, name))
            try:
                pt = catalog.station(name) if kind == "station" else catalog.landmark(name)
            except Exception:  # noqa: BLE001 - a point given by coordinates has no catalogue entry
                continue
            out.append((name, pt.lat_deg, pt.lon_deg, kind))
    return out


def plot_plan(view: PlanView):
    """Route map (left) and altitude profile (right) of a plan; a matplotlib Figure (no pyplot)."""
    from matplotlib.figure import Figure

    p = view.plan
    fig = Figure(figsize=(12, 5.2), layout="constrained")
    ax_map, ax_alt = fig.subplots(1, 2, width_ratios=(1.1, 1))
    ax_map.plot(view.lon_deg, view.lat_deg, lw=1.4, color="C0", label="nominal route")
    ax_map.plot(view.lon_deg[0], view.lat_deg[0], "k^", ms=8, label="start")
    for name, lat, lon, kind in _named_points(p):
        ax_map.plot(lon, lat, "s" if kind == "station" else "o", ms=6, color="C3" if kind == "station" else "C2")
        ax_map.annotate(name, (lon, lat), xytext=(5, 4), textcoords="offset points", fontsize=8)
    ax_map.set_aspect(1.0 / np.cos(np.radians(np.mean(view.lat_deg))), adjustable="datalim")
    ax_map.set_xlabel("longitude, deg")
    ax_map.set_ylabel("latitude, deg")
    ax_map.set_title("route (green: landmarks, red: DME stations)")
    ax_map.legend(loc="best", fontsize=8)
    ax_map.grid(alpha=0.3)
    t_min = view.t_s / 60.0
    ax_alt.plot(t_min, view.alt_m / FT_M, color="C1")
    for r in view.rows[1:]:
        ax_alt.axvline(r.t_start_s / 60.0, color="0.8", lw=0.6, zorder=0)
    ax_alt.set_xlabel("navigation time, min (grey: leg starts)")
    ax_alt.set_ylabel("altitude, ft")
    ax_alt.set_title("altitude profile")
    ax_alt.grid(alpha=0.3)
    fig.suptitle(f"plan {p.name}: {p.flight_id} {p.date.isoformat()} {p.aircraft}; navigation "
                 f"{view.navigation_s / 3600:.2f} h, {view.distance_m / NMI_M:.0f} n.mi.")
    return fig


def build_parser() -> StageParser:
    p = StageParser(STAGE, reads=READS, writes=WRITES, description=(
        "Show a flight plan without simulating it: legs with durations (min), distances (n.mi.), "
        "altitudes and speeds along the simulator's nominal trajectory, the total navigation "
        "and airborne time; with -o, a route map and altitude profile PNG."))
    p.add_argument("action", choices=ACTIONS, help="show: print the plan's table")
    p.add_argument("plan", metavar="PLAN", help="built-in plan name or a TOML plan file")
    add_out(p, default=None, metavar="PNG", help="also draw the route map and altitude profile into PNG")
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse, print the plan table (and write the PNG); the exit code."""
    from tetradcore.io import savefig_atomic

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    view = view_plan(args.plan)
    print(plan_table(view))
    if args.out:
        savefig_atomic(plot_plan(view), Path(args.out), dpi=110)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_stage(main, sys.argv[1:], STAGE))
