"""What every stage's ``run`` returns besides its own figures: the text its command
prints, the files it wrote and the exit code (one definition, the stages' Result
dataclasses derive from it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from tetradcore.errors import EXIT_DEGRADED, EXIT_OK


@dataclass(kw_only=True)
class StageResult:
    """The shared part of a stage's result.

    Attributes
    ----------
    stdout, stderr : the text the command prints on each stream.
    paths : files written, by name.
    exit_code : 0 done, 1 (``EXIT_DEGRADED``) ran with a degraded result the user must look at.
    """

    stdout: str = ""
    stderr: str = ""
    paths: dict[str, Path] = field(default_factory=dict)
    exit_code: int = EXIT_OK

    @property
    def degraded(self) -> bool:
        """True when the stage ran but the result is degraded (exit 1)."""
        return self.exit_code == EXIT_DEGRADED
