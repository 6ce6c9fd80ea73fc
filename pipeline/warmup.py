"""``tetrad warmup``: compile every numba kernel of the project once, into numba's on-disk cache.

Every ``@njit(cache=True)`` kernel is compiled the first time a process calls it and
cached next to its module (``__pycache__/*.nbi``, ``*.nbc``; ignored by git); a later
process loads the machine code instead of compiling it again. On a fresh clone that cache
is empty, so the first ``make`` and every process of the first test run would compile the
same kernels again (13 s of dmetoo's CPU, 34 s of the simulator's). ``make`` runs this
once per venv, right after building it (stamp ``.venv/.warmed``).

The kernels are compiled by running them as the reduction does, not by guessing their
signatures: a short flight (:data:`WARMUP_PLAN`, two minutes in the air near Moffett
Field with the DME in view and 40-Hz fast data) is simulated into a temporary folder,
decoded (``fltst``: the fast-data repair kernels) and referenced (``dmetoo``: the
smoother), so that each kernel is compiled for the argument types the real runs pass.
Then every kernel of :data:`KERNEL_MODULES` is checked: compiled (or loaded from the
cache) in this process, and its cache folder writable.

``tests/pipeline/test_warmup.py`` checks that :data:`KERNEL_MODULES` names every module
of the project holding a ``@njit(cache=True)`` kernel.
"""

from __future__ import annotations

import importlib
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.results import StageResult
from tetradcore.errors import EXIT_DEGRADED, EXIT_OK

STAGE = "warmup"

#: Every module holding ``@njit(cache=True)`` kernels (tests/pipeline/test_warmup.py
#: checks this list against the sources).
KERNEL_MODULES = (
    "tetradcore.earth",
    "navsim.sensors",
    "navsim.readout",
    "navsim.dme",
    "navsim.cpu1.kernel",
    "navsim.cpu1.align",
    "navsim.cpu1.navigate",
    "navsim.cpu1.loop",
    "navsim.truth.kernel",
    "navsim.truth.flight",
    "navsim.simulate",
    "pipeline.fastrepair",
    "reference.multilat",
    "reference.smoother",
)

#: The warm-up flight: alignment, a take-off, two minutes of cruise past the Moffett
#: benchmarks (DME stations in view) and a landing, fast data at 40 Hz.
WARMUP_PLAN = '''
name = "warmup"
description = "numba warm-up: a two-minute hop near Moffett Field"
date = "1979-08-14"
start_utc = "17:00:00"
aircraft = "UH-1H"
flight = "WARMUP"
start = "MOFFETT-A"

[alignment]
duration_s = 30
heading_deg = 320
rotor = true

[[fast]]
start_s = 0
decimation = 1
variables = ["gsum1", "gsum2", "gsum3", "gsum4", "asum1", "asum2", "asum3", "asum4", "gpar", "apar"]

[[legs]]
type = "ground"
duration_s = 10

[[legs]]
type = "takeoff"

[[legs]]
type = "cruise"
lat_deg = 37.43
lon_deg = -122.08
speed_kt = 80
altitude_ft = 1000

[[legs]]
type = "cruise"
to = "MOFFETT-B"
speed_kt = 80
altitude_ft = 1000

[[legs]]
type = "land"
at = "MOFFETT-B"
'''


@dataclass(frozen=True)
class Kernel:
    """One numba kernel after the warm-up.

    Attributes
    ----------
    name : ``module.function``.
    signatures : compiled signatures in this process (0: the warm-up never called it).
    loaded : signatures loaded from the on-disk cache (the rest were compiled now).
    cache_dir : the folder of its cache files.
    writable : whether this process may write there.
    inner : called by another kernel (compiled into its caller's cached code).
    """

    name: str
    signatures: int
    loaded: int
    cache_dir: str
    writable: bool
    inner: bool = False


@dataclass(kw_only=True)
class WarmupResult(StageResult):
    """What ``tetrad warmup`` compiled.

    Attributes
    ----------
    kernels : every kernel of :data:`KERNEL_MODULES`.
    cpu_s, wall_s : the cost of the warm-up (simulation, decoding and referencing included).
    """

    kernels: list[Kernel] = field(default_factory=list)
    cpu_s: float = 0.0
    wall_s: float = 0.0


def kernels() -> list[tuple[str, object]]:
    """``(module.function, dispatcher)`` of every cached numba kernel defined in :data:`KERNEL_MODULES`."""
    from numba.core.registry import CPUDispatcher

    out, seen = [], set()
    for modname in KERNEL_MODULES:
        mod = importlib.import_module(modname)
        if hasattr(mod, "compile_kernels"):      # kernels made on first use (tetradcore.jit)
            mod.compile_kernels()
        for attr, obj in sorted(vars(mod).items()):
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == modname and id(obj) not in seen \
                    and obj.py_func.__name__ == attr:                 # not an alias (earth's *_nb names)
                seen.add(id(obj))
                out.append((f"{modname}.{attr}", obj))
    return out


def _callees(found) -> set[int]:
    """Ids of the kernels another kernel calls: numba compiles them into their caller's
    machine code (cached with it), so they need no signature of their own."""
    from numba.core.registry import CPUDispatcher

    ids = set()
    for _, disp in found:
        glb = disp.py_func.__globals__
        for name in disp.py_func.__code__.co_names:
            if isinstance(glb.get(name), CPUDispatcher):
                ids.add(id(glb[name]))
    return ids


def _exercise(tmp: Path) -> None:
    """Simulate the warm-up flight into ``tmp`` and decode and reference it (the kernels run)."""
    from navsim.simulate import simulate
    from pipeline import dmetoo, fltst

    plan = tmp / "warmup.toml"
    plan.write_text(WARMUP_PLAN, encoding="utf-8")
    folder = tmp / "flight"
    simulate(plan, folder, seed=1, faults="none")
    fltst.run(folder / "tape.tap", folder)
    dmetoo.run(folder)
    # the garble repair's running median runs only on a tape with drive-flagged records:
    # called here as repair_flagged_garbles calls it (float64 samples, window, min_periods)
    import numpy as np

    from pipeline.fastrepair import GARBLE_SCALE_FRAMES, rolling_median

    rolling_median(np.linspace(0.0, 1.0, 3 * GARBLE_SCALE_FRAMES), GARBLE_SCALE_FRAMES, 20)


def run(*, argv: list[str] | None = None) -> WarmupResult:
    """Compile (or load from the cache) every numba kernel by running a short flight through them.

    Parameters
    ----------
    argv : the command line (nothing is written but numba's cache).

    Returns
    -------
    WarmupResult
        ``stdout``: one line per kernel module (kernels, compiled now, loaded from the
        cache), the cost, and the kernels the simulation and reduction never call (a
        laboratory or test path compiles them when it first calls them); exit 1 when a
        kernel's cache folder is not writable (every process would compile it again).
    """
    del argv
    os.environ.setdefault("MPLBACKEND", "Agg")
    c0, t0 = time.process_time(), time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tetrad-warmup-") as tmp:
        _exercise(Path(tmp))
    found, listed = [], kernels()
    inner = _callees(listed)
    for name, disp in listed:
        stats = disp.stats
        cache_dir = str(Path(stats.cache_path))
        found.append(Kernel(name=name, signatures=len(disp.signatures), loaded=sum(stats.cache_hits.values()),
                            cache_dir=cache_dir, writable=os.access(cache_dir, os.W_OK), inner=id(disp) in inner))
    out = WarmupResult(kernels=found, cpu_s=time.process_time() - c0, wall_s=time.perf_counter() - t0)
    lines, problems, idle = [], [], []
    for modname in KERNEL_MODULES:
        mine = [k for k in found if k.name.rsplit(".", 1)[0] == modname]
        compiled = sum(k.signatures - k.loaded for k in mine)
        loaded = sum(k.loaded for k in mine)
        inner = sum(k.inner and not k.signatures for k in mine)
        lines.append(f"  {modname:<22} {len(mine):3d} kernels ({inner} inside others), {compiled:3d} signatures "
                     f"compiled now, {loaded:3d} loaded from the cache")
        idle += [k.name for k in mine if not k.signatures and not k.inner]
        problems += [f"{k.name}: cache folder {k.cache_dir} is not writable" for k in mine if not k.writable]
    total = sum(k.signatures for k in found)
    lines.append(f"  {len(found)} kernels, {total} signatures, in {out.cpu_s:.1f} s CPU ({out.wall_s:.1f} s wall)")
    if idle:
        lines.append(f"  not on the reduction's path (compiled by their first caller): {', '.join(idle)}")
    out.stdout = "tetrad warmup: numba kernels compiled into their cache\n" + "\n".join(lines) + "\n"
    out.stderr = "".join(f"tetrad warmup: {p}\n" for p in problems)
    out.exit_code = EXIT_DEGRADED if problems else EXIT_OK
    return out
