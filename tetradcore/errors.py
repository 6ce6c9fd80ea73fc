"""The project's one error base class and its exit codes.

Policy: bad input or usage raises :class:`TetradError` (or a subclass such as
:class:`tapeformat.errors.TapeFormatError` or :class:`navsim.plans.PlanError`).  Its
message names the file, the place (byte offset, record, column, leg) and the problem;
the command line prints it as one line on stderr, without a traceback, and exits 2.
A stage that finished with a result the user must look at returns exit code 1 itself
(nothing is raised); any other exception is an internal failure (exit 3, traceback kept).
"""

from __future__ import annotations


class TetradError(Exception):
    """Bad input or usage: reported as one line on stderr, exit code 2."""

    exit_code = 2


EXIT_OK = 0          #: done
EXIT_DEGRADED = 1    #: ran, but the result is degraded (reported)
EXIT_USAGE = 2       #: usage or input error (one line on stderr)
EXIT_INTERNAL = 3    #: internal failure (our bug; traceback kept)
