"""A campaign flight's status from what its reduction found, not from the stages' exit codes.

A flight is ``degraded`` when the reduction *finds* something that makes its figures
unlike a healthy flight's, or when data it needed was lost; otherwise ``ok``.  Tape
records lost and bridged by FLTST (every tape of the ``typical`` fault preset loses a few)
are counted in the record (``lost_records``, ``lost_blocks``) and do not by themselves
degrade a flight; the campaign's exit code counts them (:func:`campaign_exit_code`).

What degrades a flight (:func:`assess`), each a one-line reason:

* **navigation lost**: CPU1's speed over the ground in navigation above
  :data:`NAV_LOST_SPEED_KN` (twice the UH-1's never-exceed speed of about 124 kn: no
  helicopter flies it, a diverging navigation passes it; the report's 5/29/80: 2649 kn);
* **parity excursion**: a slow block's 10-frame parity sum (GPMAX/GPMIN, APMAX/APMIN, in
  sensor counts: the 1977 accelerometer words are divided by their record scale; blocks
  FLTST flagged or repaired left out) beyond
  :data:`PARITY_EXCURSION_COUNTS`.  Healthy flights stay within about 5.5 counts (gyro)
  and 3 counts (accelerometer): 117 simulated flights of the packaged campaign, 3 seeds;
  the report's healthy flights within 4 and 2.1 (1978-80 scale).  A hard-over sensor
  gives hundreds (the report's 5/29/80: 1422; simulated 5/21/80: -595);
* **final velocity error beyond a healthy flight's**: the velocity error at the landing
  mark above :data:`FINAL_VELOCITY_LIMIT_KN`, about twice the largest of the report's
  healthy flights (11.0 kn; the simulated healthy flights reach about 11 kn too).  A
  sensor fault too small for the parity (a gyro bias step: the report's 5/15/80, 39.7 kn
  at the end) shows here; the voting detection, when the tape carries one, is named in
  the reason;
* **a voting switch-out on the tape**: the sensor CPU1 excludes from the solution changes
  during the navigation;
* **lost data that cost the result**: a flight without a final observer mark over a
  surveyed benchmark (no final errors), a flight or laboratory run without a tilt-drift
  fit (GTONYK refused it), a stage other than FLTST that exits 1 (its line is the
  reason), a stage whose files are missing;
* **an invalid reference in the campaign file**: the row's ``references`` name a
  reference the report found invalid (``radar-invalid``, 1978 11/17 and 12/7): the report's
  figures of that flight were measured against it, so its row cannot be compared.

The voting *detection* flag alone (``gyro_fail_detected``/``accel_fail_detected`` on the
tape: the sum of the parity residual beyond the threshold curve) is recorded
(``voting``) but does not degrade a flight: in tetrad mode four sensors detect but
cannot identify a failure, and the erratic skew accelerometer of 1979-80, the gyro
parity of a flight with large turn-on residuals, set it on about one flight in six of the
healthy program (the report counts those flights in its statistics).

``failed`` (a stage raised, the task was lost) is decided by the runner.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tetradcore.errors import EXIT_DEGRADED, EXIT_OK
from tetradcore.units import KNOT_MPS

#: CPU1 speed over the ground beyond which the navigation is lost, knots.
NAV_LOST_SPEED_KN = 250.0
#: 10-frame parity sum beyond which a sensor has failed, sensor counts.
PARITY_EXCURSION_COUNTS = 50.0
#: Final velocity error (landing mark) beyond that of a healthy flight, knots.
FINAL_VELOCITY_LIMIT_KN = 20.0

#: STATE columns the assessment reads (a few of FLTST's state.parquet).
STATE_COLUMNS = ("t_s", "nav", "vn_mps", "ve_mps", "gyro_fail_detected", "accel_fail_detected",
                 "excluded_gyro", "excluded_accel")
#: FLTST's quality flags of a STATE row; a flagged row (a bad record, a suspect value or
#: time: a tape fault) is no evidence of a sensor's or the navigation's state, nor are the
#: parity words of a row with a repaired word (a repair that guessed wrong: seen as a
#: single -259-count GPMIN on a simulated 1977 tape).
SUSPECT_COLUMNS = ("q_bad_record", "q_value_suspect", "q_time_suspect", "q_words_repaired")
#: The slow blocks' parity-sum extrema (STATE columns, recorded counts).
PARITY_COLUMNS = ("gpmax_counts", "gpmin_counts", "apmax_counts", "apmin_counts")
#: FLTST: the stage whose exit 1 (records lost and bridged) is counted, not degrading.
_LOST_DATA_STAGE = "fltst"


def lost_data(folder: Path) -> dict:
    """Records rejected and blocks lost in gaps (bridged) on the flight's tape, from FLTST's
    decode.json (``{"lost_records": n, "lost_blocks": n}``; zeros without the file)."""
    from pipeline.flightdir import read_json_object

    path = Path(folder) / "decode.json"
    if not path.is_file():
        return {"lost_records": 0, "lost_blocks": 0}
    dec = read_json_object(path)
    runs = dec["runs"] if isinstance(dec.get("runs"), list) else [dec.get("run") or {}]
    return {"lost_records": int(sum(int(r.get("records_rejected", 0)) for r in runs)),
            "lost_blocks": int(sum(int(r.get("blocks_lost", 0)) for r in runs))}


def state_findings(state) -> dict:
    """What CPU1's recorded state says about the sensors and the navigation.

    Parameters
    ----------
    state : DataFrame with :data:`STATE_COLUMNS` (FLTST's state.parquet, its navigation
        and alignment rows) and, if present, :data:`SUSPECT_COLUMNS`: the rows they flag
        are left out (a word hit on the tape is not a switch-out or a lost navigation).

    Returns
    -------
    dict : ``max_speed_kn`` (navigation rows), ``parity_counts`` (the extrema of
        :data:`PARITY_COLUMNS` over the navigation rows without a repaired word, recorded
        counts), ``voting`` (``{"gyro": t_s, "accel": t_s}``:
        the first navigation time the voting flag is set, for the kinds it is set),
        ``switch_outs`` (``[[kind, sensor, t_s]]``: each change of the excluded sensor
        during navigation).
    """
    nav = state["nav"].to_numpy(bool).copy()
    for col in SUSPECT_COLUMNS[:3]:
        if col in state.columns:
            nav &= ~state[col].to_numpy(bool)
    t = state["t_s"].to_numpy(float)[nav]
    out: dict = {"max_speed_kn": None, "voting": {}, "switch_outs": [], "parity_counts": {}}
    if not nav.any():
        return out
    clean = nav.copy()
    if "q_words_repaired" in state.columns:
        clean &= state["q_words_repaired"].to_numpy(float) == 0
    for name in PARITY_COLUMNS:
        if name in state.columns and clean.any():
            v = state[name].to_numpy(float)[clean]
            v = v[np.isfinite(v)]
            if v.size:
                out["parity_counts"][name] = float(v.max() if "max" in name else v.min())
    speed = np.hypot(state["vn_mps"].to_numpy(float)[nav], state["ve_mps"].to_numpy(float)[nav])
    finite = speed[np.isfinite(speed)]
    out["max_speed_kn"] = float(finite.max() / KNOT_MPS) if finite.size else None
    for kind in ("gyro", "accel"):
        flag = state[f"{kind}_fail_detected"].to_numpy(bool)[nav]
        if flag.any():
            out["voting"][kind] = float(t[np.argmax(flag)])
        excl = state[f"excluded_{kind}"].to_numpy(int)[nav]
        for i in np.flatnonzero(np.diff(excl)) + 1:
            out["switch_outs"].append([kind, int(excl[i]), float(t[i])])
    return out


def _parity_in_sensor_counts(figures: dict, accel_scale: float) -> dict:
    out = {}
    for name in ("gpmax_counts", "gpmin_counts", "apmax_counts", "apmin_counts"):
        v = figures.get(name)
        if v is not None and np.isfinite(v):
            out[name] = float(v) / (accel_scale if name.startswith("ap") else 1.0)
    return out


def assess(*, kind: str, references: str, figures: dict, findings: dict, stage_codes: dict,
           notes: dict, accel_parity_scale: float = 1.0) -> list[str]:
    """The reasons a flight is degraded (empty: ok), one phrase each.

    Parameters
    ----------
    kind : ``flight`` or ``lab``.
    references : the row's ``references`` (``dme+radar-invalid``, ...).
    figures : the flight's figures (:data:`pipeline.campaign.summary.FIGURES`).
    findings : :func:`state_findings` of its state (``{}`` when there is none).
    stage_codes, notes : each stage's exit code and its summary line when non-zero.
    accel_parity_scale : recorded accelerometer-parity counts per sensor count (10 in 1977).
    """
    reasons: list[str] = []
    speed = findings.get("max_speed_kn")
    if speed is not None and speed > NAV_LOST_SPEED_KN:
        reasons.append(f"navigation lost (CPU1 speed {speed:.0f} kn > {NAV_LOST_SPEED_KN:.0f} kn)")
    parity = findings.get("parity_counts") or figures      # the STATE's clean rows, else the fit's
    for name, v in _parity_in_sensor_counts(parity, accel_parity_scale).items():
        if abs(v) > PARITY_EXCURSION_COUNTS:
            what = "gyro" if name.startswith("g") else "accelerometer"
            reasons.append(f"{what} parity excursion ({name.split('_')[0].upper()} {v:.0f} counts, "
                           f"beyond {PARITY_EXCURSION_COUNTS:.0f})")
    voting = findings.get("voting") or {}
    v_final = figures.get("final_velocity_error_kn")
    if v_final is not None and np.isfinite(v_final) and v_final > FINAL_VELOCITY_LIMIT_KN and not (
            speed is not None and speed > NAV_LOST_SPEED_KN):
        seen = "; ".join(f"voting detected a {k} failure at {t:.0f} s" for k, t in voting.items())
        reasons.append(f"final velocity error {v_final:.1f} kn > {FINAL_VELOCITY_LIMIT_KN:.0f} kn of a healthy "
                       "flight" + (f" ({seen})" if seen else ""))
    for k, sensor, t in findings.get("switch_outs") or []:
        reasons.append(f"{k} {sensor} switched out at {t:.0f} s" if sensor else f"{k} switched back in at {t:.0f} s")
    if "fltst" in stage_codes:
        ref = figures.get("final_reference")
        if kind == "flight" and ref != "mark":
            reasons.append("no final observer mark over a surveyed benchmark (no final errors)")
        elif kind == "lab" and ref not in ("table", "mark"):
            reasons.append("no final position reference (no final errors)")
    if "gtonyk" in stage_codes and figures.get("error_growth_kn") is None:
        reasons.append("no tilt-drift fit (GTONYK gave no error growth)")
    for stage, code in stage_codes.items():
        if code != EXIT_OK and stage != _LOST_DATA_STAGE:
            reasons.append(f"{stage} exit {code}: {notes.get(stage, '')}".rstrip(": "))
    invalid = [r.removesuffix("-invalid") for r in str(references or "").split("+") if r.endswith("-invalid")]
    if invalid:
        reasons.append(f"the report's {', '.join(invalid)} reference was invalid (campaign file): its figures "
                       "of this flight do not compare")
    return reasons


def campaign_exit_code(records) -> int:
    """0 when every flight is ok and lost no tape data; 1 (``EXIT_DEGRADED``) otherwise.

    The project's rule: a result that left data out never exits 0, so a flight whose tape
    lost records or blocks (bridged, counted in ``lost_records``/``lost_blocks``) makes
    the campaign exit 1 even when the flight itself is ``ok``.
    """
    bad = any(r["status"] != "ok" or r.get("lost_records", 0) or r.get("lost_blocks", 0) for r in records)
    return EXIT_DEGRADED if bad else EXIT_OK
