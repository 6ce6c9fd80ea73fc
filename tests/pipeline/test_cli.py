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


# --- conventions, by introspection of every command's parser --------------------------------

import argparse  # noqa: E402
import importlib  # noqa: E402
import logging  # noqa: E402
import re  # noqa: E402
from pathlib import Path  # noqa: E402

from pipeline.commands.args import StageParser  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
COMMANDS = [(name, importlib.import_module(module)) for name, module, _ in cli.available_stages()]


def _options(parser):
    return {s for a in parser._actions for s in a.option_strings if a.help is not argparse.SUPPRESS}


@pytest.mark.parametrize(("name", "module"), COMMANDS, ids=[n for n, _ in COMMANDS])
def test_every_command_shares_the_conventions(name, module):
    p = module.build_parser()
    assert isinstance(p, StageParser) and p.prog == f"tetrad {name}"
    assert {"-h", "-v", "--verbose", "-q", "--quiet", "--version"} <= _options(p)
    # output option: -o/--out, and nothing else spelled --output
    outs = [a for a in p._actions if a.dest == "out" and a.help is not argparse.SUPPRESS]
    assert all(set(a.option_strings) == {"-o", "--out"} for a in outs)
    assert "--output" not in _options(p)
    # the files it reads and writes, from the module's tables, at the end of the help
    assert module.READS and module.WRITES
    text = p.format_help()
    assert text.endswith("\n".join(["reads:", *(f"  {r}" for r in module.READS), "writes:",
                                    *(f"  {w}" for w in module.WRITES)]) + "\n")
    assert not re.search(r"``|:(func|class|mod|data|attr):`", text), "raw reStructuredText in the help"


def test_old_output_spellings_still_work():
    from pipeline.commands import fltst, yprgrf

    assert fltst.build_parser().parse_args(["t.tap", "--output", "D"]).out == "D"
    assert yprgrf.build_parser().parse_args(["D", "--output", "x.png"]).out == "x.png"
    assert "--output" not in yprgrf.build_parser().format_help()


def test_simulate_defaults_are_makes():
    from pipeline.commands import simulate

    make = (ROOT / "Makefile").read_text()
    seed = re.search(r"^SEED \?= (\S+)$", make, re.M).group(1)
    faults = re.search(r"^FAULTS \?= (\S+)$", make, re.M).group(1)
    args = simulate.build_parser().parse_args(["triangle", "-o", "x"])
    assert (str(args.seed), args.faults) == (seed, faults)
    text = " ".join(simulate.build_parser().format_help().split())
    assert f"(default {seed}, as make's SEED)" in text and f"(default {faults}, as make's FAULTS)" in text


def test_quicklook_help_is_plain_text():
    from pipeline.commands import quicklook

    text = quicklook.build_parser().format_help()
    assert "``" not in text and "--hex dumps records" in " ".join(text.split())


def test_verbose_and_quiet_set_the_logging_level():
    from pipeline.commands import llplot

    root = logging.getLogger()
    before = root.level
    try:
        for argv, level in ((["D"], logging.WARNING), (["D", "-v"], logging.INFO), (["D", "-vv"], logging.DEBUG),
                            (["D", "-q"], logging.ERROR)):
            llplot.build_parser().parse_args(argv)
            assert root.level == level, argv
    finally:
        root.setLevel(before)


def test_version_is_listed_and_printed(capsys):
    from tetradcore import __version__

    cli.main(["--help"])
    assert "  --version   the version of tetrad" in capsys.readouterr().out
    assert cli.main(["--version"]) == 0 and capsys.readouterr().out == f"tetrad {__version__}\n"
    with pytest.raises(SystemExit) as exc:             # every command's own --version
        importlib.import_module("pipeline.commands.catalog").build_parser().parse_args(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out == f"tetrad {__version__}\n"


@pytest.mark.parametrize("shell", cli.SHELLS)
def test_completion_script_names_every_command(shell, capsys):
    assert cli.main(["completion", shell]) == 0
    script = capsys.readouterr().out
    for name, _, _ in cli.available_stages():
        assert name in script
    assert "--faults" in script and "describe" in script
    if shell == "bash":
        assert script.rstrip().endswith("-F _shtab_tetrad tetrad")
    else:
        assert script.startswith("#compdef tetrad")


def test_completion_without_a_shell_is_a_usage_error(capsys):
    assert cli.main(["completion", "fish"]) == 2
    assert capsys.readouterr().err == "tetrad completion: name one shell: tetrad completion bash|zsh\n"


def test_describe_is_an_alias_of_units():
    assert cli.ALIASES == {"describe": "units"}
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert sub.choices["describe"] is sub.choices["units"]


def test_docs_files_md_lists_every_file_a_stage_writes_into_a_flight_folder():
    files_md = (ROOT / "docs" / "files.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"`([\w.<>*-]+\.(?:parquet|json|txt|csv|html|tap|toml))`", files_md))
    for name, module in COMMANDS:
        for entry in module.WRITES:
            for part in re.sub(r"\([^)]*\)", "", entry).split(","):
                part = part.strip()
                if part.startswith("DIR/") and not part.startswith("DIR/plots/"):
                    assert part[len("DIR/"):] in documented, (name, part)


def test_the_console_script_exits_with_main_s_code_and_the_collector_frozen(monkeypatch):
    """``tetrad`` is :func:`cli.entry`: main's exit code, and gc frozen first (the
    interpreter's shutdown then skips its last collection over every library's objects)."""
    import gc
    import tomllib
    from pathlib import Path

    from pipeline import cli as cli_mod

    project = tomllib.loads((Path(cli_mod.__file__).parents[1] / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["tetrad"] == "pipeline.cli:entry"
    monkeypatch.setattr(cli_mod, "main", lambda: 3)
    gc.unfreeze()
    try:
        with pytest.raises(SystemExit) as done:
            cli_mod.entry()
        assert done.value.code == 3 and gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
