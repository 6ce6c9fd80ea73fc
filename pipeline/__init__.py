"""The ground side of tetrad: the reduction library and, on top, the commands.

Library modules (``pipeline.fltst``, ``pipeline.dmetoo``, ... one per stage, and the
shared pieces ``decode`` (FLTST's jobs), ``flightdir``, ``suspects``, ``increments``,
``plotting``, ``fastrepair``, ``tables``, ``tiltdrift``, ``spectra``) never import :mod:`pipeline.commands`; a stage module never
imports another stage module.  ``pipeline.commands.<stage>`` holds each command's thin
``main(argv)``; :mod:`pipeline.cli` is the ``tetrad`` command.
"""

from tetradcore import __version__  # noqa: F401  (the package version, one source)
