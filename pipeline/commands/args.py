"""Argument parsing for stages: usage errors become :class:`TetradError` (one line, exit 2).

Also :func:`emit`, which prints a stage result's text the way the stage prints it, and
:func:`run_stage`, the error contract every command runs under (from ``tetrad STAGE`` and
from ``python -m pipeline.commands.STAGE``).

The conventions every command shares live here, so that they cannot drift apart: the
options ``-v/--verbose``, ``-q/--quiet`` (the logging level) and ``--version``; an output
option spelled ``-o/--out`` (:func:`add_out`, older spellings kept as hidden aliases); and
a "files" section at the end of the help from the command module's ``READS`` and
``WRITES`` tables (the files a stage reads and writes, relative to its folder).
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys

from tetradcore.errors import TetradError

#: -v/-q count -> logging level: -q errors only, default warnings, -v info, -vv debug.
LOG_LEVELS = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO, 2: logging.DEBUG}
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"


def plain(text: str) -> str:
    """reStructuredText inline markup made plain for a terminal.

    ``:func:`x``` and ``:class:`~a.b.x``` -> ``x``; double back-quoted literals -> the
    literal; ``*emphasis*`` -> ``emphasis``; runs of white space -> one blank.
    """
    text = re.sub(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`", lambda m: m.group(1).split(".")[-1] if "~" in m.group(0) else m.group(1), text)
    text = re.sub(r"``([^`]*)``", r"\1", text)
    text = re.sub(r"(?<![\w*])\*([^*\s][^*]*)\*(?![\w*])", r"\1", text)
    return " ".join(text.split())


def configure_logging(verbosity: int) -> None:
    """Set the root logger's level from the -v/-q count (a handler on stderr if there is none)."""
    level = LOG_LEVELS[max(-1, min(2, verbosity))]
    root = logging.getLogger()
    if not root.handlers:
        logging.basicConfig(format=LOG_FORMAT)
    root.setLevel(level)


class StageParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`TetradError` instead of exiting.

    Parameters
    ----------
    stage : the subcommand name (the parser's prog is ``tetrad STAGE``).
    reads, writes : the files the command reads and writes (one line each), listed at
        the end of the help; the command module's ``READS`` and ``WRITES``.
    **kwargs : passed to :class:`argparse.ArgumentParser` (``description``, ...).

    Every parser has ``-v/--verbose`` (repeatable), ``-q/--quiet`` and ``--version``;
    :meth:`parse_args` sets the logging level from them.
    """

    def __init__(self, stage: str, *, reads=(), writes=(), **kwargs):
        from tetradcore import __version__

        super().__init__(prog=f"tetrad {stage}", **kwargs)
        self.reads, self.writes = tuple(reads), tuple(writes)
        group = self.add_argument_group("logging and version")
        group.add_argument("-v", "--verbose", action="count", default=0,
                           help="more messages on stderr (-v info, -vv debug)")
        group.add_argument("-q", "--quiet", action="store_true", help="only errors on stderr")
        group.add_argument("--version", action="version", version=f"tetrad {__version__}")

    def files_help(self) -> str:
        """The "files" section of the help (empty when the command names none)."""
        lines = []
        for title, names in (("reads", self.reads), ("writes", self.writes)):
            if names:
                lines.append(f"{title}:")
                lines += [f"  {n}" for n in names]
        return "\n".join(lines)

    def format_help(self) -> str:
        text = super().format_help()
        files = self.files_help()
        return f"{text}\n{files}\n" if files else text

    def parse_args(self, args=None, namespace=None):  # noqa: D401 - argparse API
        ns = super().parse_args(args, namespace)
        configure_logging(-1 if getattr(ns, "quiet", False) else getattr(ns, "verbose", 0))
        return ns

    def error(self, message):  # noqa: D401 - argparse API
        raise TetradError(f"{message} (see 'tetrad {self.prog.split()[-1]} --help')")


def add_out(parser: argparse.ArgumentParser, *, help: str, aliases=(), **kwargs) -> None:
    """The output option of a command, ``-o/--out`` (dest ``out``), with hidden older spellings.

    Parameters
    ----------
    parser : the command's parser.
    help : the option's help text.
    aliases : older spellings (e.g. ``("--output",)``), accepted but not shown in the help.
    **kwargs : passed to ``add_argument`` (``metavar``, ``default``, ``required``).
    """
    parser.add_argument("-o", "--out", dest="out", help=help, **kwargs)
    kwargs.pop("required", None)
    for alias in aliases:
        parser.add_argument(alias, dest="out", help=argparse.SUPPRESS, **kwargs)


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
