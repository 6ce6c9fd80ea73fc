"""Errors that the command line turns into one line on stderr and an exit code.

A stage raises :class:`UserError` for bad input (exit 2): the message names the
file, the place (byte offset, record, column, leg) and the problem, and is printed
as one line without a traceback.  :class:`DegradedResult` is not raised; stages
return exit code 1 themselves when they finished with a result the user must look at.
"""

from __future__ import annotations


class UserError(Exception):
    """Bad input or usage: reported as one line on stderr, exit code 2."""

    exit_code = 2


EXIT_OK = 0
EXIT_DEGRADED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
