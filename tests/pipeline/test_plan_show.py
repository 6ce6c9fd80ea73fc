"""``tetrad plan show``: legs, durations, distances without simulating; and the plan
documentation (the plan files' comments, docs/navsim.md's keys and limits) checked
against the code."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest

from navsim import plans
from pipeline import cli
from pipeline.commands.plan import plan_table, view_plan
from reference import catalog
from tests.support.synthflight import PLANS
from tetradcore.errors import TetradError
from tetradcore.units import NMI_M

ROOT = Path(__file__).resolve().parents[2]
NAVSIM_MD = (ROOT / "docs" / "navsim.md").read_text(encoding="utf-8")


def _haversine_m(a, b) -> float:
    la1, lo1, la2, lo2 = map(math.radians, (a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg))
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2
    return 2 * 6_371_000.0 * math.asin(math.sqrt(h))


def test_a_short_plan_its_legs_and_the_png(tmp_path, capsys):
    plan = tmp_path / "heli.toml"
    plan.write_text(PLANS["heli"])
    png = tmp_path / "heli.png"
    assert cli.main(["plan", "show", str(plan), "-o", str(png)]) == 0
    out = capsys.readouterr().out
    view = view_plan(str(plan))
    assert out == plan_table(view) + f"\nwrote {png}\n"
    rows = {r.leg: r for r in view.rows}
    assert [r.type for r in view.rows] == ["alignment", "ground", "takeoff", "hover", "land"]
    assert rows[0].duration_s == pytest.approx(30.0, abs=0.1) and rows[1].duration_s == pytest.approx(10.0, abs=0.1)
    assert rows[3].duration_s == pytest.approx(60.0, abs=0.1)           # the hover's duration_s
    assert view.navigation_s == pytest.approx(sum(r.duration_s for r in view.rows[1:]), abs=0.2)
    assert view.distance_m < 200.0                                         # a hover stays put
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_a_bad_plan_is_one_line(tmp_path, capsys):
    plan = tmp_path / "bad.toml"
    plan.write_text(PLANS["heli"].replace('type = "hover"', 'type = "hovr"'))
    assert cli.main(["plan", "show", str(plan)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"tetrad plan: {plan}: leg 3: unknown leg type 'hovr'")
    assert cli.main(["plan", "list", "triangle"]) == 2
    assert "invalid choice: 'list'" in capsys.readouterr().err


@pytest.mark.slow
def test_triangle_leg_geometry_in_closed_form():
    view = view_plan("triangle")
    legs = {lg.index: lg for lg in view.plan.legs}
    for r in view.rows:
        if r.type == "turn360":     # 360 deg at rate_deg_s
            assert r.duration_s == pytest.approx(360.0 / math.degrees(legs[r.leg].params["rate_rad_s"]), rel=0.02)
    # the reservoir-to-reservoir cruise: turn exit to the next turn point, about the great circle
    calaveras, san_antonio = catalog.landmark("CALAVERAS"), catalog.landmark("SAN-ANTONIO")
    leg7 = next(r for r in view.rows if r.leg == 7)
    assert leg7.target == "SAN-ANTONIO"
    assert leg7.distance_m / NMI_M == pytest.approx(_haversine_m(calaveras, san_antonio) / NMI_M, abs=0.4)
    assert leg7.speed_mps == pytest.approx(legs[7].params["speed_mps"], rel=0.03)


# --- the plan documentation, checked against the code --------------------------------------

def _plan_files():
    folder = ROOT / "navsim" / "plans"
    return sorted(folder.glob("*.toml"))


@pytest.mark.slow
@pytest.mark.parametrize("path", _plan_files(), ids=lambda p: p.stem)
def test_each_plan_comment_states_its_duration_and_ceiling(path):
    text = path.read_text(encoding="utf-8")
    comment = " ".join(line.lstrip("# ") for line in text.splitlines() if line.startswith("#"))
    hours = re.search(r"About (\d+\.\d+) h of navigation", comment)
    ceiling = re.search(r"cruising at up to (\d+) ft", comment)
    assert not re.search(r"About \d+(\.\d)? h[,.]", comment), "a duration without its meaning"
    if hours is None and ceiling is None:
        pytest.skip("the comment states no duration or ceiling")
    if hours:
        view = view_plan(str(path))
        stated = float(hours.group(1))
        assert abs(view.navigation_s / 3600 - stated) <= 0.006, (view.navigation_s / 3600, stated)
    if ceiling:
        alts = [leg.get("altitude_ft", 0) for leg in tomllib.loads(text)["legs"]]
        assert max(alts) == int(ceiling.group(1))


def test_navsim_md_states_the_built_in_flights_durations():
    for name in ("triangle", "enroute-crows", "moffett-local"):
        stated = re.search(rf"`{name}` (\d+\.\d+) h", NAVSIM_MD)
        assert stated, name
        comment = (ROOT / "navsim" / "plans" / f"{name}.toml").read_text()
        assert f"About {stated.group(1)} h of navigation" in comment, name   # the same figure, checked above


def _allowed(doc_text: str, where: str) -> set[str]:
    """The keys the parser allows at a place: from its 'unknown key' message."""
    with pytest.raises(TetradError) as exc:
        plans.parse_plan(tomllib.loads(doc_text), "p.toml")
    msg = str(exc.value)
    assert msg.startswith(f"p.toml: {where}") and ": unknown key 'zz_unknown' (allowed: " in msg, msg
    return set(msg.split("(allowed: ")[1].rstrip(")").split(", "))


BASE = 'start = "MOFFETT-A"\n'
LEGS = {
    "ground": "duration_s = 10", "takeoff": "", "hover": "duration_s = 10", "climb": "altitude_ft = 100",
    "descend": "altitude_ft = 100", "cruise": 'to = "CALAVERAS"\nspeed_kt = 60', "turn360": 'at = "CALAVERAS"',
    "land": 'at = "MOFFETT-A"',
}
LAB_LEGS = {"static": "duration_s = 10", "sine": "freq_hz = 1\namplitude_deg = 1\nduration_s = 10", "sweep": ""}


def test_navsim_md_documents_every_key_the_parser_accepts():
    documented = set(re.findall(r"`\[*([a-z_0-9]+)\]*`", NAVSIM_MD))   # keys, and tables as `[name]`
    leg = '[[legs]]\ntype = "ground"\nduration_s = 5\n'
    places = {"top level": "zz_unknown = 1\n" + BASE + leg}
    for table in ("alignment", "vibration", "turbulence", "failure"):
        places[f"[{table}]"] = BASE + leg + f"[{table}]\nzz_unknown = 1\n"
    places["run 1"] = BASE + leg + "[[runs]]\nzz_unknown = 1\n"
    places["fast"] = BASE + leg + "[[fast]]\nzz_unknown = 1\n"
    keys = {where: _allowed(text, where) for where, text in places.items()}
    for typ, body in LEGS.items():
        keys[typ] = _allowed(BASE + f'[[legs]]\ntype = "{typ}"\n{body}\nzz_unknown = 1\n', f"leg 1 ({typ})")
    for typ, body in LAB_LEGS.items():
        keys[typ] = _allowed('aircraft = "LAB"\n' + BASE + f'[[legs]]\ntype = "{typ}"\n{body}\nzz_unknown = 1\n',
                             f"leg 1 ({typ})")
    documented.add("type")                      # the column the legs table is keyed by
    missing = {where: sorted(k - documented) for where, k in keys.items() if k - documented}
    assert missing == {}


@pytest.mark.parametrize(("leg", "key", "limit"), [
    ('type = "cruise"\nto = "CALAVERAS"\nspeed_kt = {v}', "speed_kt", plans.MAX_SPEED_KT),
    ('type = "climb"\naltitude_ft = {v}', "altitude_ft", plans.MAX_ALT_FT),
])
def test_navsim_md_states_the_speed_and_altitude_caps(leg, key, limit):
    unit = "kt" if key == "speed_kt" else "ft"
    const = "MAX_SPEED_KT" if key == "speed_kt" else "MAX_ALT_FT"
    stated = re.search(rf"at most (\d+) {unit} \(`{const}`", NAVSIM_MD)
    assert stated and float(stated.group(1)) == limit
    ok = BASE + "[[legs]]\ntype = \"ground\"\nduration_s = 5\n[[legs]]\ntype = \"takeoff\"\n[[legs]]\n"
    plans.parse_plan(tomllib.loads(ok + leg.format(v=limit)), "p.toml")
    with pytest.raises(TetradError, match=rf"'{key}' = {limit + 1:g} is above {limit:g}"):
        plans.parse_plan(tomllib.loads(ok + leg.format(v=limit + 1)), "p.toml")
