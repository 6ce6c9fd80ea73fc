"""pipeline.plotting.fixed_layout: margins and gaps in inches, whatever the figure's size."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pipeline.plotting import fixed_layout  # noqa: E402


@pytest.mark.parametrize("size_in, rows, cols", [((10, 9), 4, 1), ((10, 8), 2, 2), ((15, 12), 6, 2)])
def test_fixed_layout_puts_the_axes_at_the_margins_and_gaps_asked(size_in, rows, cols):
    fig, axes = plt.subplots(rows, cols, figsize=size_in, constrained_layout=True, squeeze=False)
    m = {"left_in": 0.95, "right_in": 0.75, "top_in": 0.3, "bottom_in": 0.5, "hspace_in": 0.4, "wspace_in": 0.7}
    fixed_layout(fig, **m)
    assert fig.get_layout_engine() is None                       # no per-draw measuring
    w, h = size_in
    boxes = np.array([[ax.get_position().bounds for ax in row] for row in axes])   # x0, y0, w, h
    assert boxes[:, 0, 0] * w == pytest.approx(m["left_in"])
    assert (1 - boxes[:, -1, 0] - boxes[:, -1, 2]) * w == pytest.approx(m["right_in"])
    assert (1 - boxes[0, :, 1] - boxes[0, :, 3]) * h == pytest.approx(m["top_in"])
    assert boxes[-1, :, 1] * h == pytest.approx(m["bottom_in"])
    if rows > 1:      # the bottom of a row to the top of the next one down
        assert (boxes[0, 0, 1] - boxes[1, 0, 1] - boxes[1, 0, 3]) * h == pytest.approx(m["hspace_in"])
    if cols > 1:
        assert (boxes[0, 1, 0] - boxes[0, 0, 0] - boxes[0, 0, 2]) * w == pytest.approx(m["wspace_in"])
    plt.close(fig)


def test_fixed_layout_refuses_margins_wider_than_the_figure():
    fig, _ = plt.subplots(2, 1, figsize=(2, 2))
    with pytest.raises(ValueError, match="no room for the axes in a 2 x 2 in figure"):
        fixed_layout(fig, left_in=1.0, right_in=1.0)
    plt.close(fig)
