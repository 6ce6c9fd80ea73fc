"""Argument parsing for stages: usage errors become :class:`TetradError` (one line, exit 2).

Also :func:`emit`, which prints a stage result's text the way the stage prints it, and
:func:`run_stage`, the error contract every command runs under (from ``tetrad STAGE`` and
from ``python -m pipeline.commands.STAGE``).
"""

from __future__ import annotations

import argparse
import os
import sys

from tetradcore.errors import TetradError


class StageParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`TetradError` instead of exiting."""

    def __init__(self, stage: str, **kwargs):
        super().__init__(prog=f"tetrad {stage}", **kwargs)

    def error(self, message):  # noqa: D401 - argparse API
        raise TetradError(f"{message} (see 'tetrad {self.prog.split()[-1]} --help')")


def emit(result, *, stderr_first: bool = False) -> int:
    """Print a stage result's ``stdout`` and ``stderr`` texts on their streams; return its exit code.

    Parameters
    ----------
    result : a stage's result (any object with ``stdout``, ``stderr`` and ``exit_code``).
    stderr_first : print the stderr text (warnings) before the stdout text.
    """
    streams = [(sys.stdout, result.stdout), (sys.stderr, result.stderr)]
    for stream, text in (reversed(streams) if stderr_first else streams):
        if text:
            stream.write(text)
            stream.flush()
    return int(result.exit_code)


def run_stage(main_func, argv: list[str], prog: str) -> int:
    """Run one stage's ``main`` with the project's error contract.

    :class:`TetradError` becomes one line on stderr and exit 2; any other exception is
    an internal failure (exit 3) and keeps its traceback, since it is our bug.  A command
    draws with matplotlib's Agg backend unless the user chose one (``MPLBACKEND``); the
    library never sets a backend, so a notebook's inline plots keep working.
    """
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        return int(main_func(argv) or 0)
    except TetradError as exc:
        print(f"tetrad {prog}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"tetrad {prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head: not an error
        silence_stdout()
        return 0


def silence_stdout() -> None:
    """After a broken pipe, point stdout at devnull so the interpreter's final flush is quiet."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
