"""The campaign engine end to end on three short rows (tests/support/campaign_rows.py)
and one row whose plan is broken: serially, on a LocalCluster of 2 workers (the same
bytes), with a worker killed mid-campaign (every flight still done), resumed (nothing
redone; a touched plan redoes its flight), and the notebook over the result."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from pipeline.campaign import runner
from pipeline.campaign.runner import RECORD, run_campaign
from tests.support.campaign_rows import load_rows, plan_toml

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "notebooks" / "02-campaign.ipynb"
BROKEN = "F80-9999"


def _rows():
    rows = load_rows()
    # a fourth row whose plan the simulator refuses: it fails alone
    return rows + [dataclasses.replace(rows[1], flight_id=BROKEN, note="broken plan")]


def _plans(row):
    text = plan_toml(row)
    return text.replace('type = "takeoff"', 'type = "somersault"') if row.flight_id == BROKEN else text


def _run(out, rows=None, **kw):
    return run_campaign(_rows() if rows is None else rows, out, plan_toml=_plans, progress=False, **kw)


def _contents(out: Path) -> dict:
    """The tapes (bytes), the truth and state tables (their data: the files' provenance
    names their own folder) and the campaign tables (bytes) of a campaign folder."""
    from tetradcore.io import read_parquet

    files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.glob("*/tape.tap"))}
    for p in sorted(out.glob("*/truth.parquet")) + sorted(out.glob("*/state.parquet")):
        files[str(p.relative_to(out))] = read_parquet(p).to_csv()
    for name in ("campaign.parquet", "campaign.txt"):
        files[name] = (out / name).read_bytes()
    return files


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign") / "serial"
    return out, _run(out, workers=0)


def test_serial_campaign_records_every_flight(serial):
    out, res = serial
    status = {r["name"]: r["status"] for r in res.records}
    assert list(status) == ["L77-1207-1", "F80-0407", "F80-0415", BROKEN]
    assert status[BROKEN] == "failed"
    broken = next(r for r in res.records if r["name"] == BROKEN)
    assert broken["reason"].startswith("simulate: ") and "somersault" in broken["reason"] and "\n" not in broken["reason"]
    for r in res.records[:3]:
        # ordinary rows: tape records lost and bridged (FLTST exit 1) are counted, not degrading
        assert r["status"] == "ok", r["reason"]
        if r["lost_records"] or r["lost_blocks"]:
            assert r["stages"]["fltst"] == 1            # FLTST said so: the exit codes are kept
        assert (out / r["name"] / "plan.toml").read_text() == plan_toml(load_rows()[res.records.index(r)])
        fig = r["figures"]
        assert fig["final_velocity_error_kn"] is not None and fig["error_growth_kn"] is not None
        assert fig["gpmax_counts"] >= fig["gpmin_counts"]
    lab, flight = res.records[0], res.records[1]
    assert set(lab["stages"]) == {"simulate", "fltst", "gtonyk"}          # no DME in the laboratory
    assert lab["figures"]["final_reference"] == "table"
    assert set(flight["stages"]) == {"simulate", "fltst", "dmetoo", "gtonyk"}
    assert flight["figures"]["final_reference"] == "mark"
    # the record's figures are those of the stages' own files
    perf = json.loads((out / "F80-0407" / "performance.json").read_text())
    td = json.loads((out / "F80-0407" / "tiltdrift.json").read_text())
    assert flight["figures"]["final_position_error_nmi"] == perf["rss_err_nmi"]
    assert flight["figures"]["error_growth_kn"] == td["error_growth_knots"]
    assert res.exit_code == 1                       # a failed flight: the campaign is not ok
    text = (out / "campaign.txt").read_text()
    assert f"{BROKEN}: failed: simulate: " in text
    assert "TABLE 9 analog" in text and "TABLE 12 analog" in text and "TABLE 13 analog" in text
    assert {p.name for p in (out / "plots").iterdir()} >= {"fig17-velocity-vs-alignment.png", "fig21-alignment-heading.png"}


def test_distributed_campaign_equals_the_serial_one(serial, tmp_path):
    out, _ = serial
    res = _run(tmp_path / "dask", workers=2)
    assert [r["name"] for r in res.records] == [r["name"] for r in serial[1].records]
    assert _contents(tmp_path / "dask") == _contents(out)


def test_a_killed_worker_costs_no_flight(serial, tmp_path):
    """A worker killed while it reduces a flight: dask runs that task again elsewhere
    (the nanny restarts the worker); every flight completes, with the serial bytes."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        box = {}
        rows = load_rows()[:2]                       # the laboratory run and a flight
        th = threading.Thread(target=lambda: box.update(
            res=_run(tmp_path / "killed", rows=rows, scheduler=cluster.scheduler_address)))
        th.start()
        killed = None
        deadline = time.monotonic() + 120
        while killed is None and time.monotonic() < deadline and th.is_alive():
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                time.sleep(1.0)                              # well inside its flight
                pids = client.run(os.getpid)
                killed = pids[busy[0]]
                os.kill(killed, signal.SIGKILL)
            time.sleep(0.2)
        th.join(timeout=600)
        assert killed is not None, "no task was seen running"
    res = box["res"]
    assert [r["name"] for r in res.records] == ["L77-1207-1", "F80-0407"]
    assert all(r["status"] in ("ok", "degraded") for r in res.records)
    assert [r["figures"] for r in res.records] == [r["figures"] for r in serial[1].records[:2]]
    mine, theirs = _contents(tmp_path / "killed"), _contents(serial[0])
    assert {k: v for k, v in mine.items() if "/" in k} == {k: v for k, v in theirs.items() if k.split("/")[0] in
                                                            ("L77-1207-1", "F80-0407")}


def test_second_run_redoes_nothing_and_a_touched_plan_redoes_its_flight(serial, tmp_path):
    import shutil

    out = tmp_path / "resume"
    shutil.copytree(serial[0], out)
    # the copied records carry their folders' options; the copy keeps every mtime
    again = _run(out, workers=0)
    assert again.redone == [BROKEN]                 # a failed flight is tried again, nothing else
    assert [r["figures"] for r in again.records[:3]] == [r["figures"] for r in serial[1].records[:3]]
    plan = out / "F80-0415" / "plan.toml"
    tape_before = (out / "F80-0415" / "tape.tap").read_bytes()
    later = (out / "F80-0415" / RECORD).stat().st_mtime + 5
    os.utime(plan, (later, later))
    third = _run(out, workers=0)
    assert third.redone == ["F80-0415", BROKEN]
    assert (out / "F80-0415" / "tape.tap").read_bytes() == tape_before   # same seed, same tape
    assert (out / "F80-0415" / RECORD).stat().st_mtime_ns > plan.stat().st_mtime_ns


def test_an_unreachable_scheduler_is_one_line(tmp_path):
    from tetradcore.errors import TetradError

    t0 = time.monotonic()
    with pytest.raises(TetradError) as exc:
        _run(tmp_path / "x", scheduler="tcp://127.0.0.1:9")
    assert str(exc.value).startswith("cannot reach the scheduler at tcp://127.0.0.1:9: ")
    assert "\n" not in str(exc.value)
    assert time.monotonic() - t0 < runner.CONNECT_TIMEOUT_S + 20


def test_the_notebook_executes_on_the_campaign(serial, monkeypatch):
    import ipykernel  # noqa: F401  (the kernel nbclient starts)
    import nbclient
    import nbformat

    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    first.source = f"CAMPAIGN = {str(serial[0])!r}"
    client = nbclient.NotebookClient(nb, timeout=180, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert [o for o in outputs if o.output_type == "error"] == []
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 5 + 1                  # Figures 17-21 and the per-flight distributions
    text = "".join(o.get("text", "") for o in outputs)
    assert "4 flights and laboratory runs, 4 rows, 1 seed(s)" in text
    assert "PROGRAM STATISTICS" in text
    html = "".join(o["data"].get("text/html", "") for o in outputs if "data" in o)
    assert "report final_velocity_error_kn" in html and BROKEN in html
