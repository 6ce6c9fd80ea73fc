"""``tetrad gtonyk DIR``: fit the tilt-drift error model to a flight's position errors.

Reads ``DIR/residuals.parquet`` (docs/format.md section 9, written by dmetoo) in position mode,
and ``DIR/state.parquet`` (fltst) for the parity extrema, the flight date, the latitude
(extended model) and, in velocity mode (static laboratory runs, where the true velocity
is zero), the recorded velocities.  Writes

- ``DIR/tiltdrift.json``: docs/format.md section 10 (plus documented extra keys),
- ``DIR/gtonyk.txt``: the flight's line in the columns of the report's Tables 4, 6, 8
  and 10, with the sigmas and the model's caveats,
- ``DIR/plots/gtonyk.png``: observed and modelled north and east errors (Figure 28);

with ``--reference truth`` (the simulator's true error) the same files are named
``tiltdrift-truth.json``, ``gtonyk-truth.txt``, ``plots/gtonyk-truth.png``, so that they
never replace the fit of the DME residuals.

The model and the fits are in :mod:`pipeline.tiltdrift`; docs/gtonyk.md describes the
options and the file contents.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import tiltdrift as td
from pipeline.flightdir import flight_file, flight_id_of, open_folder
from pipeline.options import GTONYK_EVERY_S, GTONYK_MODELS, GTONYK_MODES, GTONYK_REFERENCES
from pipeline.plotting import fixed_layout, flight_title
from pipeline.results import StageResult
from pipeline.suspects import row_suspects
from tetradcore.earth import ned_displacement_m
from tetradcore.errors import EXIT_DEGRADED, EXIT_OK, TetradError
from tetradcore.io import atomic_write_json, atomic_write_text, provenance, read_parquet, savefig_atomic
from tetradcore.units import KNOT_MPS, NMI_M

log = logging.getLogger(__name__)

STAGE = "gtonyk"
RESIDUAL_COLUMNS = ("t_s", "dn_m", "de_m")
SIGMA_COLUMNS = ("sigma_n_m", "sigma_e_m")
PARITY_COLUMNS = ("gpmax_counts", "gpmin_counts", "apmax_counts", "apmin_counts")
#: Above this recorded speed a "static" run is not static (velocity mode warns, exit 1).
MAX_STATIC_SPEED_MPS = 15.0


#: The choices of ``run``'s options (``--mode``, ``--model``, ``--reference``).
MODES = GTONYK_MODES
MODELS = GTONYK_MODELS
REFERENCES = GTONYK_REFERENCES


@dataclass(frozen=True)
class _Options:
    """The options of one GTONYK run (see :func:`run`)."""

    every_s: float
    mode: str
    model: str
    weighted: bool
    reference: str
    plot: bool = True


@dataclass
class GtonykResult(StageResult):
    """What ``tetrad gtonyk`` fitted, wrote and printed.

    Attributes
    ----------
    doc : the tiltdrift.json object (docs/format.md section 10 and the extra keys).
    error_growth_knots, error_growth_sigma_knots : the primary fit's apparent error growth.
    north_drift_deg_per_hr, east_drift_deg_per_hr : its level gyro drift rates.
    warnings : why the fit is not an error model (a "static" run that moves), one each.
    table : the text of gtonyk.txt.
    stdout, stderr : the text the command prints on each stream (stderr: the warnings).
    paths : files written, by name (``tiltdrift``, ``table``, ``plot``).
    exit_code : 0, or 1 (``EXIT_DEGRADED``) when there are warnings.
    """

    doc: dict
    error_growth_knots: float
    error_growth_sigma_knots: float
    north_drift_deg_per_hr: float
    east_drift_deg_per_hr: float
    warnings: list[str]
    table: str


# ------------------------------------------------------------------------------------------
# inputs
# ------------------------------------------------------------------------------------------

def _nav_rows(state, keep_suspect: bool = False):
    """Navigation rows (nav, t_s >= 0) without the one-row value spikes of docs/format.md section 7.6
    (STATE's ``q_value_suspect``, or the same test for an older file:
    :func:`pipeline.suspects.row_suspects`), unless ``keep_suspect``."""
    ok = state["t_s"].to_numpy(dtype=float) >= 0.0
    if "nav" in state.columns:
        ok &= state["nav"].to_numpy(dtype=bool)
    nav = state[ok]
    if keep_suspect or len(nav) == 0:
        return nav
    return nav[~row_suspects(nav)]


def _suspect_count(state) -> int:
    """Navigation rows of STATE that GTONYK ignores as value spikes."""
    if state is None:
        return 0
    nav = _nav_rows(state, keep_suspect=True)
    return int(np.count_nonzero(row_suspects(nav))) if len(nav) else 0


def _load_state(path: Path, required=()):
    """STATE with ``t_s`` and ``required``; None when absent and nothing is required."""
    if not path.exists():
        if required:
            flight_file(path.parent, path.name)
        return None
    return read_parquet(path, required=("t_s",) + tuple(required))


def _position_data(dirp: Path, opts: _Options, state):
    """(t_s, dn_m, de_m, sigma_n_m, sigma_e_m, source path) of the position errors."""
    if opts.reference == "truth":
        path = dirp / "truth.parquet"
        spath = dirp / "state.parquet"
        st = _load_state(spath, ("lat_deg", "lon_deg"))
        tr = read_parquet(flight_file(dirp, path.name), required=("t_s", "lat_deg", "lon_deg", "alt_m"))
        nav = _nav_rows(st)
        tt = tr["t_s"].to_numpy(float)
        t = nav["t_s"].to_numpy(float)
        inside = (t >= tt.min()) & (t <= tt.max())
        if not np.any(inside):
            raise TetradError(f"{path}: does not cover the navigation times of {spath}")
        nav, t = nav[inside], t[inside]
        lat_t = np.deg2rad(np.interp(t, tt, tr["lat_deg"].to_numpy(float)))
        lon_t = np.deg2rad(np.interp(t, tt, np.rad2deg(np.unwrap(np.deg2rad(tr["lon_deg"].to_numpy(float))))))
        alt_t = np.interp(t, tt, tr["alt_m"].to_numpy(float))
        ned = ned_displacement_m(lat_t, lon_t, alt_t, np.deg2rad(nav["lat_deg"].to_numpy(float)),
                                 np.deg2rad(nav["lon_deg"].to_numpy(float)), alt_t)
        return t, ned[:, 0], ned[:, 1], None, None, path
    if opts.reference == "static":
        path = dirp / "state.parquet"
        st = _load_state(path, ("lat_deg", "lon_deg", "alt_m"))
        nav = _nav_rows(st)
        if len(nav) == 0:
            raise TetradError(f"{path}: no navigation rows (nav, t_s >= 0)")
        lat = np.deg2rad(nav["lat_deg"].to_numpy(float))
        lon = np.deg2rad(nav["lon_deg"].to_numpy(float))
        alt0 = float(nav["alt_m"].iloc[0])
        ned = ned_displacement_m(lat[0], lon[0], alt0, lat, lon, np.full(lat.shape, alt0))
        return nav["t_s"].to_numpy(float), ned[:, 0], ned[:, 1], None, None, path
    path = flight_file(dirp, "residuals.parquet",
                       note="for a laboratory run at rest use --reference static or --mode velocity")
    need = RESIDUAL_COLUMNS + (SIGMA_COLUMNS if opts.weighted else ())
    res = read_parquet(path, required=need)
    t = res["t_s"].to_numpy(float)
    # navigation part, rows where the reference gave a position (NaN rows would take the
    # place of a valid neighbour in the sampling)
    keep = (t >= 0.0) & np.isfinite(res["dn_m"].to_numpy(float)) & np.isfinite(res["de_m"].to_numpy(float))
    res = res[keep]
    sn = res["sigma_n_m"].to_numpy(float) if opts.weighted else None
    se = res["sigma_e_m"].to_numpy(float) if opts.weighted else None
    return res["t_s"].to_numpy(float), res["dn_m"].to_numpy(float), res["de_m"].to_numpy(float), sn, se, path


def _velocity_data(dirp: Path, state):
    path = dirp / "state.parquet"
    if state is None:
        flight_file(dirp, path.name, note="velocity mode needs the recorded velocities")
    for c in ("vn_mps", "ve_mps"):
        if c not in state.columns:
            raise TetradError(f"{path}: missing column {c!r}")
    nav = _nav_rows(state)
    nav = nav[np.isfinite(nav["vn_mps"].to_numpy(float)) & np.isfinite(nav["ve_mps"].to_numpy(float))]
    return nav["t_s"].to_numpy(float), nav["vn_mps"].to_numpy(float), nav["ve_mps"].to_numpy(float), path


#: The keys of DMETOO's ``quality.navigator_drift`` that GTONYK reads (docs/files.md).
DRIFT_KEYS = ("north_deg_per_hr", "east_deg_per_hr", "north_sigma_deg_per_hr", "east_sigma_deg_per_hr",
              "correlation")


def navigator_drift(path: Path) -> dict | None:
    """DMETOO's smoother's mean level drift, read from residuals.parquet's provenance.

    ``quality.navigator_drift`` (written by ``tetrad dmetoo``; docs/files.md): the mean level
    drift over the navigation time estimated inside the smoother from the ranges, with its
    covariance.  Returns the tiltdrift.json ``navigator_drift`` object (the drift rates in
    the section 10 layout, their correlation, the implied error growth R|ω| with its sigma
    by the delta method, :func:`pipeline.tiltdrift.level_drift_growth_knots`), or None when the file has none (an
    older DMETOO, the epoch reference, the kinematic smoother).

    Raises
    ------
    TetradError : the object is there but a value is missing or not a finite number.
    """
    from tetradcore.io import read_provenance

    q = (read_provenance(path).get("quality") or {}).get("navigator_drift")
    if q is None:
        return None
    vals = {}
    for k in DRIFT_KEYS:
        v = q.get(k) if isinstance(q, dict) else None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise TetradError(f"{path}: provenance quality.navigator_drift.{k}: not a finite number ({v!r})")
        vals[k] = float(v)
    sn, se = vals["north_sigma_deg_per_hr"], vals["east_sigma_deg_per_hr"]
    d = td.DEG_PER_HR_RAD_PER_S
    w = np.array([vals["north_deg_per_hr"], vals["east_deg_per_hr"]]) * d
    cov = np.array([[sn * sn, vals["correlation"] * sn * se], [vals["correlation"] * sn * se, se * se]]) * d * d
    g, gs = td.level_drift_growth_knots(w, cov, magnitude_bias=False)   # the delta method (docs/gtonyk.md)
    return {"north": {"drift_deg_per_hr": vals["north_deg_per_hr"], "drift_sigma_deg_per_hr": sn},
            "east": {"drift_deg_per_hr": vals["east_deg_per_hr"], "drift_sigma_deg_per_hr": se},
            "correlation": vals["correlation"], "error_growth_knots": g, "error_growth_sigma_knots": gs,
            "t_start_s": q.get("t_start_s"), "t_end_s": q.get("t_end_s"), "gyro_model": q.get("gyro_model"),
            "source": f"{path.name}: provenance quality.navigator_drift (DMETOO's smoother)",
            "note": "the mean level drift the navigator felt over the navigation time, estimated inside "
                    "DMETOO's smoother from the ranges (docs/gtonyk.md): the drift rates to trust as gyro drift"}


def _sample(t, *cols, every):
    idx = td.sample_times(t, every)
    return (t[idx],) + tuple(None if c is None else c[idx] for c in cols)


def _fit(kind, t, n, e, sn, se, path, model, lat_rad, position_obs=None, motion=None):
    """Classical fit, and the extended (at rest) or physical (along the flight) one."""
    try:
        cl = td.fit_tilt_drift(t, n, e, kind, sn, se, position_obs=position_obs)
        ex = None
        if model == "extended":
            ex = td.fit_extended(t, n, e, lat_rad, kind, sn, se)
        elif model == "physical" and kind == "position":
            track, prior = motion
            ex = td.fit_physical(track, t, n, e, sn, se, prior=prior)
    except td.TiltDriftError as exc:
        raise TetradError(f"{path}: {exc}") from None
    return cl, ex


def _motion(state, state_path: Path):
    """(navigator track, prior) of the physical model from STATE's navigation rows."""
    need = ("lat_deg", "lon_deg", "vn_mps", "ve_mps", "roll_deg", "pitch_deg", "heading_deg")
    if state is None:
        flight_file(state_path.parent, state_path.name, note="the physical model needs the recorded motion")
    missing = [c for c in need if c not in state.columns]
    if missing:
        raise TetradError(f"{state_path}: the physical model needs column {missing[0]!r} (recorded motion)")
    nav = _nav_rows(state)
    nav = nav[np.all(np.isfinite(nav[list(need)].to_numpy(float)), axis=1)]
    if len(nav) < 2:
        raise TetradError(f"{state_path}: no navigation rows with the recorded motion")
    t_all = state["t_s"].to_numpy(float)
    align = -float(np.nanmin(t_all)) if np.nanmin(t_all) < 0 else td.PhysicalPrior().alignment_s
    return td.nav_track_from_state(nav), td.PhysicalPrior(alignment_s=align)


def output_names(reference: str) -> dict:
    """The files one run writes, by what produced them: ``-truth`` for ``--reference truth``."""
    sfx = "-truth" if reference == "truth" else ""
    return {"tiltdrift": f"tiltdrift{sfx}.json", "table": f"gtonyk{sfx}.txt", "plot": f"plots/gtonyk{sfx}.png"}


def _flight_date(state, dirp: Path) -> str:
    if state is not None and "utc" in state.columns and len(state):
        import pandas as pd  # the frame's own library (STATE is read as a DataFrame)

        try:
            u = pd.Timestamp(_nav_rows(state)["utc"].iloc[0] if len(_nav_rows(state)) else state["utc"].iloc[0])
            return f"{u.month}/{u.day:02d}/{u.year % 100:02d}"
        except Exception:  # noqa: BLE001 - an unusable timestamp just means no date
            pass
    return dirp.resolve().name


def _parity(state):
    """Parity-sum extrema over the navigation rows, counts (None where absent)."""
    out = {}
    nav = _nav_rows(state) if state is not None else None
    for c in PARITY_COLUMNS:
        if nav is None or c not in nav.columns or len(nav) == 0:
            out[c] = None
            continue
        v = nav[c].to_numpy(float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            out[c] = None
        else:
            out[c] = float(v.max() if "max" in c else v.min())
    return out


# ------------------------------------------------------------------------------------------
# outputs
# ------------------------------------------------------------------------------------------

def _extended_icd(ex) -> dict:
    s = ex.summary()
    out = {}
    for axis in ("north", "east"):
        a = s[axis]
        out[axis] = {"drift_deg_per_hr": a["drift_deg_per_hr"], "tilt_deg": a.get("apparent_tilt_deg", a["tilt_deg"]),
                     "drift_sigma_deg_per_hr": a["drift_sigma_deg_per_hr"],
                     "tilt_sigma_deg": a.get("apparent_tilt_sigma_deg", a["tilt_sigma_deg"])}
    out["error_growth_knots"] = s["error_growth_knots"]
    out["error_growth_sigma_knots"] = s["error_growth_sigma_knots"]
    out["n_samples"] = s["n_samples"]
    return out


def _drift_row(drift: dict) -> dict:
    """DMETOO's drift in the section 10 layout of one gtonyk.txt row (no tilts)."""
    nan = float("nan")
    return {"error_growth_knots": drift["error_growth_knots"],
            "error_growth_sigma_knots": drift["error_growth_sigma_knots"],
            **{ax: {"drift_deg_per_hr": drift[ax]["drift_deg_per_hr"],
                    "drift_sigma_deg_per_hr": drift[ax]["drift_sigma_deg_per_hr"], "tilt_deg": nan,
                    "tilt_sigma_deg": nan} for ax in ("north", "east")}}


def _fmt(v, fmt, width):
    if v is None or not np.isfinite(v):
        return f"{'---':>{width}}"
    return f"{format(v, fmt):>{width}}"


_HEAD = (
    ("Flight", "date", "", 9),
    ("Fit", "", "", 16),
    ("Apparent", "nav. error", "growth, kn", 11),
    ("North", "drift rate,", "deg/hr", 11),
    ("North", "tilt,", "deg", 10),
    ("East", "drift rate,", "deg/hr", 11),
    ("East", "tilt,", "deg", 10),
    ("Gyro par.", "error,", "max", 9),
    ("Gyro par.", "error,", "min", 9),
    ("Acc. par.", "error,", "max", 9),
    ("Acc. par.", "error,", "min", 9),
)


def _table_rows(date, label, vals, sig, parity):
    """Two text lines: the values and, below them, their 1-sigma."""
    w = [max(h[3], len(date)) if i == 0 else h[3] for i, h in enumerate(_HEAD)]
    row = [f"{date:<{w[0]}}", f"{label:<{w[1]}}",
           _fmt(vals[0], ".2f", w[2]), _fmt(vals[1], ".4f", w[3]), _fmt(vals[2], ".4f", w[4]),
           _fmt(vals[3], ".4f", w[5]), _fmt(vals[4], ".4f", w[6])]
    row += [_fmt(parity[c], ".0f", wi) for c, wi in zip(PARITY_COLUMNS, w[7:])]
    srow = [f"{'':<{w[0]}}", f"{'  1-sigma':<{w[1]}}",
            _fmt(sig[0], ".2f", w[2]), _fmt(sig[1], ".4f", w[3]), _fmt(sig[2], ".4f", w[4]),
            _fmt(sig[3], ".4f", w[5]), _fmt(sig[4], ".4f", w[6])]
    return " ".join(row).rstrip(), " ".join(srow).rstrip()


def _icd_vals(d):
    vals = (d["error_growth_knots"], d["north"]["drift_deg_per_hr"], d["north"]["tilt_deg"],
            d["east"]["drift_deg_per_hr"], d["east"]["tilt_deg"])
    sig = (d["error_growth_sigma_knots"], d["north"]["drift_sigma_deg_per_hr"], d["north"]["tilt_sigma_deg"],
           d["east"]["drift_sigma_deg_per_hr"], d["east"]["tilt_sigma_deg"])
    return vals, sig


def format_table(date: str, fits: list[tuple[str, dict]], parity: dict, notes: list[str]) -> str:
    """gtonyk.txt: the columns of the report's Tables 4, 6, 8 and 10, one row per fit."""
    lines = ["GTONYK: tilt-drift error model fit (report Appendix A; docs/format.md section 10)", ""]
    widths = [max(h[3], len(date)) if i == 0 else h[3] for i, h in enumerate(_HEAD)]
    for k in range(3):
        lines.append(" ".join(f"{h[k]:<{w}}" if i < 2 else f"{h[k]:>{w}}"
                              for i, (h, w) in enumerate(zip(_HEAD, widths))).rstrip())
    lines.append("-" * (sum(widths) + len(widths) - 1))
    for label, d in fits:
        vals, sig = _icd_vals(d)
        lines.extend(_table_rows(date, label, vals, sig, parity))
    lines.append("")
    lines += [f"Note: {n}" for n in notes]
    return "\n".join(lines) + "\n"


def _plot(path: Path, panels, folder: Path):
    """GTONYK's figure: per fitted kind (columns), the observed north and east errors, the
    samples fitted and the models; titled with the flight (:func:`plotting.flight_title`)
    and each model's error growth."""
    import matplotlib.pyplot as plt

    ncol = len(panels)
    fig, axes = plt.subplots(2, ncol, figsize=(6.5 * ncol, 7.0), sharex="col", squeeze=False)
    for j, pnl in enumerate(panels):
        kind = pnl["kind"]
        scale, unit = (1.0 / NMI_M, "n.mi.") if kind == "position" else (1.0 / KNOT_MPS, "knots")
        t_all = pnl["t_all"]
        t_fine = np.linspace(0.0, max(float(np.nanmax(t_all)) if t_all.size else 1.0, 1.0), 600)
        cl_n, cl_e = pnl["classical"].model(t_fine)
        ex_n = ex_e = None
        if pnl["extended"] is not None:
            ex_n, ex_e = pnl["extended"].model(t_fine)
        for i, (axis, obs_all, obs_s, mod, mex) in enumerate((
                ("North", pnl["n_all"], pnl["n_s"], cl_n, ex_n), ("East", pnl["e_all"], pnl["e_s"], cl_e, ex_e))):
            ax = axes[i, j]
            ax.plot(t_all / 60.0, obs_all * scale, color="0.65", lw=0.8, label="observed")
            ax.plot(pnl["t_s"] / 60.0, obs_s * scale, "o", ms=3, color="k", label="samples fitted")
            ax.plot(t_fine / 60.0, mod * scale, color="C0", lw=1.6, label="tilt-drift model")
            if mex is not None:
                ax.plot(t_fine / 60.0, mex * scale, "--", color="C3", lw=1.4,
                        label=pnl.get("extended_label", "extended model"))
            ax.set_ylabel(f"{axis} {kind} error, {unit}")
            ax.grid(True, lw=0.4)
            if i == 0:
                growth = (f"error growth {pnl['classical'].error_growth_knots:.2f} ± "
                          f"{pnl['classical'].error_growth_sigma_knots:.2f} kn (tilt-drift)")
                if pnl["extended"] is not None:
                    g, gs = pnl["extended"].error_growth()
                    growth += f", {g:.2f} ± {gs:.2f} kn ({pnl.get('extended_label', 'extended model')})"
                ax.set_title(flight_title(folder, f"GTONYK {kind} mode\n{growth}"), fontsize=10)
                ax.legend(fontsize=8, loc="best")
        axes[1, j].set_xlabel("navigation time, min")
    fixed_layout(fig, left_in=0.85, right_in=0.2, top_in=0.7, bottom_in=0.55, hspace_in=0.2, wspace_in=0.85)
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------
# main
# ------------------------------------------------------------------------------------------

def run(
    folder,
    *,
    every_s: float = GTONYK_EVERY_S,
    mode: str = "position",
    model: str = "classical",
    weighted: bool = False,
    reference: str = "dme",
    argv: list[str] | None = None,
    plot: bool = True,
) -> GtonykResult:
    """Fit the tilt-drift error model to one flight folder; write tiltdrift.json, gtonyk.txt
    and plots/gtonyk.png.

    Parameters
    ----------
    folder : the flight folder (residuals.parquet, state.parquet; truth.parquet for
        ``reference="truth"``).
    every_s : sampling interval of the errors, s (``--every``).
    mode : ``position``, ``velocity`` (static laboratory runs) or ``both`` (``--mode``).
    model : ``classical``, ``extended`` (at rest) or ``physical`` (along the flight) (``--model``).
    weighted : weighted least squares with DMETOO's sigmas (``--weighted``, position mode).
    reference : position reference: ``dme``, ``truth`` or ``static`` (``--reference``).
    argv : the command line, recorded in tiltdrift.json's provenance.
    plot : draw plots/gtonyk.png (False: not drawn and not in ``paths``, e.g. for a campaign).

    Returns
    -------
    GtonykResult

    Raises
    ------
    TetradError : no such folder or input file, bad options, or a fit that cannot be made.
    """
    for name, value, choices in (("--mode", mode, MODES), ("--model", model, MODELS),
                                 ("--reference", reference, REFERENCES)):
        if value not in choices:
            raise TetradError(f"{name} {value!r}: choose one of {', '.join(choices)}")
    opts = _Options(every_s=every_s, mode=mode, model=model, weighted=bool(weighted), reference=reference,
                    plot=bool(plot))
    dirp = open_folder(folder)
    doc, table = _fit_folder(dirp, opts, argv)
    warnings = list(doc["warnings"])
    stdout = (f"{dirp.name}: error growth {doc['error_growth_knots']:.2f} ± "
              f"{doc['error_growth_sigma_knots']:.2f} kn, north drift {doc['north']['drift_deg_per_hr']:+.4f} "
              f"deg/hr, east drift {doc['east']['drift_deg_per_hr']:+.4f} deg/hr ({doc['mode']}, {doc['model']})\n")
    nd = doc.get("navigator_drift")
    if nd is not None:
        stdout += (f"{dirp.name}: navigator drift (DMETOO's smoother, the rates to trust): north "
                   f"{nd['north']['drift_deg_per_hr']:+.4f} ± {nd['north']['drift_sigma_deg_per_hr']:.4f}, east "
                   f"{nd['east']['drift_deg_per_hr']:+.4f} ± {nd['east']['drift_sigma_deg_per_hr']:.4f} deg/hr, "
                   f"error growth {nd['error_growth_knots']:.2f} ± {nd['error_growth_sigma_knots']:.2f} kn\n")
    return GtonykResult(
        doc=doc, error_growth_knots=doc["error_growth_knots"], error_growth_sigma_knots=doc["error_growth_sigma_knots"],
        north_drift_deg_per_hr=doc["north"]["drift_deg_per_hr"], east_drift_deg_per_hr=doc["east"]["drift_deg_per_hr"],
        warnings=warnings, table=table, stdout=stdout,
        stderr="".join(f"tetrad {STAGE}: warning: {w}\n" for w in warnings),
        paths={k: dirp / v for k, v in output_names(reference).items() if plot or k != "plot"},
        exit_code=EXIT_DEGRADED if warnings else EXIT_OK)


def _fit_folder(dirp: Path, opts: _Options, argv) -> tuple[dict, str]:
    """The fits of one folder: writes the three outputs, returns (tiltdrift.json object, gtonyk.txt)."""
    if not (opts.every_s > 0 and np.isfinite(opts.every_s)):
        raise TetradError(f"--every must be a positive number of seconds, not {opts.every_s}")
    if opts.weighted and (opts.reference != "dme" or opts.mode == "velocity"):
        raise TetradError("--weighted uses DMETOO's sigmas: only with position mode from residuals.parquet")
    state_path = dirp / "state.parquet"
    state = _load_state(state_path)
    lat_rad = None
    motion = None
    if opts.model == "physical":
        if opts.mode == "velocity" or opts.reference == "static":
            raise TetradError("--model physical fits a flight's position errors (--reference dme or truth, "
                              "position mode); for a laboratory run at rest use --model extended")
        motion = _motion(state, state_path)
    if opts.model == "extended":
        if state is None or "lat_deg" not in state.columns:
            raise TetradError(f"{state_path}: the extended model needs the latitude (lat_deg) from STATE")
        nav = _nav_rows(state)
        lat_rad = float(np.deg2rad(np.nanmean(nav["lat_deg"].to_numpy(float) if len(nav) else state["lat_deg"].to_numpy(float))))

    kinds = ("position", "velocity") if opts.mode == "both" else (opts.mode,)
    inputs, panels, results, warnings = {}, [], {}, []
    pos_obs = None
    for kind in kinds:
        if kind == "position":
            t, n, e, sn, se, path = _position_data(dirp, opts, state)
            pos_obs = (t, n, e)
            if opts.reference == "static" and state is not None and {"vn_mps", "ve_mps"} <= set(state.columns):
                nav = _nav_rows(state)
                v = np.hypot(nav["vn_mps"].to_numpy(float), nav["ve_mps"].to_numpy(float))
                speed = float(np.nanmax(v)) if np.isfinite(v).any() else 0.0
                if speed > MAX_STATIC_SPEED_MPS:
                    warnings.append(f"{path}: the recorded speed reaches {speed / KNOT_MPS:.0f} knots; "
                                    "--reference static assumes the run stays at its starting position (a "
                                    "static laboratory run), so this position fit is not an error model")
        else:
            t, n, e, path = _velocity_data(dirp, state)
            sn = se = None
            speed = float(np.nanmax(np.hypot(n, e))) if n.size else 0.0
            if speed > MAX_STATIC_SPEED_MPS:
                warnings.append(f"{path}: the recorded speed reaches {speed / KNOT_MPS:.0f} knots; velocity "
                                "mode assumes the true velocity is zero (a static laboratory run), so this "
                                "velocity fit is not an error model")
            if pos_obs is None:
                try:
                    tp, pn, pe, _, _, _ = _position_data(dirp, opts, state)
                    pos_obs = (tp, pn, pe)
                except TetradError:
                    pos_obs = None
        inputs[path.stem] = path
        ts, ns, es, sns, ses = _sample(t, n, e, sn, se, every=opts.every_s)
        cl, ex = _fit(kind, ts, ns, es, sns, ses, path, opts.model, lat_rad,
                      position_obs=pos_obs if kind == "velocity" else None, motion=motion)
        results[kind] = (cl, ex)
        panels.append({"kind": kind, "t_all": t, "n_all": n, "e_all": e, "t_s": ts, "n_s": ns, "e_s": es,
                       "classical": cl, "extended": ex,
                       "extended_label": "physical model" if opts.model == "physical" else "extended model"})
    if state is not None:
        inputs["state"] = state_path
    drift = navigator_drift(inputs["residuals"]) if opts.reference == "dme" and "residuals" in inputs else None

    primary = kinds[0]
    cl, ex = results[primary]
    out = _extended_icd(ex) if ex is not None else {}
    base = cl.icd_dict()
    if ex is not None:
        base.update(out)
        base["residual_rms_m"] = ex.residual_rms if primary == "position" else base.get("residual_rms_m")
    doc = {"flight_id": flight_id_of(dirp), "folder": dirp.resolve().name}
    doc.update(base)
    doc["mode"] = primary
    doc["model"] = opts.model
    doc["weighted"] = bool(opts.weighted)
    doc["reference"] = opts.reference
    doc["every_s"] = float(opts.every_s)
    doc["radius_m"] = cl.radius_m
    doc["gravity_mps2"] = cl.gravity_mps2
    doc["tilt_note"] = td.TILT_NOTE
    doc["warnings"] = warnings
    if ex is not None:
        doc["classical"] = cl.icd_dict()
        doc[opts.model] = ex.summary()
    if "velocity" in results and primary != "velocity":
        doc["velocity"] = results["velocity"][0].icd_dict()
        if results["velocity"][1] is not None:
            doc["velocity"]["extended"] = results["velocity"][1].summary()
    doc["navigator_drift"] = drift
    parity = _parity(state)
    doc["parity_counts"] = parity
    doc["provenance"] = provenance(STAGE, argv, inputs,
                                   {"every_s": opts.every_s, "mode": opts.mode, "model": opts.model,
                                    "weighted": opts.weighted, "reference": opts.reference})
    names = output_names(opts.reference)
    atomic_write_json(dirp / names["tiltdrift"], doc)

    date = _flight_date(state, dirp)
    n_suspect = _suspect_count(state)
    rows = []
    for kind in kinds:
        c, x = results[kind]
        label = f"{kind[:3]} classical" + (" W" if opts.weighted and kind == "position" else "")
        rows.append((label, c.icd_dict()))
        if x is not None:
            rows.append((f"{kind[:3]} {opts.model}", _extended_icd(x)))
    if drift is not None:
        rows.append(("DMETOO drift", _drift_row(drift)))
    notes = [f"WARNING: {w}." for w in warnings] + [td.TILT_NOTE + ".",
             "drift rates are the steady level gyro drifts the model needs; initial velocity errors "
             "and vertical drift are neglected, as in the report.",
             f"{n_suspect} navigation row{'' if n_suspect == 1 else 's'} of STATE flagged q_value_suspect "
             "(one-row value spikes: a word corrupted beyond bit repair) ignored.",
             f"samples every {opts.every_s:g} s; 1-sigma from the covariance of the fit with the residuals "
             "taken as an AR(1) sequence in time (coefficient and variance by restricted maximum likelihood, "
             "averaged over the coefficient's likelihood; docs/gtonyk.md); parity extrema are STATE's, counts."]
    if drift is not None:
        notes.append("DMETOO drift: the navigator's mean level drift over the navigation time, estimated "
                     "inside DMETOO's smoother from the ranges (its states integrate the body-axis gyro "
                     "errors turned with the recorded attitude; sigmas from its covariance, drift "
                     f"correlation {drift['correlation']:+.2f}); the drift rates and error growth to trust "
                     "as gyro drift (docs/gtonyk.md). Tilts: not estimated there (---).")
    if opts.model == "physical":
        px = results["position"][1]
        notes.append("physical: the navigator's error equations along the flight (azimuth error acting on "
                     "every turn and acceleration, body-axis gyro biases with their in-run drift and start-up "
                     "transient turned with the recorded attitude; DMETOO's smoother model); its drift rates "
                     "are the mean level drift the navigator felt over the navigation time, the ones to "
                     "trust as gyro drift (docs/gtonyk.md). The reference's own error: Gauss-Markov, "
                     f"correlation time {px.ref_tau_s[0]:.0f} / {px.ref_tau_s[1]:.0f} s, "
                     f"{px.ref_sigma_m[0]:.1f} / {px.ref_sigma_m[1]:.1f} m (north / east, maximum likelihood).")
        notes.append("classical: the apparent drift rates and error growth of the report (how this navigator's "
                     "error grew), which absorb the azimuth error in turns: not the gyro drift.")
    if opts.model == "extended":
        notes.append("extended: error-state model with Earth-rate coupling (azimuth, accelerometer biases); "
                     "its tilts are the combinations theta - a/g the data determine, its east drift and "
                     "azimuth error are nearly inseparable at rest (sigmas say so).")
    for kind in kinds:
        c = results[kind][0]
        unit = "m" if kind == "position" else "m/s"
        rho = float(np.nanmax([c.east.lag1_autocorr, c.north.lag1_autocorr, -1.0]))
        notes.append(f"{kind}: {c.n_samples} samples, residual RMS {c.residual_rms:.3g} {unit}, "
                     f"lag-1 residual autocorrelation {c.east.lag1_autocorr:.2f} (north error), "
                     f"{c.north.lag1_autocorr:.2f} (east error); AR(1) coefficient {c.east.ar1_phi:.3f}, "
                     f"{c.north.ar1_phi:.3f}.")
        if np.isfinite(rho) and rho > 0.5:
            ratio = max(c.north.drift_sigma_deg_per_hr / (np.sqrt(c.north.cov[0, 0]) / td.DEG_PER_HR_RAD_PER_S),
                        c.east.drift_sigma_deg_per_hr / (np.sqrt(c.east.cov[0, 0]) / td.DEG_PER_HR_RAD_PER_S))
            notes.append(f"{kind}: the residuals are correlated from sample to sample (the model misses a "
                         f"slow error or the samples are too dense): the sigmas allow for it (up to {ratio:.1f} "
                         f"times the independent-sample ones).")
    table = format_table(date, rows, parity, notes)
    atomic_write_text(dirp / names["table"], table)
    if opts.plot:
        _plot(dirp / names["plot"], panels, dirp)
    return doc, table
