"""Defaults of the stages' options that their command lines show, in a module that imports
nothing: ``tetrad STAGE --help`` builds its parser from here without importing the stage
(numpy, pandas, pyarrow, numba, matplotlib: 1.5 s of CPU before a line of help).

The stages take their defaults from here too (re-exported under their old names,
``pipeline.fltst.DEFAULT_EVERY_S`` ...), so each value is written once.
"""

from __future__ import annotations

#: FLTST: interval of the attitude and range tabulation, s of navigation.
FLTST_EVERY_S = 60.0

#: MYGRAF: parity-sum detection threshold, counts, and the window summed, frames.
MYGRAF_THRESHOLD_COUNTS = 8.0
MYGRAF_WINDOW_FRAMES = 10

#: FOOREA: the channel analysed (the pitch gyro) and the frequency resolution, Hz.
FOOREA_CHANNEL = "gyro2"
FOOREA_RESOLUTION_HZ = 0.05

#: DMETOO: the references it can compute (``--method``) and the epoch fixes' window, s
#: (the ranges of the last ``window`` seconds; ``reference.multilat.EpochConfig``'s default,
#: which a test keeps equal).
DMETOO_METHODS = ("smooth", "epoch")
DMETOO_WINDOW_S = 4.0

#: GTONYK: the choices of ``--mode``, ``--model`` and ``--reference``, and the sampling
#: interval of the errors, s.
GTONYK_MODES = ("position", "velocity", "both")
GTONYK_MODELS = ("classical", "extended", "physical")
GTONYK_REFERENCES = ("dme", "truth", "static")
GTONYK_EVERY_S = 60.0
