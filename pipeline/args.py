"""Argument parsing for stages: usage errors become :class:`UserError` (one line, exit 2)."""

from __future__ import annotations

import argparse

from pipeline.errors import UserError


class StageParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`UserError` instead of exiting."""

    def __init__(self, stage: str, **kwargs):
        super().__init__(prog=f"tetrad {stage}", **kwargs)

    def error(self, message):  # noqa: D401 - argparse API
        raise UserError(f"{message} (see 'tetrad {self.prog.split()[-1]} --help')")
