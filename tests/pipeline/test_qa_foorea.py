"""QA: FOOREA's peak labels do not print over each other (enroute-crows: the labels of
the 0.67 and 0.86 Hz peaks, and of 1.92 and 2.81 Hz, overlapped)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from pipeline import foorea, spectra  # noqa: E402


def test_close_peaks_get_labels_that_do_not_overlap():
    fs = 40.0
    t = np.arange(0.0, 400.0, 1.0 / fs)
    rng = np.random.default_rng(5)
    freqs = (0.67, 0.86, 1.92, 2.81, 10.5, 19.0)
    x = sum(a * np.sin(2 * np.pi * f * t) for f, a in zip(freqs, (0.3, 0.25, 0.08, 0.1, 1.0, 0.3)))
    x = x + 0.01 * rng.standard_normal(t.size)
    psd = spectra.welch_psd(x, fs, 0.05)
    peaks = pd.DataFrame({"freq_hz": [10.5, 19.0, 0.67, 0.86, 2.81, 1.92],
                          "power": [1.0, 0.05, 0.03, 0.024, 0.004, 0.0017],
                          "label": ["2/rev", "4/rev alias", "", "", "", "8/rev alias"]})
    fig = foorea.plot_spectrum(t, x, psd, peaks, "deg/s", "gyro 2")
    ax = fig.axes[1]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = [Text.get_window_extent(a, r) for a in ax.texts]        # the text alone, not its leader line
    assert [a.get_text().split(" Hz")[0] for a in ax.texts] == ["10.50", "19.00", "0.67", "0.86", "2.81", "1.92"]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (ax.texts[i].get_text(), ax.texts[j].get_text())
    top = ax.get_window_extent(r).y1
    assert max(b.y1 for b in boxes) <= top                            # inside the axes, not over the title
