"""One-row value spikes of STATE: navigation words corrupted beyond bit repair.

A random bit error in a record the drive did not flag (docs/format.md section 7.6) is
not caught by the protected-block repair: the word decodes to a wrong value.  FLTST
flags such rows (STATE's ``q_value_suspect``) with :func:`value_suspects`; DMETOO,
LLPLOT, GTONYK and YPRGRF leave them out through :func:`row_suspects`, which reads the
flag or, for a file written before it, computes the same test.  Every stage shares this
one module, so no stage imports another.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from reference import geodesy

if TYPE_CHECKING:
    import pandas as pd

#: One-row outliers (docs/format.md section 7.6: a random bit error beyond bit repair in a record the drive
#: did not flag).  A step between navigation rows departs from what the neighbour's rate
#: word predicts (zero for a word without one) by more than ``tol + acc * dt**2``; a row
#: is suspect when both its steps do, in opposite directions, and the step over both
#: (row before to row after) does not (the value jumps and returns).  For a word without
#: a rate, opposite steps mean a turning point, whose steps a bounded second derivative
#: ``acc`` keeps below ``acc * dt**2``.  End rows (one neighbour) need twice that plus
#: ``rate_max * dt``, with the next step holding.
SPIKE_TOLERANCES = {
    # field: (tol, acc, rate_max)
    "position": (50.0, 5.0, 0.0),            # m, m/s^2 (steps predicted with the neighbours' velocities)
    "alt_m": (30.0, 5.0, 0.0),               # m, m/s^2 (predicted with the neighbours' vertical velocity)
    "baro_alt_m": (100.0, 5.0, 30.0),        # m, m/s^2, m/s (a 6000-ft/min climb)
    "velocity": (3.0, 5.0, 60.0),            # m/s, m/s^2 (an acceleration reversing within a block), m/s^2
    "attitude": (10.0, 10.0, 40.0),          # deg, deg/s^2, deg/s
    "dcm": (0.05, 0.2, 0.7),                 # 1, 1/s^2 (about 10 deg/s^2), 1/s
}
DCM_NORM_TOL = 0.01                          #: | |row| - 1 | and |row1 . row2| beyond this: suspect


def _spike_masks(steps, dt, pred_prev, pred_next, tol, acc, rate_max) -> np.ndarray:
    """Rows that are one-row outliers of several series at once: (k, n) from their
    ``steps`` (k, n - 1).

    ``pred_prev[i, j]`` / ``pred_next[i, j]`` are step j of series i predicted from row
    j / row j + 1 (a rate word times ``dt``; zero when there is none); ``tol``, ``acc``,
    ``rate_max`` (k,) each series' bounds; see :data:`SPIKE_TOLERANCES`.  Elementwise,
    so each row is what the series alone gives.
    """
    k, m = steps.shape
    out = np.zeros((k, m + 1), bool)
    if m < 2:
        return out
    pp, pn = pred_prev, pred_next
    tol, acc, rate_max = (np.asarray(v, float)[:, None] for v in (tol, acc, rate_max))
    lim = tol + acc * dt**2
    lim_end = 2.0 * lim + rate_max * dt
    e_l = np.nan_to_num(steps - pp, nan=np.inf)          # step j from row j's rate
    e_r = np.nan_to_num(steps - pn, nan=np.inf)          # step j from row j+1's rate
    a, b = e_l[:, :-1], e_r[:, 1:]                      # row k = 1..n-2: into it, out of it
    with np.errstate(invalid="ignore"):
        pair = np.abs(steps[:, :-1] + steps[:, 1:] - pp[:, :-1] - pn[:, 1:])
        out[:, 1:-1] = (np.abs(a) > lim[:, :-1]) & (np.abs(b) > lim[:, 1:]) & (np.sign(a) != np.sign(b)) \
            & (pair <= 0.5 * np.minimum(np.abs(a), np.abs(b)))
        out[:, 0] = (np.abs(e_r[:, 0]) > lim_end[:, 0]) & (np.abs(e_l[:, 1]) <= lim[:, 1])
        out[:, -1] = (np.abs(e_l[:, -1]) > lim_end[:, -1]) & (np.abs(e_r[:, -2]) <= lim[:, -2])
    return out


def _spike_mask(steps, dt, pred_prev=None, pred_next=None, *, tol, acc, rate_max):
    """Rows that are one-row outliers of a series given by its ``steps`` (n - 1)
    (:func:`_spike_masks` of one series; a prediction not given is zero)."""
    steps = np.asarray(steps, float)
    zero = np.zeros(steps.size)
    pp = zero if pred_prev is None else pred_prev
    pn = zero if pred_next is None else pred_next
    return _spike_masks(steps[None, :], dt, np.asarray(pp, float)[None, :], np.asarray(pn, float)[None, :],
                        [tol], [acc], [rate_max])[0]


def value_suspects(rows) -> dict[str, np.ndarray]:
    """One-row value spikes of navigation rows, per field: ``{column or 'dcm': mask}``.

    ``rows`` is a mapping of STATE columns (a DataFrame or the dict of build_state),
    restricted to consecutive navigation rows; columns it lacks are not tested.
    Position is tested north and east (``lat_deg``, ``lon_deg``) against the step the
    neighbours' velocities predict, ``alt_m`` against the vertical velocity, the
    velocities, baro altitude and attitude against their neighbours with the physical
    bounds of :data:`SPIKE_TOLERANCES`; the DCM rows must stay unit length and
    orthogonal and its elements must not spike.  A non-finite value is suspect.  All
    vectorised: every series' steps stacked and tested at once (:func:`_spike_masks`).
    """
    def col(c):
        return np.asarray(rows[c], float) if c in rows else None

    t = col("t_s")
    n = 0 if t is None else t.size
    out: dict[str, np.ndarray] = {}
    if n == 0:
        return out
    dt = np.diff(t)
    zero = np.zeros(n - 1)
    series = []                       # (output name, steps, pred_prev, pred_next, bounds, rows always suspect)

    def add(name, steps, bounds, pp=zero, pn=zero, bad=None):
        series.append((name, np.asarray(steps, float), pp, pn, bounds, bad))

    lat, lon = col("lat_deg"), col("lon_deg")
    if lat is not None and lon is not None:
        bad = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90.0))
        la, lo = np.where(bad, 0.0, lat), np.where(bad, 0.0, lon)
        step_n, step_e = geodesy.ne_offset_m(la[1:], lo[1:], la[:-1], lo[:-1])
        for name, step, vc in (("lat_deg", step_n, "vn_mps"), ("lon_deg", step_e, "ve_mps")):
            v = col(vc)
            v = np.zeros(n) if v is None else np.nan_to_num(v)
            add(name, step, SPIKE_TOLERANCES["position"], v[:-1] * dt, v[1:] * dt, bad)
    alt, vu = col("alt_m"), col("vu_mps")
    if alt is not None:
        v = np.zeros(n) if vu is None else np.nan_to_num(vu)
        # no vertical velocity: the bounds of the baro altitude
        add("alt_m", np.diff(alt), SPIKE_TOLERANCES["alt_m" if vu is not None else "baro_alt_m"],
            v[:-1] * dt, v[1:] * dt, ~np.isfinite(alt))
    b = col("baro_alt_m")
    if b is not None:
        add("baro_alt_m", np.diff(b), SPIKE_TOLERANCES["baro_alt_m"], bad=~np.isfinite(b))
    for c in ("vn_mps", "ve_mps", "vu_mps"):
        v = col(c)
        if v is not None:
            add(c, np.diff(v), SPIKE_TOLERANCES["velocity"], bad=~np.isfinite(v))
    for c in ("roll_deg", "pitch_deg", "heading_deg", "wander_deg"):
        a = col(c)
        if a is not None:
            add(c, (np.diff(a) + 180.0) % 360.0 - 180.0, SPIKE_TOLERANCES["attitude"], bad=~np.isfinite(a))
    names = ("c11", "c12", "c13", "c21", "c22", "c23")
    dcm = None
    if all(c in rows for c in names):
        d = np.column_stack([col(c) for c in names])
        r1, r2 = d[:, :3], d[:, 3:]
        with np.errstate(invalid="ignore"):
            dcm = ~np.isfinite(d).all(axis=1)
            dcm |= (np.abs(np.linalg.norm(r1, axis=1) - 1.0) > DCM_NORM_TOL) \
                | (np.abs(np.linalg.norm(r2, axis=1) - 1.0) > DCM_NORM_TOL) \
                | (np.abs(np.einsum("ij,ij->i", r1, r2)) > DCM_NORM_TOL)
        for j in range(6):
            add("dcm", np.diff(d[:, j]), SPIKE_TOLERANCES["dcm"])
    if not series:
        return out
    masks = _spike_masks(np.stack([s[1] for s in series]), dt, np.stack([s[2] for s in series]),
                         np.stack([s[3] for s in series]), *zip(*(s[4] for s in series)))
    for (name, *_, bad), m in zip(series, masks):
        if name == "dcm":
            dcm |= m
        else:
            out[name] = m if bad is None else bad | m
    if dcm is not None:
        out["dcm"] = dcm
    return out


def row_suspects(nav_rows) -> np.ndarray:
    """Suspect rows of consecutive navigation rows (a DataFrame of STATE columns).

    STATE's ``q_value_suspect`` when the file has it; for an older file the same test,
    :func:`value_suspects`, computed here.  Rows with a non-finite or impossible
    position are always suspect.
    """
    lat = nav_rows["lat_deg"].to_numpy(float) if "lat_deg" in nav_rows else np.zeros(len(nav_rows))
    lon = nav_rows["lon_deg"].to_numpy(float) if "lon_deg" in nav_rows else np.zeros(len(nav_rows))
    bad = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90.0))
    if "q_value_suspect" in nav_rows:
        return bad | nav_rows["q_value_suspect"].to_numpy(bool)
    for m in value_suspects(nav_rows).values():
        bad |= m
    return bad


def suspect_summary(t_s, block, nav, fields: dict[str, np.ndarray]) -> tuple[np.ndarray, list[dict]]:
    """(row mask over all rows, decode.json list) from :func:`value_suspects` of the nav rows."""
    nav = np.asarray(nav, bool)
    idx = np.flatnonzero(nav)
    mask = np.zeros(nav.size, bool)
    if not fields or idx.size == 0:
        return mask, []
    names = list(fields)
    stack = np.column_stack([fields[k] for k in names])
    hit = stack.any(axis=1)
    mask[idx[hit]] = True
    listing = [{"row": int(idx[k]), "block": int(block[idx[k]]), "t_s": float(t_s[idx[k]]),
                "fields": [names[j] for j in np.flatnonzero(stack[k])]} for k in np.flatnonzero(hit)]
    return mask, listing

def value_suspect_rows(state: pd.DataFrame, nav: np.ndarray) -> np.ndarray:
    """Rows not drawn: STATE's ``q_value_suspect`` (one-row value spikes, docs/format.md section 7.6), or
    for an older file the same test on the navigation rows
    (:func:`row_suspects`, without its position-validity part)."""
    if "q_value_suspect" in state.columns:
        return state["q_value_suspect"].to_numpy(dtype=bool)
    out = np.zeros(len(state), bool)
    idx = np.flatnonzero(nav)
    for m in value_suspects(state.iloc[idx]).values():
        out[idx[m]] = True
    return out
