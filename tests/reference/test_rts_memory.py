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


def _transition(which, dt=0.7):
    """A model block's transition, its pattern and values: the physical block's (a banked
    turn, sparse Φ) or a dense random one; with its process noise."""
    rng = np.random.default_rng(5)
    if which == "physical":
        cfg = smoother.SmootherConfig()
        c = smoother.body_to_ned(np.radians(25.0), np.radians(-2.0), np.radians(290.0))
        inputs = {"lat_rad": np.radians([36.9]), "vn_mps": np.array([-35.0]), "ve_mps": np.array([22.0]),
                  "f_ned_mps2": np.array([[-0.8, 3.1, -10.2]]), "c_bn": c[None]}
        fk = smoother.physical_block(inputs, cfg)[0]
        qc, _ = smoother.physical_block_noise(cfg)
    else:
        fk = 0.1 * rng.normal(size=(13, 13))
        qc = rng.uniform(0.0, 1.0, 13)
    rc, fv = smoother.dynamics_nonzeros(fk[None])
    phi, q = smoother._discretise_nz(rc, fv[0], qc, dt)
    pat = smoother.transition_pattern(rc, qc.size)
    phv = np.empty(pat[1].size)
    smoother.transition_values(phi, pat[0], pat[1], phv)
    return phi, q, pat, phv


@pytest.mark.parametrize("which", ["physical", "dense"])
def test_transition_pattern_holds_every_non_zero(which):
    phi, q, pat, phv = _transition(which)
    prow, pcol, ppos, tptr, trow, tpos = pat
    nk = phi.shape[0]
    inside = np.zeros((nk, nk), bool)
    inside[np.repeat(np.arange(nk), np.diff(prow)), pcol] = True
    for dt in (0.0, 0.05, 0.7, 3.0):                     # outside the pattern Φ is exactly zero
        assert not _transition(which, dt)[0][~inside].any()
    if which == "physical":
        assert 150 <= inside.sum() <= 170 and np.sum(phi != 0) == inside.sum()   # the bias rows: diagonal
    else:
        assert inside.all()
    assert np.array_equal(ppos, np.arange(pcol.size))
    # by columns: the same entries, each once
    cols = np.repeat(np.arange(nk), np.diff(tptr))
    assert np.array_equal(phv[tpos], phi[trow, cols]) and np.array_equal(np.sort(tpos), ppos)


@pytest.mark.parametrize("which", ["physical", "dense"])
def test_predict_is_the_dense_prediction(which):
    phi, q, pat, phv = _transition(which)
    rng = np.random.default_rng(7)
    nk, n = phi.shape[0], phi.shape[0] + 4
    a = rng.normal(size=(n, n))
    p = a @ a.T
    x = rng.normal(size=n)
    f = np.eye(n)
    f[:nk, :nk] = phi
    qm = np.zeros((n, n))
    qm[:nk, :nk] = q
    xr, pr = f @ x, f @ p @ f.T + qm
    xk, pk = x.copy(), p.copy()
    smoother._predict(xk, pk, phv, pat, q, smoother._work_arrays(nk, n))
    assert np.allclose(xk, xr, rtol=1e-13, atol=1e-13 * np.abs(xr).max())
    assert np.allclose(pk, pr, rtol=1e-13, atol=1e-13 * np.abs(pr).max())
    assert np.array_equal(pk, pk.T)
    xk, pk = x.copy(), p.copy()                          # dt = 0: Φ = I, Q = 0, P and x unchanged
    phi0, q0, pat0, phv0 = _transition(which, 0.0)
    smoother._predict(xk, pk, phv0, pat0, q0, smoother._work_arrays(nk, n))
    assert np.array_equal(xk, x) and np.array_equal(pk, p)


@pytest.mark.parametrize("which", ["physical", "dense"])
def test_bryson_frazier_step_matches_reference(which):
    phi, _, pat, phv = _transition(which)
    rng = np.random.default_rng(5)
    nk = phi.shape[0]
    n = nk + 3
    a = rng.normal(size=(n, n))
    lmat = a @ a.T
    lam = rng.normal(size=n)
    h = np.zeros(n)
    h[:2] = rng.normal(size=2)
    h[nk + 1] = 1.0
    kgain = rng.normal(size=n)
    for nu_s, inv_s in ((0.7, 0.04), (0.0, 0.0)):           # a measurement used, and none
        lr, lmr = smoother.bf_step_reference(lam, lmat, phi, h, kgain, nu_s, inv_s)
        lk, lmk = lam.copy(), lmat.copy()
        smoother._bf_step(lk, lmk, phv, pat, h, kgain, nu_s, inv_s, smoother._work_arrays(nk, n))
        assert np.allclose(lk, lr, rtol=1e-12, atol=1e-12 * np.abs(lr).max())
        assert np.allclose(lmk, lmr, rtol=1e-12, atol=1e-12 * np.abs(lmr).max())
        assert np.array_equal(lmk, lmk.T)


def test_kept_transitions_reused_give_the_same_figures_bit_for_bit():
    # one segment: the first call keeps every event's (Φ, Q), the second reads them instead
    # of the series; the same numbers as computing them (kalman_rts_lean)
    t, fk, qc, hrow, y, rvar, x0, p0 = _problem()
    keep = rvar == 0.0
    cs = np.array([0, 1, 6, 7, 8, 9, hrow.shape[1] - 1])
    rc, fv = smoother.dynamics_nonzeros(fk)
    ref = smoother.kalman_rts_lean(t, rc, fv, qc, hrow, y, rvar, x0, p0, 5.0, keep, cs)
    pat = smoother.transition_pattern(rc, qc.size)
    phs = np.full((t.size, pat[1].size), np.nan)
    qs = np.full((t.size, qc.size, qc.size), np.nan)
    rest = (qc, hrow, y, rvar, x0, p0, 5.0, keep, cs, 5000, (pat, phs, qs))
    first = smoother.kalman_rts_lean(t, rc, fv, *rest, False)
    assert np.isfinite(phs).all() and np.isfinite(qs).all()
    fv_bad = np.full_like(fv, np.nan)                   # a reusing call does not look at F
    second = smoother.kalman_rts_lean(t, rc, fv_bad, *rest, True)
    for r, a_, b_ in zip(ref, first, second):
        assert np.array_equal(r, a_) and np.array_equal(r, b_)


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
