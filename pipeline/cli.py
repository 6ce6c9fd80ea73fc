"""The ``tetrad`` command: one subcommand per stage, each in its own module.

Every stage has a command module, ``pipeline.commands.STAGE``, with ``build_parser()``
and ``main(argv) -> int`` (a thin layer over the stage's ``run`` in ``pipeline.STAGE``)
so that tests can call it in-process.  The registry below is the single list of stages
and commands; a stage whose module is not installed yet is simply not offered.

``tetrad completion bash|zsh`` prints a shell-completion script (shtab) built from the
same registry: one sub-parser per command, from its module's ``build_parser()``.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import sys

from pipeline.commands.args import run_stage, silence_stdout
from tetradcore import __version__
from tetradcore.errors import EXIT_INTERNAL, EXIT_USAGE

__all__ = ["STAGES", "available_stages", "main", "run_stage"]

#: (subcommand, module, one-line description), in the order of the reduction chain.
STAGES: tuple[tuple[str, str, str], ...] = (
    ("simulate", "pipeline.commands.simulate", "fly a flight plan (or a lab profile) and write tape.tap + truth.parquet"),
    ("quicklook", "pipeline.commands.quicklook", "list runs, record statuses and slow data of a tape (the H316 quick look)"),
    ("fltst", "pipeline.commands.fltst", "decode a tape into state.parquet + fast.parquet, tabulate performance"),
    ("yprgrf", "pipeline.commands.yprgrf", "plot velocities, altitude and attitude against time"),
    ("dmetoo", "pipeline.commands.dmetoo", "DME reference trajectory and navigator position errors"),
    ("llplot", "pipeline.commands.llplot", "ground tracks of navigator, DME reference and truth"),
    ("gtonyk", "pipeline.commands.gtonyk", "fit the tilt-drift error model to the position errors"),
    ("mygraf", "pipeline.commands.mygraf", "raw sensor increments and parity residuals from FAST"),
    ("foorea", "pipeline.commands.foorea", "power spectrum (and Allan deviation) of a FAST channel"),
    ("faultstudy", "pipeline.commands.faultstudy", "off-line parity failure-detection study on recorded raw sums"),
    ("report", "pipeline.commands.report", "write DIR/report.html: the flight's results, plots and time series in one page"),
    ("warmup", "pipeline.commands.warmup", "compile every numba kernel once into its cache (make runs it once per venv)"),
    ("run", "pipeline.commands.run", "every stage after simulate over one flight folder, two at a time, skipping those up to date (make's demo)"),
    ("units", "pipeline.commands.units", "columns, dtypes, units and provenance of a parquet or JSON product"),
    ("plan", "pipeline.commands.plan", "'plan show PLAN': legs, durations, distances and a route map, without simulating"),
    ("catalog", "pipeline.commands.catalog", "tables of the reference catalogue: landmarks, DME stations, sites"),
    ("campaign", "pipeline.commands.campaign", "simulate and reduce a whole campaign of flights on dask, beside the report"),
)

#: Other names of commands: alias -> subcommand.
ALIASES: dict[str, str] = {"describe": "units"}

#: Shells ``tetrad completion`` writes a script for.
SHELLS = ("bash", "zsh")


def available_stages() -> list[tuple[str, str, str]]:
    """The stages whose modules are importable in this installation."""
    out = []
    for name, module, text in STAGES:
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            out.append((name, module, text))
    return out


def _usage(stages) -> str:
    width = max((len(n) for n, _, _ in stages), default=8)
    lines = [
        "usage: tetrad STAGE [options]   (tetrad STAGE --help for a stage's options)",
        "",
        "Post-flight data reduction for the Tetrad strapdown INS flight tests.",
        "",
        "stages:",
    ]
    lines += [f"  {n:<{width}}  {t}" for n, _, t in stages]
    lines += [f"  {'completion':<{width}}  print a shell-completion script: tetrad completion {'|'.join(SHELLS)}",
              "",
              "aliases: " + ", ".join(f"{a} = {n}" for a, n in ALIASES.items()),
              "",
              "options:",
              "  -h, --help  this list",
              "  --version   the version of tetrad",
              "",
              "every stage also takes -v/--verbose (repeatable) and -q/--quiet (logging on stderr)"]
    return "\n".join(lines)


#: Positional metavar -> what shtab completes it with.
_COMPLETE = {"DIR": "DIRECTORY", "TAPE": "FILE", "FILE": "FILE", "PLAN": "FILE", "dir": "DIRECTORY", "tape": "FILE"}


def build_parser():
    """The whole command line as one argparse parser (sub-parsers from each command's
    ``build_parser()``), for shell completion and for introspection."""
    import argparse

    import shtab

    from tetradcore import __version__

    parser = argparse.ArgumentParser(prog="tetrad", description="Post-flight data reduction for the Tetrad strapdown INS flight tests.")
    parser.add_argument("--version", action="version", version=f"tetrad {__version__}")
    sub = parser.add_subparsers(dest="stage", metavar="STAGE")
    for name, module, text in available_stages():
        stage_parser = importlib.import_module(module).build_parser()
        aliases = [a for a, n in ALIASES.items() if n == name]
        child = sub.add_parser(name, parents=[stage_parser], add_help=False, help=text, aliases=aliases,
                               description=stage_parser.description)
        for action in child._actions:
            kind = _COMPLETE.get(action.metavar or action.dest) if not action.option_strings else None
            if kind:
                action.complete = getattr(shtab, kind)
    comp = sub.add_parser("completion", help="print a shell-completion script")
    comp.add_argument("shell", choices=SHELLS)
    return parser


def completion(shell: str) -> str:
    """The completion script of ``tetrad`` for ``shell`` (bash or zsh)."""
    import shtab

    return shtab.complete(build_parser(), shell=shell)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    stages = available_stages()
    if not argv or argv[0] in ("-h", "--help", "help"):
        try:
            print(_usage(stages), file=sys.stdout if argv else sys.stderr)
            sys.stdout.flush()
        except BrokenPipeError:  # `tetrad --help | head`
            silence_stdout()
        return 0 if argv else EXIT_USAGE
    if argv[0] == "--version":
        print(f"tetrad {__version__}")
        return 0
    name, rest = ALIASES.get(argv[0], argv[0]), argv[1:]
    if name == "completion":
        if len(rest) != 1 or rest[0] not in SHELLS:
            print(f"tetrad completion: name one shell: tetrad completion {'|'.join(SHELLS)}", file=sys.stderr)
            return EXIT_USAGE
        print(completion(rest[0]), end="")
        return 0
    for stage, module, _ in stages:
        if stage == name:
            mod = importlib.import_module(module)
            try:
                return run_stage(mod.main, rest, name)
            except Exception:  # noqa: BLE001 - internal failure, keep the traceback
                import traceback

                traceback.print_exc()
                return EXIT_INTERNAL
    print(f"tetrad: unknown stage {name!r}; 'tetrad --help' lists the stages", file=sys.stderr)
    return EXIT_USAGE


def entry() -> None:
    """The ``tetrad`` command (the console script; ``python -m pipeline.cli``): :func:`main`,
    then the process exits with its code.

    Before the interpreter shuts down, the garbage collector's objects are frozen
    (:func:`gc.freeze`): shutdown's last collection then leaves the objects of every library
    the command imported alone (0.55 s of ``tetrad run``'s exit, after numba, matplotlib,
    bokeh and pandas), and they are freed as the modules go, as before.  Only here, where the
    process ends: a caller of :func:`main` (a test, a notebook) keeps its collector.
    """
    code = main()
    import gc

    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
