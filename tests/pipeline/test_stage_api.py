"""Every stage as ``run(folder, *, options) -> Result`` under a thin command.

For each stage: ``python -m pipeline.commands.STAGE --help`` prints the usage and exits 0;
``pipeline.STAGE.run`` with plain keyword arguments returns its Result dataclass, whose
text is exactly what ``pipeline.commands.STAGE.main`` prints; and a missing folder, a file
given as the folder, or a missing input file reads the same in every stage.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import importlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import cli, dmetoo, foorea, gtonyk, llplot, mygraf, quicklook, report, yprgrf

ROOT = Path(__file__).resolve().parents[2]
STAGES = ("quicklook", "yprgrf", "dmetoo", "llplot", "gtonyk", "mygraf", "foorea", "report")
FOLDER_STAGES = STAGES[1:]


@pytest.mark.parametrize("stage", STAGES)
def test_command_module_prints_help_and_exits_0(stage):
    proc = subprocess.run([sys.executable, "-m", f"pipeline.commands.{stage}", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: tetrad {stage} ")


def test_command_module_usage_error_is_one_line_exit_2():
    proc = subprocess.run([sys.executable, "-m", "pipeline.commands.dmetoo", "DIR", "--method", "bogus"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("tetrad dmetoo: argument --method: invalid choice")


@pytest.fixture(scope="module")
def folder(simulated_flight, tmp_path_factory):
    """A copy of the short simulated helicopter flight (tape, STATE, FAST, header, truth),
    with DMETOO's residuals for GTONYK."""
    d = tmp_path_factory.mktemp("api") / "heli"
    shutil.copytree(simulated_flight("heli"), d)
    dmetoo.run(d)
    return d


#: stage -> (the command line after the stage name, the same as run's keyword arguments).
CASES = {
    "quicklook": (["--every", "20", "--limit", "3"], {"every": 20, "limit": 3}),
    "yprgrf": (["--start", "0"], {"start_s": 0.0}),
    "dmetoo": (["--method", "epoch"], {"method": "epoch"}),
    "llplot": ([], {}),
    "gtonyk": (["--reference", "truth", "--every", "10"], {"reference": "truth", "every_s": 10.0}),
    "mygraf": (["--window", "20"], {"window_frames": 20}),
    "foorea": (["--channel", "gyro4", "--peaks", "3"], {"channel": "gyro4", "peaks": 3}),
    "report": (["--max-points", "500"], {"max_points": 500}),
}
MODULES = {"quicklook": quicklook, "yprgrf": yprgrf, "dmetoo": dmetoo, "llplot": llplot, "gtonyk": gtonyk,
           "mygraf": mygraf, "foorea": foorea, "report": report}


def _written_patterns(command) -> list[str]:
    """The file patterns of a command's WRITES table, relative to DIR (``<x>`` and ``*`` match anything)."""
    out = []
    for entry in command.WRITES:
        for part in re.sub(r"\([^)]*\)", "", entry).split(","):
            part = part.strip()
            if part.startswith("DIR/"):
                out.append(re.sub(r"<[^>]+>", "*", part[len("DIR/"):]))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("stage", STAGES)
def test_run_returns_the_result_whose_text_main_prints(stage, folder, capsys):
    options, kwargs = CASES[stage]
    target = folder / "tape.tap" if stage == "quicklook" else folder
    result = MODULES[stage].run(target, **kwargs)
    assert dataclasses.is_dataclass(result) and type(result).__name__ == f"{stage.capitalize()}Result"
    assert isinstance(result.exit_code, int) and result.degraded == (result.exit_code == 1)
    assert all(Path(p).exists() for p in result.paths.values())
    if stage != "quicklook":
        assert result.paths                                      # every folder stage writes something
    capsys.readouterr()
    command = importlib.import_module(f"pipeline.commands.{stage}")
    code = command.main([str(target), *options])
    out, err = capsys.readouterr()
    assert code == result.exit_code
    assert (out, err) == (result.stdout, result.stderr)
    # what it wrote is what its help says it writes
    patterns = _written_patterns(command)
    for path in result.paths.values():
        rel = str(Path(path).relative_to(folder))
        assert any(fnmatch.fnmatch(rel, pat) for pat in patterns), (stage, rel, patterns)


def test_run_result_figures(folder):
    """The Result holds the figures the command prints, not only the text."""
    g = gtonyk.run(folder, reference="truth", every_s=10.0)
    assert f"error growth {g.error_growth_knots:.2f} ± {g.error_growth_sigma_knots:.2f} kn" in g.stdout
    assert f"north drift {g.north_drift_deg_per_hr:+.4f} deg/hr" in g.stdout
    f = foorea.run(folder, peaks=2)
    assert len(f.peaks) <= 2 and f.stdout.splitlines()[-len(f.peaks) - 1] == f"{f.label}: {f.spectrum}"
    q = quicklook.run(folder / "tape.tap", limit=1)
    assert q.runs >= 1 and f"records: used {q.counts['used']}," in q.stdout


def _err_line(capsys, stage, path):
    assert cli.main([stage, str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"tetrad {stage}: ")
    return err[len(f"tetrad {stage}: "):].rstrip("\n")


def test_missing_folder_reads_the_same_in_every_stage(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    want = f"{missing}: no such flight folder (run 'tetrad fltst TAPE -o {missing}' first)"
    assert {stage: _err_line(capsys, stage, missing) for stage in FOLDER_STAGES} == dict.fromkeys(FOLDER_STAGES, want)


def test_a_file_for_the_folder_reads_the_same_in_every_stage(tmp_path, capsys):
    path = tmp_path / "state.parquet"
    path.write_bytes(b"not a folder")
    msgs = {stage: _err_line(capsys, stage, path) for stage in FOLDER_STAGES}
    assert set(msgs.values()) == {f"{path}: not a flight folder but a file (a flight folder is what "
                                  "'tetrad fltst TAPE -o DIR' writes)"}


def test_missing_input_file_names_the_file_and_the_command_that_writes_it(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    need = {"yprgrf": "state.parquet", "dmetoo": "state.parquet", "llplot": "state.parquet",
            "gtonyk": "residuals.parquet", "mygraf": "fast.parquet", "foorea": "fast.parquet",
            "report": "state.parquet"}
    for stage, name in need.items():
        writer = "tetrad dmetoo" if name == "residuals.parquet" else "tetrad fltst"
        assert _err_line(capsys, stage, empty).startswith(f"{empty / name}: no such file (run '{writer}' first"), stage
