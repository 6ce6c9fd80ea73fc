"""The one exception type of :mod:`tapeformat`.

Corrupt tape *data* never raises: it becomes per-item and per-record statuses with
byte offsets.  :class:`TapeFormatError` is raised only for misuse: encoding a value
outside its field's range, an unknown field name, a schedule that exceeds the word
budget, a path that is a directory or cannot be opened, a wrong argument type.
"""

from __future__ import annotations

from tetradcore.errors import TetradError


class TapeFormatError(TetradError, ValueError):
    """Misuse of the tape-format library (never raised for corrupt tape data)."""
