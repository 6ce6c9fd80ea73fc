"""tetrad warmup: it knows every cached numba kernel of the project and leaves them compiled."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pipeline import cli, warmup

ROOT = Path(__file__).resolve().parents[2]


def _modules_with_cached_kernels() -> set[str]:
    found = set()
    for pkg in ("tetradcore", "tapeformat", "reference", "navsim", "pipeline"):
        for path in (ROOT / pkg).rglob("*.py"):
            if re.search(r"^@(numba\.)?njit\((.*\b)?cache=True", path.read_text(encoding="utf-8"), re.M):
                parts = path.relative_to(ROOT).with_suffix("").parts
                found.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return found


def test_the_list_names_every_module_with_a_cached_kernel():
    assert set(warmup.KERNEL_MODULES) == _modules_with_cached_kernels()


def test_kernels_are_found_once_each_and_callees_are_told_apart():
    found = warmup.kernels()
    names = [n for n, _ in found]
    assert len(names) == len(set(names)) and len({id(d) for _, d in found}) == len(found)
    assert {n.rsplit(".", 1)[0] for n in names} == set(warmup.KERNEL_MODULES)
    assert "tetradcore.earth.radii_m" in names and "tetradcore.earth.radii_m_nb" not in names   # an alias
    by_name = dict(found)
    inner = warmup._callees(found)
    assert id(by_name["reference.smoother._predict"]) in inner            # kalman_rts calls it
    assert id(by_name["reference.smoother.kalman_rts"]) not in inner


def test_warmup_help_is_cheap_and_names_what_it_writes(capsys):
    with pytest.raises(SystemExit):
        cli.main(["warmup", "--help"])
    assert "numba's cache" in capsys.readouterr().out


@pytest.mark.slow
def test_the_warmup_leaves_every_kernel_on_the_reductions_path_compiled(capsys):
    assert cli.main(["warmup"]) == 0
    text = capsys.readouterr().out
    res = warmup.run()                       # a second run in the same process: nothing new to compile
    assert res.exit_code == 0 and not res.stderr
    for k in res.kernels:
        assert k.writable, k
        assert k.signatures or k.inner or k.name in text.rsplit("compiled by their first caller): ", 1)[-1], k
    assert any(k.name == "pipeline.fastrepair._rolling_median_kernel" and k.signatures for k in res.kernels)
    assert any(k.name == "reference.smoother.kalman_rts_lean" and k.signatures for k in res.kernels)   # DMETOO's smoother
