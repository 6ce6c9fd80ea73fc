"""make is keyed by what made a flight folder: plan, seed and fault preset name the
folder, and the plan file and the simulator's sources are real prerequisites, so another
seed simulates again instead of printing the old results.  Also: ``make lab`` (JupyterLab
with the venv's kernel), the flight report in the demo, and the README's "your own
flight" walk-through, run as written.

The runs that execute make use this checkout's code through the running interpreter
(``TETRAD="python -m pipeline.cli"``) and a fresh venv stamp, so that they neither build a
venv nor run another checkout's installed ``tetrad``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.support.synthflight import PLANS

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="no make on this machine")


def _make(*args, question=False):
    cmd = ["make", "-C", str(ROOT), "-q" if question else "-n", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def _this_checkout(tmp_path) -> list[str]:
    """make variables that run this checkout's code with the running interpreter, no venv build."""
    stamp = tmp_path / "venv-stamp"
    stamp.touch()
    pyproject = (ROOT / "pyproject.toml").stat().st_mtime
    while time.time() <= pyproject:              # newer than pyproject.toml, never in the future
        time.sleep(0.05)                         # (a stamp ahead of the clock makes every output out of date)
    now = time.time()
    os.utime(stamp, (now, now))
    return [f"STAMP={stamp}", f"WARM_STAMP={stamp}", f"TETRAD={sys.executable} -m pipeline.cli"]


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
    args = [f"OUT={out}", f"PLAN={plan}", *_this_checkout(tmp_path)]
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


def test_make_lab_installs_the_lab_extra_and_starts_jupyterlab_on_the_notebooks(tmp_path):
    fresh = tmp_path / "lab-stamp"                 # as on a clone where the extra is not installed yet
    out = _make(f"LAB_STAMP={fresh}", "lab").stdout
    assert "-m pip install -q -e '.[test,lab]'" in out
    assert "\n.venv/bin/jupyter lab --notebook-dir=notebooks\n" in out
    fresh.touch()
    later = time.time() + 60                       # installed after the venv (stamped at +5 s)
    os.utime(fresh, (later, later))
    again = _make(f"LAB_STAMP={fresh}", *_this_checkout(tmp_path)[:2], "lab").stdout
    assert "pip install" not in again and "jupyter lab --notebook-dir=notebooks" in again


def test_the_notebooks_kernel_is_the_venvs():
    from jupyter_client.kernelspec import KernelSpecManager

    specs = KernelSpecManager().find_kernel_specs()
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        name = json.loads(nb.read_text())["metadata"]["kernelspec"]["name"]
        assert name in specs, (nb.name, name)
        spec = KernelSpecManager().get_kernel_spec(name)
        # jupyter runs a kernel whose argv[0] is "python" with its own interpreter: the venv's
        assert spec.argv[0] in ("python", "python3", sys.executable), spec.argv
        assert Path(sys.prefix) in Path(specs[name]).parents or spec.argv[0] == sys.executable


def test_the_demo_writes_the_report_and_prints_its_path(tmp_path):
    """The demo: the tape's rule, then one ``tetrad run`` over the folder (every stage, the
    report included), not one process per stage."""
    out = _make(f"OUT={tmp_path}", *_this_checkout(tmp_path)).stdout
    folder = f"{tmp_path}/triangle-s1-typical"
    assert f"-m pipeline.cli simulate navsim/plans/triangle.toml -o {folder}" in out
    assert f"-m pipeline.cli run {folder} || test $? -eq 1" in out
    assert [ln for ln in out.splitlines() if "-m pipeline.cli " in ln and " simulate " not in ln] == [
        f"{sys.executable} -m pipeline.cli run {folder} || test $? -eq 1"]
    assert f'echo "flight report (open in a browser): {folder}/report.html"' in out


def _rules(tmp_path, target: str) -> dict[str, list[str]]:
    """make's prerequisites of every file it would make for ``target`` in a fresh folder
    (its database after a dry run), names relative to the folder and to the checkout."""
    db = subprocess.run(["make", "-C", str(ROOT), "-pn", f"OUT={tmp_path}", *_this_checkout(tmp_path), target],
                        capture_output=True, text=True, timeout=120).stdout
    folder = f"{tmp_path}/triangle-s1-typical/"
    rules = {}
    for line in db.splitlines():
        if line.startswith(folder) and ":" in line and not line.startswith(folder + "%"):
            name, _, prereqs = line.partition(":")
            rules[name.removeprefix(folder)] = [p.removeprefix(folder) for p in prereqs.split()]
    return rules


def test_tetrad_runs_table_is_the_makefiles_rules(tmp_path):
    """One graph: every file a stage's pattern rule makes is an output of that stage in
    pipeline.chain.STAGES, its folder prerequisites are the stage's inputs, and its code
    prerequisites the stage's code files; so `make out/X/...` and `tetrad run` agree on
    what is up to date."""
    from pipeline import chain

    rules = _rules(tmp_path, f"{tmp_path}/triangle-s1-typical/report.html")
    made = {o: s for s in chain.STAGES for o in s.outputs}
    folder_files = {o for s in chain.STAGES for o in s.outputs} | {"tape.tap", "truth.parquet"}
    prereqs_of: dict[str, set[str]] = {}                   # a rule of several targets lists them once
    for target, prereqs in rules.items():
        if target not in ("tape.tap", "truth.parquet"):      # the simulation's rule
            prereqs_of.setdefault(made[target].name, set()).update(prereqs)
    for name, prereqs in prereqs_of.items():
        stage = chain.BY_NAME[name]
        files = {p for p in prereqs if p in folder_files}
        assert files <= set(chain.inputs_of(stage, chain.STAGES)) | {"tape.tap"}, (name, files)
        code = sorted(prereqs - folder_files)
        assert code == sorted(str(f.relative_to(ROOT)) for f in chain._source_files(stage)), name
    stages_with_rules = set(prereqs_of)
    assert stages_with_rules == set(chain.FLIGHT_STEPS)
    # the report's rule lists a product of every other stage
    assert {made[p].name for p in rules["report.html"] if p in made} == set(chain.FLIGHT_STEPS) - {"report"}


def _readme_walkthrough():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Your own flight", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^( *)```(\w*)\n(.*?)^\1```", section, re.S | re.M)
    plan = next(textwrap.dedent(body) for _, lang, body in blocks if lang == "toml")
    commands = [textwrap.dedent(body).strip() for _, lang, body in blocks if lang == ""]
    return section, plan, commands


@pytest.mark.slow
def test_the_readme_walkthrough_as_written(tmp_path):
    """The README's "your own flight", step by step: the plan as printed, its commands as
    printed (the output folder moved into tmp; this checkout's code), the files it names."""
    section, plan_text, commands = _readme_walkthrough()
    assert commands == [".venv/bin/tetrad plan show myplan.toml -o myplan.png", "make PLAN=myplan.toml"]
    work = tmp_path / "repo"
    work.mkdir()
    (work / "myplan.toml").write_text(plan_text)
    # step 2: plan show (".venv/bin/tetrad" is this checkout's CLI)
    show = subprocess.run([sys.executable, "-m", "pipeline.cli", *commands[0].split()[1:]], cwd=work,
                          capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert show.returncode == 0, show.stderr
    assert "navigation time" in show.stdout and (work / "myplan.png").stat().st_size > 10_000
    # step 3: make PLAN=myplan.toml, from the folder holding the plan
    out = tmp_path / "out"
    args = [f"PLAN={work / 'myplan.toml'}", f"OUT={out}", *_this_checkout(tmp_path)]
    run = subprocess.run(["make", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stderr[-2000:]
    folder = "myplan-s1-typical"
    assert f"`out/{folder}/`" in section and f"`out/{folder}/report.html`" in section
    assert (out / "myplan").resolve() == (out / folder).resolve()          # out/myplan links to it
    assert f"flight report (open in a browser): {out / folder / 'report.html'}" in run.stdout
    # make again: the one `tetrad run` finds every stage up to date, and the stages' own
    # rules agree (tetrad run and `make out/X/tiltdrift.json` do not fight)
    again = subprocess.run(["make", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "9 stages, 0 run on 2 processes, 9 up to date" in again.stdout, again.stdout
    for product in ("quicklook.txt", "state.parquet", "plots/yprgrf.png", "residuals.parquet", "plots/llplot.png",
                    "tiltdrift.json", "parity.parquet", "foorea-gyro2.csv", "report.html"):
        assert _make(*args, str(out / folder / product), question=True).returncode == 0, product
    page = (out / folder / "report.html").read_text(encoding="utf-8")
    assert "MY-790904" in page and page.count("data:image/png;base64,") >= 6
    # step 4: the notebook cell the README names exists as written
    nb = json.loads((ROOT / "notebooks" / "01-explore-a-flight.ipynb").read_text())
    assert 'FLIGHT = REPO / "out" /' in "".join(nb["cells"][1]["source"])
    assert "make lab" in section and "01-explore-a-flight.ipynb" in section


def test_the_numba_warmup_runs_once_per_venv_after_it_is_built(tmp_path):
    """A fresh clone: the venv is built, then `tetrad warmup` compiles the kernels into their
    cache, before the first simulation and before the tests; with its stamp present, never again."""
    stamp, warm = tmp_path / "venv-stamp", tmp_path / "warm-stamp"
    args = [f"STAMP={stamp}", f"WARM_STAMP={warm}", f"OUT={tmp_path}"]
    for goal in ("demo", "test", "bench"):
        out = _make(*args, goal).stdout
        assert "pip install -q -e '.[test]'" in out, goal
        assert out.index("pip install -q -e") < out.index("tetrad warmup") < out.index(
            "tetrad simulate" if goal == "demo" else "-m pytest -n 2" if goal == "test" else "python bench/all.py"), goal
        assert f"touch {warm}" in out
    stamp.touch()
    warm.touch()
    later = time.time() + 60          # the venv rebuilt after the warm-up: no second warm-up
    os.utime(stamp, (later, later))
    assert "warmup" not in _make(*args, "test").stdout
    ignored = (ROOT / ".gitignore").read_text().split()
    assert {"__pycache__/", "*.nbi", "*.nbc"} <= set(ignored)   # numba's cache files are never committed
