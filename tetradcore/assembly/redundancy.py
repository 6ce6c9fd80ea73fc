"""CPU1 redundancy management: orthogonal increments, parity, voting, simulated failures.

Geometry.  The four sensors of a kind have estimated input axes u_1..u_4 (rows of the
4×3 matrix A, Tetrad frame).  A sensor measures m = A x (x the orthogonal increment):

* tetrad mode: least squares x = (AᵀA)⁻¹Aᵀ m;
* triad mode: x = A_123⁻¹ m_123 (sensors 1-3);
* one sensor k excluded: the direct 3×3 solution from the other three.

Parity.  Four measurements of a 3-vector satisfy one linear relation: the parity
vector v (vᵀA = 0), scaled so that v_4 = 1, gives the residual r = vᵀm.  For the
ortho-skew assembly v = (−1/√3, −1/√3, −1/√3, 1), r = m4 − (m1 + m2 + m3)/√3.  CPU1
computes r in counts on the compensated increments of every frame.  A bias b on
sensor 4 shifts r by b, on sensor 1, 2 or 3 by −b/√3.

Why four sensors detect but cannot identify: a failure of sensor k adds f·e_k to m
and f·v_k to r.  The residual is a scalar, so a failure of any sensor produces the
same signature up to scale; nothing in r says which sensor moved (identification
needs at least five sensors, or other information such as the simulated-failure
selection, which is what the Tetrad's switch-out used).

Voting.  S(t) = Σ r (counts) since the start of the run; a failure is declared when
S² > k0 + k1 t + k2 t², the three terms standing for quantization (the integrated
residual of quantized running counts is bounded: the sum telescopes), random walk
(variance growing as t) and bias uncertainty (growing as t²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tetradcore.units import DEG_PER_HR_RAD_PER_S, G0_MPS2

#: tape specification FAILSEL type codes.
FAIL_KINDS = {"none": 0, "bias": 1, "scale": 2, "open": 3, "hardover": 4}


@dataclass
class SimFailure:
    """A simulated sensor failure, as CPU1's failure-simulation software applies it.

    Attributes
    ----------
    kind : "bias" | "scale" | "open" | "hardover".
    sensor : "gyro" | "accel".
    index : sensor 1-4.
    magnitude : bias step in rad/s (gyro) or m/s² (accel); scale-factor step
        (dimensionless); hard-over output in counts per 40-Hz frame; unused for open.
    onset_s : navigation time at which the failure starts, s (negative: in alignment).
    """

    kind: str
    sensor: str
    index: int
    magnitude: float = 0.0
    onset_s: float = 0.0

    def __post_init__(self):
        if self.kind not in FAIL_KINDS or self.kind == "none":
            raise ValueError(f"simulated failure kind {self.kind!r}: expected one of "
                             "bias, scale, open, hardover")
        if self.sensor not in ("gyro", "accel"):
            raise ValueError(f"simulated failure sensor {self.sensor!r}: expected gyro or accel")
        if not 1 <= int(self.index) <= 4:
            raise ValueError(f"simulated failure index {self.index}: expected 1-4")

    @classmethod
    def bias_deg_per_hr(cls, index: int, deg_per_hr: float, onset_s: float = 0.0):
        """Gyro bias step given in deg/hr."""
        return cls("bias", "gyro", index, deg_per_hr * DEG_PER_HR_RAD_PER_S, onset_s)

    @classmethod
    def bias_ug(cls, index: int, micro_g: float, onset_s: float = 0.0):
        """Accelerometer bias step given in µg."""
        return cls("bias", "accel", index, micro_g * 1e-6 * G0_MPS2, onset_s)

    @property
    def column(self) -> int:
        """Column 0-7 of the failed sensor in the count array."""
        return int(self.index) - 1 + (4 if self.sensor == "accel" else 0)

    @property
    def kind_code(self) -> int:
        return FAIL_KINDS[self.kind]


@dataclass
class VotingThresholds:
    """Coefficients of the voting threshold S² > k0 + k1 t + k2 t² (counts, seconds).

    Given as one-sigma-like magnitudes, squared for the test: ``quant_counts`` (k0 =
    quant²), ``random_walk_counts_rt_s`` (k1 = rw²), ``bias_counts_per_s`` (k2 = b²).
    """

    quant_counts: float = 8.0
    random_walk_counts_rt_s: float = 0.3
    bias_counts_per_s: float = 0.08

    def coefficients(self) -> np.ndarray:
        return np.array([self.quant_counts ** 2, self.random_walk_counts_rt_s ** 2,
                         self.bias_counts_per_s ** 2])


#: Default thresholds.  Gyro (counts of 1.57 arcsec): 8 counts for quantization (three
#: times the 1 + √3 bound of a quantized frame, the report's 8-count threshold), random
#: walk 0.3 counts/√s (3σ of a 0.004 deg/√hr gyro pair), bias 0.08 counts/s (4σ of
#: the parity drift of 0.02 deg/hr residual biases: 0.0127 counts/s per sensor, ×√2).
#: Accelerometer (counts of 0.01 ft/s): 8 counts, 0.5 counts/√s, 1.2 counts/s (4σ of a
#: ≈ 90 µg parity drift: 30 µg residual bias, 10 arcsec misalignment and 50 ppm scale
#: factor acting on 1 g).
GYRO_THRESHOLDS = VotingThresholds(8.0, 0.3, 0.08)
ACCEL_THRESHOLDS = VotingThresholds(8.0, 0.5, 1.2)


def parity_vector(axes) -> np.ndarray:
    """Parity coefficients v (4,) with vᵀA = 0 and v_4 = 1 for axes A (4, 3)."""
    a = np.asarray(axes, float)
    # v = (−A_123⁻ᵀ u_4, 1): v_123ᵀ A_123 = −u_4ᵀ
    v123 = -np.linalg.solve(a[:3].T, a[3])
    return np.concatenate([v123, [1.0]])


def solution_matrices(axes) -> np.ndarray:
    """Orthogonal-increment matrices (5, 3, 4): [0] least squares of all four,
    [k] (k = 1..4) the direct 3×3 solution without sensor k (zero column k)."""
    a = np.asarray(axes, float)
    out = np.zeros((5, 3, 4))
    out[0] = np.linalg.solve(a.T @ a, a.T)
    for k in range(4):
        keep = [i for i in range(4) if i != k]
        out[k + 1][:, keep] = np.linalg.inv(a[keep])
    return out


def parity_residual(m, axes) -> np.ndarray:
    """Parity residuals vᵀm for increments m (..., 4) (same unit as m)."""
    return np.asarray(m, float) @ parity_vector(axes)


def window_sums(r, n: int = 10) -> np.ndarray:
    """Sum of the last n values at every index (fewer at the start)."""
    c = np.cumsum(np.asarray(r, float))
    out = c.copy()
    out[n:] -= c[:-n]
    return out


def threshold_counts2(t_s, thresholds: VotingThresholds):
    """k0 + k1 t + k2 t², counts²."""
    k = thresholds.coefficients()
    t = np.asarray(t_s, float)
    return k[0] + k[1] * t + k[2] * t * t
