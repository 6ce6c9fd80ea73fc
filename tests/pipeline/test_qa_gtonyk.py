"""QA: ``gtonyk --reference static`` on a run that moved warns (exit 1), like velocity mode.

Found by running it on the triangle flight: "error growth 15.92 kn" and exit 0, with no
word that the static reference (the position at the start of navigation) is meaningless
for an aircraft that flew away from it.
"""

from __future__ import annotations

import json

import pandas as pd

from tests.pipeline.test_gtonyk import _run, _write_flight
from tetradcore.io import provenance, write_parquet


def _moving(tmp_path, add_ve_mps):
    _write_flight(tmp_path)
    st = pd.read_parquet(tmp_path / "state.parquet")
    st["ve_mps"] = st["ve_mps"] + add_ve_mps
    write_parquet(tmp_path / "state.parquet", {c: st[c].to_numpy() for c in st.columns},
                  {c: "1" for c in st.columns}, provenance("test", []))


def test_static_reference_on_a_moving_run_warns_exit_1(tmp_path, capsys):
    _moving(tmp_path, 40.0)                        # 78 knots
    rc, out, err = _run([tmp_path, "--reference", "static"], capsys)
    assert rc == 1
    assert err.count("\n") == 1
    head, _, rest = err.partition(" knots; ")
    assert head.startswith(f"tetrad gtonyk: warning: {tmp_path / 'state.parquet'}: the recorded speed reaches ")
    assert 77 <= int(head.rsplit(" ", 1)[1]) <= 82                # 40 m/s = 78 kn plus the model's velocity error
    assert rest.startswith("--reference static assumes the run stays at its starting position")
    doc = json.loads((tmp_path / "tiltdrift.json").read_text())
    assert len(doc["warnings"]) == 1 and doc["reference"] == "static"


def test_static_reference_on_a_static_run_is_clean(tmp_path, capsys):
    _moving(tmp_path, 0.0)
    rc, out, err = _run([tmp_path, "--reference", "static", "--mode", "both"], capsys)
    assert rc == 0 and err == ""
    assert json.loads((tmp_path / "tiltdrift.json").read_text())["warnings"] == []
