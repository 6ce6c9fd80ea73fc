"""Units, count weights and rates: the one module that holds these numbers.

SI inside the code; the report's units (ft, ft/s, knots, n.mi., deg/hr) only at the
edges (tape words, tables, plots).  Every conversion goes through these constants.
"""

from __future__ import annotations

import math

# --- length, speed -----------------------------------------------------------------
FT_M = 0.3048                      #: metres per international foot
NMI_M = 1852.0                     #: metres per nautical mile
KNOT_MPS = NMI_M / 3600.0          #: metres per second per knot
FTPS_MPS = FT_M                    #: (m/s) per (ft/s)
G0_MPS2 = 9.80665                  #: standard gravity, m/s^2 (for "g" and "µg" units)

# --- angle, rate ---------------------------------------------------------------------
DEG_RAD = math.pi / 180.0          #: radians per degree
ARCSEC_RAD = DEG_RAD / 3600.0      #: radians per arcsecond
ARCMIN_RAD = DEG_RAD / 60.0        #: radians per arcminute
DEG_PER_HR_RAD_PER_S = DEG_RAD / 3600.0   #: (rad/s) per (deg/hr)

# --- Tetrad sensor count weights (nominal; the header carries the values in use) -----
GYRO_COUNT_ARCSEC = 1.57           #: laser-gyro count weight, arcsec per count
ACCEL_COUNT_FTPS = 0.01            #: accelerometer count weight, ft/s per count
GYRO_COUNT_RAD = GYRO_COUNT_ARCSEC * ARCSEC_RAD
ACCEL_COUNT_MPS = ACCEL_COUNT_FTPS * FT_M

# --- rates of the airborne computers ---------------------------------------------------
SAMPLE_HZ = 160.0                  #: sensor sampling (sub-sample) rate in navigation
NAV_HZ = 40.0                      #: CPU1 navigation interrupt rate
ALIGN_HZ = 20.0                    #: CPU1 alignment rate
SUBSAMPLES = int(SAMPLE_HZ / NAV_HZ)   #: sensor samples per navigation frame (4)
FRAMES_PER_BLOCK = 40              #: interrupts per slow block
NAV_FRAME_S = 1.0 / NAV_HZ         #: 0.025 s
SLOW_BLOCK_NAV_S = FRAMES_PER_BLOCK / NAV_HZ     #: 1 s in navigation
SLOW_BLOCK_ALIGN_S = FRAMES_PER_BLOCK / ALIGN_HZ  #: 2 s in alignment
WORDS_PER_INTERRUPT = 16           #: recorder -> formatter budget per 25-ms interrupt
WORDS_PER_SECOND = WORDS_PER_INTERRUPT * int(NAV_HZ)   #: 640

# --- DME --------------------------------------------------------------------------------
DME_FREQ_BASE_MHZ = 108.00         #: frequency code 0 origin
DME_FREQ_STEP_MHZ = 0.05           #: frequency code step
DME_RESOLUTION_NMI = 0.01          #: receiver range resolution

SQRT3 = math.sqrt(3.0)
