"""Fixtures shared by the whole suite: the synthetic and simulated flight builders.

The builders themselves live in :mod:`tests.support` (plain functions, so a fixture can
combine them); tests get them through these fixtures, which own where the files go
(pytest's temporary folders) and how long a built flight is kept:

- ``simulated_flight(name, faults="none")``: a flight folder made by the simulator and
  FLTST from one of :data:`tests.support.synthflight.PLANS`, built once per session;
- ``synth_flight(spec=SynthSpec())``: a synthetic flight folder (closed-form raw sums,
  :func:`tests.support.synthflight.make_flight`) in the test's temporary folder;
- ``dme_flight(**options)``: the synthetic one-hour DME flight folder
  (:func:`tests.support.dmeflight.build_flight`) in the test's temporary folder;
- ``run_tape(specs=(RunSpec(),), faults=None, rng=None)``: a tape of synthetic runs
  (:func:`tests.support.fltst_tapes.write_run_tape`) in the test's temporary folder.

``pytest -m "not slow"`` leaves out the tests marked ``slow`` (over about 10 s each);
``make test`` runs them all. Property tests are derandomised (same examples every run);
``HYPOTHESIS_PROFILE=explore`` draws fresh ones.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# The suite is reproducible: property tests draw the same examples on every run, so CI
# cannot pass or fail by luck. ``HYPOTHESIS_PROFILE=explore`` draws fresh examples
# to hunt for new failures; a failure found so is added as an ``@example``.
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

from pipeline import cli
from tests.support import dmeflight, fltst_tapes, synthflight


@pytest.fixture(scope="session")
def simulated_flight(tmp_path_factory):
    """Factory: ``simulated_flight(name, faults="none") -> Path`` of a simulated and
    decoded flight folder (seed 3), made once per session per (name, faults)."""
    made: dict[tuple[str, str], Path] = {}

    def build(name: str, faults: str = "none") -> Path:
        key = (name, faults)
        if key not in made:
            root = tmp_path_factory.mktemp(f"sim-{name}-{faults}")
            plan = root / f"{name}.toml"
            plan.write_text(synthflight.PLANS[name])
            folder = root / "flight"
            assert cli.main(["simulate", str(plan), "-o", str(folder), "--seed", "3", "--faults", faults]) == 0
            # exit 1: decoded, but the tape lost data (whether a short faulty tape loses a
            # record depends on the draw)
            code = cli.main(["fltst", str(folder / "tape.tap"), "-o", str(folder)])
            assert code in ((0,) if faults == "none" else (0, 1))
            made[key] = folder
        return made[key]

    return build


@pytest.fixture
def synth_flight(tmp_path):
    """Factory: ``synth_flight(spec=None, name="flight") -> Path`` (default ``SynthSpec()``) of a synthetic
    flight folder in the test's temporary folder."""

    def build(spec: synthflight.SynthSpec | None = None, name: str = "flight") -> Path:
        return synthflight.make_flight(tmp_path / name, spec)

    return build


@pytest.fixture
def dme_flight(tmp_path):
    """Factory: ``dme_flight(name="dme", **options)`` -> the synthetic DME flight
    (:class:`tests.support.dmeflight.Flight`) built in the test's temporary folder."""

    def build(name: str = "dme", **options):
        return dmeflight.build_flight(tmp_path / name, **options)

    return build


@pytest.fixture
def run_tape(tmp_path):
    """Factory: ``run_tape(specs=None, faults=None, rng=None, name="run.tap")`` (default one ``RunSpec()``)
    -> ``(path, fault log or None, [expected values per run])`` of a tape of synthetic
    runs in the test's temporary folder."""

    def build(specs=None, faults=None, rng=None, name: str = "run.tap"):
        path = tmp_path / name
        log, expected = fltst_tapes.write_run_tape(path, specs, faults=faults, rng=rng)
        return path, log, expected

    return build
