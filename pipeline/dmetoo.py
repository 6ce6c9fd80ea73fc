"""``tetrad dmetoo DIR``: the DME reference trajectory and the navigator's position errors.

Reads ``DIR/state.parquet`` (fltst), extracts the DME readings once each
(:mod:`reference.readings`), computes epoch fixes (:mod:`reference.multilat`) and, by
default, the smoothed reference (:mod:`reference.smoother`), and writes

- ``dme.parquet``: the reference trajectory (docs/format.md section 9);
- ``residuals.parquet``: navigator minus reference, north and east, with sigmas;
- ``dmetoo.txt``: readings per station, rejections, station biases, HDOP statistics;
- ``plots/dmetoo.png``: north and east position errors against time with the +-sigma
  band and the landmark fixes (the report's Figure 27).

Exit 0; exit 1 when there are no usable DME readings (the residuals then come from the
observer-mark landmark fixes alone, as one line on stderr says); exit 2 for bad input.
See docs/dmetoo.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.flightdir import flight_file, open_folder
from pipeline.options import DMETOO_METHODS, DMETOO_WINDOW_S
from pipeline.plotting import TIME_LABEL, figure_style, fixed_layout, flight_title, lean_ticks, minutes, truth_of_run
from pipeline.results import StageResult
from pipeline.suspects import row_suspects
from reference import catalog
from reference.multilat import STATUS_TEXT, EpochConfig, NavTrack, epoch_fixes
from reference.readings import extract_readings
from reference.smoother import SmootherConfig, landmark_fixes, smooth
from tetradcore.earth import ned_displacement_m
from tetradcore.errors import EXIT_DEGRADED, TetradError
from tetradcore.io import atomic_write_text, provenance, read_parquet, savefig_atomic, write_parquet
from tetradcore.units import DEG_PER_HR_RAD_PER_S, NMI_M

STAGE = "dmetoo"
REQUIRED = ("t_s", "lat_deg", "lon_deg", "baro_alt_m", "nav", "event")

DME_UNITS = {"t_s": "s", "lat_deg": "deg", "lon_deg": "deg", "alt_m": "m", "sigma_n_m": "m", "sigma_e_m": "m",
             "hdop": "1", "n_ranges": "1"}
RES_UNITS = {"t_s": "s", "dn_m": "m", "de_m": "m", "sigma_n_m": "m", "sigma_e_m": "m"}
#: The true navigator error columns residuals.parquet carries when truth.parquet is present.
TRUE_ERROR_UNITS = {"dn_truth_m": "m", "de_truth_m": "m"}


#: The references ``run`` can compute (``--method``).
METHODS = DMETOO_METHODS


@dataclass
class DmetooResult(StageResult):
    """What ``tetrad dmetoo`` computed, wrote and printed.

    Attributes
    ----------
    source : the reference of the residuals: ``smoothed``, ``epoch`` or ``landmarks``
        (no usable DME readings).
    quality : the counts recorded in the outputs' provenance (readings, fixes, gating,
        station biases, ...) and ``plot``: what the plot shows (labels, limits, legends, notes).
    report : the text of dmetoo.txt.
    residual_rows : rows of residuals.parquet.
    stdout, stderr : the text the command prints on each stream.
    paths : files written, by name (``dme``, ``residuals``, ``report``, ``plot``).
    exit_code : 0, or 1 (``EXIT_DEGRADED``) when there were no usable DME readings.
    """

    source: str
    quality: dict
    report: str
    residual_rows: int


def nav_track(state) -> NavTrack:
    nv = state[state["nav"].to_numpy(bool)]
    nv = nv[~row_suspects(nv)]
    get = lambda c: nv[c].to_numpy(float) if c in nv else None  # noqa: E731
    return NavTrack(nv["t_s"].to_numpy(float), nv["lat_deg"].to_numpy(float), nv["lon_deg"].to_numpy(float),
                    nv["baro_alt_m"].to_numpy(float), get("vn_mps"), get("ve_mps"), get("vu_mps"),
                    get("roll_deg"), get("pitch_deg"), get("heading_deg"))


def alignment_age_s(state) -> float:
    """Age of the gyros' start-up transient at navigation start, s: STATE's first navigation
    time minus its first row's (power-on at the start of alignment, which STATE's rows begin
    with); the smoother's ``SmootherConfig.alignment_s``."""
    t = state["t_s"].to_numpy(float)
    nav = state["nav"].to_numpy(bool)
    return float(max(t[nav].min() - t.min(), 0.0)) if nav.any() else 0.0


def smoother_config(state, config: SmootherConfig | None = None) -> SmootherConfig:
    """The smoother's configuration for a flight's STATE (``config``'s, or the default, with
    the alignment's duration from STATE)."""
    return replace(config or SmootherConfig(), alignment_s=alignment_age_s(state))


def output_paths(folder: Path, method: str = "smooth") -> dict[str, Path]:
    """The files ``run`` writes, named by what produced them: the smoothed reference (the
    default, what GTONYK and LLPLOT read) as ``dme.parquet``, ``residuals.parquet``,
    ``dmetoo.txt``, ``plots/dmetoo.png``; the epoch fixes (``--method epoch``) beside them
    with ``-epoch`` in every name, so that neither replaces the other."""
    tag = "" if method == "smooth" else f"-{method}"
    return {"dme": folder / f"dme{tag}.parquet", "residuals": folder / f"residuals{tag}.parquet",
            "report": folder / f"dmetoo{tag}.txt", "plot": folder / "plots" / f"dmetoo{tag}.png"}


def run(folder, *, method: str = "smooth", window_s: float = DMETOO_WINDOW_S,
        argv: list[str] | None = None, plot: bool = True) -> DmetooResult:
    """The whole stage: reference, residuals, report and plot of one flight folder.

    Parameters
    ----------
    folder : the flight folder holding state.parquet.
    method : ``smooth`` (the smoothed reference) or ``epoch`` (independent epoch fixes).
    window_s : epoch fixes use the ranges of the last ``window_s`` seconds (``--window``).
    argv : the command line, recorded in the outputs' provenance.
    plot : draw plots/dmetoo.png (False: not drawn and not in ``paths``, e.g. for a campaign).

    Returns
    -------
    DmetooResult

    Raises
    ------
    TetradError : no such folder or state.parquet, unusable STATE, bad method or window.
    """
    d = open_folder(folder)
    if method not in METHODS:
        raise TetradError(f"--method {method!r}: choose one of {', '.join(METHODS)}")
    if not (np.isfinite(window_s) and window_s > 0):
        raise TetradError(f"--window {window_s:g}: must be a positive number of seconds")
    state_path = flight_file(d, "state.parquet")
    state = read_parquet(state_path, required=REQUIRED)
    if not state["nav"].to_numpy(bool).any():
        raise TetradError(f"{state_path}: no navigation blocks (column 'nav' is false everywhere)")
    n_nav_rows = int(state["nav"].to_numpy(bool).sum())
    nav = nav_track(state)
    if nav.t_s.size < 2 or np.any(np.diff(nav.t_s) <= 0):
        raise TetradError(f"{state_path}: column 't_s' of the navigation blocks is not increasing")
    readings = extract_readings(state)
    in_nav = (readings.t_s >= nav.t_s[0] - window_s) & (readings.t_s <= nav.t_s[-1])
    readings = readings.subset(in_nav)
    ev = state[(state["event"].to_numpy() > 0) & state["nav"].to_numpy(bool)]
    scfg = smoother_config(state)
    lms = landmark_fixes(nav, ev["t_s"].to_numpy(float), ev["event"].to_numpy(int), scfg)
    ecfg = EpochConfig(window_s=window_s)
    fixes = epoch_fixes(nav, readings, config=ecfg)
    params = {"method": method, "window_s": window_s, "smoother_model": scfg.model,
              "gate_sigmas": scfg.gate_sigmas, "range_noise_sigma_m": scfg.errors.noise_sigma_m,
              "range_bias_sigma_m": scfg.errors.bias_sigma_m}
    degraded = len(readings) == 0
    sm = None
    if degraded:
        t = np.array([f.t_s for f in lms])
        lm = [catalog.landmark(f.number) for f in lms]
        sig = np.array([f.sigma_m for f in lms])
        dme = {"t_s": t, "lat_deg": np.array([x.lat_deg for x in lm]), "lon_deg": np.array([x.lon_deg for x in lm]),
               "alt_m": np.array([x.alt_m for x in lm]), "sigma_n_m": sig, "sigma_e_m": sig,
               "hdop": np.full(t.size, np.nan), "n_ranges": np.zeros(t.size, np.int64)}
        res = {"t_s": t, "dn_m": np.array([f.dn_m for f in lms]), "de_m": np.array([f.de_m for f in lms]),
               "sigma_n_m": sig, "sigma_e_m": sig}
        source = "landmarks"
    elif method == "smooth":
        sm = smooth(nav, readings, lms, fixes.t_s, fixes.dn_m, fixes.de_m, exclude=fixes.reading_rejected, config=scfg)
        dme = {"t_s": sm.t_s, "lat_deg": sm.lat_deg, "lon_deg": sm.lon_deg, "alt_m": sm.alt_m,
               "sigma_n_m": sm.sigma_n_m, "sigma_e_m": sm.sigma_e_m, "hdop": fixes.hdop, "n_ranges": sm.n_ranges}
        res = {"t_s": sm.t_s, "dn_m": sm.dn_m, "de_m": sm.de_m, "sigma_n_m": sm.sigma_n_m, "sigma_e_m": sm.sigma_e_m}
        source = "smoothed"
    else:
        ok = fixes.ok
        dme = {"t_s": fixes.t_s[ok], "lat_deg": fixes.lat_deg[ok], "lon_deg": fixes.lon_deg[ok],
               "alt_m": fixes.alt_m[ok], "sigma_n_m": fixes.sigma_n_m[ok], "sigma_e_m": fixes.sigma_e_m[ok],
               "hdop": fixes.hdop[ok], "n_ranges": fixes.n_ranges[ok].astype(np.int64)}
        res = {"t_s": fixes.t_s[ok], "dn_m": fixes.dn_m[ok], "de_m": fixes.de_m[ok],
               "sigma_n_m": fixes.sigma_n_m[ok], "sigma_e_m": fixes.sigma_e_m[ok]}
        source = "epoch"
    quality = {"source": source, **readings.counts, **fixes.counts, "landmark_fixes": len(lms),
               "navigator_rows_dropped": n_nav_rows - int(nav.t_s.size)}
    if sm is not None:
        quality.update({k: v for k, v in sm.counts.items()})
        quality["station_bias_m"] = {catalog.stations()[i].name: [float(b), float(s)]
                                     for i, b, s in zip(sm.station, sm.bias_m, sm.bias_sigma_m)}
        drift = navigator_drift(sm, scfg)
        if drift is not None:
            quality["navigator_drift"] = drift
    inputs = {"state": state_path}
    res_units = RES_UNITS
    if (d / "truth.parquet").exists():
        true_err = true_position_error(nav, d / "truth.parquet", np.asarray(res["t_s"], float))
        res = {**res, **true_err}
        res_units = {**RES_UNITS, **TRUE_ERROR_UNITS}
        inputs["truth"] = d / "truth.parquet"
        quality["true_error_rows"] = int(np.isfinite(true_err["dn_truth_m"]).sum())
    prov = provenance(STAGE, argv, inputs, params, dict(quality))
    paths = output_paths(d, method)
    write_parquet(paths["dme"], dme, DME_UNITS, prov)
    write_parquet(paths["residuals"], res, res_units, prov)
    text = _report(d, readings, fixes, sm, lms, res, source, quality["navigator_rows_dropped"])
    atomic_write_text(paths["report"], text)
    if plot:
        quality["plot"] = _plot(paths["plot"], res, lms, source, flight_title(d, PLOT_TITLE))
    else:
        del paths["plot"]
    result = DmetooResult(source=source, quality=quality, report=text, residual_rows=len(res["t_s"]),
                          paths=paths)
    if degraded:
        if lms:
            what = f"; residuals from {len(lms)} landmark fixes only"
        else:
            what = (" and no landmark fixes: residuals.parquet is empty (a laboratory run? "
                    "use 'tetrad gtonyk DIR --reference static')")
        result.stderr = f"tetrad dmetoo: {state_path}: no usable DME readings{what}\n"
        result.exit_code = EXIT_DEGRADED
    return result


def navigator_drift(sm, config: SmootherConfig) -> dict | None:
    """The smoother's mean level drift of the navigator as the JSON object DMETOO records.

    ``quality.navigator_drift`` in dme.parquet's and residuals.parquet's provenance
    (docs/files.md): the gyro errors the navigator integrated, turned to north and east with
    the recorded attitude and averaged over the navigation time (J(T)/T,
    :mod:`reference.smoother`), in the classical model's sign (a north drift grows an east
    error), with the sigmas and correlation from the smoother's covariance.  None without
    it (kinematic model, or a single navigation row).
    """
    if sm.level_drift_rad_s is None:
        return None
    w = np.asarray(sm.level_drift_rad_s, float) / DEG_PER_HR_RAD_PER_S
    c = np.asarray(sm.level_drift_cov, float) / DEG_PER_HR_RAD_PER_S**2
    sig = np.sqrt(np.diag(c))
    t0, t1 = sm.level_drift_span_s
    return {"north_deg_per_hr": float(w[0]), "east_deg_per_hr": float(w[1]),
            "north_sigma_deg_per_hr": float(sig[0]), "east_sigma_deg_per_hr": float(sig[1]),
            "correlation": float(c[0, 1] / (sig[0] * sig[1])) if sig.all() else 0.0,
            "t_start_s": float(t0), "t_end_s": float(t1), "gyro_model": config.gyro_model,
            "alignment_s": float(config.alignment_s),
            "definition": "mean over the navigation time of the body-axis gyro errors turned to north and east "
                          "with the recorded attitude (smoother state J(T)/T); classical sign: a north drift "
                          "grows an east error"}


def _report(d, readings, fixes, sm, lms, res, source, n_dropped=0) -> str:
    st = catalog.stations()
    c = readings.counts
    lines = [f"DMETOO  {d}", f"reference: {source}", "",
             f"DME fields recorded {c.get('slots', 0)}, unique readings {c.get('unique', 0)}, kept {c.get('kept', 0)}",
             f"rejected: unknown frequency {c.get('unknown_freq', 0)}, impossible range {c.get('impossible_range', 0)}, "
             f"unresolvable time tag {c.get('bad_tag', 0)}; copies disagreeing {c.get('copies_disagree', 0)}",
             f"false locks rejected by the epoch residual tests: {int(fixes.reading_rejected.sum())}",
             f"navigation blocks dropped as position/baro spikes (no residual there): {n_dropped}"]
    if sm is not None:
        lines.append(f"ranges gated by the smoother: {sm.counts['ranges_gated']}, used: {sm.counts['ranges_used']}")
        if sm.level_drift_rad_s is not None:
            w = sm.level_drift_rad_s / DEG_PER_HR_RAD_PER_S
            sg = np.sqrt(np.diag(sm.level_drift_cov)) / DEG_PER_HR_RAD_PER_S
            lines.append(f"navigator's mean level drift over the navigation time (smoother): north {w[0]:+.4f} "
                         f"± {sg[0]:.4f}, east {w[1]:+.4f} ± {sg[1]:.4f} deg/hr (GTONYK prints its error growth)")
    lines += ["", f"{'station':<14} {'MHz':>6} {'readings':>8} {'rejected':>8} {'bias nmi':>9} {'sigma':>7}"]
    bias = {} if sm is None else {int(i): (b, s) for i, b, s in zip(sm.station, sm.bias_m, sm.bias_sigma_m)}
    for i in np.unique(readings.station):
        sel = readings.station == i
        b, s = bias.get(int(i), (np.nan, np.nan))
        lines.append(f"{st[i].name:<14} {st[i].freq_mhz:6.1f} {int(sel.sum()):8d} {int((sel & fixes.reading_rejected).sum()):8d} "
                     f"{b / NMI_M:9.3f} {s / NMI_M:7.3f}")
    ok = fixes.ok
    lines += ["", f"epoch fixes: {int(ok.sum())} of {fixes.t_s.size} epochs"]
    for code, txt in STATUS_TEXT.items():
        if code:
            lines.append(f"  not fixed, {txt}: {int((fixes.status == code).sum())}")
    if ok.any():
        h = fixes.hdop[ok]
        lines.append(f"HDOP: median {np.median(h):.2f}, 95% {np.percentile(h, 95):.2f}, max {h.max():.2f}; "
                     f"ranges per fix: mean {fixes.n_ranges[ok].mean():.1f}")
    lines.append(f"landmark fixes: {len(lms)}" + ("".join(f"\n  t={f.t_s:8.1f} s  landmark {f.number:2d}  "
                                                          f"dn {f.dn_m / NMI_M:7.3f} de {f.de_m / NMI_M:7.3f} n.mi."
                                                          for f in lms)))
    if len(res["t_s"]):
        lines.append(f"residuals: {len(res['t_s'])} rows; rms north {np.sqrt(np.mean(res['dn_m'] ** 2)) / NMI_M:.3f}, "
                     f"east {np.sqrt(np.mean(res['de_m'] ** 2)) / NMI_M:.3f} n.mi.; median sigma north "
                     f"{np.median(res['sigma_n_m']):.0f} m, east {np.median(res['sigma_e_m']):.0f} m")
    return "\n".join(lines) + "\n"


def true_position_error(nav: NavTrack, truth_path, t_s: np.ndarray) -> dict[str, np.ndarray]:
    """The navigator's true horizontal position error at ``t_s``: navigator minus truth.

    Both the navigator track (linear between its samples, :meth:`NavTrack.at`) and the
    true trajectory (``truth.parquet``, linear between its 40-Hz samples, longitude
    unwrapped; of the folder's run, :func:`pipeline.plotting.truth_of_run`) are taken at ``t_s``; the error is the north and east components of the
    vector from the true position to the navigator's, both at the true altitude (the
    horizontal error alone), in the true position's local level frame
    (:func:`tetradcore.earth.ned_displacement_m`). NaN outside either track's time span.

    Returns
    -------
    dict
        ``dn_truth_m``, ``de_truth_m`` (m), aligned with ``t_s``.
    """
    tr = read_parquet(truth_path, required=("t_s", "lat_deg", "lon_deg", "alt_m"),
                      columns=("t_s", "lat_deg", "lon_deg", "alt_m", "run"))
    tr = truth_of_run(tr, Path(truth_path).parent)            # a tape of several runs: this folder's
    tt = tr["t_s"].to_numpy(float)
    t_s = np.asarray(t_s, float)
    out = {"dn_truth_m": np.full(t_s.shape, np.nan), "de_truth_m": np.full(t_s.shape, np.nan)}
    if tt.size < 2 or nav.t_s.size < 2 or t_s.size == 0:
        return out
    inside = ((t_s >= max(tt[0], nav.t_s[0])) & (t_s <= min(tt[-1], nav.t_s[-1])))
    t = t_s[inside]
    lat_t = np.deg2rad(np.interp(t, tt, tr["lat_deg"].to_numpy(float)))
    lon_t = np.interp(t, tt, np.unwrap(np.deg2rad(tr["lon_deg"].to_numpy(float))))
    alt_t = np.interp(t, tt, tr["alt_m"].to_numpy(float))
    lat_n, lon_n, _ = nav.at(t)
    ned = ned_displacement_m(lat_t, lon_t, alt_t, np.deg2rad(lat_n), np.deg2rad(lon_n), alt_t)
    out["dn_truth_m"][inside] = ned[:, 0]
    out["de_truth_m"][inside] = ned[:, 1]
    return out


NO_DATA_TEXT = "no DME readings and no landmark fixes: no reference"
PLOT_TITLE = "DMETOO navigator position error against the DME reference"
TRUE_LABEL = "navigator − truth"


def _within(e: np.ndarray, s: np.ndarray) -> float | None:
    """Fraction of the finite ``e`` with ``|e| <= s`` (about 0.68 for a calibrated 1 sigma)."""
    ok = np.isfinite(e) & np.isfinite(s)
    return float(np.mean(np.abs(e[ok]) <= s[ok])) if ok.any() else None


def _plot(path, res, lms, source, title: str = PLOT_TITLE):
    """Figure 27: north and east residuals with their band and the landmark fixes; with
    the true error in ``res`` (``dn_truth_m``, ``de_truth_m``), the navigator's true error
    over them and two more panels, reference minus truth with the reference's 1-sigma
    band about zero. Returns what it shows (labels, limits, legends, notes)."""
    import matplotlib.pyplot as plt

    with figure_style():
        fig, info = _figure(res, lms, source, title)
    lean_ticks(fig)
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)
    return info


def _figure(res, lms, source, title: str):
    """The figure of :func:`_plot` and what it shows (under :func:`pipeline.plotting.figure_style`)."""
    import matplotlib.pyplot as plt

    has_truth = "dn_truth_m" in res and np.isfinite(np.asarray(res["dn_truth_m"], float)).any()
    n = 4 if has_truth else 2
    fig, axes = plt.subplots(n, 1, figsize=(10, 3.2 * n + 0.6), sharex=True, squeeze=False)
    axes = list(axes[:, 0])
    t_min = minutes(res["t_s"])
    info: dict = {"ref_minus_truth": {}, "within_1sigma": {}}
    for k, (key, sk, name) in enumerate((("dn_m", "sigma_n_m", "north"), ("de_m", "sigma_e_m", "east"))):
        ax = axes[k]
        y = np.asarray(res[key], float) / NMI_M
        s = np.asarray(res[sk], float) / NMI_M
        if source == "landmarks":
            ax.errorbar(t_min, y, yerr=s, fmt="o", color="C0", label="landmark fixes")
        else:
            ax.fill_between(t_min, y - s, y + s, color="C0", alpha=0.3, lw=0, label="±1σ reference")
            ax.plot(t_min, y, color="C0", lw=1.0, label=f"navigator − DME ({source})")
            if lms:
                lt = minutes([f.t_s for f in lms])
                ly = np.array([getattr(f, key) for f in lms]) / NMI_M
                ls = np.array([f.sigma_m for f in lms]) / NMI_M
                ax.errorbar(lt, ly, yerr=ls, fmt="s", color="C3", ms=4, label="landmark fixes")
        if has_truth:
            true = np.asarray(res[key.replace("_m", "_truth_m")], float)
            ax.plot(t_min, true / NMI_M, color="k", lw=0.8, ls="--", label=TRUE_LABEL)
            # reference minus truth = (navigator - truth) - (navigator - reference)
            d_ref = (true - np.asarray(res[key], float)) / NMI_M
            info["ref_minus_truth"][name] = d_ref
            frac = _within(d_ref, s)
            info["within_1sigma"][name] = frac
            rax = axes[2 + k]
            rax.fill_between(t_min, -s, s, color="C1", alpha=0.3, lw=0, label="±1σ reference")
            rax.plot(t_min, d_ref, color="C1", lw=0.9, label="DME reference − truth")
            rax.axhline(0.0, color="0.4", lw=0.6)
            rms = np.sqrt(np.nanmean(d_ref ** 2)) if np.isfinite(d_ref).any() else np.nan
            rax.set_title(f"{name}: rms {rms:.3f} n.mi., inside ±1σ {100 * (frac or 0):.0f} % of the time",
                          loc="right", fontsize=8, pad=2)
            rax.set_ylabel(f"{name} reference error, n.mi.")
            sec = rax.secondary_yaxis("right", functions=(lambda v: v * NMI_M, lambda v: v / NMI_M))
            sec.set_ylabel("m", fontsize=8)
        ax.set_ylabel(f"{name} position error, n.mi.")
        if not len(t_min):
            ax.text(0.5, 0.5, NO_DATA_TEXT, ha="center", va="center", transform=ax.transAxes, color="C3")
    for ax in axes:
        ax.grid(True, alpha=0.4)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(title, fontsize=10, x=0.01, ha="left")
    fixed_layout(fig, left_in=0.9, right_in=0.75 if has_truth else 0.25, top_in=0.55, bottom_in=0.55,
                 hspace_in=0.3)
    info.update({"ylabels": [a.get_ylabel() for a in axes], "xlabel": axes[-1].get_xlabel(),
                 "ylims": [a.get_ylim() for a in axes], "xlim": axes[-1].get_xlim(),
                 "legends": [[t.get_text() for t in a.get_legend().get_texts()] if a.get_legend() else []
                             for a in axes],
                 "notes": [[t.get_text() for t in a.texts] for a in axes], "title": title})
    return fig, info
