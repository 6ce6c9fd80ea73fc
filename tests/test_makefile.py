"""make is keyed by what made a flight folder: plan, seed and fault preset name the
folder, and the plan file and the simulator's sources are real prerequisites, so another
seed simulates again instead of printing the old results."""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import pytest

from tests.support.synthflight import PLANS

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="no make on this machine")


def _make(*args, question=False):
    cmd = ["make", "-C", str(ROOT), "-q" if question else "-n", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_a_flight_folder_is_named_by_plan_seed_and_faults(tmp_path):
    out = _make(f"OUT={tmp_path}", f"{tmp_path}/lab-sine-2hz-s3-harsh/tiltdrift.json").stdout
    assert f"simulate navsim/plans/lab-sine-2hz.toml -o {tmp_path}/lab-sine-2hz-s3-harsh --seed 3 --faults harsh" in out
    assert f"gtonyk {tmp_path}/lab-sine-2hz-s3-harsh --reference static --mode both" in out
    demo = _make(f"OUT={tmp_path}", "SEED=2", "FAULTS=none").stdout
    assert f"simulate navsim/plans/triangle.toml -o {tmp_path}/triangle-s2-none --seed 2 --faults none" in demo


def test_another_seed_simulates_again_and_an_edited_plan_too(tmp_path):
    plan = tmp_path / "plans" / "heli.toml"          # a custom plan, anywhere
    plan.parent.mkdir()
    plan.write_text(PLANS["heli"])
    out = tmp_path / "out"
    args = [f"OUT={out}", f"PLAN={plan}"]
    target = f"{out}/heli-s1-none/tape.tap"
    run = subprocess.run(["make", "-C", str(ROOT), *args, "FAULTS=none", target],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert f"simulate {plan} -o {out}/heli-s1-none --seed 1 --faults none" in run.stdout
    assert _make(*args, target, question=True).returncode == 0                 # up to date
    again = _make(*args, f"{out}/heli-s2-none/tape.tap").stdout                 # another seed
    assert f"simulate {plan} -o {out}/heli-s2-none --seed 2 --faults none" in again
    later = time.time() + 2
    os.utime(plan, (later, later))                                              # the plan edited
    assert _make(*args, target, question=True).returncode == 1
