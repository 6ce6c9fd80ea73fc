"""CPU1, the Tetrad navigation computer (the report's Appendix C), as a library.

- :mod:`~navsim.cpu1.computer`: :func:`run_cpu1` on arrays of 160-Hz counts, its
  configuration, initial conditions and outputs;
- :mod:`~navsim.cpu1.align`: 20-Hz self-alignment (levelling, gyrocompassing);
- :mod:`~navsim.cpu1.navigate`: 40-Hz wander-azimuth strapdown navigation;
- :mod:`~navsim.cpu1.loop`: the numba frame loop tying them together;
- :mod:`~navsim.cpu1.kernel`: small numba matrix / rotation kernels.

Compensation, parity and voting are the sensor assembly's (:mod:`tetradcore.assembly`).
"""

from navsim.cpu1.computer import (
                                   AUTO_ALIGN_S,
                                   SAMPLES_PER_NAV_FRAME,
                                   Cpu1Config,
                                   Cpu1Output,
                                   Cpu1Stream,
                                   InitialConditions,
                                   run_cpu1,
)

__all__ = ["AUTO_ALIGN_S", "SAMPLES_PER_NAV_FRAME", "Cpu1Config", "Cpu1Output", "Cpu1Stream", "InitialConditions", "run_cpu1"]
