"""The tetrad command: stage list, usage errors, error contract."""

import pytest

from pipeline import cli
from tetradcore.errors import TetradError


def test_help_lists_available_stages(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: tetrad STAGE")
    for name, _, text in cli.available_stages():
        assert f"  {name}" in out and text in out


def test_no_arguments_is_a_usage_error(capsys):
    assert cli.main([]) == 2


def test_unknown_stage(capsys):
    assert cli.main(["frobnicate"]) == 2
    assert capsys.readouterr().err.strip() == "tetrad: unknown stage 'frobnicate'; 'tetrad --help' lists the stages"


def test_user_error_is_one_line_exit_2(capsys):
    def stage(argv):
        raise TetradError("f.tap: byte 12: length word 2147483648 exceeds the 1024 bytes left")

    assert cli.run_stage(stage, [], "quicklook") == 2
    err = capsys.readouterr().err
    assert err == "tetrad quicklook: f.tap: byte 12: length word 2147483648 exceeds the 1024 bytes left\n"


def test_stage_parser_errors_raise_user_error():
    from pipeline.commands.args import StageParser

    p = StageParser("gtonyk")
    p.add_argument("--every", type=float)
    with pytest.raises(TetradError, match=r"argument --every: invalid float value: 'x' \(see 'tetrad gtonyk --help'\)"):
        p.parse_args(["--every", "x"])


def test_help_into_a_closed_pipe_is_quiet():
    import subprocess
    import sys

    proc = subprocess.run(
        f"{sys.executable} -m pipeline.cli --help | head -1", shell=True, capture_output=True, text=True
    )
    assert proc.stdout.startswith("usage: tetrad STAGE")
    assert "Traceback" not in proc.stderr
