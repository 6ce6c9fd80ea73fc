"""Argument parsing for stages: usage errors become :class:`TetradError` (one line, exit 2)."""

from __future__ import annotations

import argparse

from tetradcore.errors import TetradError


class StageParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`TetradError` instead of exiting."""

    def __init__(self, stage: str, **kwargs):
        super().__init__(prog=f"tetrad {stage}", **kwargs)

    def error(self, message):  # noqa: D401 - argparse API
        raise TetradError(f"{message} (see 'tetrad {self.prog.split()[-1]} --help')")
