"""The commands: one thin module per stage, ``main(argv) -> int`` over the library's
``run(...)``.  Nothing below this package imports it; :mod:`pipeline.cli` dispatches to it.
Every module here runs as ``python -m pipeline.commands.<stage>``."""
