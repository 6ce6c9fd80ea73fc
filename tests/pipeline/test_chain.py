"""``tetrad run DIR``: make's chain of stages over real stages (pipeline.chain): two at once
gives the bytes one at a time gives, the products are those of the stages run alone, a
laboratory run, a refusal.  The scheduler itself: tests/pipeline/test_chain_schedule.py."""

from __future__ import annotations

import json
import shutil

import pytest

from pipeline import chain, cli
from tetradcore.errors import TetradError

pytestmark = pytest.mark.slow          # every stage over a flight: over 10 s


def _copy_tape(src, dst):
    dst.mkdir()
    for name in ("tape.tap", "truth.parquet"):
        shutil.copy(src / name, dst / name)
    return dst


def _files(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_a_flight_through_every_stage_as_make_runs_them(simulated_flight, tmp_path, capsys):
    d = _copy_tape(simulated_flight("heli"), tmp_path / "heli")
    argv = ["run", str(d)]
    res = chain.run(d, jobs=2, argv=argv)
    assert not res.lab and list(res.codes) == list(chain.FLIGHT_STEPS) and res.skipped == []
    assert set(res.cpu_seconds) == set(chain.FLIGHT_STEPS) and all(v > 0 for v in res.cpu_seconds.values())
    assert res.cpu_s >= sum(res.cpu_seconds.values())                      # the children's CPU counted
    assert set(res.ahead) == {"report"}                 # its time series drawn beside yprgrf, llplot, gtonyk
    # two at once writes the bytes one at a time writes (same folder, same command line)
    parallel = _files(d)
    assert set(chain.FLIGHT_STEPS) <= {p.split(".")[0] for p in res.paths}
    assert {o for s in chain.STAGES for o in s.outputs} <= set(parallel)
    serial = chain.run(d, jobs=1, force=True, argv=argv)
    assert serial.skipped == [] and serial.codes == res.codes
    again = _files(d)
    assert sorted(again) == sorted(parallel)
    assert [name for name in again if again[name] != parallel[name]] == []
    assert res.exit_code == max(res.codes.values()) == 0                    # a clean tape: every stage ok
    for name in ("quicklook.txt", "state.parquet", "fast.parquet", "dme.parquet", "residuals.parquet",
                 "tiltdrift.json", "parity.parquet", "foorea-gyro2.csv", "report.html", "plots/yprgrf.png",
                 "plots/llplot.png", "plots/gtonyk.png", "plots/dmetoo.png"):
        assert (d / name).is_file(), name
    assert (d / "quicklook.txt").read_text().startswith("tape ")
    # the same products as the stage run on its own (make's rule: tetrad gtonyk DIR)
    alone = _copy_tape(simulated_flight("heli"), tmp_path / "alone")
    for argv in (["fltst", str(alone / "tape.tap"), "-o", str(alone)], ["dmetoo", str(alone)], ["gtonyk", str(alone)]):
        assert cli.main(argv) == 0
    capsys.readouterr()
    a, b = (json.loads((x / "tiltdrift.json").read_text()) for x in (d, alone))
    for doc in (a, b):
        doc.pop("folder", None)
        doc.pop("provenance", None)
    assert a == b
    # the command prints one line per stage and exits with the worst code; all up to date now
    assert cli.main(["run", str(d)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"tetrad run {d}: flight, 9 stages, 0 run on 2 processes, 9 up to date"
    assert [ln.split()[0] for ln in out[1:-1]] == list(chain.FLIGHT_STEPS)
    assert _files(d) == again


def test_a_laboratory_run_leaves_out_the_dme_stages_and_a_refusal_names_its_stage(simulated_flight, tmp_path):
    """The 70-s motion-table run: no DME stages; GTONYK against the rest position refuses
    so short a run (one 60-s sample), and the chain stops there, naming the stage."""
    d = _copy_tape(simulated_flight("lab2hz"), tmp_path / "lab")
    with pytest.raises(TetradError, match=r"^gtonyk: .*state.parquet: north position error: too few samples"):
        chain.run(d)
    assert (d / "plots" / "yprgrf.png").is_file()                     # the stages before it ran
    assert not (d / "dme.parquet").exists() and not (d / "plots" / "llplot.png").exists()


def test_a_folder_without_a_tape_is_one_line(tmp_path):
    with pytest.raises(TetradError, match=r"no tape.tap \(simulate a plan into it first"):
        chain.run(tmp_path)
