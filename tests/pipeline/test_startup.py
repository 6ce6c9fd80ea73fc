"""Start-up: the top-level help and ``tetrad STAGE --help`` import no heavy library (numpy's
0.2 s at most), so they answer in a fraction of a second; the stage's libraries are imported
when there is work."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("pandas", "pyarrow", "numba", "matplotlib", "scipy", "bokeh", "dask", "distributed")
#: Commands whose help imports none of HEAVY (report reads its option choices from its
#: stage module, which imports them).
LIGHT = ("fltst", "yprgrf", "llplot", "mygraf", "foorea", "run", "warmup", "quicklook", "units", "catalog",
         "dmetoo", "gtonyk")

PROBE = """
import contextlib, io, json, sys
from pipeline import cli
out = {}
for argv in json.loads(sys.argv[1]):
    before = set(sys.modules)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            cli.main(argv)
        except SystemExit:
            pass
    out[" ".join(argv)] = sorted({m.split(".")[0] for m in set(sys.modules) - before})
print(json.dumps(out))
"""


def test_help_imports_no_heavy_library():
    argvs = [["--help"]] + [[name, "--help"] for name in LIGHT]
    res = subprocess.run([sys.executable, "-c", PROBE, json.dumps(argvs)], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr
    imported = json.loads(res.stdout)
    for argv, mods in imported.items():
        assert not set(mods) & set(HEAVY), (argv, sorted(set(mods) & set(HEAVY)))


def test_option_defaults_are_the_stages_own():
    """pipeline.options holds the values the help shows; the stages and the library use them."""
    from pipeline import dmetoo, gtonyk, options
    from pipeline.commands import dmetoo as dmetoo_cmd
    from pipeline.commands import gtonyk as gtonyk_cmd
    from reference.multilat import EpochConfig

    assert options.DMETOO_WINDOW_S == EpochConfig.window_s
    assert dmetoo_cmd.STAGE == dmetoo.STAGE and gtonyk_cmd.STAGE == gtonyk.STAGE
    assert dmetoo.METHODS == options.DMETOO_METHODS
    assert (gtonyk.MODES, gtonyk.MODELS, gtonyk.REFERENCES) == (options.GTONYK_MODES, options.GTONYK_MODELS,
                                                               options.GTONYK_REFERENCES)


def test_a_command_process_runs_openblas_on_one_thread_unless_told():
    code = "import os, pipeline.commands; print(os.environ['OPENBLAS_NUM_THREADS'])"
    env = {k: v for k, v in __import__("os").environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.split() == ["1"]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env | {"OPENBLAS_NUM_THREADS": "3"}, check=True)
    assert out.stdout.split() == ["3"]
    # the library alone sets nothing
    lib = subprocess.run([sys.executable, "-c", "import os, pipeline.fltst; print(os.environ.get('OPENBLAS_NUM_THREADS'))"],
                         capture_output=True, text=True, env=env, check=True)
    assert lib.stdout.strip() == "None"
