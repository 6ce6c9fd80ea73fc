"""Hostile plan files are one line and exit 2, quickly: binary bytes, deep nesting, a
huge dotted key, too many runs, absurd error-budget values, an oversized file."""

from __future__ import annotations

import pytest

from navsim.plans import MAX_PLAN_BYTES, MAX_RUNS, plans_folder
from pipeline import cli

TRIANGLE = plans_folder().joinpath("triangle.toml").read_text()


def _hostile(kind: str) -> bytes:
    if kind == "binary":
        return bytes(range(256)) * 8
    if kind == "nested-arrays":
        return b"x = " + b"[" * 100_000 + b"]" * 100_000 + b"\n"
    if kind == "nested-tables":
        return b"x = " + b"{a = " * 50_000 + b"1" + b"}" * 50_000 + b"\n"
    if kind == "dotted-key":
        return (".".join(["a"] * 50_000) + " = 1\n").encode()
    if kind == "runs":
        return (TRIANGLE + "\n" + '[[runs]]\nmode = "tetrad"\n' * 1000).encode()
    if kind == "arw":
        return (TRIANGLE + "\n[sensor_errors]\ngyro_arw_deg_per_rthr = 1e300\n").encode()
    if kind == "big":
        return b"# " + b"x" * (MAX_PLAN_BYTES + 10) + b"\n"
    raise ValueError(kind)


EXPECT = {
    "binary": "not UTF-8 text",
    "nested-arrays": "nested deeper than",
    "nested-tables": "nested deeper than",
    "dotted-key": "a dotted key of more than",
    "runs": f"a tape holds at most {MAX_RUNS}",
    "arw": "'gyro_arw_deg_per_rthr' = 1e+300 is out of range",
    "big": "too large for a flight plan",
}


@pytest.mark.parametrize("kind", sorted(EXPECT))
def test_hostile_plan_is_one_line_exit_2(tmp_path, kind, capsys):
    plan = tmp_path / f"{kind}.toml"
    plan.write_bytes(_hostile(kind))
    assert cli.main(["simulate", str(plan), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and EXPECT[kind] in err and str(plan) in err, err
    assert not (tmp_path / "out" / "tape.tap").exists()


def test_plans_with_many_floats_on_a_line_and_dotted_tables_still_load(tmp_path):
    """The structure check counts key parts, not the decimal points of numbers."""
    from navsim.plans import load_plan

    plan = tmp_path / "ok.toml"
    plan.write_text(TRIANGLE + "\n[sensor_errors]\ngyro_sf_residual_ppm = [1.5, 2.5, 3.5, 4.5]\n"
                    "gyro_dither_hz = [378.5, 421.7, 383.1, 418.3]\n")
    assert load_plan(plan).sensor_errors["gyro_sf_residual_ppm"] == [1.5, 2.5, 3.5, 4.5]
