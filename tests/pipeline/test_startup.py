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
#: Commands whose help imports none of HEAVY (dmetoo, gtonyk and report read option
#: choices from their stage modules, which import them).
LIGHT = ("fltst", "yprgrf", "llplot", "mygraf", "foorea", "run", "warmup", "quicklook", "units", "catalog")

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
