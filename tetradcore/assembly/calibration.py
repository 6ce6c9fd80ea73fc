"""The sensor calibration the navigator believes: what the tape header carries.

One object shared by the sensor model (which produces it as true values minus
calibration residuals), CPU1 (which compensates with it), the recorder (which writes
it into the header, docs/format.md section 4) and the ground stages (which read it back).

Compensation convention (docs/format.md section 4): for sensor i over an interval dt,

    compensated increment = counts × weight × (1 + sf[i]) − bias[i] × dt

along the estimated input axis ``axes[i]`` (a unit vector in the Tetrad frame).
The Tetrad frame is the body frame: x forward, y right, z down; sensors 1-3 lie
nominally along x, y, z and sensor 4 along (1, 1, 1)/√3.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tetradcore.units import ACCEL_COUNT_FTPS, GYRO_COUNT_ARCSEC, SQRT3

#: Nominal input axes of the ortho-skew assembly, rows = sensors 1-4, Tetrad frame.
NOMINAL_AXES = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1 / SQRT3, 1 / SQRT3, 1 / SQRT3]]
)


def _zeros4():
    return np.zeros(4)


def _nominal_axes():
    return NOMINAL_AXES.copy()


@dataclass
class Calibration:
    """Compensation coefficients for the four gyros and four accelerometers.

    Attributes
    ----------
    gbias_deg_per_hr, abias_ftps2 : (4,) bias compensation per sensor.
    gsf, asf : (4,) scale-factor corrections (dimensionless).
    gaxes, aaxes : (4, 3) estimated input-axis unit vectors, Tetrad frame.
    gweight_arcsec : gyro count weight, arcsec per count.
    aweight_ftps : accelerometer count weight, ft/s per count.
    """

    gbias_deg_per_hr: np.ndarray = field(default_factory=_zeros4)
    abias_ftps2: np.ndarray = field(default_factory=_zeros4)
    gsf: np.ndarray = field(default_factory=_zeros4)
    asf: np.ndarray = field(default_factory=_zeros4)
    gaxes: np.ndarray = field(default_factory=_nominal_axes)
    aaxes: np.ndarray = field(default_factory=_nominal_axes)
    gweight_arcsec: float = GYRO_COUNT_ARCSEC
    aweight_ftps: float = ACCEL_COUNT_FTPS

    def __post_init__(self):
        for name in ("gbias_deg_per_hr", "abias_ftps2", "gsf", "asf"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=float).reshape(4))
        for name in ("gaxes", "aaxes"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=float).reshape(4, 3))
