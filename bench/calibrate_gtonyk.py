"""GTONYK's fits against the simulator's true gyro drifts, on simulated flights.

For every (plan, seed) the flight is simulated and decoded once (as in
``bench/calibrate_dmetoo.py``, tape faults ``typical``), DMETOO's smoothed reference is
computed in-process (physical smoother) and cached in the folder
(``gtonyk-calibration.npz``), and GTONYK's fits of the residuals (navigator minus
reference, samples every 60 s) are compared with the simulator's truth.

The true level drift rates (:func:`true_level_drift`)
-----------------------------------------------------
The gyro error the navigator integrates is, per sensor, the true bias minus the header
calibration CPU1 compensates (``gyro_bias_residual_deg_per_hr`` in truth.parquet's
provenance), plus the start-up transient (amplitude ``gyro_thermal_deg_per_hr``,
decaying with ``gyro_thermal_tau_s`` from power-on at the start of alignment) and the
in-run Gauss-Markov drift.  The drift's realisation is not in the provenance; it is
re-drawn here from the flight's seed exactly as ``navsim.sensors.simulate_sensors``
draws it (the same generator, the same order; the re-drawn turn-on biases are checked
against the recorded ones).  The four sensor errors are resolved to body axes by least
squares over the true gyro axes (CPU1's tetrad-mode solution), turned to north-east-down
with the TRUE attitude of truth.parquet at each of its rows in the navigation time
(t from 0 to the last navigation row of STATE), and averaged with equal weight per row.
With the sign of the classical model (docs/format.md section 10), ω_N and ω_E are the
north and east components of that mean.  The implied error growth is R √(ω_N² + ω_E²).

Printed: for DMETOO's smoother's own mean level drift (``smoother/dme``: J(T)/T of
``reference.smoother`` with its covariance, the growth with the delta method's sigma as
GTONYK prints it; ``smoother-magbias/dme``: the growth sigma with the allowance for a
magnitude's bias) and for each fit of the residuals (classical, extended at rest,
physical), the share of flights whose north drift, east drift and error growth are within
their printed 1 and 2 sigma of the truth and the z rms, pooled and per plan; for the fit
of the noise-free true navigator error (``--truth-fit``) the same.  ``--smoother-only``
skips the fits of the residuals; ``--dmetoo`` adds DMETOO's calibration on the same
flights (``bench/calibrate_dmetoo.py``'s figures, from the same smoother run);
``--model`` picks the smoother's configuration (``physical``, ``physical-rw``: the earlier
random-walk gyro error, ``physical-acc``: the accelerometer error in components too).

Usage::

    python bench/calibrate_gtonyk.py [--seeds 1-8] [--plans triangle,enroute-crows,moffett-local]
        [--flights out/calibrate_dmetoo] [--per-flight] [--smoother-only] [--dmetoo] [--model physical]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_dmetoo import (  # noqa: E402
    MODEL_CONFIGS,
    PLANS,
    _print_dme,
    _seeds,
    dme_statistics,
    make_flight,
    reduce_flight,
    true_errors,
)

from navsim.plans import load_plan  # noqa: E402
from navsim.sensors import UG_MPS2, _gauss_markov_grid, _v4, draw_truth, errors_for_plan  # noqa: E402
from navsim.simulate import random_streams  # noqa: E402
from navsim.truth import build_trajectory  # noqa: E402
from pipeline import dmetoo  # noqa: E402
from pipeline import tiltdrift as td  # noqa: E402
from reference import geodesy  # noqa: E402
from reference.smoother import body_to_ned  # noqa: E402
from tetradcore.io import read_parquet, read_provenance  # noqa: E402
from tetradcore.units import DEG_PER_HR_RAD_PER_S, SAMPLE_HZ  # noqa: E402

EVERY_S = 60.0


def gyro_error_series(d: Path):
    """The true gyro errors of run 1 of a flight folder, per sensor, as a function of time.

    Returns ``f(t_s) -> (n, 4)`` rad/s (residual turn-on bias + start-up transient +
    Gauss-Markov drift; navigation time) and the true gyro axes (4, 3).
    """
    prov = read_provenance(d / "truth.parquet")
    par = prov["parameters"]
    plan = load_plan(par["plan"])
    runs, _ = random_streams(int(par["seed"]), plan.name, len(plan.runs))
    rngs = runs[0]
    traj = build_trajectory(plan, rngs["truth"])
    errors = errors_for_plan(plan)
    rng = rngs["sensors"]
    truth = draw_truth(errors, rng)
    te = true_errors(d)["sensor_errors"]
    rec = np.asarray(te["gyro_bias_deg_per_hr"], float) * DEG_PER_HR_RAD_PER_S
    if not np.allclose(truth.gyro_bias_rad_s, rec, rtol=1e-12, atol=1e-18):
        raise RuntimeError(f"{d}: re-drawn gyro biases differ from the recorded ones")
    rng.uniform(0.0, 1.0, 8)
    n = int(np.floor((traj.t_end_s - traj.t_start_s) * SAMPLE_HZ + 1e-6))
    t = traj.t_start_s + np.arange(n + 1) / SAMPLE_HZ
    drift_sig = np.concatenate([_v4(errors.gyro_drift_deg_per_hr) * DEG_PER_HR_RAD_PER_S,
                                _v4(errors.accel_drift_ug) * UG_MPS2])
    drift_tau = np.maximum(np.concatenate([_v4(errors.gyro_drift_tau_s), _v4(errors.accel_drift_tau_s)]), 1.0)
    gm = _gauss_markov_grid(rng, drift_sig, drift_tau, t[-1] - t[0])[:, :4]
    resid = np.asarray(te["gyro_bias_residual_deg_per_hr"], float) * DEG_PER_HR_RAD_PER_S
    th_amp = _v4(errors.gyro_thermal_deg_per_hr) * DEG_PER_HR_RAD_PER_S
    th_tau = np.maximum(_v4(errors.gyro_thermal_tau_s), 1e-9)
    t_on = traj.t_start_s - float(errors.warmup_s)

    def at(ts):
        ts = np.asarray(ts, float)
        u = ts - traj.t_start_s
        g = np.stack([np.interp(u, np.arange(gm.shape[0]), gm[:, s]) for s in range(4)], axis=-1)
        th = th_amp * np.exp(-(ts[:, None] - t_on) / th_tau)
        return resid + th + g

    return at, np.asarray(te["gyro_axes"], float), {"resid": resid, "th_amp": th_amp, "t_on": t_on}


def true_level_drift(d: Path, t_end_s: float, parts: bool = False, t_start_s: float = 0.0):
    """The true mean level drift rates (north, east), rad/s, over navigation time [t_start, t_end].

    See the module docstring.  With ``parts``, also the turn-on residual alone (the
    definition of the earlier bench, ``bench/calibrate_dmetoo.py``).
    """
    at, axes, info = gyro_error_series(d)
    tr = read_parquet(d / "truth.parquet", columns=["t_s", "roll_deg", "pitch_deg", "heading_deg", "run"])
    tr = tr[(tr["run"].to_numpy() == 1) & (tr["t_s"].to_numpy() >= t_start_s) & (tr["t_s"].to_numpy() <= t_end_s)]
    ts = tr["t_s"].to_numpy(float)
    c = body_to_ned(*(np.radians(tr[k].to_numpy(float)) for k in ("roll_deg", "pitch_deg", "heading_deg")))
    pinv = np.linalg.pinv(axes)
    b_body = at(ts) @ pinv.T
    full = np.einsum("kij,kj->ki", c, b_body).mean(axis=0)[:2]
    if not parts:
        return full
    resid = (c @ (pinv @ info["resid"])).mean(axis=0)[:2]
    return full, resid


def true_nav_error(d: Path, t_s):
    """Navigator minus truth (north, east), m, at STATE's navigation times ``t_s``."""
    st = read_parquet(d / "state.parquet", columns=["t_s", "lat_deg", "lon_deg"])
    tr = read_parquet(d / "truth.parquet", columns=["t_s", "lat_deg", "lon_deg", "run"])
    tr = tr[tr["run"].to_numpy() == 1]
    tt = tr["t_s"].to_numpy(float)
    lat_n = np.interp(t_s, st["t_s"].to_numpy(float), st["lat_deg"].to_numpy(float))
    lon_n = np.interp(t_s, st["t_s"].to_numpy(float), st["lon_deg"].to_numpy(float))
    lat_t = np.interp(t_s, tt, tr["lat_deg"].to_numpy(float))
    lon_t = np.interp(t_s, tt, tr["lon_deg"].to_numpy(float))
    n, e = geodesy.ne_offset_m(lat_n, lon_n, lat_t, lon_t)     # point (navigator) minus reference (truth)
    return np.asarray(n), np.asarray(e)


def flight_data(d: Path, model: str = "physical") -> dict:
    """DMETOO's smoothed reference of a flight: residuals, the smoother's mean level drift and
    the reference's errors against truth (cached in ``gtonyk-calibration-<model>.npz``)."""
    cache = d / f"gtonyk-calibration-{model}.npz"
    if cache.exists():
        return dict(np.load(cache))
    f = reduce_flight(d, MODEL_CONFIGS[model])
    sm = f["smooth"]
    out = {"t_s": sm.t_s, "dn_m": sm.dn_m, "de_m": sm.de_m, "sigma_n_m": sm.sigma_n_m, "sigma_e_m": sm.sigma_e_m,
           "lat_deg": sm.lat_deg, "err_n_m": f["err_n_m"], "err_e_m": f["err_e_m"], "bias_z": f["bias_z"],
           "level_drift_rad_s": sm.level_drift_rad_s, "level_drift_cov": sm.level_drift_cov,
           "level_drift_span_s": np.asarray(sm.level_drift_span_s, float)}
    np.savez(cache, **out)
    return out


def check_flight(d: Path, every_s: float = EVERY_S, weighted: bool = False, truth_fit: bool = False,
                 weighted_only: bool = False, model: str = "physical", fits: bool = True) -> dict:
    """All fits of one flight against the truth: normalised errors (fit - true) / printed sigma.

    ``smoother/dme``: DMETOO's smoother's own mean level drift (J(T)/T, reference.smoother)
    and its growth; with ``fits`` also GTONYK's fits of the residuals.
    """
    fd = flight_data(d, model)
    state = read_parquet(d / "state.parquet")
    track = dmetoo.nav_track(state)
    prior = td.PhysicalPrior(alignment_s=-float(state["t_s"].min()))
    keep = fd["t_s"] >= 0.0
    t, dn, de = fd["t_s"][keep], fd["dn_m"][keep], fd["de_m"][keep]
    idx = td.sample_times(t, every_s)
    ts = t[idx]
    # the navigation time: the smoother's span, STATE's first to last navigation row
    t_start, t_end = (float(v) for v in fd["level_drift_span_s"])
    w_true, w_resid = true_level_drift(d, t_end, parts=True, t_start_s=t_start)
    g_true = td.error_growth_knots(*w_true)[0]
    en, ee = true_nav_error(d, ts)
    lat = float(np.radians(np.mean(fd["lat_deg"])))
    out = {"name": d.name, "true_deg_per_hr": w_true / DEG_PER_HR_RAD_PER_S,
           "true_resid_deg_per_hr": w_resid / DEG_PER_HR_RAD_PER_S, "growth_true_kn": g_true}

    def z_of(wfit, cov, g, gs):
        s = np.sqrt(np.diag(cov))
        return np.array([(wfit[0] - w_true[0]) / s[0], (wfit[1] - w_true[1]) / s[1], (g - g_true) / gs])

    w_sm, c_sm = fd["level_drift_rad_s"], fd["level_drift_cov"]
    # the growth as GTONYK prints it (delta method), and with the physical fit's allowance for
    # the bias of a magnitude
    out["smoother/dme"] = z_of(w_sm, c_sm, *td.level_drift_growth_knots(w_sm, c_sm, magnitude_bias=False))
    out["smoother-magbias/dme"] = z_of(w_sm, c_sm, *td.level_drift_growth_knots(w_sm, c_sm))
    out["smoother/dme/fit"] = (w_sm, c_sm)
    out["plan"] = d.name.rsplit("-s", 1)[0]
    if not fits:
        return out
    for label, zn, ze in ((("dme", dn[idx], de[idx]),) if not weighted_only else ()) + (
            (("truth", en, ee),) if truth_fit else ()):
        cl = td.fit_tilt_drift(ts, zn, ze)
        out[f"classical/{label}"] = z_of((cl.north.drift_rad_s, cl.east.drift_rad_s),
                                         np.diag([cl.north.cov_reported[0, 0], cl.east.cov_reported[0, 0]]),
                                         cl.error_growth_knots, cl.error_growth_sigma_knots)
        ex = td.fit_extended(ts, zn, ze, lat)
        g, gs = ex.error_growth()
        ii = [td._I["drift_n_rad_s"], td._I["drift_e_rad_s"]]
        out[f"extended/{label}"] = z_of(ex.x0[ii], ex.cov[np.ix_(ii, ii)], g, gs)
        ph = td.fit_physical(track, ts, zn, ze, prior=prior,
                             reference_error=((1e4, 1e4), (0.05, 0.05)) if label == "truth" else None)
        g, gs = ph.error_growth()
        out[f"physical/{label}"] = z_of(ph.level_drift_rad_s, ph.level_cov, g, gs)
        out[f"physical/{label}/fit"] = ph
        out[f"classical/{label}/fit"] = cl
    if weighted or weighted_only:
        sn, se = fd["sigma_n_m"][keep][idx], fd["sigma_e_m"][keep][idx]
        phw = td.fit_physical(track, ts, dn[idx], de[idx], sigma_n=sn, sigma_e=se, prior=prior)
        g, gs = phw.error_growth()
        out["physical-weighted/dme"] = z_of(phw.level_drift_rad_s, phw.level_cov, g, gs)
        out["physical-weighted/dme/fit"] = phw
    return out


def _shares(z: np.ndarray) -> str:
    z = np.asarray(z, float)
    a = np.abs(z)
    return (f"within 1 sigma {np.mean(a[:, 0] < 1):.2f} / {np.mean(a[:, 1] < 1):.2f} / {np.mean(a[:, 2] < 1):.2f}, "
            f"2 sigma {np.mean(a[:, 0] < 2):.2f} / {np.mean(a[:, 1] < 2):.2f} / {np.mean(a[:, 2] < 2):.2f}; z rms "
            + " / ".join(f"{np.sqrt(np.mean(z[:, i] ** 2)):.2f}" for i in range(3)))


def _print_summary(checks: list[dict]) -> None:
    """Per fit, pooled and per plan: shares within 1 and 2 sigma and z rms (north drift / east drift / growth)."""
    keys = [k for k in checks[0] if k.count("/") == 1 and isinstance(checks[0][k], np.ndarray)]
    print("  (north drift / east drift / error growth)")
    for k in keys:
        z = np.array([c[k] for c in checks])
        print(f"  {k:<24} {len(checks)} flights: {_shares(z)}")
        for plan in dict.fromkeys(c["plan"] for c in checks):
            zp = np.array([c[k] for c in checks if c["plan"] == plan])
            print(f"    {plan:<22} {len(zp)} flights: {_shares(zp)}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", default="1-8", help="seeds, e.g. 1-8 or 1,3,5 (default 1-8)")
    p.add_argument("--plans", default=",".join(PLANS), help="comma-separated plans (default the three flights)")
    p.add_argument("--flights", default="out/calibrate_dmetoo", help="folder of the simulated flights (reused)")
    p.add_argument("--per-flight", action="store_true", help="one line per flight as well")
    p.add_argument("--weighted", action="store_true", help="also the physical fit weighted by DMETOO's sigmas")
    p.add_argument("--weighted-only", action="store_true", help="only the weighted physical fit")
    p.add_argument("--truth-fit", action="store_true",
                   help="also fit the noise-free true navigator error (navigator minus truth)")
    p.add_argument("--model", default="physical", choices=[k for k in MODEL_CONFIGS if k.startswith("physical")],
                   help="DMETOO's smoother: physical (default) or physical-rw (the earlier random-walk gyro error)")
    p.add_argument("--smoother-only", action="store_true",
                   help="only the smoother's own mean level drift, not GTONYK's fits of the residuals")
    p.add_argument("--dmetoo", action="store_true",
                   help="also DMETOO's calibration on the same flights (bench/calibrate_dmetoo.py's figures)")
    args = p.parse_args(argv)
    dirs = [make_flight(Path(args.flights), plan, seed) for seed in _seeds(args.seeds) for plan in args.plans.split(",")]
    print(f"{len(dirs)} flights: plans {args.plans}, seeds {args.seeds}, tape faults typical; samples every "
          f"{EVERY_S:g} s; physical smoother reference")
    checks = []
    for d in dirs:
        c = check_flight(d, weighted=args.weighted, truth_fit=args.truth_fit, weighted_only=args.weighted_only,
                         model=args.model, fits=not args.smoother_only)
        checks.append(c)
        w, cv = c["smoother/dme/fit"]
        ws, ss = w / DEG_PER_HR_RAD_PER_S, np.sqrt(np.diag(cv)) / DEG_PER_HR_RAD_PER_S
        if args.per_flight:
            print(f"  {d.name:<18} true {c['true_deg_per_hr'][0]:+.4f} {c['true_deg_per_hr'][1]:+.4f} | smoother "
                  f"{ws[0]:+.4f}±{ss[0]:.4f} {ws[1]:+.4f}±{ss[1]:.4f} deg/hr, z "
                  f"{np.array2string(c['smoother/dme'], precision=2)}", flush=True)
        if args.smoother_only:
            continue
        if args.per_flight and args.weighted_only:
            ph = c["physical-weighted/dme/fit"]
            w = ph.level_drift_rad_s / DEG_PER_HR_RAD_PER_S
            s = np.sqrt(np.diag(ph.level_cov)) / DEG_PER_HR_RAD_PER_S
            print(f"  {d.name:<18} true {c['true_deg_per_hr'][0]:+.4f} {c['true_deg_per_hr'][1]:+.4f} | weighted "
                  f"physical {w[0]:+.4f}±{s[0]:.4f} {w[1]:+.4f}±{s[1]:.4f}, reference error tau "
                  f"{ph.ref_tau_s[0]:.0f}/{ph.ref_tau_s[1]:.0f} s sigma {ph.ref_sigma_m[0]:.0f}/{ph.ref_sigma_m[1]:.0f} m"
                  f", z {np.array2string(c['physical-weighted/dme'], precision=2)}", flush=True)
        elif args.per_flight:
            ph = c["physical/dme/fit"]
            w = ph.level_drift_rad_s / DEG_PER_HR_RAD_PER_S
            s = np.sqrt(np.diag(ph.level_cov)) / DEG_PER_HR_RAD_PER_S
            cl = c["classical/dme/fit"]
            line = (f"  {d.name:<18} true {c['true_deg_per_hr'][0]:+.4f} {c['true_deg_per_hr'][1]:+.4f} "
                    f"(turn-on only {c['true_resid_deg_per_hr'][0]:+.4f} {c['true_resid_deg_per_hr'][1]:+.4f}) | "
                    f"physical {w[0]:+.4f}±{s[0]:.4f} {w[1]:+.4f}±{s[1]:.4f}, reference error tau "
                    f"{ph.ref_tau_s[0]:.0f}/{ph.ref_tau_s[1]:.0f} s sigma {ph.ref_sigma_m[0]:.0f}/{ph.ref_sigma_m[1]:.0f} m"
                    f", z {np.array2string(c['physical/dme'], precision=2)} | classical {cl.north.drift_deg_per_hr:+.4f} "
                    f"{cl.east.drift_deg_per_hr:+.4f} rms {cl.residual_rms:.0f} m")
            if "physical/truth/fit" in c:
                pt = c["physical/truth/fit"]
                wt = pt.level_drift_rad_s / DEG_PER_HR_RAD_PER_S
                st = np.sqrt(np.diag(pt.level_cov)) / DEG_PER_HR_RAD_PER_S
                line += f" | physical fit of the true error {wt[0]:+.4f}±{st[0]:.4f} {wt[1]:+.4f}±{st[1]:.4f}"
            print(line, flush=True)
    _print_summary(checks)
    sig = np.array([np.sqrt(np.diag(c["smoother/dme/fit"][1])) for c in checks]) / DEG_PER_HR_RAD_PER_S
    tru = np.array([c["true_deg_per_hr"] for c in checks])
    print(f"  smoother's sigma, median north / east {np.median(sig[:, 0]):.4f} / {np.median(sig[:, 1]):.4f} deg/hr; "
          f"true mean level drift rms {np.sqrt(np.mean(tru[:, 0]**2)):.4f} / {np.sqrt(np.mean(tru[:, 1]**2)):.4f}")
    if args.dmetoo:
        fl = [flight_data(d, args.model) for d in dirs]
        _print_dme(args.model, dme_statistics(fl))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
