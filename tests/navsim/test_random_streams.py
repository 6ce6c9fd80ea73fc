"""navsim.simulate.random_streams: independent draws per plan, per run and per part."""

import numpy as np
import pytest

from navsim.simulate import RANDOM_PARTS, random_streams, simulate, stable_hash
from tetradcore.io import read_provenance

PLAN = """
name = "{name}"
date = "1979-08-14"
start_utc = "17:00:00"
aircraft = "UH-1H"
flight = "STREAMS"
start = "MOFFETT-A"

[alignment]
duration_s = 60
heading_deg = 60

[[runs]]
mode = "tetrad"

[[legs]]
type = "ground"
duration_s = 10

[[legs]]
type = "takeoff"
hover_ft = 10

[[legs]]
type = "cruise"
lat_deg = 37.44
lon_deg = -122.02
speed_kt = 70
altitude_ft = 800

[[legs]]
type = "land"
at = "MOFFETT-A"
approach_kt = 50
duration_s = 20
"""


def _first(streams):
    runs, tape = streams
    return [[float(r[p].random()) for p in RANDOM_PARTS] for r in runs], float(tape.random())


def test_streams_are_reproducible_and_independent():
    assert stable_hash("triangle") == stable_hash("triangle") != stable_hash("moffett-local")
    a = _first(random_streams(1, "triangle", 2))
    assert a == _first(random_streams(1, "triangle", 2))
    draws = np.array(a[0]).ravel().tolist() + [a[1]]
    assert len(set(draws)) == len(draws)                 # every run and part its own stream
    for other in (random_streams(1, "moffett-local", 2), random_streams(2, "triangle", 2)):
        b = _first(other)
        assert not set(np.array(b[0]).ravel()) & set(np.array(a[0]).ravel())
    # a second run does not change the first run's streams
    assert _first(random_streams(1, "triangle", 1))[0][0] == a[0][0]


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    d = tmp_path_factory.mktemp("streams")
    out = {}
    for key, name in (("a1", "alpha"), ("a2", "alpha"), ("b", "bravo")):
        plan = d / f"{key}.toml"
        plan.write_text(PLAN.format(name=name))
        res = simulate(str(plan), d / key, seed=3, faults="typical")
        out[key] = (res, (d / key / "tape.tap").read_bytes())
    return out


@pytest.mark.slow
def test_same_plan_and_seed_byte_identical(flights):
    assert flights["a1"][1] == flights["a2"][1]


@pytest.mark.slow
def test_other_plan_same_seed_independent_draws(flights):
    (ra, ta), (rb, tb) = flights["a1"], flights["b"]
    assert ta != tb
    ea = read_provenance(ra.out_dir / "truth.parquet")["quality"]["true_errors"][0]
    eb = read_provenance(rb.out_dir / "truth.parquet")["quality"]["true_errors"][0]
    # the same route and channels, but other sensor errors and other station biases
    assert list(ea["dme_station_bias_m"]) == list(eb["dme_station_bias_m"])
    assert not set(ea["dme_station_bias_m"].values()) & set(eb["dme_station_bias_m"].values())
    assert not set(ea["sensor_errors"]["gyro_bias_deg_per_hr"]) & set(eb["sensor_errors"]["gyro_bias_deg_per_hr"])
