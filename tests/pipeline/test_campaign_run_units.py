"""The campaign engine's pieces without running a flight: seeds, folders, the record's
up-to-date rule, the statistics and the side-by-side text."""

from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd
import pytest

from pipeline.campaign import runner, summary
from pipeline.campaign.runner import FIGURES, FlightTask, folder_name, make_tasks, simulation_seed
from tests.support.campaign_rows import load_rows, plan_toml
from tetradcore.errors import TetradError


def test_simulation_seeds_are_stable_and_distinct():
    assert simulation_seed("F77-0609", 1) == simulation_seed("F77-0609", 1)
    seeds = {simulation_seed(f, s) for f in ("F77-0609", "F77-0610", "L77-1207-1") for s in (1, 2, 3)}
    assert len(seeds) == 9 and all(0 <= s < 2**32 for s in seeds)
    # the same value in another process (no salted hash)
    import subprocess
    import sys

    code = "from pipeline.campaign.runner import simulation_seed; print(simulation_seed('F77-0609', 1))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONHASHSEED": "123"}).stdout
    assert int(out) == simulation_seed("F77-0609", 1)


def test_folders_and_tasks(tmp_path):
    assert folder_name("F77-0609", 1, 1) == "F77-0609"
    assert folder_name("F77-0609", 3, 20) == "F77-0609-s3"
    tasks = make_tasks(load_rows(), tmp_path, seeds=2, plan_toml=plan_toml)
    assert [t.name for t in tasks] == ["L77-1207-1-s1", "F80-0407-s1", "F80-0415-s1",     # seed by seed
                                       "L77-1207-1-s2", "F80-0407-s2", "F80-0415-s2"]
    assert tasks[0].plan_text == tasks[3].plan_text and tasks[0].options() != tasks[3].options()
    with pytest.raises(TetradError, match=r"--seeds 0: must be at least 1"):
        make_tasks(load_rows(), tmp_path, seeds=0, plan_toml=plan_toml)
    with pytest.raises(TetradError, match=r"--faults 'bad': choose one of none, typical, harsh"):
        make_tasks(load_rows(), tmp_path, faults="bad", plan_toml=plan_toml)
    rows = load_rows()
    with pytest.raises(TetradError, match="flight ids selected more than once: F80-0407"):
        make_tasks(rows + rows[1:2], tmp_path, plan_toml=plan_toml)


def test_a_row_without_a_plan_stops_the_campaign_before_anything_runs(tmp_path):
    def no_plan(row):
        raise TetradError(f"campaign.csv: row 3: column area: unknown area {row.area!r}")

    with pytest.raises(TetradError, match="row 3: column area: unknown area 'lab-static'"):
        runner.run_campaign(load_rows(), tmp_path / "c", plan_toml=no_plan)
    assert not (tmp_path / "c").exists()


def test_zero_workers_on_a_cluster_is_refused():
    with pytest.raises(TetradError, match=r"--workers 0: must be at least 1"):
        runner.connect(None, 0)


def _task(tmp_path, text="name = 'x'\n"):
    return FlightTask(flight_id="F80-0407", seed=1, folder=str(tmp_path / "F80-0407"), kind="flight", plan_text=text)


def test_up_to_date_rule(tmp_path):
    t = _task(tmp_path)
    os.makedirs(t.folder)
    runner._write_plan(t)
    assert runner.up_to_date(t) is None                       # no record yet
    rec = runner.failed_record(t, "x") | {"status": "ok"}
    from tetradcore.io import atomic_write_json

    atomic_write_json(os.path.join(t.folder, runner.RECORD), rec)
    plan = os.path.join(t.folder, "plan.toml")
    os.utime(plan, ns=(1, 1))
    assert runner.up_to_date(t) == rec                        # record newer than the plan
    mtime = os.stat(plan).st_mtime_ns
    runner._write_plan(t)                                     # same text: not rewritten
    assert os.stat(plan).st_mtime_ns == mtime
    assert runner.up_to_date(_task(tmp_path, "name = 'y'\n")) is None   # another plan text
    os.utime(plan)                                            # touched: newer than the record
    os.utime(os.path.join(t.folder, runner.RECORD), ns=(2, 2))
    assert runner.up_to_date(t) is None
    atomic_write_json(os.path.join(t.folder, runner.RECORD), rec | {"status": "failed"})
    assert runner.up_to_date(t) is None                       # a failed flight is always redone


def _records(values, report, seeds=(1,), kind="flight", mode="tetrad", shift=0.0):
    recs = []
    for s in seeds:
        for i, (v, r) in enumerate(zip(values, report)):
            fig = {n: None for n in FIGURES} | {"final_position_error_nmi": v + shift * (s - 10), "error_growth_kn": v}
            row = {"flight_id": f"F79-{i:04d}", "year": 1979, "table": 7, "kind": kind, "mode": mode,
                   "date": "1979-06-01", "in_report_stats": i != 3, "report_final_position_error_nmi": r,
                   "report_error_growth_kn": r}
            recs.append({"name": f"F79-{i:04d}-s{s}", "flight_id": row["flight_id"], "seed": s, "kind": kind,
                         "status": "ok", "reason": "", "figures": fig, "row": row})
    return recs


def test_statistics_are_the_mean_and_sample_sd_of_the_counted_flights():
    vals, rep = [1.0, 2.0, 4.0, 100.0], [2.0, 2.0, 2.0, math.nan]
    df = summary.frame(_records(vals, rep))
    m, s, n, rm, rs, rn = summary.program_stats(df, "final_position_error_nmi")
    assert (n, rn) == (3, 3)                                 # the fourth row is not counted
    assert m == pytest.approx(7 / 3) and s == pytest.approx(np.std([1, 2, 4], ddof=1))
    assert rm == 2.0 and rs == 0.0
    df.loc[0, "status"] = "failed"
    assert summary.program_stats(df, "final_position_error_nmi")[2] == 2
    assert summary.program_stats(df, "final_position_error_nmi", group={"mode": "triad"})[2] == 0


def test_side_by_side_text_and_ratios():
    df = summary.frame(_records([1.0, 2.0, 3.0], [2.0, 2.0, 2.0]))
    text = summary.format_text(df)
    assert "TABLE 7 analog: flight data, 1979" in text and "TABLE 8 analog: tilt-drift reduction, 1979" in text
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("final position error"))
    assert "mean   2.00 | 2.00 ratio 1.00 (within 30%)" in line
    assert "  1979   tetrad    3             2.00 | 2.00" in text


def test_monte_carlo_intervals_say_whether_the_report_is_inside():
    df = summary.frame(_records([1.0, 2.0, 3.0], [2.0, 2.0, 2.0], seeds=range(1, 21), shift=0.1))
    mc = summary.monte_carlo(df)
    assert len(mc) == 20
    shifts = 0.1 * (np.arange(1, 21) - 10)
    assert mc["final_position_error_nmi_mean"].to_numpy() == pytest.approx(2.0 + shifts)
    text = summary.format_text(df)
    lines = [ln for ln in text.splitlines() if ln.strip().startswith("final position error, n.mi.")]
    mean_line = next(ln for ln in lines if " mean " in ln and "[" in ln)
    lo, hi = np.percentile(2.0 + shifts, [5, 95])
    assert f"[{lo:.2f}, {hi:.2f}]  report 2.00: inside; printed 2.66: inside" in mean_line
    sd_line = next(ln for ln in lines if " sd " in ln and "[" in ln)
    assert "[1.00, 1.00]  report 0.00: OUTSIDE; printed 1.48: OUTSIDE" in sd_line   # every seed: sd 1


def test_monte_carlo_per_year_and_mode_is_the_group_statistic_per_seed():
    tetrad = _records([1.0, 2.0, 3.0], [2.0, 2.0, 2.0], seeds=range(1, 21), shift=0.1)
    triad = _records([5.0, 7.0], [1.0, 1.0], seeds=range(1, 21), mode="triad")
    for r in triad:                                          # other flights, other ids
        r["flight_id"] = r["row"]["flight_id"] = r["flight_id"].replace("F79-", "F79-T")
        r["name"] = r["name"].replace("F79-", "F79-T")
    df = summary.frame(tetrad + triad)
    mc = summary.monte_carlo(df, group={"year": 1979, "mode": "triad"})
    assert mc["final_position_error_nmi_mean"].to_numpy() == pytest.approx(np.full(20, 6.0))
    assert mc["final_position_error_nmi_sd"].to_numpy() == pytest.approx(np.full(20, np.sqrt(2.0)))
    assert mc["report_final_position_error_nmi_mean"].iloc[0] == 1.0
    whole = summary.monte_carlo(df)                           # all five flights per seed
    assert whole["final_position_error_nmi_mean"].iloc[9] == pytest.approx((1 + 2 + 3 + 5 + 7) / 5)
    text = summary.format_text(df)
    section = text[text.index("MONTE CARLO by year and mode"):]
    lines = section.splitlines()
    i = lines.index("  final position error, n.mi.")
    assert lines[i + 1].startswith("    1979 triad ") and "mean  6.00 [6.00, 6.00] report 1.00 OUTSIDE" in lines[i + 1]
    lo, med, hi = np.percentile(2.0 + 0.1 * (np.arange(1, 21) - 10), [5, 50, 95])
    assert f"mean  {med:.2f} [{lo:.2f}, {hi:.2f}] report 2.00 inside" in lines[i + 2]
    assert summary.interval([np.nan]) is None


def test_parquet_columns_and_units(tmp_path):
    from tetradcore.io import read_parquet, read_units

    res = runner.CampaignResult(out_dir=tmp_path, records=_records([1.0, 2.0], [2.0, 3.0]), redone=[], reused=[])
    paths = summary.write_summary(res, plots=False)
    df = read_parquet(paths["parquet"])
    for c in ("flight_id", "year", "kind", "seed", "status", "in_report_stats", "error_growth_kn",
              "final_position_error_nmi", "final_velocity_error_kn", "gpmax_counts", "gpmin_counts"):
        assert c in df.columns and f"report_{c}" in df.columns or c in summary.IDENTITY
    units = read_units(paths["parquet"])
    assert units["final_position_error_nmi"] == "nmi" and units["report_error_growth_kn"] == "kn"
    assert df["in_report_stats"].tolist() == [True, True]
    assert isinstance(df, pd.DataFrame)


def test_the_command_with_an_unreachable_scheduler_prints_one_line_and_exits_2(monkeypatch, capsys, tmp_path):
    from pipeline import cli
    from pipeline.commands import campaign as cmd

    monkeypatch.setattr(cmd, "load_rows", lambda path, selection: load_rows())   # the stand-in rows
    monkeypatch.setattr(runner, "_default_plan_toml", lambda: plan_toml)
    code = cli.main(["campaign", "-o", str(tmp_path / "c"), "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("tetrad campaign: cannot reach the scheduler at tcp://127.0.0.1:9: ") and "\n" not in err


def test_the_command_refuses_bad_options(capsys, tmp_path):
    from pipeline import cli

    assert cli.main(["campaign", "-o", str(tmp_path), "--seeds", "x"]) == 2
    assert "argument --seeds: invalid int value: 'x'" in capsys.readouterr().err
    assert "campaign" in [s for s, _, _ in cli.available_stages()]


def test_committed_notebook_is_stripped_and_starts_with_the_campaign_path():
    import json
    from pathlib import Path

    nb = json.loads((Path(__file__).resolve().parents[2] / "notebooks" / "02-campaign.ipynb").read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(c["outputs"] == [] and c["execution_count"] is None for c in code)
    assert 'CAMPAIGN = REPO / "out" / "campaign"' in "".join(code[0]["source"])
