"""Calibration of DMETOO's smoothed reference (and GTONYK's sigmas) on simulated flights.

For every (plan, seed) the flight is simulated (``navsim.simulate.simulate``, tape
faults ``typical``) and reduced (fltst), once, into ``FLIGHTS/<plan>-s<seed>/``; then the
smoothed reference is computed in-process with the chosen navigator-error model and
compared with ``truth.parquet`` in a local north/east frame at the reference's times.

Printed (pooled over all flights, per axis north/east):

- share of epochs with |reference - truth| < 1 sigma and < 2 sigma (calibrated:
  0.683 / 0.954);
- z rms (rms of error/sigma);
- normalised flight-mean offsets (mean error over the flight / median sigma) and
  their rms;
- station-bias z-scores, (estimated - simulated bias) / sigma, with the simulator's
  biases from truth.parquet's provenance (``quality.true_errors[].dme_station_bias_m``);
- horizontal RMS of the reference.

With ``--gtonyk`` also GTONYK's classical and extended fits of the DME residuals,
against the true level drift rates (see :func:`true_level_drift`): share of flights
whose north and east drift and error growth lie within their printed 1 sigma.

Usage::

    python bench/calibrate_dmetoo.py [--seeds 1-8] [--plans triangle,enroute-crows,moffett-local]
        [--model physical|kinematic|tuned] [--flights out/calibrate] [--gtonyk]

The flights take about a minute each to simulate on one core (the folder is reused).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from navsim.simulate import simulate  # noqa: E402
from pipeline import dmetoo  # noqa: E402
from pipeline import tiltdrift as td  # noqa: E402
from pipeline.commands import fltst  # noqa: E402
from reference import catalog, geodesy  # noqa: E402
from reference.multilat import EpochConfig, epoch_fixes  # noqa: E402
from reference.readings import extract_readings  # noqa: E402
from reference.smoother import SmootherConfig, body_to_ned, landmark_fixes, smooth  # noqa: E402
from tetradcore.io import read_parquet, read_provenance  # noqa: E402
from tetradcore.units import DEG_PER_HR_RAD_PER_S  # noqa: E402

#: The navigator-error models compared (docs/dmetoo.md): the physical model (default),
#: the physical model with the earlier random-walk gyro error, the earlier kinematic model, and the kinematic model with its acceleration PSD tuned
#: up until it calibrates (1e-4 m^2/s^3), for reference.
MODEL_CONFIGS = {"physical": SmootherConfig(),
                 "physical-rw": SmootherConfig(gyro_model="random-walk"),
                 "physical-acc": SmootherConfig(accel_model="components"),
                 "kinematic": SmootherConfig(model="kinematic"),
                 "tuned": SmootherConfig(model="kinematic", accel_psd_m2_s3=1e-4)}

PLANS = ("triangle", "enroute-crows", "moffett-local")


def flight_dir(root: Path, plan: str, seed: int) -> Path:
    return Path(root) / f"{plan}-s{seed}"


def make_flight(root: Path, plan: str, seed: int, faults: str = "typical") -> Path:
    """Simulate and decode one flight into ``root/<plan>-s<seed>`` unless already there."""
    d = flight_dir(root, plan, seed)
    if (d / "state.parquet").exists() and (d / "truth.parquet").exists():
        return d
    simulate(plan, d, seed=seed, faults=faults)
    fltst.main([str(d / "tape.tap"), "-o", str(d)])
    return d


def true_errors(d: Path) -> dict:
    """The simulator's true errors of run 1 (truth.parquet's provenance)."""
    return read_provenance(d / "truth.parquet")["quality"]["true_errors"][0]


def reduce_flight(d: Path, config: SmootherConfig) -> dict:
    """DMETOO's smoothed reference of one flight folder, compared with truth.parquet.

    Returns the reference errors (truth minus reference, north/east, m: ``ne_offset_m``
    gives its first point minus its second; the statistics are symmetric) and sigmas at the
    reference's times, and the station-bias z-scores (estimate - simulated) / sigma.
    """
    state = read_parquet(d / "state.parquet")
    config = dmetoo.smoother_config(state, config)
    nav = dmetoo.nav_track(state)
    rd = extract_readings(state)
    rd = rd.subset((rd.t_s >= nav.t_s[0] - EpochConfig.window_s) & (rd.t_s <= nav.t_s[-1]))
    ev = state[(state["event"].to_numpy() > 0) & state["nav"].to_numpy(bool)]
    lms = landmark_fixes(nav, ev["t_s"].to_numpy(float), ev["event"].to_numpy(int), config)
    fx = epoch_fixes(nav, rd)
    sm = smooth(nav, rd, lms, fx.t_s, fx.dn_m, fx.de_m, exclude=fx.reading_rejected, config=config)
    tr = read_parquet(d / "truth.parquet")
    tr = tr[tr["run"].to_numpy() == 1]
    tt = tr["t_s"].to_numpy(float)
    lat_t = np.interp(sm.t_s, tt, tr["lat_deg"].to_numpy(float))
    lon_t = np.interp(sm.t_s, tt, tr["lon_deg"].to_numpy(float))
    err_n, err_e = geodesy.ne_offset_m(lat_t, lon_t, sm.lat_deg, sm.lon_deg)
    true_bias = true_errors(d)["dme_station_bias_m"]
    names = [catalog.stations()[i].name for i in sm.station]
    bias_z = np.array([(b - true_bias[nm]) / s for nm, b, s in zip(names, sm.bias_m, sm.bias_sigma_m)])
    return {"t_s": sm.t_s, "err_n_m": np.asarray(err_n), "err_e_m": np.asarray(err_e), "sigma_n_m": sm.sigma_n_m,
            "sigma_e_m": sm.sigma_e_m, "bias_z": bias_z, "smooth": sm}


def dme_statistics(flights: list[dict]) -> dict:
    """Pooled calibration figures of the reference over flights (:func:`reduce_flight` outputs)."""
    out = {}
    for ax in ("n", "e"):
        z = np.concatenate([f[f"err_{ax}_m"] / f[f"sigma_{ax}_m"] for f in flights])
        off = np.array([np.mean(f[f"err_{ax}_m"]) / np.median(f[f"sigma_{ax}_m"]) for f in flights])
        out[ax] = {"within_1sigma": float(np.mean(np.abs(z) < 1.0)), "within_2sigma": float(np.mean(np.abs(z) < 2.0)),
                   "z_rms": float(np.sqrt(np.mean(z * z))), "offset_z": off,
                   "offset_z_rms": float(np.sqrt(np.mean(off * off)))}
    bz = np.concatenate([f["bias_z"] for f in flights])
    out["bias_z"] = bz
    out["bias_z_rms"] = float(np.sqrt(np.mean(bz * bz)))
    h2 = np.concatenate([f["err_n_m"] ** 2 + f["err_e_m"] ** 2 for f in flights])
    out["horizontal_rms_m"] = float(np.sqrt(np.mean(h2)))
    return out


def true_level_drift(d: Path) -> tuple[float, float]:
    """The simulator's true level drift rates (north, east), rad/s, of a flight folder.

    The residual gyro biases (``gyro_bias_residual_deg_per_hr``: true bias minus the
    header calibration CPU1 compensates) of the four gyros are resolved to body axes by
    least squares over the true gyro axes (CPU1's tetrad-mode solution), turned to
    north-east-down with the true attitude of truth.parquet at every row of the
    navigation time (t >= 0), and averaged.  With the sign convention of the classical
    model (docs/format.md section 10), the drift ω of an axis is that mean component.
    """
    te = true_errors(d)["sensor_errors"]
    axes = np.asarray(te["gyro_axes"], float)
    res = np.asarray(te["gyro_bias_residual_deg_per_hr"], float) * DEG_PER_HR_RAD_PER_S
    b_body = np.linalg.lstsq(axes, res, rcond=None)[0]
    tr = read_parquet(d / "truth.parquet", columns=["t_s", "roll_deg", "pitch_deg", "heading_deg", "run"])
    tr = tr[(tr["run"].to_numpy() == 1) & (tr["t_s"].to_numpy() >= 0.0)]
    c = body_to_ned(*(np.radians(tr[k].to_numpy(float)) for k in ("roll_deg", "pitch_deg", "heading_deg")))
    b_ned = (c @ b_body).mean(axis=0)
    return float(b_ned[0]), float(b_ned[1])


def gtonyk_check(d: Path, flight: dict, every_s: float = 60.0) -> dict:
    """GTONYK's classical and extended fits of the smoothed residuals against the true drifts.

    Returns per fit the normalised errors (fitted - true) / printed sigma of the north
    and east drift and of the error growth.
    """
    sm = flight["smooth"]
    keep = sm.t_s >= 0.0
    t, dn, de = sm.t_s[keep], sm.dn_m[keep], sm.de_m[keep]
    idx = td.sample_times(t, every_s)
    wn, we = true_level_drift(d)
    g_true, _ = td.error_growth_knots(wn, we)
    cl = td.fit_tilt_drift(t[idx], dn[idx], de[idx])
    lat = float(np.radians(np.mean(sm.lat_deg)))
    ex = td.fit_extended(t[idx], dn[idx], de[idx], lat)
    g_ex, gs_ex = ex.error_growth()
    # --weighted (DMETOO's sigmas) and the fit of the true navigator error (--reference truth)
    sn, se = sm.sigma_n_m[keep][idx], sm.sigma_e_m[keep][idx]
    cw = td.fit_tilt_drift(t[idx], dn[idx], de[idx], sigma_n=sn, sigma_e=se)
    # navigator minus truth = (navigator minus reference) - (truth minus reference)
    en = dn[idx] - np.interp(t[idx], sm.t_s, flight["err_n_m"])
    ee = de[idx] - np.interp(t[idx], sm.t_s, flight["err_e_m"])
    ct = td.fit_tilt_drift(t[idx], en, ee)
    return {
        "vs_truth_fit": np.array([(cl.error_growth_knots - ct.error_growth_knots) / cl.error_growth_sigma_knots,
                                  (cw.error_growth_knots - ct.error_growth_knots) / cw.error_growth_sigma_knots]),
        "weighted_minus_truth_fit_kn": cw.error_growth_knots - ct.error_growth_knots,
        "classical": np.array([(cl.north.drift_rad_s - wn) / np.sqrt(cl.north.cov_reported[0, 0]),
                               (cl.east.drift_rad_s - we) / np.sqrt(cl.east.cov_reported[0, 0]),
                               (cl.error_growth_knots - g_true) / cl.error_growth_sigma_knots]),
        "classical_white": np.array([(cl.north.drift_rad_s - wn) / np.sqrt(cl.north.cov[0, 0]),
                                     (cl.east.drift_rad_s - we) / np.sqrt(cl.east.cov[0, 0]), np.nan]),
        "extended": np.array([(ex.value("drift_n_rad_s") - wn) / ex.sigma("drift_n_rad_s"),
                              (ex.value("drift_e_rad_s") - we) / ex.sigma("drift_e_rad_s"),
                              (g_ex - g_true) / gs_ex]),
        "true_deg_per_hr": (wn / DEG_PER_HR_RAD_PER_S, we / DEG_PER_HR_RAD_PER_S),
        "fit_deg_per_hr": (cl.north.drift_deg_per_hr, cl.east.drift_deg_per_hr),
        "growth_kn": (g_true, cl.error_growth_knots, cl.error_growth_sigma_knots),
    }


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def _print_dme(name: str, st: dict) -> None:
    print(f"model {name}: horizontal RMS {st['horizontal_rms_m']:.1f} m; station-bias z rms {st['bias_z_rms']:.2f} "
          f"over {st['bias_z'].size} stations (|z| max {np.max(np.abs(st['bias_z'])):.1f})")
    for ax, label in (("n", "north"), ("e", "east")):
        a = st[ax]
        print(f"  {label}: within 1 sigma {a['within_1sigma']:.3f}, within 2 sigma {a['within_2sigma']:.3f}, "
              f"z rms {a['z_rms']:.2f}; flight-mean offset / median sigma: rms {a['offset_z_rms']:.2f}, "
              f"max |.| {np.max(np.abs(a['offset_z'])):.2f}")


def _print_gtonyk(checks: list[dict]) -> None:
    v = np.array([c["vs_truth_fit"] for c in checks])
    dw = np.array([c["weighted_minus_truth_fit_kn"] for c in checks])
    print(f"  GTONYK error growth against the fit of the true navigator error (--reference truth): within the "
          f"printed 1 sigma on {np.mean(np.abs(v[:, 0]) < 1):.2f} of flights (unweighted), "
          f"{np.mean(np.abs(v[:, 1]) < 1):.2f} (--weighted); --weighted minus truth fit rms {np.sqrt(np.mean(dw**2)):.2f} kn")
    for fit in ("classical", "classical_white", "extended"):
        z = np.array([c[fit] for c in checks])
        inside = np.abs(z) < 1.0
        print(f"  GTONYK {fit:<15}: share of flights within the printed 1 sigma: north drift {inside[:, 0].mean():.2f}, "
              f"east drift {inside[:, 1].mean():.2f}" + ("" if fit.endswith("white") else
                                                        f", error growth {inside[:, 2].mean():.2f}")
              + f"; z rms {np.sqrt(np.mean(z[:, 0] ** 2)):.2f} / {np.sqrt(np.mean(z[:, 1] ** 2)):.2f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", default="1-8", help="seeds, e.g. 1-8 or 1,3,5 (default 1-8)")
    p.add_argument("--plans", default=",".join(PLANS), help="comma-separated plans (default the three flights)")
    p.add_argument("--flights", default="out/calibrate_dmetoo", help="folder of the simulated flights (reused)")
    p.add_argument("--model", default="physical", help=f"comma-separated, of {', '.join(MODEL_CONFIGS)}")
    p.add_argument("--gtonyk", action="store_true", help="also GTONYK's fits against the true drifts")
    p.add_argument("--per-flight", action="store_true", help="one line per flight as well")
    p.add_argument("--only-simulate", action="store_true", help="make the flights, reduce nothing")
    args = p.parse_args(argv)
    dirs = []
    for seed in _seeds(args.seeds):
        for plan in args.plans.split(","):
            dirs.append(make_flight(Path(args.flights), plan, seed))
    print(f"{len(dirs)} flights: plans {args.plans}, seeds {args.seeds}, tape faults typical")
    if args.only_simulate:
        return 0
    for name in args.model.split(","):
        flights, checks = [], []
        for d in dirs:
            f = reduce_flight(d, replace(MODEL_CONFIGS[name]))
            flights.append(f)
            if args.per_flight:
                st = dme_statistics([f])
                print(f"  {d.name:<18} within 1 sigma {st['n']['within_1sigma']:.2f} / {st['e']['within_1sigma']:.2f}, "
                      f"offset z {st['n']['offset_z'][0]:+.2f} / {st['e']['offset_z'][0]:+.2f}, "
                      f"bias z {np.array2string(st['bias_z'], precision=1)}, RMS {st['horizontal_rms_m']:.1f} m",
                      flush=True)
            if args.gtonyk:
                checks.append(gtonyk_check(d, f))
        _print_dme(name, dme_statistics(flights))
        if args.gtonyk:
            _print_gtonyk(checks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
