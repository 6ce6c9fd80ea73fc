"""FAULTSTUDY: the off-line parity-residual failure-detection study (report Tables 15, 16
and Figure 8), rerun on recorded raw sums.

``tetrad faultstudy DIR... -o OUT [--threshold COUNTS] [--cases N] [--sensor gyro|accel] [--frames K] [--seed S]``

For each flight folder (an environment: ``stationary``, ``sine-0.1hz``, ``sine-2hz``,
``flight``) the 40-Hz raw sums of fast.parquet are rerun through the navigator's own
compensation and parity (:func:`tetradcore.assembly.parity.frame_parity_counts`) with a
step-bias failure added to one sensor from an onset frame on, as whole counts from an
accumulator that carries its remainder; the parity residuals summed since onset are
compared with the threshold, and the frame of detection counted.  Outputs in OUT:

* ``faultstudy.csv``: per environment, sensor, axis (x, y, z, orthogonal = pooled, skew)
  and level (0 = no failure: false detections) the cases detected in frame 1..K,
  later, never;
* ``faultstudy.txt``: Tables 15 and 16, the false detections, the counts per frame of
  each level, the failure-time estimates, the threshold trade and the isolation results;
* ``faultstudy-onset.csv``, ``faultstudy-trade.csv``, ``faultstudy-isolation.csv``,
  ``faultstudy-noise.csv`` (the parity-noise budget of each environment);
  ``faultstudy.json`` (provenance, parameters, parity weights);
* ``plots/faultstudy-ENV.png`` (cumulative detection probability), ``plots/faultstudy-onset.png``,
  ``plots/faultstudy-trade.png``, ``plots/faultstudy-isolation.png``.

Modules: :mod:`~pipeline.faultstudy.cases` (levels, onsets, failure counts),
:mod:`~pipeline.faultstudy.segments` (the recorded segments),
:mod:`~pipeline.faultstudy.detection` (the kernel), :mod:`~pipeline.faultstudy.isolation`
(five and six sensors), :mod:`~pipeline.faultstudy.trade` (threshold trade),
:mod:`~pipeline.faultstudy.study` (the study), :mod:`~pipeline.faultstudy.report` (writing).
See docs/faultstudy.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pipeline.faultstudy.cases import LEVEL_UNITS
from pipeline.faultstudy.detection import HORIZON_FRAMES, ONSET_FRACTION
from pipeline.faultstudy.report import csv_text, plot_detection, plot_isolation, plot_onset, plot_trade, report_text
from pipeline.faultstudy.segments import Segment, load_segment
from pipeline.faultstudy.study import StudyOptions, StudyTables, case_trace, study
from tetradcore.errors import EXIT_DEGRADED, EXIT_OK, TetradError
from tetradcore.io import atomic_write_json, atomic_write_text, provenance, savefig_atomic

STAGE = "faultstudy"

#: Default seed of the case draws.
DEFAULT_SEED = 1

__all__ = ["FaultStudyResult", "StudyOptions", "StudyTables", "Segment", "load_segment", "load_segments", "run", "study", "case_trace", "DEFAULT_SEED"]


@dataclass
class FaultStudyResult:
    """What :func:`run` did.

    Attributes
    ----------
    tables : the study's tables (:class:`~pipeline.faultstudy.study.StudyTables`).
    paths : files written, by short name (``csv``, ``txt``, ``json``, ``onset``, ``trade``,
        ``isolation``, ``noise``, ``plot-ENV``, ``plot-onset``, ``plot-trade``, ``plot-isolation``).
    exit_code : EXIT_OK, or EXIT_DEGRADED when a folder's fast data had lost records
        (the study ran on the longest stretch without one).
    segments : the segments studied.
    """

    tables: StudyTables
    paths: dict[str, Path] = field(default_factory=dict)
    exit_code: int = EXIT_OK
    segments: list[Segment] = field(default_factory=list)


def _check_options(opts: StudyOptions) -> None:
    if not opts.threshold_counts > 0:
        raise TetradError(f"--threshold must be positive (got {opts.threshold_counts:g} counts)")
    if opts.cases < 1:
        raise TetradError(f"--cases must be at least 1 (got {opts.cases})")
    if opts.frames < 1:
        raise TetradError(f"--frames must be at least 1 (got {opts.frames})")
    if opts.horizon_frames < opts.frames:
        raise TetradError(f"--horizon ({opts.horizon_frames} frames) must be at least --frames ({opts.frames})")
    if opts.sensor not in LEVEL_UNITS:
        raise TetradError(f"--sensor must be gyro or accel (got {opts.sensor!r})")
    if not 0 <= opts.onset_fraction < 1:
        raise TetradError(f"onset fraction must be in [0, 1) (got {opts.onset_fraction:g})")


def load_segments(folders, opts: StudyOptions) -> list[Segment]:
    """The segments of the folders, checked long enough for the cases; environments
    met twice get the folder name appended."""
    segs = []
    seen: dict[str, int] = {}
    for folder in folders:
        seg = load_segment(folder, opts.sensor)
        need = opts.horizon_frames + opts.cases
        if seg.n_frames < need:
            raise TetradError(f"{seg.folder / 'fast.parquet'}: the segment studied has {seg.n_frames} frames of 40-Hz raw sums "
                              f"({seg.n_frames * 0.025:.1f} s), the cases need at least {need} ({opts.cases} onsets + a {opts.horizon_frames}-frame horizon)")
        if seg.environment in seen:
            seg.environment = f"{seg.environment}-{seg.folder.name}"
        seen[seg.environment] = 1
        segs.append(seg)
    return segs


def run(folders, out, *, threshold_counts: float = 5.0, cases: int = 80, sensor: str = "gyro", frames: int = 10,
        seed: int = DEFAULT_SEED, horizon_frames: int = HORIZON_FRAMES, onset_fraction: float = ONSET_FRACTION,
        levels=None, isolation: bool = True, trade: bool = True, plots: bool = True, argv=None) -> FaultStudyResult:
    """Run the failure study on flight folders and write OUT.

    Parameters
    ----------
    folders : flight folders (fltst output: fast.parquet with the raw sums, header.json).
    out : output folder.
    threshold_counts : detection threshold on the parity sum since onset, counts.
    cases : onset frames per level (and axis).
    sensor : ``gyro`` (levels in deg/hr) or ``accel`` (µg).
    frames : K, the frames counted one by one (frame1 .. frameK columns).
    seed : seed of the case draws (:func:`pipeline.faultstudy.cases.environment_rng`).
    horizon_frames : frames after onset within which a detection counts (else never).
    onset_fraction : preset level of the onset estimate, fraction of the threshold.
    levels : failure levels (default: the study's 49 levels of the sensor kind).
    isolation, trade : run the five/six-sensor isolation and the threshold trade.
    plots : write the figures.
    argv : the command line, for the provenance.

    Raises
    ------
    TetradError : bad options or folders (one line naming the file and the problem).
    """
    opts = StudyOptions(threshold_counts=float(threshold_counts), cases=int(cases), sensor=sensor, frames=int(frames), seed=int(seed),
                        horizon_frames=int(horizon_frames), onset_fraction=float(onset_fraction),
                        levels=None if levels is None else tuple(float(v) for v in levels), isolation=isolation, trade=trade)
    _check_options(opts)
    if not folders:
        raise TetradError("no flight folder given")
    segs = load_segments(folders, opts)
    tables = study(segs, opts)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    unit = LEVEL_UNITS[opts.sensor][0]
    paths = {"csv": out / "faultstudy.csv", "txt": out / "faultstudy.txt", "json": out / "faultstudy.json"}
    atomic_write_text(paths["csv"], csv_text(tables.detection))
    folder_of = {s.environment: str(s.folder) for s in segs}
    atomic_write_text(paths["txt"], report_text(tables, opts, folder_of))
    for name, df in (("onset", tables.onset), ("trade", tables.trade), ("isolation", tables.isolation), ("noise", tables.noise)):
        if not df.empty:
            paths[name] = out / f"faultstudy-{name}.csv"
            atomic_write_text(paths[name], csv_text(df))
    if plots:
        import matplotlib.pyplot as plt  # only when plotting (0.5-1 s)

        for seg in segs:
            fig = plot_detection(tables.detection, seg.environment, unit)
            paths[f"plot-{seg.environment}"] = out / "plots" / f"faultstudy-{seg.environment}.png"
            savefig_atomic(fig, paths[f"plot-{seg.environment}"], dpi=110)
            plt.close(fig)
        figures = [("onset", plot_onset, (tables.onset, unit)), ("trade", plot_trade, (tables.trade, unit)),
                   ("isolation", plot_isolation, (tables.isolation, opts.frames))]
        for name, func, args in figures:
            if not args[0].empty:
                fig = func(*args)
                paths[f"plot-{name}"] = out / "plots" / f"faultstudy-{name}.png"
                savefig_atomic(fig, paths[f"plot-{name}"], dpi=110)
                plt.close(fig)
    lost = {s.environment: s.lost_records for s in segs if s.lost_records}
    inputs = {f"{s.environment}/fast": s.folder / "fast.parquet" for s in segs}
    params = {"threshold_counts": opts.threshold_counts, "cases": opts.cases, "sensor": opts.sensor, "frames": opts.frames,
              "seed": opts.seed, "horizon_frames": opts.horizon_frames, "onset_fraction": opts.onset_fraction,
              "levels": list(opts.study_levels())}
    quality = {"segments": {s.environment: {"frames": s.n_frames, "t0_s": float(s.t_s[0]), "t1_s": float(s.t_s[-1]), "lost_records": s.lost_records} for s in segs},
               "parity_weights": tables.weights.to_dict(orient="records"), "timing": tables.timing}
    atomic_write_json(paths["json"], provenance(STAGE, argv, inputs, params, quality))
    return FaultStudyResult(tables=tables, paths=paths, exit_code=EXIT_DEGRADED if lost else EXIT_OK, segments=segs)
