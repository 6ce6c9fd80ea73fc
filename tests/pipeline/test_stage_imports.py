"""Start-up: each stage module imports only the libraries its work needs, and FLTST's
decode of a clean tape imports no pandas, scipy.ndimage or matplotlib.

Each check runs in a fresh interpreter (``sys.modules`` of this one holds everything the
other tests imported).  The heavy libraries cost 0.3-0.8 s of CPU each to import
(pandas, numba, scipy's subpackages, matplotlib); a stage that does not use one must not
pay for it at start-up.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: module -> libraries (top-level names, or a scipy subpackage) its import must not load
NOT_IMPORTED = {
    "pipeline.fltst": ("pandas", "numba", "llvmlite", "scipy", "matplotlib"),
    "pipeline.faultstudy": ("pandas", "numba", "llvmlite", "scipy", "matplotlib"),
    "pipeline.quicklook": ("pandas", "pyarrow", "numba", "scipy", "matplotlib"),
    "tetradcore.earth": ("numba", "llvmlite", "pandas"),
    "tetradcore.io": ("pandas", "numba"),
    "pipeline.tables": ("pandas", "numba"),
    # the reference's kernels compile on first use (tetradcore.jit), pandas and scipy.special
    # are imported by the functions that use them
    "reference.multilat": ("numba", "llvmlite", "pandas", "scipy"),
    "reference.smoother": ("numba", "llvmlite", "pandas", "scipy"),
    "reference.readings": ("numba", "pandas", "scipy"),
    "pipeline.gtonyk": ("numba", "llvmlite", "pandas", "scipy", "matplotlib"),
    "pipeline.dmetoo": ("numba", "llvmlite", "pandas", "scipy", "matplotlib"),
}

PROBE = """
import json, sys
import {module}
print(json.dumps(sorted(sys.modules)))
"""


def _loaded(code: str, *args: str) -> set[str]:
    res = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr
    return set(json.loads(res.stdout.strip().splitlines()[-1]))


def _hits(mods: set[str], libraries) -> list[str]:
    return sorted(lib for lib in libraries if any(m == lib or m.startswith(lib + ".") for m in mods))


@pytest.mark.parametrize("module", sorted(NOT_IMPORTED))
def test_stage_module_imports_no_library_it_does_not_use(module):
    assert _hits(_loaded(PROBE.format(module=module)), NOT_IMPORTED[module]) == []


RUN = """
import json, sys
from pipeline import fltst
from tests.support.fltst_tapes import RunSpec, write_run_tape
write_run_tape(sys.argv[1] + "/t.tap", (RunSpec(n_align=5, n_nav=60, marks={30.0: 4}),))
before = set(sys.modules)
res = fltst.run(sys.argv[1] + "/t.tap", sys.argv[1] + "/out")
assert res.exit_code == 0, res.lines
print(json.dumps(sorted(set(sys.modules) - before)))
"""


def test_fltst_decode_of_a_clean_tape_imports_no_pandas_scipy_ndimage_or_matplotlib(tmp_path):
    """The decode writes parquet through pyarrow (whose ``pa.array`` would import pandas),
    repairs the raw sums with numpy (no scipy.ndimage) and draws nothing."""
    new = _loaded(RUN, str(tmp_path))
    assert _hits(new, ("pandas", "scipy.ndimage", "matplotlib")) == []
    assert (tmp_path / "out" / "fast.parquet").exists()
