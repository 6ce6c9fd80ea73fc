"""The commands: one thin module per stage, ``main(argv) -> int`` over the library's
``run(...)``.  Nothing below this package imports it; :mod:`pipeline.cli` dispatches to it.
Every module here runs as ``python -m pipeline.commands.<stage>``.

A command process runs OpenBLAS on one thread unless the user says otherwise
(``OPENBLAS_NUM_THREADS`` set in the environment is kept): the stages' matrices are
small (27 states at most), and the pool of threads OpenBLAS starts when numpy is
imported costs about 0.15 s of CPU in every process, a third of a stage's start-up on
the 2-core machine, and oversubscribes the cores when the campaign runs two workers.
Set before anything imports numpy (this package is imported first by the ``tetrad``
command and by ``python -m pipeline.commands.<stage>``); the library itself sets nothing.
"""

import os as _os

_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
