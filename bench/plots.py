"""Benchmark: the CPU time of each plotting stage's figures, in-process.

Each stage (dmetoo, yprgrf, llplot, mygraf, foorea) is run whole on a flight folder
(``stage.run(folder)``) with its plotting functions and its ``savefig_atomic`` wrapped by
a CPU clock (``time.process_time``; the outermost call only, so a plot function that saves
its own figure is not counted twice): the figure's share of the stage, building it, drawing
it and writing the PNG. The first run of each stage is a warm-up (imports, numba cache,
matplotlib's font cache); then the best of ``--repeat`` runs is printed, per stage and in
total, with the stage's whole CPU time beside it.

``--root`` names the checkout whose code runs (default: this one), so that two branches
can be measured side by side in the same minutes::

    .venv/bin/python bench/plots.py DIR --root /path/to/other/checkout

``--keep DIR2`` copies the PNGs of the last run into DIR2 (to compare two branches' figures
pixel by pixel). ``DIR`` is a flight folder that ``tetrad run`` has been through (every
stage's inputs present), e.g. ``out/triangle-s1-typical`` after ``make``.

Usage: .venv/bin/python bench/plots.py DIR [--repeat N] [--only dmetoo,...] [--root PATH] [--keep DIR2]
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import io
import shutil
import sys
import time
from pathlib import Path

#: Per stage: the module's functions that build or save its figures.
PLOT_FUNCTIONS = {
    "dmetoo": ("_plot",),
    "yprgrf": ("plot_yprgrf", "savefig_atomic"),
    "llplot": ("_draw",),
    "mygraf": ("plot_sensors", "plot_parity", "savefig_atomic"),
    "foorea": ("plot_spectrum", "plot_allan", "savefig_atomic"),
}


class Clock:
    """CPU seconds spent inside the wrapped functions (outermost calls only)."""

    def __init__(self) -> None:
        self.cpu_s = 0.0
        self.depth = 0

    def wrap(self, fn):
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            self.depth += 1
            c0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.depth -= 1
                if self.depth == 0:
                    self.cpu_s += time.process_time() - c0
        return timed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default=",".join(PLOT_FUNCTIONS))
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--keep", type=Path, default=None)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(args.root.resolve()))
    import matplotlib

    matplotlib.use("Agg")
    stages = [s for s in args.only.split(",") if s]
    print(f"code: {importlib.import_module('pipeline').__file__}")
    print(f"{'stage':8s} {'plot CPU s':>10s} {'stage CPU s':>11s}")
    total = 0.0
    for name in stages:
        mod = importlib.import_module(f"pipeline.{name}")
        clock = Clock()
        for fn in PLOT_FUNCTIONS[name]:
            setattr(mod, fn, clock.wrap(getattr(mod, fn)))
        best_plot = best_stage = float("inf")
        for i in range(args.repeat + 1):
            clock.cpu_s = 0.0
            c0 = time.process_time()
            with contextlib.redirect_stdout(io.StringIO()):
                mod.run(args.folder)
            stage_s = time.process_time() - c0
            if i:                                   # run 0 warms up
                best_plot, best_stage = min(best_plot, clock.cpu_s), min(best_stage, stage_s)
        total += best_plot
        print(f"{name:8s} {best_plot:10.3f} {best_stage:11.3f}", flush=True)
    print(f"{'total':8s} {total:10.3f}")
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        for png in sorted((args.folder / "plots").glob("*.png")):
            shutil.copy2(png, args.keep / png.name)
        print(f"figures copied to {args.keep}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
