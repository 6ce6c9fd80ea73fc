"""Plot helpers shared by the plotting stages (no stage imports another)."""

from __future__ import annotations

import warnings

import numpy as np

#: Above this many points a time history is drawn as its min/max envelope.
PLOT_MAX_POINTS = 20000


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = PLOT_MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """A long series reduced for plotting to the minimum and maximum of each of
    ``max_points / 2`` bins (so spikes stay visible); short series unchanged."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(y) <= max_points:
        return t, y
    k = int(np.ceil(2 * len(y) / max_points))
    n = len(y) // k * k
    yb = y[:n].reshape(-1, k)
    tb = t[:n].reshape(-1, k)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN bins (gaps) stay NaN
        lo, hi = np.nanmin(yb, axis=1), np.nanmax(yb, axis=1)
    tt = np.repeat(tb.mean(axis=1), 2)
    yy = np.column_stack([lo, hi]).ravel()
    return np.concatenate([tt, t[n:]]), np.concatenate([yy, y[n:]])
