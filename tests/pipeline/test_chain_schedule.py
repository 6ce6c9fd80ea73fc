"""``tetrad run``'s scheduler (pipeline.chain) over stand-in stages: the stage graph, two
stages at once in forked children, the serial order with one job, up-to-date stages left
alone, a refusal and a crash each stopping the chain in one line.

The stand-in (:func:`_fake_step`, put in place of ``chain._step`` before the forks, so
the children run it too) writes every output the table names and logs when and in which
process it ran; the real stages are run by tests/pipeline/test_chain.py.
"""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from pipeline import chain, cli
from pipeline.results import StageResult
from tetradcore.errors import EXIT_DEGRADED, EXIT_INTERNAL, TetradError

#: How long each stand-in stage takes, s (dmetoo the longest, as on the default flight).
SLEEP_S = {"dmetoo": 0.4, "mygraf": 0.15, "foorea": 0.15, "yprgrf": 0.1, "llplot": 0.1}
#: What the stand-ins do besides writing their outputs (set by a test before the run).
BEHAVIOUR: dict[str, str] = {}


def _log_line(folder, **fields):
    fd = os.open(folder / "log.jsonl", os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    os.write(fd, (json.dumps(fields) + "\n").encode())
    os.close(fd)


def _fake_prepare(name, folder):
    """The stand-in of a stage's part ahead (the report's time series): logged as NAME.ahead,
    its value names the process that made it."""
    t0 = time.monotonic()
    time.sleep(SLEEP_S.get(name + chain.AHEAD, 0.02))
    if BEHAVIOUR.get(name + chain.AHEAD) == "refuse":
        raise TetradError(f"{folder / 'residuals.parquet'}: row 3: not a number")
    _log_line(folder, name=name + chain.AHEAD, pid=os.getpid(), t0=t0, t1=time.monotonic(), lab=None)
    return {"made by": os.getpid()}


def _fake_step(name, folder, argv, lab, series=None):
    t0 = time.monotonic()
    time.sleep(SLEEP_S.get(name, 0.02))
    what = BEHAVIOUR.get(name)
    if what == "refuse":
        raise TetradError(f"{folder / 'state.parquet'}: row 7: no DME range")
    if what == "raise":
        raise ZeroDivisionError("a bug")
    if what == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    for out in chain.BY_NAME[name].outputs:
        (folder / out).parent.mkdir(exist_ok=True)
        text = json.dumps({"aircraft": BEHAVIOUR.get("aircraft", "UH-1H")}) if out == "header.json" else name
        (folder / out).write_text(text)
    _log_line(folder, name=name, pid=os.getpid(), t0=t0, t1=time.monotonic(), lab=lab, series=series)
    degraded = name == "quicklook"           # as the default flight's tape: a record lost
    return StageResult(exit_code=EXIT_DEGRADED if degraded else 0,
                       stderr=f"tetrad {name}: LOST DATA\n" if degraded else "",
                       paths={"first": folder / chain.BY_NAME[name].outputs[0]})


@pytest.fixture
def fake(monkeypatch, tmp_path):
    monkeypatch.setattr(chain, "_step", _fake_step)
    monkeypatch.setattr(chain, "_prepare", _fake_prepare)
    monkeypatch.setattr(chain, "PRELOAD", ())          # the real stages and libraries are not the point here
    monkeypatch.setattr(chain, "stage_module", lambda name: "pipeline.results")
    BEHAVIOUR.clear()
    d = tmp_path / "flight"
    d.mkdir()
    (d / "tape.tap").write_bytes(b"\0" * 16)
    (d / "truth.parquet").write_bytes(b"truth")
    return d


def _log(d):
    lines = (d / "log.jsonl").read_text().splitlines() if (d / "log.jsonl").exists() else []
    return {r["name"]: r for r in map(json.loads, lines)}


def test_the_graph_of_the_table():
    """Each stage needs those that write its inputs; the report needs all the others."""
    needs = {s.name: chain.needs(s, chain.STAGES) for s in chain.STAGES}
    assert needs == {"quicklook": set(), "fltst": set(), "dmetoo": {"fltst"}, "yprgrf": {"fltst", "dmetoo"},
                     "llplot": {"fltst", "dmetoo"}, "gtonyk": {"fltst", "dmetoo"}, "mygraf": {"fltst"},
                     "foorea": {"fltst"}, "report": set(chain.FLIGHT_STEPS) - {"report"}}
    lab = tuple(s for s in chain.STAGES if not s.flight_only)
    assert [s.name for s in lab] == list(chain.LAB_STEPS) == ["quicklook", "fltst", "yprgrf", "gtonyk", "mygraf",
                                                              "foorea", "report"]
    assert chain.needs(chain.BY_NAME["yprgrf"], lab) == {"fltst"}
    # the longest remaining path: dmetoo, then the longer of its three followers, then the report
    c = {s.name: s.cost_s for s in chain.STAGES}
    level = chain.priorities(chain.STAGES)
    assert level["report"] == c["report"]
    assert level["dmetoo"] == pytest.approx(c["dmetoo"] + max(c["yprgrf"], c["llplot"], c["gtonyk"]) + c["report"])
    assert level["fltst"] == pytest.approx(c["fltst"] + level["dmetoo"])
    assert level["mygraf"] == pytest.approx(c["mygraf"] + c["report"])


def test_two_jobs_run_independent_stages_side_by_side_after_what_they_need(fake, monkeypatch):
    for name, seconds in (("dmetoo", 1.5), ("yprgrf", 0.6), ("llplot", 0.6)):   # margins for a busy machine
        monkeypatch.setitem(SLEEP_S, name, seconds)
    res = chain.run(fake, jobs=2, argv=["run", str(fake)])
    log = _log(fake)
    assert set(log) == {*chain.FLIGHT_STEPS, "report.ahead"} and list(res.codes) == list(chain.FLIGHT_STEPS)
    assert res.exit_code == EXIT_DEGRADED and res.codes["quicklook"] == EXIT_DEGRADED and res.skipped == []
    assert res.stderr == "tetrad quicklook: LOST DATA\n"
    for s in chain.STAGES:                       # nothing starts before what it needs has ended
        for n in chain.needs(s, chain.STAGES):
            assert log[s.name]["t0"] >= log[n]["t1"], (s.name, n)
        assert log[s.name]["pid"] != os.getpid()   # each in a child
    # the report's time series: drawn in a child of its own once fltst and dmetoo are done, beside
    # yprgrf/llplot/gtonyk; the report takes what it made
    ahead = log["report.ahead"]
    assert ahead["t0"] >= max(log["fltst"]["t1"], log["dmetoo"]["t1"]) and ahead["t1"] <= log["report"]["t0"]
    assert ahead["pid"] not in (os.getpid(), log["report"]["pid"])
    assert ahead["t0"] < max(log[n]["t1"] for n in ("yprgrf", "llplot", "gtonyk"))
    assert log["report"]["series"] == {"made by": ahead["pid"]}
    assert set(res.ahead) == {"report"} and res.ahead["report"][1] > 0
    # dmetoo (the longest path) and mygraf + foorea on the other process, at once
    assert log["mygraf"]["t0"] < log["dmetoo"]["t1"] and log["foorea"]["t1"] < log["dmetoo"]["t1"]
    assert log["yprgrf"]["t0"] < log["llplot"]["t1"] and log["llplot"]["t0"] < log["yprgrf"]["t1"]
    assert max(len({n for n, r in log.items() if r["t0"] <= log[m]["t0"] < r["t1"]}) for m in log) == 2
    assert res.wall_s < sum(res.seconds.values())
    assert res.paths["report.first"] == fake / "report.html"
    lines = res.stdout.splitlines()
    assert lines[0] == f"tetrad run {fake}: flight, 9 stages, 9 run on 2 processes"
    assert [ln.split()[0] for ln in lines[1:-1]] == list(chain.FLIGHT_STEPS)
    assert lines[1].split()[1:3] == ["degraded", "(see"] and lines[-1].split()[0] == "total"


def test_one_job_runs_the_serial_order_in_this_process(fake):
    res = chain.run(fake, jobs=1)
    log = _log(fake)
    assert sorted(log, key=lambda n: log[n]["t0"]) == list(chain.FLIGHT_STEPS)
    assert {r["pid"] for r in log.values()} == {os.getpid()}
    assert log["report"]["series"] is None and res.ahead == {}       # the report draws it all itself
    assert res.stdout.splitlines()[0] == f"tetrad run {fake}: flight, 9 stages, 9 run in one process"


def test_a_laboratory_run_leaves_out_the_dme_stages(fake):
    BEHAVIOUR["aircraft"] = "LAB"
    res = chain.run(fake, jobs=2)
    log = _log(fake)
    ahead = log.pop("report.ahead")                # the time series once fltst is done (no DME residuals)
    assert res.lab and list(res.codes) == list(chain.LAB_STEPS) == sorted(log, key=chain.LAB_STEPS.index)
    assert log["fltst"]["t1"] <= ahead["t0"] and ahead["t1"] <= log["report"]["t0"]
    assert log["gtonyk"]["lab"] and not log["fltst"]["lab"]      # gtonyk against the rest position
    assert not (fake / "dme.parquet").exists()


def test_up_to_date_stages_are_not_run_and_force_runs_them_all(fake):
    chain.run(fake, jobs=2)
    (fake / "log.jsonl").unlink()
    again = chain.run(fake, jobs=2)
    assert not (fake / "log.jsonl").exists() and again.skipped == list(chain.FLIGHT_STEPS) and again.ahead == {}
    assert again.exit_code == 0 and again.codes == dict.fromkeys(chain.FLIGHT_STEPS, 0)
    assert again.stdout.splitlines()[0].endswith("9 stages, 0 run on 2 processes, 9 up to date")
    assert all(ln.split()[1:] == ["up", "to", "date"] for ln in again.stdout.splitlines()[1:-1])
    time.sleep(0.05)
    os.utime(fake / "fast.parquet")              # FAST decoded again: what reads it is out of date
    later = chain.run(fake, jobs=2)
    assert set(_log(fake)) == {"mygraf", "foorea", "report", "report.ahead"}    # the time series drawn again
    assert later.skipped == ["quicklook", "fltst", "dmetoo", "yprgrf", "llplot", "gtonyk"]
    (fake / "log.jsonl").unlink()
    time.sleep(0.05)
    os.utime(fake / "tape.tap")                  # a new tape: everything
    chain.run(fake, jobs=1)
    assert set(_log(fake)) == set(chain.FLIGHT_STEPS)
    (fake / "log.jsonl").unlink()
    (fake / "plots" / "llplot.png").unlink()     # an output missing: that stage and the report
    chain.run(fake, jobs=1)
    assert set(_log(fake)) == {"llplot", "report"}
    (fake / "log.jsonl").unlink()
    forced = chain.run(fake, jobs=2, force=True)
    assert forced.skipped == [] and set(_log(fake)) == {*chain.FLIGHT_STEPS, "report.ahead"}


def test_a_code_file_newer_than_the_outputs_runs_the_stage_again(fake, monkeypatch, tmp_path):
    """As the Makefile's FLTST_SRC and pipeline/report.py prerequisites."""
    code = tmp_path / "code"
    code.mkdir()
    (code / "report.py").write_text("")
    monkeypatch.setattr(chain, "PACKAGE", code)
    chain.run(fake, jobs=1)
    (fake / "log.jsonl").unlink()
    time.sleep(0.05)
    (code / "report.py").write_text("# edited")
    chain.run(fake, jobs=1)
    assert set(_log(fake)) == {"report"}


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_refusal_stops_the_chain_naming_the_stage(fake, jobs):
    BEHAVIOUR["dmetoo"] = "refuse"
    with pytest.raises(TetradError, match=rf"^dmetoo: {fake / 'state.parquet'}: row 7: no DME range$") as err:
        chain.run(fake, jobs=jobs)
    assert err.value.exit_code == 2
    log = _log(fake)
    assert not {"yprgrf", "llplot", "gtonyk", "report"} & set(log)      # nothing after it starts
    if jobs == 2:
        assert "mygraf" in log                    # what ran beside it finished (its files whole)


def test_a_refusal_of_a_part_ahead_names_its_stage(fake):
    BEHAVIOUR["report.ahead"] = "refuse"
    with pytest.raises(TetradError, match=rf"^report: {fake / 'residuals.parquet'}: row 3: not a number$"):
        chain.run(fake, jobs=2)
    assert "report" not in _log(fake)


@pytest.mark.parametrize(("what", "said"), [("kill", "its process ended without a result (killed by signal 9)"),
                                             ("raise", "ZeroDivisionError: a bug")])
def test_a_crashed_child_is_one_line_and_exit_3(fake, capsys, what, said):
    BEHAVIOUR["mygraf"] = what
    t0 = time.monotonic()
    assert cli.main(["run", str(fake), "--jobs", "2"]) == EXIT_INTERNAL
    assert time.monotonic() - t0 < 30                                   # no hang
    err = capsys.readouterr().err.splitlines()
    assert err == [f"tetrad run: mygraf: crashed: {said}"]
    assert "report" not in _log(fake)


def test_jobs_below_one_is_refused(fake, capsys):
    with pytest.raises(TetradError, match=r"^--jobs 0: must be at least 1$"):
        chain.run(fake, jobs=0)
    assert cli.main(["run", str(fake), "--jobs", "0"]) == 2
    assert capsys.readouterr().err == "tetrad run: argument -j/--jobs: 0: must be at least 1 (see 'tetrad run --help')\n"
    assert chain.default_jobs() == min(2, len(os.sched_getaffinity(0)))
