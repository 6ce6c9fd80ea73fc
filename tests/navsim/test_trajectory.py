"""Truth trajectories: closed-form consistency and an independent integration.

The key check: an independent high-order integration, written here in ECEF
(the trajectory itself works in NED on the ellipsoid), of the exact 160-Hz increments
of a 10-minute flight segment reproduces the truth attitude to 1e-8 rad and the
position to 1 mm.
"""

import numpy as np
import pytest
from numba import njit

from navsim.plans import load_plan
from navsim.truth import build_trajectory
from navsim.truth.trajectory import hermite_coef
from tetradcore import earth
from tetradcore.units import G0_MPS2


@pytest.fixture(scope="module")
def triangle():
    return build_trajectory(load_plan("triangle"), np.random.default_rng(7))


def test_hermite_matches_end_conditions():
    rng = np.random.default_rng(0)
    p, v, a = rng.standard_normal((3, 5))
    dt = 0.7
    c = hermite_coef(p, v, a, dt)
    for i in range(4):
        poly = np.polynomial.Polynomial(c[i])
        for x, k in ((0.0, i), (dt, i + 1)):
            assert abs(poly(x) - p[k]) < 1e-12
            assert abs(poly.deriv(1)(x) - v[k]) < 1e-11
            assert abs(poly.deriv(2)(x) - a[k]) < 1e-10


def test_velocity_and_rates_are_derivatives(triangle):
    """v_n is the derivative of the position, ω_nb the derivative of the attitude."""
    t = np.array([-100.3, 150.2, 800.7, 2000.1, 3000.55])
    e = 1e-3
    s = triangle.sample(t)
    S = [triangle.sample(t + k * e) for k in (-2, -1, 1, 2)]

    def d(get):   # fourth-order central difference
        return (get(S[0]) - 8 * get(S[1]) + 8 * get(S[2]) - get(S[3])) / (12 * e)

    rm, rn = earth.radii_m(s.lat_rad)
    vn = d(lambda x: x.lat_rad) * (rm + s.alt_m)
    ve = d(lambda x: x.lon_rad) * (rn + s.alt_m) * np.cos(s.lat_rad)
    vd = -d(lambda x: x.alt_m)
    assert np.max(np.abs(np.stack([vn, ve, vd], 1) - s.vel_ned_mps)) < 1e-5
    # C_nbᵀ dC_nb/dt = [ω_nb×];  ω_nb = ω_ib − C_bn (ω_ie + ω_en)
    dC = d(lambda x: x.mat_nb)
    om = np.einsum("nji,njk->nik", s.mat_nb, dC)
    w_nb = np.stack([om[:, 2, 1], om[:, 0, 2], om[:, 1, 0]], 1)
    w_in = earth.earth_rate_ned(s.lat_rad) + earth.transport_rate_ned(
        s.lat_rad, s.alt_m, s.vel_ned_mps[:, 0], s.vel_ned_mps[:, 1])
    w_ib = w_nb + np.einsum("nji,nj->ni", s.mat_nb, w_in)
    assert np.max(np.abs(w_ib - s.omega_ib_b_rad_s)) < 1e-7


def test_acceleration_continuous_across_knots(triangle):
    tk = triangle.knot_t0_s + triangle.knot_dt_s * np.array([400, 1100, 2050])
    a, b = triangle.sample(tk - 1e-7), triangle.sample(tk + 1e-7)
    assert np.max(np.abs(a.f_b_mps2 - b.f_b_mps2)) < 1e-4
    assert np.max(np.abs(a.omega_ib_b_rad_s - b.omega_ib_b_rad_s)) < 1e-6


def test_coordinated_turn_and_flight_envelope():
    from navsim.plans import parse_plan

    # a calm copy of the triangle: no vibration or turbulence, so the turn itself is visible
    doc = dict(load_plan("triangle").raw)
    doc["vibration"] = {"angular_deg_s": 0.0, "linear_g": 0.0}
    doc["turbulence"] = {"attitude_deg": 0.0, "linear_mps2": 0.0}
    doc["alignment"] = dict(doc["alignment"], gust_deg=0.0, gust_mps2=0.0)
    plan = parse_plan(doc, "calm.toml")
    traj = build_trajectory(plan, np.random.default_rng(1))
    turn = next(s for s in traj.segments if s["type"] == "turn360")
    t = np.linspace(turn["t_start_s"] + 30, turn["t_end_s"] - 30, 50)
    s = traj.sample(t)
    v = np.hypot(s.vel_ned_mps[:, 0], s.vel_ned_mps[:, 1])
    rate = np.gradient(np.unwrap(s.heading_rad), t)
    assert np.allclose(np.abs(rate), np.deg2rad(2.0), rtol=0.02)
    # bank from speed and turn rate; no side force in a coordinated turn
    assert np.allclose(np.tan(s.roll_rad), v * rate / G0_MPS2, atol=2e-3)
    assert np.max(np.abs(s.f_b_mps2[:, 1])) < 0.02
    tab = traj.to_truth_table(1.0)
    assert tab["alt_m"].max() < 5000 * 0.3048
    assert 1.0 <= traj.duration_s / 3600 <= 3.0


def test_truth_table_columns(triangle):
    tab = triangle.to_truth_table(40.0)
    assert list(tab) == ["t_s", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vu_mps",
                         "roll_deg", "pitch_deg", "heading_deg"]
    assert tab["t_s"][0] == triangle.t_start_s == -300.0
    assert np.allclose(np.diff(tab["t_s"][:100]), 0.025)
    assert np.all((tab["heading_deg"] >= 0) & (tab["heading_deg"] < 360))


def test_marks_over_landmarks(triangle):
    from reference.catalog import landmark

    assert [n for _, n in triangle.marks] == [12, 13, 14, 13, 12, 1]
    for t, n in triangle.marks:
        lm = landmark(n)
        s = triangle.sample([t])
        d = earth.ned_displacement_m(np.deg2rad(lm.lat_deg), np.deg2rad(lm.lon_deg), 0.0,
                                     s.lat_rad[0], s.lon_rad[0], 0.0)
        assert np.hypot(d[0], d[1]) < 60.0, (n, d)


def test_seeded_turbulence(triangle):
    again = build_trajectory(load_plan("triangle"), np.random.default_rng(7))
    other = build_trajectory(load_plan("triangle"), np.random.default_rng(8))
    t = np.array([500.0, 1500.0])
    assert np.array_equal(triangle.sample(t).f_b_mps2, again.sample(t).f_b_mps2)
    assert not np.allclose(triangle.sample(t).f_b_mps2, other.sample(t).f_b_mps2)


# ----------------------------------------------------------- independent integration
def _deriv_weights(offsets, x):
    """Weights of the derivative at x of the Lagrange polynomial through ``offsets``."""
    n = len(offsets)
    w = np.zeros(n)
    for j in range(n):
        others = [offsets[m] for m in range(n) if m != j]
        den = np.prod([offsets[j] - o for o in others])
        s = 0.0
        for k in range(len(others)):
            s += np.prod([x - o for i, o in enumerate(others) if i != k])
        w[j] = s / den
    return w


@njit(cache=True)
def _geodetic(x, y, z):
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - earth.E2))
    h = 0.0
    for _ in range(6):
        s = np.sin(lat)
        rn = earth.A_M / np.sqrt(1.0 - earth.E2 * s * s)
        h = p / np.cos(lat) - rn
        lat = np.arctan2(z, p * (1.0 - earth.E2 * rn / (rn + h)))
    return lat, lon, h


@njit(cache=True)
def _rhs(q, v, r, w, f, dq, dv, dr):
    """ECEF strapdown equations: q̇ = ½ q⊗ω − ½ Ω⊗q, v̇ = C f + g − 2Ω×v, ṙ = v."""
    W = earth.OMEGA_IE_RAD_S
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    # ½ q ⊗ (0, w)
    a0 = -q1 * w[0] - q2 * w[1] - q3 * w[2]
    a1 = q0 * w[0] + q2 * w[2] - q3 * w[1]
    a2 = q0 * w[1] + q3 * w[0] - q1 * w[2]
    a3 = q0 * w[2] + q1 * w[1] - q2 * w[0]
    # ½ (0, 0, 0, W) ⊗ q
    b0 = -W * q3
    b1 = -W * q2
    b2 = W * q1
    b3 = W * q0
    dq[0] = 0.5 * (a0 - b0)
    dq[1] = 0.5 * (a1 - b1)
    dq[2] = 0.5 * (a2 - b2)
    dq[3] = 0.5 * (a3 - b3)
    c00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    c01 = 2 * (q1 * q2 - q0 * q3)
    c02 = 2 * (q1 * q3 + q0 * q2)
    c10 = 2 * (q1 * q2 + q0 * q3)
    c11 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    c12 = 2 * (q2 * q3 - q0 * q1)
    c20 = 2 * (q1 * q3 - q0 * q2)
    c21 = 2 * (q2 * q3 + q0 * q1)
    c22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    lat, lon, h = _geodetic(r[0], r[1], r[2])
    g = earth.gravity_mps2(lat, h)
    # gravity along the ellipsoid normal, down: −(cos φ cos λ, cos φ sin λ, sin φ)
    gx = -g * np.cos(lat) * np.cos(lon)
    gy = -g * np.cos(lat) * np.sin(lon)
    gz = -g * np.sin(lat)
    dv[0] = c00 * f[0] + c01 * f[1] + c02 * f[2] + gx + 2 * W * v[1]
    dv[1] = c10 * f[0] + c11 * f[1] + c12 * f[2] + gy - 2 * W * v[0]
    dv[2] = c20 * f[0] + c21 * f[1] + c22 * f[2] + gz
    dr[0] = v[0]
    dr[1] = v[1]
    dr[2] = v[2]


@njit(cache=True)
def _rk4(q, v, r, wq, fq, H):
    """RK4 with step H over quarter-sample inputs: step i uses wq[2i], wq[2i+1], wq[2i+2]."""
    nsteps = (wq.shape[0] - 1) // 2
    k = np.empty((4, 10))
    y = np.empty(10)
    ys = np.empty(10)
    y[:4] = q
    y[4:7] = v
    y[7:] = r
    for i in range(nsteps):
        for s in range(4):
            c = (0.0, 0.5, 0.5, 1.0)[s]
            if s == 0:
                ys[:] = y
            else:
                ys[:] = y + c * H * k[s - 1]
            j = 2 * i + (0, 1, 1, 2)[s]
            _rhs(ys[:4], ys[4:7], ys[7:], wq[j], fq[j], k[s, :4], k[s, 4:7], k[s, 7:])
        y += H / 6.0 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
        nq = np.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2 + y[3] ** 2)
        y[:4] /= nq
    return y


def _quat_from_dcm(C):
    q0 = 0.5 * np.sqrt(1 + np.trace(C))
    return np.array([q0, (C[2, 1] - C[1, 2]) / (4 * q0), (C[0, 2] - C[2, 0]) / (4 * q0),
                     (C[1, 0] - C[0, 1]) / (4 * q0)])


def _dcm_from_quat(q):
    q0, q1, q2, q3 = q
    return np.array([[q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
                     [2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)],
                     [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3]])


def _truth_ecef(traj, t):
    s = traj.sample([t])
    Cen = earth.mat_en(s.lat_rad[0], s.lon_rad[0])
    return (Cen @ s.mat_nb[0], Cen @ s.vel_ned_mps[0],
            earth.geodetic_to_ecef(s.lat_rad[0], s.lon_rad[0], s.alt_m[0]))


def test_independent_integration_reproduces_truth(triangle):
    """ECEF RK4 of the exact 160-Hz increments: 10 minutes with a 360° turn, rotor
    vibration and turbulence -> attitude within 1e-8 rad, position within 1 mm."""
    h = 1.0 / 160.0
    t0, t1 = 650.0, 1250.0          # cruise to Calaveras, the turn over it, cruise on
    pad = 8
    edges = t0 - pad * h + h * np.arange(int(round((t1 - t0) / h)) + 2 * pad + 1)
    dth, dv, _, _ = triangle.increments(edges)
    th = np.vstack([np.zeros(3), np.cumsum(dth, 0)])
    vv = np.vstack([np.zeros(3), np.cumsum(dv, 0)])
    # rates at quarter-sample points from the derivative of the interpolated cumulative sums
    stencil = np.arange(-5, 7)      # degree-11 interpolation of the cumulative sums
    n = int(round((t1 - t0) / h))
    wq = np.empty((4 * n + 1, 3))
    fq = np.empty((4 * n + 1, 3))
    ks = pad + np.arange(n + 1)
    for j in range(4):
        wts = _deriv_weights(stencil, j / 4) / h
        kk = ks if j == 0 else ks[:-1]
        wq[j::4] = sum(wts[m] * (th[kk + stencil[m]] - th[kk]) for m in range(12))
        fq[j::4] = sum(wts[m] * (vv[kk + stencil[m]] - vv[kk]) for m in range(12))
    C0, v0, r0 = _truth_ecef(triangle, t0)
    y = _rk4(_quat_from_dcm(C0), v0.copy(), r0.copy(), wq, fq, h / 2)
    C1, _, r1 = _truth_ecef(triangle, t1)
    dC = _dcm_from_quat(y[:4]).T @ C1
    att_err = np.linalg.norm([dC[2, 1] - dC[1, 2], dC[0, 2] - dC[2, 0], dC[1, 0] - dC[0, 1]]) / 2
    pos_err = np.linalg.norm(y[7:] - r1)
    assert att_err < 1e-8, att_err
    assert pos_err < 1e-3, pos_err


def test_nominal_dynamics_step_matches_python_reference():
    """One step of the helicopter model (numba) against a plain-Python step."""
    import math

    from navsim.truth import flight as F

    def ratelim(ref, cmd, k, lim, dt):
        return ref + max(-lim, min(lim, k * (cmd - ref))) * dt

    def step(lat, lon, h, V, Vd, Vref, chi, r, rd, rref, vz, vzd, vzref, vcmd, rcmd, zcmd, rm, rn, dt):
        Vref = ratelim(Vref, vcmd, 0.5, F.ACCEL_MAX_MPS2, dt)
        rref = ratelim(rref, rcmd, 1.0, F.TURN_ACC_MAX_RAD_S2, dt)
        vzref = ratelim(vzref, zcmd, 0.5, F.VZ_ACCEL_MAX_MPS2, dt)
        acc = [w * w * (ref - x) - 2 * w * xd for w, ref, x, xd in
               ((F.W_V, Vref, V, Vd), (F.W_R, rref, r, rd), (F.W_Z, vzref, vz, vzd))]
        V, Vd = V + Vd * dt + acc[0] * dt * dt / 2, Vd + acc[0] * dt
        r, rd = r + rd * dt + acc[1] * dt * dt / 2, rd + acc[1] * dt
        vz, vzd = vz + vzd * dt + acc[2] * dt * dt / 2, vzd + acc[2] * dt
        chi = chi + r * dt
        lat = lat + V * math.cos(chi) / (rm + h) * dt
        lon = lon + V * math.sin(chi) / ((rn + h) * math.cos(lat)) * dt
        return lat, lon, h + vz * dt, V, Vd, Vref, chi, r, rd, rref, vz, vzd, vzref

    rng = np.random.default_rng(4)
    for _ in range(20):
        state = [0.65 + 0.01 * rng.standard_normal(), -2.13, 500 * rng.uniform(), 40 * rng.uniform(),
                 rng.standard_normal(), 40 * rng.uniform(), rng.uniform(0, 6), 0.05 * rng.standard_normal(),
                 0.01 * rng.standard_normal(), 0.05 * rng.standard_normal(), rng.standard_normal(),
                 0.1 * rng.standard_normal(), rng.standard_normal()]
        cmds = [50 * rng.uniform(), 0.05 * rng.standard_normal(), 3 * rng.standard_normal()]
        rm, rn = earth.radii_m(state[0])
        got = F._dyn_step(*state, *cmds, rm, rn, F.FINE_DT_S)
        want = step(*state, *cmds, rm, rn, F.FINE_DT_S)
        assert np.allclose(got, want, rtol=1e-14, atol=1e-15)


def _increments_by_sections(traj, edges, threads, monkeypatch):
    """traj.increments with the kernel cut into sections of at least 64 intervals."""
    from navsim.truth import trajectory as tmod

    monkeypatch.setattr(tmod, "MIN_SECTION", 64)
    monkeypatch.setattr(tmod, "kernel_threads", lambda: threads)
    return traj.increments(edges)


@pytest.mark.parametrize("uniform", [True, False])
def test_threaded_sections_are_bit_identical(triangle, uniform, monkeypatch):
    """The increments (and samples) of a span cut into 1, 2 or 5 thread sections are the
    same bits: a later section rebuilds the rotated sines the sequential pass carries."""
    if uniform:
        edges = 1000.0 + np.arange(3001) / 160.0
    else:
        edges = np.sort(np.random.default_rng(4).uniform(1000.0, 1020.0, 3001))
    one = _increments_by_sections(triangle, edges, 1, monkeypatch)
    for threads in (2, 5):
        got = _increments_by_sections(triangle, edges, threads, monkeypatch)
        for a, b in zip(one, got):
            np.testing.assert_array_equal(a, b)
    s1 = triangle.sample(edges)
    from navsim.truth import trajectory as tmod

    monkeypatch.setattr(tmod, "kernel_threads", lambda: 3)
    s3 = triangle.sample(edges)
    for f in ("lat_rad", "lon_rad", "alt_m", "vel_ned_mps", "mat_nb", "omega_ib_b_rad_s", "f_b_mps2"):
        np.testing.assert_array_equal(getattr(s1, f), getattr(s3, f), err_msg=f)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_started_kernels_equal_the_waited_ones(triangle, threads, monkeypatch):
    """increments_start / sample_start / truth_rows_start (all sections on the workers,
    or on a caller's executor) give the bits of increments / sample / to_truth_table;
    truth_table_chunks (each next piece started ahead, the first one given) equals the
    whole table."""
    from concurrent.futures import ThreadPoolExecutor

    from navsim.truth import trajectory as tmod

    monkeypatch.setattr(tmod, "MIN_SECTION", 64)
    monkeypatch.setattr(tmod, "kernel_threads", lambda: threads)
    edges = 1000.0 + np.arange(3001) / 160.0
    pending = triangle.increments_start(edges)
    want = triangle.increments(edges)
    for a, b in zip(want, pending.wait()):
        np.testing.assert_array_equal(a, b)
    with ThreadPoolExecutor(max_workers=1) as ex:
        started = [triangle.sample_start(edges), triangle.sample_start(edges, executor=ex)]
        s1 = triangle.sample(edges)
        for p in started:
            s2 = p.wait()
            for f in ("lat_rad", "alt_m", "vel_ned_mps", "mat_nb", "heading_rad", "omega_ib_b_rad_s", "f_b_mps2"):
                np.testing.assert_array_equal(getattr(s1, f), getattr(s2, f), err_msg=f)
        whole = triangle.to_truth_table(40.0)
        n = triangle.truth_rows(40.0)
        first = triangle.truth_rows_start(40.0, 0, 7000, executor=ex)
        parts = list(triangle.truth_table_chunks(40.0, rows=7000, first=first))
    assert len(parts) == -(-n // 7000)
    for c in whole:
        np.testing.assert_array_equal(np.concatenate([p[c] for p in parts]), whole[c], err_msg=c)


def increments_step_reference(traj, ta_s, tb_s, quad_points=4):
    """Pure-Python reference of one step of the increments kernel: the Lobatto
    quadrature over [ta, tb] of ω_ib_b, f_b and ω ωᵀ from the trajectory sampled at the
    nodes (direct sines, no rotations, no shared end points)."""
    from navsim.truth.kernel import lobatto

    xq, wq = lobatto(quad_points)
    h = tb_s - ta_s
    s = traj.sample(ta_s + xq * h)
    w, f = s.omega_ib_b_rad_s, s.f_b_mps2
    ww = np.einsum("ni,nj->nij", w, w)[:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    return h * (wq @ w), h * (wq @ f), h * (wq @ ww), w[0], w[-1]


def test_increments_kernel_step_matches_python_reference(triangle):
    """Intervals after 0, 63, 64, 65, 200 and 999 rotation steps (anchors every 64) agree
    with the reference quadrature to the rounding of the rotated sines.

    Edges a power-of-two interval apart near t = 8 s: the node times are exact to
    2e-15 s, so the direct sines of the reference and the kernel's rotations differ by
    the rotations' own rounding only (at t = 2000 s the rounding of the times, 2e-13 s,
    moves a 21-Hz phase by 3e-11 rad, which is what the two would differ by)."""
    edges = 8.0 + np.arange(1001) / 128.0
    dth, dv, dww, w_edge = triangle.increments(edges)
    for i in (0, 63, 64, 65, 200, 999):
        r_th, r_dv, r_ww, w0, w1 = increments_step_reference(triangle, edges[i], edges[i + 1])
        for got, want in ((dth[i], r_th), (dv[i], r_dv), (dww[i], r_ww), (w_edge[i], w0), (w_edge[i + 1], w1)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


def test_truth_kernel_gives_the_sample_kernels_bits(triangle):
    """The truth.parquet kernel (_truth_core: position, velocity and attitude only) gives
    the bits of the full sampling kernel (_sample_core) for them, with envelopes live and
    dead (the triangle's turbulence and ground gusts) and with coning; the truth table is
    the sample's columns."""
    from navsim.truth import kernel as K
    from navsim.truth.motion_table import coning_trajectory

    coning = coning_trajectory(0.01, 2 * np.pi * 2.0, 0.65, -2.1, 10.0, 30.0)
    for traj, t in ((triangle, np.linspace(triangle.t_start_s, triangle.t_end_s, 20_011)),
                    (coning, np.linspace(0.0, 30.0, 2_001))):
        n = t.size
        full = traj._sample_arrays(n)
        K._sample_core(0, n, t, *traj.kernel_args(), *full, *K.sample_scratch(traj._om, traj.coef))
        part = (np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3, 3)))
        K._truth_core(0, n, t, *traj.kernel_args(), *part, *K.truth_scratch(traj._om, traj.coef))
        for name, a, b in zip(("pos", "v_n", "mat_nb"), full, part):
            np.testing.assert_array_equal(a, b, err_msg=name)
    tab = triangle.to_truth_table(40.0)
    s = triangle.sample(tab["t_s"])
    for col, want in (("lat_deg", np.rad2deg(s.lat_rad)), ("vu_mps", -s.vel_ned_mps[:, 2]),
                      ("roll_deg", np.rad2deg(s.roll_rad)), ("heading_deg", np.rad2deg(s.heading_rad))):
        np.testing.assert_array_equal(tab[col], want, err_msg=col)


def test_fd_derivatives_at_some_indices_are_the_whole_signals_bits():
    """fd_derivatives(y, dt, at=idx) (the trajectory builder's knots only) is the
    whole-signal result at idx bit for bit: inner points, both end rules, short signals."""
    from navsim.truth.trajectory import fd_derivatives

    rng = np.random.default_rng(3)
    for n in (5, 6, 9, 101, 4001):
        y = np.cumsum(rng.standard_normal(n))
        w1, w2 = fd_derivatives(y, 0.05)
        for at in (np.arange(n), np.arange(0, n, 20), np.array([0, 1, n - 2, n - 1]), np.array([2, n - 3])):
            g1, g2 = fd_derivatives(y, 0.05, at=at)
            np.testing.assert_array_equal(g1, w1[at])
            np.testing.assert_array_equal(g2, w2[at])
