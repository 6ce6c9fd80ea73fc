"""reference.smoother.kalman_rts_lean: the checkpointed Bryson-Frazier smoother gives kalman_rts's
(the RTS smoother's) figures, the filter's bit for bit, the smoothed ones to rounding; its step
against a plain-numpy reference."""

import numpy as np
import pytest

from reference import smoother


def _problem(n_ev=300, m=3, seed=3, outlier_every=37):
    """Time-ordered events of the physical model with ``m`` station biases: ranges (some
    outliers, gated), landmark-like fixes and output instants (rvar = 0)."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.0, 0.8, n_ev))
    inputs = {"lat_rad": np.radians(37.4 + 0.01 * rng.normal(size=n_ev)),
              "vn_mps": 40.0 * np.cos(t / 60.0), "ve_mps": 40.0 * np.sin(t / 60.0),
              "f_ned_mps2": np.stack([0.7 * np.sin(t / 60.0), -0.7 * np.cos(t / 60.0), np.full(n_ev, -9.8)], -1),
              "c_bn": smoother.body_to_ned(0.2 * np.sin(t / 30.0), 0.02 * np.ones(n_ev), t / 60.0)}
    fk = smoother.physical_dynamics(inputs)
    qc, sig = smoother.model_noise(smoother.SmootherConfig())
    nk = qc.size
    n = nk + m
    kind = rng.integers(0, 3, n_ev)                  # 0 range, 1 fix, 2 output instant
    hrow = np.zeros((n_ev, n))
    u = rng.normal(size=(n_ev, 2))
    u /= np.linalg.norm(u, axis=1)[:, None]
    hrow[kind == 0, :2] = u[kind == 0]
    hrow[np.flatnonzero(kind == 0), nk + rng.integers(0, m, n_ev)[kind == 0]] = 1.0
    hrow[kind == 1, rng.integers(0, 2)] = 1.0
    rvar = np.where(kind == 0, 25.0, np.where(kind == 1, 100.0, 0.0))
    y = rng.normal(size=n_ev) * np.sqrt(np.maximum(rvar, 1.0)) + 30.0 * np.sin(t / 200.0)
    y[::outlier_every] += 1e4                         # outliers for the gate
    x0 = np.zeros(n)
    p0 = np.diag(np.concatenate([sig**2, [30.0**2] * m]))
    return t, fk, qc, hrow, y, rvar, x0, p0


@pytest.mark.parametrize("segment", [1, 7, 64, 299, 300, 301, 5000])
def test_lean_smoother_agrees_with_the_full_one(segment):
    t, fk, qc, hrow, y, rvar, x0, p0 = _problem()
    n_ev, n = hrow.shape
    nk = qc.size
    xs, ps, gated, innov, ll = smoother.kalman_rts(t, fk, qc, hrow, y, rvar, x0, p0, 5.0)
    assert gated.sum() >= 3                          # the gate was exercised
    keep = rvar == 0.0
    cov_states = np.array([0, 1, 6, 7, 8, 9, n - 1])
    rc, fv = smoother.dynamics_nonzeros(fk)
    assert rc.shape[0] < fk.shape[1] ** 2 / 3                      # F's non-zeros only
    xl, hph, pk, p_first, gl, il, lll = smoother.kalman_rts_lean(t, rc, fv, qc, hrow, y, rvar, x0, p0, 5.0, keep,
                                                                 cov_states, segment)
    # the forward filter: the same operations on the same numbers
    assert np.array_equal(gl, gated) and np.array_equal(il, innov) and ll == lll
    # the smoothed figures: Bryson-Frazier against RTS, to rounding, in units of the smoothed sigmas
    sig = np.sqrt(np.diag(ps[0]))
    assert np.max(np.abs(xl - xs) / sig) < 1e-8
    meas = rvar > 0.0
    hph_full = np.array([h @ (p @ h) for h, p in zip(hrow[meas], ps[meas])])
    assert np.allclose(hph[meas], hph_full, rtol=1e-4, atol=0.0)
    assert np.all(hph[~meas] == 0.0)
    sc = sig[cov_states]
    assert np.max(np.abs(pk - ps[keep][:, cov_states][:, :, cov_states]) / np.outer(sc, sc)) < 1e-4
    assert np.max(np.abs(p_first - ps[0]) / np.outer(sig, sig)) < 1e-4
    # the invariants of the constant station biases: the smoothed estimate and variance are the
    # same at every event, the last event's filtered ones (smoothed = filtered there)
    b = np.arange(nk, n)
    assert np.allclose(xl[:, b], xs[-1, b], rtol=0.0, atol=1e-10 * sig[b].max())
    assert np.allclose(pk[:, -1, -1], ps[-1, n - 1, n - 1], rtol=1e-10)
    assert np.allclose(np.diag(p_first)[b], np.diag(ps[-1])[b], rtol=1e-10)


def test_bryson_frazier_step_matches_reference():
    rng = np.random.default_rng(5)
    nk, n = 13, 16
    phi = np.eye(nk) + 0.1 * rng.normal(size=(nk, nk))
    a = rng.normal(size=(n, n))
    lmat = a @ a.T
    lam = rng.normal(size=n)
    h = np.zeros(n)
    h[:2] = rng.normal(size=2)
    h[14] = 1.0
    kgain = rng.normal(size=n)
    for nu_s, inv_s in ((0.7, 0.04), (0.0, 0.0)):           # a measurement used, and none
        lr, lmr = smoother.bf_step_reference(lam, lmat, phi, h, kgain, nu_s, inv_s)
        lk, lmk = lam.copy(), lmat.copy()
        smoother._bf_step(lk, lmk, phi, h, kgain, nu_s, inv_s)
        assert np.allclose(lk, lr, rtol=1e-12, atol=1e-12 * np.abs(lr).max())
        assert np.allclose(lmk, lmr, rtol=1e-12, atol=1e-12 * np.abs(lmr).max())
        assert np.array_equal(lmk, lmk.T)


_CHILD = """
import numpy as np
from tests.reference.test_rts_memory import _problem
from reference import smoother


def hwm_mb():
    return next(int(line.split()[1]) / 1024 for line in open("/proc/self/status") if line.startswith("VmHWM:"))


t, fk, qc, hrow, y, rvar, x0, p0 = _problem(n_ev=40000, outlier_every=997)
keep = np.zeros(t.size, bool)
keep[::100] = True
cs = np.array([0, 1])
rc, fv = smoother.dynamics_nonzeros(fk)
smoother.kalman_rts_lean(t[:50], rc, fv[:50], qc, hrow[:50], y[:50], rvar[:50], x0, p0, 5.0, keep[:50], cs, 64)
before = hwm_mb()
smoother.kalman_rts_lean(t, rc, fv, qc, hrow, y, rvar, x0, p0, 5.0, keep, cs, 64)
print(hwm_mb() - before)
"""


def test_lean_smoother_memory_does_not_grow_with_the_events():
    # 40,000 events of 16 states: the full smoother holds 3 x 40,000 x 16^2 doubles of
    # covariances (246 MB); the lean one 3 x 64 x 16^2 of them (0.4 MB), a checkpoint per
    # 64 events (4 MB) and what it returns (the states, 5 MB).  Its own process's peak.
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, cwd=root, check=True)
    grew_mb = float(out.stdout.strip().splitlines()[-1])
    assert grew_mb < 40.0, grew_mb
