"""The floor plan (docs/architecture.md) is checked, not hoped: import-linter's contracts
in pyproject.toml hold on the tree, and they fail when an upward import, a cycle or a
stage importing another stage is added (shown on a copy of the tree)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tetradcore", "tapeformat", "reference", "navsim", "pipeline")
LINT = [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; "
        "sys.exit(lint_imports_command())", "--no-cache"]


def _lint(root: Path, *contracts: str) -> subprocess.CompletedProcess:
    """lint-imports on the tree at ``root`` (only the contracts with these ids, if given)."""
    env = dict(os.environ, PYTHONPATH=str(root))
    args = [a for c in contracts for a in ("--contract", c)]
    return subprocess.run(LINT + args, cwd=root, env=env, capture_output=True, text=True, timeout=300)


def test_the_tree_keeps_every_contract():
    res = _lint(ROOT)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert "BROKEN" not in res.stdout


@pytest.fixture(scope="module")
def tree_copy(tmp_path_factory):
    """The packages and pyproject.toml copied to a temporary folder (no tests, no venv)."""
    dst = tmp_path_factory.mktemp("tree")
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.png", "*.parquet"))
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")
    return dst


@pytest.mark.parametrize("module, line, contract, named", [
    # floor 0 -> floor 3
    ("tetradcore/units.py", "import pipeline.cli", "floors", "pipeline.cli"),
    # siblings on floor 1
    ("tapeformat/words.py", "import reference.catalog", "floors", "reference.catalog"),
    # the navigator sees the truth
    ("navsim/cpu1/computer.py", "import navsim.truth.trajectory", "airborne", "navsim.truth.trajectory"),
    # a stage imports a stage
    ("pipeline/dmetoo.py", "import pipeline.gtonyk", "ground", "pipeline.gtonyk"),
    # the library imports a command
    ("pipeline/flightdir.py", "import pipeline.commands.args", "ground", "pipeline.commands.args"),
    # a cycle: calibration -> units -> calibration
    ("tetradcore/units.py", "import tetradcore.assembly.calibration", "acyclic", ".units -> .assembly"),
])
def test_an_added_forbidden_import_breaks_its_contract(tree_copy, module, line, contract, named):
    path = tree_copy / module
    original = path.read_text()
    try:
        path.write_text(original + f"\n{line}  # added by the architecture test\n")
        res = _lint(tree_copy, contract)
        assert res.returncode != 0, res.stdout[-3000:]
        assert "BROKEN" in res.stdout
        assert named in res.stdout                     # the report names the added import
    finally:
        path.write_text(original)
    assert _lint(tree_copy, contract).returncode == 0  # and the copy keeps it again without it
