"""A campaign flight's status decided by what its reduction found (pipeline.campaign.status):
each rule on its own, then end to end on short stand-in flights carrying the packaged
malfunctions (degraded, with the reason) beside an ordinary one (ok, its lost tape
records counted, the campaign exiting 1 for them)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.campaign.status import (
    FINAL_VELOCITY_LIMIT_KN,
    NAV_LOST_SPEED_KN,
    PARITY_EXCURSION_COUNTS,
    assess,
    campaign_exit_code,
    state_findings,
)
from tetradcore.units import KNOT_MPS

HEALTHY = {"final_reference": "mark", "final_velocity_error_kn": 4.0, "error_growth_kn": 1.5,
           "gpmax_counts": 4.6, "gpmin_counts": -4.5, "apmax_counts": 2.4, "apmin_counts": -2.5}
STAGES = {"simulate": 0, "fltst": 1, "dmetoo": 0, "gtonyk": 0}


def _assess(figures=None, findings=None, stages=None, references="dme", kind="flight", scale=1.0, notes=None):
    return assess(kind=kind, references=references, figures={**HEALTHY, **(figures or {})},
                  findings=findings or {}, stage_codes=STAGES if stages is None else stages,
                  notes=notes or {}, accel_parity_scale=scale)


def _state(n=200, speed_kn=80.0, gyro_flag_from=None, excl_gyro_from=None):
    t = np.arange(n, dtype=float) - 20.0
    nav = t >= 0
    g = np.zeros(n, bool)
    if gyro_flag_from is not None:
        g[t >= gyro_flag_from] = True
    excl = np.zeros(n, int)
    if excl_gyro_from is not None:
        excl[t >= excl_gyro_from] = 4
    return pd.DataFrame({"t_s": t, "nav": nav, "vn_mps": np.where(nav, speed_kn * KNOT_MPS, 0.0),
                         "ve_mps": 0.0, "gyro_fail_detected": g, "accel_fail_detected": np.zeros(n, bool),
                         "excluded_gyro": excl, "excluded_accel": np.zeros(n, int)})


def test_a_healthy_flight_with_lost_tape_records_is_ok():
    # FLTST's exit 1 (records lost and bridged) alone does not degrade the flight
    assert _assess(findings=state_findings(_state())) == []


def test_state_findings_speed_voting_and_switch_outs():
    f = state_findings(_state(speed_kn=95.0, gyro_flag_from=50.0, excl_gyro_from=120.0))
    assert f["max_speed_kn"] == pytest.approx(95.0)
    assert f["voting"] == {"gyro": 50.0}
    assert f["switch_outs"] == [["gyro", 4, 120.0]]


def test_navigation_lost():
    f = state_findings(_state(speed_kn=NAV_LOST_SPEED_KN + 1))
    (reason,) = _assess(findings=f, figures={"final_velocity_error_kn": 900.0})
    assert reason == f"navigation lost (CPU1 speed {NAV_LOST_SPEED_KN + 1:.0f} kn > {NAV_LOST_SPEED_KN:.0f} kn)"
    assert _assess(findings=state_findings(_state(speed_kn=NAV_LOST_SPEED_KN - 1))) == []


def test_parity_excursions_in_sensor_counts():
    assert _assess(figures={"apmin_counts": -595.0}) == ["accelerometer parity excursion (APMIN -595 counts, beyond 50)"]
    assert _assess(figures={"gpmax_counts": 2047.9}) == ["gyro parity excursion (GPMAX 2048 counts, beyond 50)"]
    # 1977's accelerometer words are thousandths of a ft/s: 25 recorded counts are 2.5 counts
    assert _assess(figures={"apmax_counts": 25.0, "apmin_counts": -30.0}, scale=10.0) == []
    big = PARITY_EXCURSION_COUNTS + 10.0
    assert _assess(figures={"apmax_counts": big}, scale=10.0) == []
    assert _assess(figures={"apmax_counts": big}) == [f"accelerometer parity excursion (APMAX {big:.0f} counts, beyond 50)"]


def test_parity_of_a_repaired_block_is_no_evidence():
    st = _state()
    st["gpmax_counts"], st["gpmin_counts"], st["apmax_counts"], st["apmin_counts"] = 4.0, -4.0, 2.0, -2.0
    st["q_words_repaired"] = 0
    hit = st.index[st["t_s"] == 100.0]
    st.loc[hit, "gpmin_counts"] = -259.0          # a repair that guessed a wrong word
    assert _assess(findings=state_findings(st)) == ["gyro parity excursion (GPMIN -259 counts, beyond 50)"]
    st.loc[hit, "q_words_repaired"] = 1
    f = state_findings(st)
    assert f["parity_counts"] == {"gpmax_counts": 4.0, "gpmin_counts": -4.0, "apmax_counts": 2.0, "apmin_counts": -2.0}
    assert _assess(findings=f) == []


def test_final_velocity_beyond_a_healthy_flight_names_the_voting():
    v = FINAL_VELOCITY_LIMIT_KN + 10.9
    f = state_findings(_state(gyro_flag_from=40.0))
    assert _assess(figures={"final_velocity_error_kn": v}, findings=f) == [
        f"final velocity error {v:.1f} kn > {FINAL_VELOCITY_LIMIT_KN:.0f} kn of a healthy flight "
        "(voting detected a gyro failure at 40 s)"]
    # the voting flag alone (false alarms of healthy flights, the erratic skew accelerometer) does not degrade
    assert _assess(findings=f) == []


def test_a_switch_out_degrades():
    assert _assess(findings=state_findings(_state(excl_gyro_from=60.0))) == ["gyro 4 switched out at 60 s"]


def test_rows_the_decoder_flags_are_no_evidence():
    # a bad record whose excluded-sensor bits were hit (seen on a simulated 1978 tape) and
    # whose velocity words are garbage: neither a switch-out nor a lost navigation
    st = _state()
    hit = st.index[st["t_s"] == 100.0]
    st.loc[hit, "excluded_accel"] = 2
    st.loc[hit, "vn_mps"] = 900.0
    # unflagged, the row counts
    assert _assess(findings=state_findings(st)) == [
        "navigation lost (CPU1 speed 1749 kn > 250 kn)", "accel 2 switched out at 100 s",
        "accel switched back in at 101 s"]
    st["q_bad_record"] = False
    st.loc[hit, "q_bad_record"] = True
    f = state_findings(st)
    assert f["switch_outs"] == [] and f["max_speed_kn"] == pytest.approx(80.0)
    assert _assess(findings=f) == []


def test_lost_data_that_cost_the_result():
    assert _assess(figures={"final_reference": "none", "final_velocity_error_kn": None}) == [
        "no final observer mark over a surveyed benchmark (no final errors)"]
    assert _assess(figures={"error_growth_kn": None}) == ["no tilt-drift fit (GTONYK gave no error growth)"]
    assert _assess(stages={**STAGES, "gtonyk": 1}, notes={"gtonyk": "tetrad gtonyk: fit warning"}) == [
        "gtonyk exit 1: tetrad gtonyk: fit warning"]
    # a laboratory run's final errors are against the table
    assert _assess(kind="lab", figures={"final_reference": "table"}, stages={"simulate": 0, "fltst": 0, "gtonyk": 0}) == []


def test_an_invalid_report_reference():
    assert _assess(references="dme+radar-invalid") == [
        "the report's radar reference was invalid (campaign file): its figures of this flight do not compare"]


def test_campaign_exit_code_counts_lost_data():
    ok = {"status": "ok", "lost_records": 0, "lost_blocks": 0}
    assert campaign_exit_code([ok, ok]) == 0
    assert campaign_exit_code([ok, {**ok, "lost_blocks": 2}]) == 1
    assert campaign_exit_code([ok, {**ok, "status": "degraded"}]) == 1


# ------------------------------------------------------------------------------- end to end
def _malfunction_rows():
    """Stand-in rows (20-min local flights) carrying the packaged malfunctions of 1980 5/21
    (velocity jump at 600 s), 5/29 (skew gyro hard over for the last 300 s) and the
    invalid radar reference of 1978 12/7, beside an ordinary row."""
    from tests.support.campaign_rows import CSV, load_rows

    head, lab, ordinary, _ = CSV.splitlines(keepends=True)[:4]
    rows = [ordinary]
    for fid, mal, refs in (("F80-0521", "velocity-jump", "dme"), ("F80-0529", "failed-skew-gyro", "dme"),
                           ("F78-1207", "invalid-radar", "dme+radar-invalid")):
        cells = ordinary.split(",")
        cells[0], cells[13], cells[-3], cells[-2] = fid, refs, "false", mal
        rows.append(",".join(cells))
    return load_rows(head + "".join(rows))


def _plan_with_faults(row):
    """The stand-in's short plan with the row's [sensor_errors] (year's calibration,
    malfunction faults) of the campaign's own plan maker."""
    from pipeline.campaign.flights import dump_toml, sensor_errors_for
    from tests.support.campaign_rows import plan_toml

    return plan_toml(row) + "\n" + dump_toml({"sensor_errors": sensor_errors_for(row)})


@pytest.mark.slow
def test_malfunction_rows_come_out_degraded_with_their_reason_and_ordinary_rows_ok(tmp_path):
    from pipeline.campaign.runner import run_campaign

    res = run_campaign(_malfunction_rows(), tmp_path / "c", workers=0, plan_toml=_plan_with_faults,
                       progress=False, summary=False)
    rec = {r["flight_id"]: r for r in res.records}
    assert rec["F80-0407"]["status"] == "ok", rec["F80-0407"]["reason"]
    assert "parity excursion (APMIN" in rec["F80-0521"]["reason"] and rec["F80-0521"]["status"] == "degraded"
    assert rec["F80-0529"]["reason"].startswith("navigation lost (CPU1 speed ")
    assert "gyro parity excursion (GPMAX" in rec["F80-0529"]["reason"]
    assert rec["F78-1207"]["reason"].endswith("radar reference was invalid (campaign file): its figures "
                                              "of this flight do not compare")
    for r in res.records:          # the stages' exit codes kept; lost tape data counted
        assert set(r["stages"]) == {"simulate", "fltst", "dmetoo", "gtonyk"}
        assert r["lost_records"] >= 0 and r["lost_blocks"] >= 0
        # the stages' plots only with --plots (1-3 s of a flight's CPU time)
        assert not any((tmp_path / "c" / r["name"] / "plots" / f).exists() for f in ("dmetoo.png", "gtonyk.png"))
        assert (tmp_path / "c" / r["name"] / "tiltdrift.json").is_file()
    assert res.exit_code == 1
