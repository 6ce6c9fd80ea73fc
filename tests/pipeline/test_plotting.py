"""pipeline.plotting: fixed_layout (margins and gaps in inches, whatever the figure's size),
lean_ticks (the same pixels from fewer tick objects), the truth readers."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pipeline.plotting import fixed_layout, lean_ticks  # noqa: E402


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


def _lean_ticks_figure(lean: bool):
    """Stacked shared-x panels, a secondary axis, a log axis with minor ticks and grid,
    and a panel of one tick in view; drawn (with ``lean_ticks`` when ``lean``)."""
    fig, axes = plt.subplots(4, 1, figsize=(6, 7), dpi=60, sharex=True)
    t = np.linspace(-3.0, 67.0, 500)
    axes[0].plot(t, 0.3 * np.sin(t / 9.0) - 0.2)
    axes[1].plot(t, 1e-3 * np.cos(t / 5.0) + 4.2e-3)        # a formatter offset/precision case
    axes[1].secondary_yaxis("right", functions=(lambda v: v * 1852.0, lambda v: v / 1852.0))
    axes[2].semilogy(t, 10 ** (t / 20.0))
    axes[2].grid(True, which="both", lw=0.3)
    axes[3].plot(t, t * 0 + 1.0)
    axes[3].set_ylim(0.95, 1.05)                            # ticks every 0.02: five inside
    for ax in axes[:3]:
        ax.grid(True, alpha=0.4)
    fixed_layout(fig)
    if lean:
        lean_ticks(fig)
    fig.canvas.draw()
    return fig, axes


def _labels_in_view(axis) -> list[str]:
    """The texts of an axis' major tick labels that lie inside its view (those drawn)."""
    lo, hi = sorted(axis.get_view_interval())
    k = 0 if axis.axis_name == "x" else 1
    eps = 1e-9 * (hi - lo)
    return [t.get_text() for t in axis.get_ticklabels() if lo - eps <= t.get_position()[k] <= hi + eps]


def test_lean_ticks_draws_the_same_pixels_from_ticks_inside_the_view_only():
    fig0, axes0 = _lean_ticks_figure(lean=False)
    fig1, axes1 = _lean_ticks_figure(lean=True)
    try:
        np.testing.assert_array_equal(np.asarray(fig0.canvas.buffer_rgba()), np.asarray(fig1.canvas.buffer_rgba()))
        for a0, a1 in zip(axes0, axes1):
            for ax0, ax1 in ((a0.xaxis, a1.xaxis), (a0.yaxis, a1.yaxis)):
                lo, hi = sorted(ax0.get_view_interval())
                before = ax0.get_majorticklocs()
                inside = before[(before >= lo - 1e-9 * (hi - lo)) & (before <= hi + 1e-9 * (hi - lo))]
                after = ax1.get_majorticklocs()
                np.testing.assert_array_equal(after, inside if inside.size >= 2 else before)
                assert len(ax1.majorTicks) <= len(ax0.majorTicks)
                assert _labels_in_view(ax1) == _labels_in_view(ax0)
        # fewer tick objects in all: the x axis of the shared panels had -10 and 70 outside
        n0 = sum(len(a.xaxis.majorTicks) + len(a.yaxis.majorTicks) for a in axes0)
        n1 = sum(len(a.xaxis.majorTicks) + len(a.yaxis.majorTicks) for a in axes1)
        assert n1 < n0
        assert axes1[0].xaxis.isDefault_majloc == axes0[0].xaxis.isDefault_majloc
    finally:
        plt.close(fig0)
        plt.close(fig1)


def test_lean_ticks_keeps_every_location_when_fewer_than_two_are_in_view():
    fig, ax = plt.subplots()
    ax.set_xlim(0.05, 0.95)
    ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator([0.0, 0.5, 1.0]))
    lean_ticks(fig)
    assert list(ax.xaxis.get_majorticklocs()) == [0.0, 0.5, 1.0]       # one inside: all kept
    ax.set_xlim(-0.1, 0.6)
    assert list(ax.xaxis.get_majorticklocs()) == [0.0, 0.5]            # two inside
    lean_ticks(fig)                                                    # twice: wrapped once
    assert isinstance(ax.xaxis.get_major_locator().base, matplotlib.ticker.FixedLocator)
    assert list(ax.xaxis.get_majorticklocs()) == [0.0, 0.5]
    plt.close(fig)


def test_fixed_layout_refuses_margins_wider_than_the_figure():
    fig, _ = plt.subplots(2, 1, figsize=(2, 2))
    with pytest.raises(ValueError, match="no room for the axes in a 2 x 2 in figure"):
        fixed_layout(fig, left_in=1.0, right_in=1.0)
    plt.close(fig)


# --------------------------------------------------------------------------- truth read row group by row group

import json  # noqa: E402

import pandas as pd  # noqa: E402
import pyarrow as pa  # noqa: E402

from pipeline.plotting import (  # noqa: E402
    iter_truth_of_run,
    truth_every,
    truth_near_times,
    truth_of_run,
    truth_run_wanted,
)
from tetradcore.errors import TetradError  # noqa: E402
from tetradcore.io import (  # noqa: E402
    ParquetStream,
    frame_with_units,
    iter_parquet_row_groups,
    open_parquet,
    provenance,
    read_parquet,
)

TRUTH_COLUMNS = ("t_s", "alt_m", "heading_deg", "run")


def _truth_table(rng, runs=(1, 2), n=2000, rate_hz=40.0):
    """Two runs' truth, each from its own start (they overlap in time), a heading turning
    through north several times, a few NaN samples, and times with repeats."""
    parts = []
    for r in runs:
        t = -5.0 + np.arange(n) / rate_hz
        t[700:703] = t[700]                                    # repeated times
        alt = 100.0 * r + np.cumsum(rng.normal(0.0, 0.5, n))
        alt[rng.choice(n, 25, replace=False)] = np.nan          # non-finite samples of one column
        hdg = np.mod(40.0 * t * r + rng.normal(0.0, 0.1, n), 360.0)
        parts.append(pd.DataFrame({"t_s": t, "alt_m": alt, "heading_deg": hdg, "run": np.full(n, r)}))
    return pd.concat(parts, ignore_index=True)


def _write_row_groups(path, frame, rows_per_group):
    with ParquetStream(path, {c: "1" for c in frame.columns}, prov=provenance("simulate", ["test"])) as out:
        for k in range(0, len(frame), rows_per_group):
            out.write(frame.iloc[k:k + rows_per_group].reset_index(drop=True))
        out.close()


def _interp(t_nav, frame, col, wraps=False):
    """np.interp of the whole table after a stable sort, first of equal times kept (yprgrf's rule)."""
    from pipeline.yprgrf import _truth_at

    return _truth_at(t_nav, frame["t_s"].to_numpy(float), frame[col].to_numpy(float), wraps)


@pytest.fixture(params=[333, 400], ids=["groups-across-runs", "one-run-a-group"])
def truth_file(tmp_path, request):
    """13 row groups, one holding the end of run 1 and the start of run 2 (its run from
    the column); or 10, one run each (the runs from the row groups' statistics)."""
    frame = _truth_table(np.random.default_rng(7))
    _write_row_groups(tmp_path / "truth.parquet", frame, request.param)
    (tmp_path / "header.json").write_text(json.dumps({"flight": "T", "run": 2}))
    return tmp_path, frame


def test_iter_parquet_row_groups_concatenates_to_read_parquet(truth_file):
    d, frame = truth_file
    chunks = list(iter_parquet_row_groups(d / "truth.parquet", columns=["t_s", "run", "nope"]))
    size = max(c.num_rows for c in chunks)
    assert len(chunks) == -(-len(frame) // size) and size in (333, 400)
    whole = read_parquet(d / "truth.parquet", columns=["t_s", "run", "nope"])
    got = frame_with_units(pa.concat_tables(chunks))
    pd.testing.assert_frame_equal(got, whole)
    assert got.attrs == whole.attrs and got.attrs["units"]["t_s"] == "1"


def test_iter_parquet_row_groups_names_the_file_and_the_bad_row_group(truth_file):
    d, _ = truth_file
    (d / "text.parquet").write_text("not parquet")
    with pytest.raises(TetradError, match=r"text\.parquet: not a parquet file"):
        open_parquet(d / "text.parquet")
    with pytest.raises(TetradError, match=r"nothing\.parquet: no such file"):
        next(iter_parquet_row_groups(d / "nothing.parquet"))
    with pytest.raises(TetradError, match=r"truth\.parquet: missing column 'lat_deg'"):
        next(iter_parquet_row_groups(d / "truth.parquet", required=("t_s", "lat_deg")))
    raw = bytearray((d / "truth.parquet").read_bytes())
    with open_parquet(d / "truth.parquet") as pf:
        meta = pf.metadata
    col = meta.row_group(5).column(1)                         # alt_m of the sixth row group
    mid = col.data_page_offset + col.total_compressed_size // 2
    raw[mid] ^= 0xFF
    (d / "bad.parquet").write_bytes(bytes(raw))
    got = iter_parquet_row_groups(d / "bad.parquet")
    for _ in range(5):
        next(got)                                              # the first five row groups are sound
    with pytest.raises(TetradError, match=rf"bad\.parquet: row group 6 of {meta.num_row_groups}: corrupt parquet file"):
        next(got)


def test_the_run_is_that_of_truth_of_run(truth_file, tmp_path):
    d, frame = truth_file
    assert truth_run_wanted(d / "truth.parquet", d) == 2                    # header.json's run
    (d / "header.json").write_text(json.dumps({"run": 9}))                  # not in the table: the first
    assert truth_run_wanted(d / "truth.parquet", d) == 1
    got = [pd.DataFrame(c) for c in iter_truth_of_run(d / "truth.parquet", d, ["alt_m", "heading_deg"])]
    pd.testing.assert_frame_equal(pd.concat(got, ignore_index=True),
                                  truth_of_run(frame, d)[["t_s", "alt_m", "heading_deg"]].reset_index(drop=True))
    frame.drop(columns="run").to_parquet(d / "one-run.parquet")                # no run column: every row
    assert truth_run_wanted(d / "one-run.parquet", d) is None
    assert sum(c["t_s"].size for c in iter_truth_of_run(d / "one-run.parquet", d, [])) == len(frame)


@pytest.mark.parametrize("window", [(None, None), (3.0, 31.0)])
def test_truth_near_times_interpolates_as_the_whole_table(truth_file, window):
    d, frame = truth_file
    t0, t1 = window
    rng = np.random.default_rng(3)
    t_nav = np.concatenate([np.arange(-10.0, 60.0, 1.0), rng.uniform(-6.0, 52.0, 50), [np.nan],
                            frame["t_s"].to_numpy()[[0, 700, 1999]]])         # exact sample times, repeats
    whole = truth_of_run(frame, d)
    t = whole["t_s"].to_numpy()
    whole = whole[(t >= (t0 if t0 is not None else -np.inf)) & (t <= (t1 if t1 is not None else np.inf))]
    near = truth_near_times(d / "truth.parquet", d, t_nav, ["alt_m", "heading_deg"], t_min_s=t0, t_max_s=t1)
    assert len(near) < 0.4 * len(whole)                                    # it keeps only what is interpolated
    assert set(near["t_s"]) <= set(whole["t_s"])                           # genuine samples, none made up
    for col, wraps in (("alt_m", False), ("heading_deg", True)):
        want, got = _interp(t_nav, whole, col, wraps), _interp(t_nav, near, col, wraps)
        assert np.array_equal(np.isnan(want), np.isnan(got))
        ok = ~np.isnan(want)
        if wraps:                                                          # the same angle, whole turns apart
            assert np.allclose(np.mod(got[ok] - want[ok] + 180.0, 360.0) - 180.0, 0.0, atol=1e-9)
        else:
            assert np.array_equal(got[ok], want[ok])


def test_truth_near_times_of_unsorted_row_groups(tmp_path):
    """Row groups out of time order (and one unsorted inside): still the whole table's interpolation."""
    frame = _truth_table(np.random.default_rng(11), runs=(1,), n=1200)
    shuffled = pd.concat([frame.iloc[800:], frame.iloc[:400].iloc[::-1], frame.iloc[400:800]], ignore_index=True)
    _write_row_groups(tmp_path / "truth.parquet", shuffled, 400)
    t_nav = np.arange(-6.0, 26.0, 0.7)
    near = truth_near_times(tmp_path / "truth.parquet", tmp_path, t_nav, ["alt_m"])
    assert np.array_equal(_interp(t_nav, near, "alt_m"), _interp(t_nav, shuffled, "alt_m"), equal_nan=True)


def test_truth_near_times_of_an_empty_selection(truth_file):
    d, _ = truth_file
    near = truth_near_times(d / "truth.parquet", d, np.arange(5.0), ["alt_m", "nope"], t_min_s=1e6)
    assert len(near) == 0 and list(near.columns) == ["t_s", "alt_m"]


@pytest.mark.parametrize("n_max", [1, 7, 150, 1000, 5000])
def test_truth_every_is_every_step_th_row_of_the_whole_selection(truth_file, n_max):
    d, frame = truth_file
    whole = truth_of_run(frame, d)
    whole = whole[whole["t_s"].to_numpy() >= 2.0][["t_s", "heading_deg"]].reset_index(drop=True)
    step = max(1, len(whole) // n_max)
    got = truth_every(d / "truth.parquet", d, ["heading_deg"], n_max, t_min_s=2.0)
    pd.testing.assert_frame_equal(got, whole.iloc[::step].reset_index(drop=True), check_dtype=False)
    assert len(got) < 2 * max(n_max, 1) or step == 1
