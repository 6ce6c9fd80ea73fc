"""Flight plans: built-in plans, parsed extras, and one-line errors for bad plans."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from navsim import plans as plans_mod
from navsim.plans import DEFAULT_PLAN, TABLE_LIMIT_DEG, PlanError, builtin_plans, load_plan, plans_folder
from navsim.simulate import plan_text
from navsim.truth import build_trajectory
from pipeline.commands.simulate import build_parser
from tetradcore.errors import TetradError
from tetradcore.units import FT_M

FLIGHT_HEAD = """
name = "t"
date = "1979-08-14"
start_utc = "17:10:00"
aircraft = "UH-1H"
start = "MOFFETT-A"
[alignment]
duration_s = 60
heading_deg = 10
"""
LAB_HEAD = """
name = "l"
aircraft = "LAB"
start = "MOFFETT-A"
start_offset_m = [-380.0, -820.0]
[alignment]
duration_s = 60
"""
TAKEOFF = """
[[legs]]
type = "takeoff"
"""
LAND = """
[[legs]]
type = "land"
at = "MOFFETT-A"
"""


def _write(tmp_path, text, name="plan.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _error(tmp_path, text):
    p = _write(tmp_path, text)
    with pytest.raises(PlanError) as ei:
        load_plan(p)
    msg = str(ei.value)
    assert "\n" not in msg and isinstance(ei.value, TetradError)
    return msg.replace(str(p), "FILE")


def _help(monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")          # no line wrapping in the help
    return build_parser().format_help()


def test_builtin_plan_list_is_the_package_folder(monkeypatch):
    """The built-in plans are the TOML files of navsim/plans/, the default first, then
    sorted; simulate's help and the unknown-plan error list exactly them."""
    names = builtin_plans()
    stems = sorted(Path(str(e)).stem for e in plans_folder().iterdir() if e.name.endswith(".toml"))
    assert names[0] == DEFAULT_PLAN == "triangle"
    assert list(names[1:]) == sorted(names[1:]) and sorted(names) == stems
    assert {"enroute-crows", "moffett-local", "lab-static", "lab-sine-0.1hz", "lab-sine-2hz",
            "lab-sweep"} <= set(names)
    assert f"built-in plan name ({', '.join(names)}) or a TOML plan file" in _help(monkeypatch)
    with pytest.raises(PlanError, match=f"built-in plans: {', '.join(names)}\\)$"):
        load_plan("no-such-plan")


def test_plan_dropped_into_the_folder_is_built_in(tmp_path, monkeypatch):
    """A TOML file added to (a copy of) the package's plan folder is found by name."""
    folder = tmp_path / "plans"
    shutil.copytree(str(plans_folder()), folder)
    text = (folder / "lab-static.toml").read_text().replace('name = "lab-static"', 'name = "aaa-extra"')
    (folder / "aaa-extra.toml").write_text(text)
    (folder / "notes.txt").write_text("not a plan")
    monkeypatch.setattr(plans_mod, "plans_folder", lambda: folder)
    names = builtin_plans()
    assert names[:2] == ("triangle", "aaa-extra") and "notes" not in names
    plan = load_plan("aaa-extra")
    assert plan.name == "aaa-extra" and plan.source == "aaa-extra.toml"
    assert plan.legs == load_plan("lab-static").legs
    assert plan_text("aaa-extra") == text
    assert "(triangle, aaa-extra, enroute-crows," in _help(monkeypatch)


@pytest.mark.parametrize("name", builtin_plans())
def test_builtin_plans_load(name):
    plan = load_plan(name)
    assert plan.name == name and plan.legs
    if name.startswith("lab-"):
        assert plan.aircraft == "LAB" and plan.start_landmark is None
    else:
        assert plan.aircraft == "UH-1H" and plan.start_landmark == 1
        assert all(leg.params.get("alt_m", 0) < 5000 * FT_M for leg in plan.legs)
    assert plan.alignment.duration_s == 300


@pytest.mark.parametrize("name", ["enroute-crows", "moffett-local"])
def test_builtin_flights(name):
    traj = build_trajectory(load_plan(name), np.random.default_rng(0))
    tab = traj.to_truth_table(0.5)
    assert 1.0 <= traj.duration_s / 3600 <= 3.0
    assert tab["alt_m"].max() < 5000 * FT_M
    assert traj.marks and all(isinstance(n, int) for _, n in traj.marks)
    if name == "enroute-crows":
        assert {4, 6, 7, 8, 10, 11} <= {n for _, n in traj.marks}
        assert sum(s["type"] == "land" for s in traj.segments) == 4


@pytest.mark.parametrize("name", ["lab-static", "lab-sine-0.1hz", "lab-sine-2hz", "lab-sweep"])
def test_lab_profiles_within_table_limits(name):
    traj = build_trajectory(load_plan(name), None)
    tab = traj.to_truth_table(200.0 if name != "lab-static" else 1.0)
    yaw = (tab["heading_deg"] - np.rad2deg(load_plan(name).alignment.heading_rad) + 180) % 360 - 180
    for col in (tab["roll_deg"], tab["pitch_deg"], yaw):
        assert np.max(np.abs(col)) <= TABLE_LIMIT_DEG
    assert np.ptp(tab["alt_m"]) < 1e-6 and np.max(np.abs(tab["vn_mps"])) < 1e-6
    moving = {"lab-static": 0.0, "lab-sine-0.1hz": 10.0, "lab-sine-2hz": 1.0, "lab-sweep": 0.5}[name]
    assert abs(max(np.max(np.abs(c)) for c in (tab["roll_deg"], tab["pitch_deg"], yaw)) - moving) < 0.01


def test_plan_extras_parsed(tmp_path):
    text = FLIGHT_HEAD + """
[[runs]]
mode = "triad"
[[runs]]
mode = "tetrad"
[[fast]]
start_s = 0
decimation = 2
variables = ["GSUM1", "gpar"]
[failure]
kind = "bias"
sensor = "gyro"
index = 4
magnitude = 2.5
onset_s = 600
[sensor_errors]
gyro_arw_deg_per_rthr = 0.01
accel_bias_residual_ug = [10, 20, 30, 40]
[[sensor_errors.faults]]
kind = "erratic"
sensor = "accel"
index = 4
onset_s = 100
magnitude = 0.002
""" + TAKEOFF + LAND
    plan = load_plan(_write(tmp_path, text))
    assert [r.mode for r in plan.runs] == ["triad", "tetrad"]
    assert plan.fast[0].variables == ["gsum1", "gpar"] and plan.fast[0].decimation == 2
    f = plan.failure
    assert (f.kind, f.sensor, f.index, f.magnitude, f.onset_s) == ("bias", "gyro", 4, 2.5, 600.0)
    assert plan.sensor_errors == {"gyro_arw_deg_per_rthr": 0.01, "accel_bias_residual_ug": [10, 20, 30, 40]}
    assert plan.sensor_faults[0].kind == "erratic" and plan.sensor_faults[0].index == 4
    assert plan.start_utc_s == 17 * 3600 + 600
    from navsim.sensors import errors_for_plan

    e = errors_for_plan(plan)
    assert e.gyro_arw_deg_per_rthr == 0.01 and len(e.faults) == 1


CASES = [
    # the four cases
    (FLIGHT_HEAD + TAKEOFF + """
[[legs]]
type = "cruise"
to = "CALAVRAS"
speed_kt = 80
""" + LAND, "FILE: leg 2 (cruise): unknown landmark 'CALAVRAS' (known: MOFFETT-A, MOFFETT-B, MOFFETT-D, "
            "CROWS-AP, CROWS-L, CROWS-R, CROWS-MTR, CROWS-N, CROWS-P, CROWS-M, CROWS-TTR, CALAVERAS, "
            "SAN-ANTONIO, DEL-VALLE)"),
    (FLIGHT_HEAD + TAKEOFF + """
[[legs]]
type = "hover"
duration_s = -30
""" + LAND, "FILE: leg 2 (hover): 'duration_s' must be positive, got -30"),
    (FLIGHT_HEAD + TAKEOFF + """
[[legs]]
type = "cruise"
to = "CALAVERAS"
speed_kt = 0
""" + LAND, "FILE: leg 2 (cruise): 'speed_kt' must be positive, got 0"),
    (LAB_HEAD + """
[[legs]]
type = "sine"
axes = ["pitch"]
freq_hz = 0.5
amplitude_deg = 20
duration_s = 60
""", "FILE: leg 1 (sine): amplitude 20 deg exceeds the motion table's ±15 deg limit"),
    # more
    (LAB_HEAD + """
[[legs]]
type = "climb"
altitude_ft = 2000
""", "FILE: leg 1 (climb): leg type not available for the motion table (aircraft LAB) "
     "(allowed: static, sine, sweep)"),
    (FLIGHT_HEAD + TAKEOFF + """
[[legs]]
type = "loop"
""" + LAND, "FILE: leg 2: unknown leg type 'loop' (allowed: ground, takeoff, hover, climb, descend, "
            "cruise, turn360, land)"),
    (FLIGHT_HEAD + TAKEOFF + """
[[legs]]
type = "climb"
altitude_ft = 12000
""" + LAND, "FILE: leg 2 (climb): 'altitude_ft' = 12000 is above 10000"),
    (FLIGHT_HEAD + TAKEOFF + """
[[legs]]
type = "cruise"
to = "CALAVERAS"
speed_kt = 80
spead = 3
""" + LAND, "FILE: leg 2 (cruise): unknown key 'spead' (allowed: altitude_ft, elev_ft, lat_deg, lon_deg, "
            "mark, note, rate_fpm, speed_kt, station, to, type)"),
    (FLIGHT_HEAD.replace('"MOFFETT-A"', '"NOWHERE"') + TAKEOFF + LAND,
     "FILE: start: unknown landmark 'NOWHERE' (known: MOFFETT-A, MOFFETT-B, MOFFETT-D, CROWS-AP, CROWS-L, "
     "CROWS-R, CROWS-MTR, CROWS-N, CROWS-P, CROWS-M, CROWS-TTR, CALAVERAS, SAN-ANTONIO, DEL-VALLE)"),
    (FLIGHT_HEAD + "[failure]\nkind = \"bias\"\nsensor = \"gyro\"\nindex = 7\nmagnitude = 1\nonset_s = 1\n"
     + TAKEOFF + LAND, "FILE: [failure]: index must be 1-4, got 7"),
    (FLIGHT_HEAD + "[[fast]]\ndecimation = 1\nvariables = [" + ", ".join(['"gsum1"'] * 16) + "]\n"
     + TAKEOFF + LAND, "FILE: fast entry 1: 16 variables at decimation 1 need 704 words/s (limit 640)"),
    (FLIGHT_HEAD + "[[runs]]\nmode = \"quad\"\n" + TAKEOFF + LAND,
     "FILE: run 1: mode must be 'tetrad' or 'triad', got 'quad'"),
    (FLIGHT_HEAD + "[sensor_errors]\ngyro_arw = 1.0\n" + TAKEOFF + LAND,
     None),   # message lists the known names; checked by prefix below
    ("name = 'x'\nstart = \n", None),
]


@pytest.mark.parametrize("text,want", CASES)
def test_bad_plan_one_line(tmp_path, text, want):
    msg = _error(tmp_path, text)
    if want is not None:
        assert msg == want
    else:
        assert msg.startswith("FILE: ")
        assert ("unknown sensor-error parameter 'gyro_arw'" in msg) or ("not valid TOML" in msg)


def test_missing_file_and_sequence_errors(tmp_path):
    with pytest.raises(PlanError, match=r"nope.toml: no such plan file \(built-in plans: triangle, "):
        load_plan(tmp_path / "nope.toml")
    p = _write(tmp_path, FLIGHT_HEAD + """
[[legs]]
type = "cruise"
to = "CALAVERAS"
speed_kt = 80
""")
    with pytest.raises(PlanError) as ei:
        build_trajectory(load_plan(p), np.random.default_rng(0))
    assert str(ei.value) == f"{p}: leg 1 (cruise): the aircraft is on the ground (add a takeoff leg first)"
    p = _write(tmp_path, FLIGHT_HEAD + TAKEOFF + """
[[legs]]
type = "turn360"
at = "CALAVERAS"
""" + LAND, "turn.toml")
    with pytest.raises(PlanError) as ei:
        build_trajectory(load_plan(p), np.random.default_rng(0))
    assert str(ei.value).startswith(f"{p}: leg 2 (turn360): the aircraft is ")
    assert str(ei.value).endswith(" m from the turn point (add a cruise leg to it first)")
