"""What each plot object holds and sends, without a browser: its columns (x in iterations or
episodes, one block per colour slot, NaN for a slot with no curve), how its series are drawn
(each slot in its own colour, a band's edges invisible, the baseline dashed), its ranges and
axes, and that while the compared set stays the same only the data is sent, inside one atomic
batch with any settings that changed."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from tests.web.test_curves import runs
from web.curves import held_range, learning_curves, parameter_curves
from web.palette import COLORS, rgba
from web.plots import DiscardedPlot, ParameterPlot, ReturnsPlot, SuccessPlot, band_columns
from web.success import SuccessCurve, SuccessCurves

NAN = np.nan


class Handle:
    """A uPlot handle that keeps what was set on it, and in which batch."""

    sets: list[tuple[int | None, str]]
    batch: int | None

    def __init__(self, settings: dict[str, Any]) -> None:
        object.__setattr__(self, "sets", [])
        object.__setattr__(self, "batch", None)
        for name, value in settings.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        self.sets.append((self.batch, name))
        object.__setattr__(self, name, value)


class Gui:
    def __init__(self) -> None:
        self.batches = 0
        self.handle: Handle | None = None

    def add_uplot(self, **settings: Any) -> Handle:
        self.handle = Handle(settings)
        return self.handle

    @contextlib.contextmanager
    def atomic(self) -> Iterator[None]:
        assert self.handle is not None and self.handle.batch is None, "batches do not nest"
        self.batches += 1
        object.__setattr__(self.handle, "batch", self.batches)
        yield
        object.__setattr__(self.handle, "batch", None)


def made(cls: Any, *height: int) -> tuple[Any, Gui]:
    gui = Gui()
    return cls(gui, gui.atomic, *height), gui


def columns(handle: Any) -> list[np.ndarray]:
    data = [np.asarray(c) for c in handle.data]
    assert all(c.dtype == np.float64 for c in data), "uPlot's columns are numbers (NaN: none)"
    return data


def sent(handle: Handle, batch: int) -> list[str]:
    return [name for b, name in handle.sets if b == batch]


# -- the columns --------------------------------------------------------------------------


def test_the_discarded_plot_has_one_column_per_slot_against_the_iterations() -> None:
    plot, _ = made(DiscardedPlot)
    plot.show(learning_curves(runs(), "runs"), {"e1": 0, "e2": 1}, 10)
    x, a, b = columns(plot.handle)
    np.testing.assert_array_equal(x, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(a, [2.0, 2.0, 2.0])  # run 1 discards 2 at each iteration
    np.testing.assert_array_equal(b[:2], [0.0, 0.0])  # run 2 has two iterations
    assert np.isnan(b[2])
    assert plot.handle.scales["x"]["range"] == (-0.5, 9.5)
    # 0 to 2 with 30% headroom each side (web.curves.held_range)
    assert plot.handle.scales["y"]["range"] == pytest.approx((-0.6, 2.6))


def test_against_episodes_the_discarded_counts_sit_at_the_episodes_spent() -> None:
    plot, _ = made(DiscardedPlot)
    plot.show(learning_curves(runs(), "runs"), {"e1": 0, "e2": 1}, 10, per=4)
    np.testing.assert_array_equal(columns(plot.handle)[0], [4.0, 8.0, 12.0])
    # iteration 0's end at 4 episodes, iteration 9's at 40: half an iteration either side
    assert plot.handle.scales["x"]["range"] == (2.0, 42.0)
    assert plot.handle.axes[0]["label"] == "episodes"


def test_a_slot_with_no_curve_gets_nan_columns_and_no_runs_one_empty_slot() -> None:
    plot, _ = made(ReturnsPlot)
    # run 2 in slot 2, slots 0 and 1 unused (e.g. their runs were taken out of the set)
    only_b = learning_curves(runs()[1:], "runs")
    plot.show(only_b, {"e2": 2}, 10)
    data = columns(plot.handle)
    assert len(data) == 1 + 3 * ReturnsPlot.per_slot
    assert all(np.isnan(c).all() for c in data[1:11])
    assert np.isfinite(data[13]).sum() == 2  # slot 2's mean: two iterations


@pytest.mark.parametrize("cls", [ReturnsPlot, DiscardedPlot, ParameterPlot])
def test_with_nothing_compared_a_plot_shows_one_empty_slot_at_x_0(cls: Any) -> None:
    plot, _ = made(cls)
    if cls is ParameterPlot:
        plot.show(parameter_curves([], "b"), {}, 10)
    else:
        plot.show(learning_curves([], "runs"), {}, 10)
    x, *slot = columns(plot.handle)
    np.testing.assert_array_equal(x, [0.0])  # a single x so that uPlot has a column
    assert len(slot) == cls.per_slot and all(np.isnan(c).all() for c in slot)
    assert len(plot.handle.series) == 1 + cls.per_slot


def test_the_parameter_plot_starts_at_eta0_and_names_its_parameter() -> None:
    plot, _ = made(ParameterPlot)
    plot.show(parameter_curves(runs(), "b"), {1: 0, 2: 1}, 10)
    np.testing.assert_array_equal(columns(plot.handle)[0], [0.0, 1.0, 2.0, 3.0])
    assert plot.handle.title == "η ± σ of b per iteration"
    # x = 0 is η₀, so one iteration more than the returns: -0.5 to 10.5
    assert plot.handle.scales["x"]["range"] == (-0.5, 10.5)
    plot.show(parameter_curves(runs(), "b"), {1: 0, 2: 1}, 10, per=4)
    assert plot.handle.scales["x"]["range"] == (-2.0, 42.0)
    assert [a["label"] for a in plot.handle.axes] == ["episodes", "θ"]
    plot.show(parameter_curves(runs(), "b"), {1: 0, 2: 1}, 10)
    assert [a["label"] for a in plot.handle.axes] == ["iteration", "θ"]
    plot.show(parameter_curves(runs(), ""), {1: 0, 2: 1}, 10)
    assert plot.handle.title == "η ± σ"


def test_the_returns_x_range_is_its_iterations_or_the_episodes_spent_by_their_ends() -> None:
    plot, _ = made(ReturnsPlot)
    plot.show(learning_curves(runs(), "runs"), {"e1": 0, "e2": 1}, 10)
    assert plot.handle.scales["x"]["range"] == (-0.5, 9.5)
    plot.show(learning_curves(runs(), "runs"), {"e1": 0, "e2": 1}, 10, per=4)
    assert plot.handle.scales["x"]["range"] == (2.0, 42.0)
    assert [a["label"] for a in plot.handle.axes] == ["episodes", "R(h)"]
    batches = {b for b, _ in plot.handle.sets}
    plot.show(learning_curves(runs(), "runs"), {"e1": 0, "e2": 1}, 10, per=4)
    assert sent(plot.handle, max(batches) + 1) == ["data"]  # the label is remembered


def test_a_y_range_is_held_while_it_holds_the_values() -> None:
    plot, _ = made(ReturnsPlot)
    plot.show(learning_curves(runs(), "runs"), {"e1": 0, "e2": 1}, 10)
    held = plot.handle.scales["y"]["range"]
    # run 1 alone spans 1–13 of the 0–13 before: the range stays, though a fresh one differs
    alone = learning_curves(runs()[:1], "runs")
    plot.show(alone, {"e1": 0}, 10)
    assert plot.handle.scales["y"]["range"] == held
    assert held_range(None, alone.y_values) != held


def test_the_success_plot_is_hidden_until_a_run_posts_success() -> None:
    shown, _ = made(SuccessPlot)
    one = SuccessCurve("m/a", "a", 1, np.array([0.0, 1.0]))
    two = SuccessCurve("m/b", "b", 2, np.array([0.5, 0.5]))
    shown.show(SuccessCurves(np.array([0.0, 4.0]), (one, two)), {"m/a": 0, "m/b": 1}, True)
    assert "visible" not in [name for _, name in shown.handle.sets]  # visible as made
    _, a, b = columns(shown.handle)
    np.testing.assert_array_equal(a, [0.0, 1.0])
    np.testing.assert_array_equal(b, [0.5, 0.5])
    plot, gui = made(SuccessPlot)
    curve = SuccessCurve("mcartpole/pgpe", "pgpe", 1, np.array([0.0, 0.5, 1.0]))
    curves = SuccessCurves(np.array([0.0, 4.0, 8.0]), (curve,))
    plot.show(curves, {"mcartpole/pgpe": 0}, False)
    assert plot.handle.visible is False and gui.batches == 0
    plot.show(curves, {"mcartpole/pgpe": 0}, True)
    assert plot.handle.visible is True
    x, fraction = columns(plot.handle)
    np.testing.assert_array_equal(x, [0.0, 4.0, 8.0])
    np.testing.assert_array_equal(fraction, [0.0, 0.5, 1.0])
    assert plot.handle.scales["x"]["range"] == (0.0, 8.0)
    assert plot.handle.scales["y"]["range"] == pytest.approx((-0.3, 1.3))  # 0 to 1, ± 30%
    visible_sets = [name for _, name in plot.handle.sets].count("visible")
    plot.show(curves, {"mcartpole/pgpe": 0}, True)
    assert [name for _, name in plot.handle.sets].count("visible") == visible_sets
    empty = SuccessCurves(np.zeros(0), ())
    plot.show(empty, {}, True)
    assert plot.handle.scales["x"]["range"] == (0.0, 1.0)
    x, column = columns(plot.handle)
    np.testing.assert_array_equal(x, [0.0])
    assert np.isnan(column).all() and len(plot.handle.series) == 2


# -- what is sent, and when ---------------------------------------------------------------


def test_while_the_set_stays_the_same_only_the_data_is_sent_in_one_batch() -> None:
    plot, _ = made(ReturnsPlot)
    curves = learning_curves(runs(), "runs")
    plot.show(curves, {"e1": 0, "e2": 1}, 10)
    first = sent(plot.handle, 1)
    assert set(first) == {"series", "bands", "scales", "data"}  # the x label is as made
    assert first[-1] == "data"  # the settings before the data, in the same batch
    plot.show(curves, {"e1": 0, "e2": 1}, 10)
    assert sent(plot.handle, 2) == ["data"]
    plot.show(curves, {"e1": 0}, 10)  # one slot fewer: the series again, not the axes
    assert set(sent(plot.handle, 3)) == {"series", "bands", "data"}
    assert len(plot.handle.series) == 1 + ReturnsPlot.per_slot
    plot.show(curves, {"e1": 0}, 20)  # a longer run: a new x range
    assert sent(plot.handle, 4) == ["scales", "data"]
    assert all(batch is not None for batch, _ in plot.handle.sets), "nothing outside a batch"


def test_the_first_plot_is_an_empty_chart_with_fixed_ranges() -> None:
    plot, _ = made(ReturnsPlot, 210)
    h = plot.handle
    assert h.height == 210 and h.title == "Return per iteration"
    assert h.scales == {"x": {"time": False, "range": (-0.5, 9.5)}, "y": {"range": (0.0, 1.0)}}
    assert [len(c) for c in h.data] == [1, 1] and np.isnan(h.data[1]).all()
    assert h.legend == {"show": False} and h.cursor == {"drag": {"x": True, "y": False}}
    assert h.padding == (10, 18, 0, 0)
    assert h.series == ({"label": "x"}, _hidden_series("none"))
    assert made(DiscardedPlot)[0].handle.height == 170  # the default


# -- how the series are drawn -------------------------------------------------------------


def _hidden_series(label: str) -> dict[str, Any]:
    return {"label": label, "stroke": "rgba(0,0,0,0)", "width": 0, "points": {"show": False}}


def _dotted(label: str, color: str, width: float, size: int) -> dict[str, Any]:
    """A line through dots of its colour."""
    points = {"show": True, "size": size, "fill": color, "stroke": color}
    return {"label": label, "stroke": color, "width": width, "points": points}


def _hidden(series: dict[str, Any]) -> bool:
    return (
        series["stroke"] == "rgba(0,0,0,0)"
        and series["width"] == 0
        and not series["points"]["show"]
    )


@pytest.mark.parametrize("slots", [1, 3])
def test_the_returns_series_each_slot_in_its_colour_band_edges_invisible(slots: int) -> None:
    plot, _ = made(ReturnsPlot)
    keys = {f"e{k}": k for k in range(slots)}
    plot.show(learning_curves(runs(), "runs"), keys, 10)
    series, bands = plot.handle.series, plot.handle.bands
    assert series[0] == {"label": "iteration"} and len(series) == 1 + 5 * slots
    for s in range(slots):
        color = COLORS[s]
        lower, upper, mean, baseline, dots = series[1 + 5 * s : 6 + 5 * s]
        assert lower["label"] == f"mean − SE {s}" and upper["label"] == f"mean + SE {s}"
        assert _hidden(lower) and _hidden(upper)
        assert mean == _dotted(f"mean {s}", color, 2, 5)
        assert baseline["label"] == f"baseline {s}" and baseline["stroke"] == rgba(color, 0.9)
        assert baseline["dash"] == (5.0, 4.0) and baseline["width"] == 1.25
        assert baseline["points"] == {"show": False}
        assert dots["label"] == f"returns {s}" and dots["stroke"] == "rgba(0,0,0,0)"
        assert dots["width"] == 0
        assert dots["points"] == {
            "show": True,
            "size": 4,
            "width": 0.5,
            "fill": rgba(color, 0.28),
            "stroke": rgba(color, 0.45),
        }
        # the band fills from mean + SE down to mean − SE, in the slot's colour
        assert bands[s] == {"series": (2 + 5 * s, 1 + 5 * s), "fill": rgba(color, 0.16)}


def test_the_parameter_and_discarded_series_each_slot_in_its_colour() -> None:
    plot, _ = made(ParameterPlot)
    plot.show(parameter_curves(runs(), "b"), {1: 0, 2: 1}, 10)
    series, bands = plot.handle.series, plot.handle.bands
    assert len(series) == 1 + 3 * 2 and len(bands) == 2
    for s in range(2):
        color = COLORS[s]
        lower, upper, eta = series[1 + 3 * s : 4 + 3 * s]
        assert (lower["label"], upper["label"]) == (f"η − σ {s}", f"η + σ {s}")
        assert _hidden(lower) and _hidden(upper)
        assert eta == _dotted(f"η {s}", color, 2.0, 4)
        assert bands[s] == {"series": (2 + 3 * s, 1 + 3 * s), "fill": rgba(color, 0.16)}
    discarded, _ = made(DiscardedPlot)
    discarded.show(learning_curves(runs(), "runs"), {"e1": 0, "e2": 1}, 10)
    assert discarded.handle.bands == ()
    for s in range(2):
        line = discarded.handle.series[1 + s]
        assert line["label"] == f"discarded {s}" and line["stroke"] == COLORS[s]
        assert line["width"] == 1.5
    success, _ = made(SuccessPlot)
    curves = SuccessCurves(np.array([0.0, 4.0]), (SuccessCurve("m/x", "x", 1, np.ones(2)),))
    success.show(curves, {"m/x": 0}, True)
    assert success.handle.series[1]["label"] == "success 0"
    assert success.handle.series[1]["stroke"] == COLORS[0]
    assert success.handle.series[1]["width"] == 2.0


def test_the_axes_name_their_units_and_tick_whole_iterations() -> None:
    for cls, x_label, y_label in (
        (ReturnsPlot, "iteration", "R(h)"),
        (DiscardedPlot, "iteration", "discarded"),
        (ParameterPlot, "iteration", "θ"),
        (SuccessPlot, "episodes", "success"),
    ):
        plot, _ = made(cls)
        x_axis, y_axis = plot.handle.axes
        assert (x_axis["label"], y_axis["label"]) == (x_label, y_label)
        for axis in (x_axis, y_axis):
            assert axis["labelSize"] == 18
            assert axis["font"] == axis["labelFont"] == "11px system-ui, sans-serif"
        assert (x_axis["size"], y_axis["size"]) == (30, 52)
        incrs = x_axis["incrs"]
        assert incrs[0] == 1.0 and incrs[-1] == 10000.0 and list(incrs) == sorted(incrs)
        assert all(float(i).is_integer() for i in incrs) and len(incrs) == 15
        mantissas = {i / 10 ** math.floor(math.log10(i)) for i in incrs}
        assert mantissas == {1.0, 2.0, 2.5, 5.0}  # 1-2-5 steps (and 25, 250, 2500)
        assert "incrs" not in y_axis


# -- the band's edges ---------------------------------------------------------------------


def test_a_bands_edges_close_at_the_mean_outside_its_values_and_join_across_gaps() -> None:
    x = np.arange(6.0)
    lower = np.array([NAN, 1.0, NAN, 3.0, NAN, NAN])
    upper = np.array([NAN, 3.0, NAN, 7.0, NAN, NAN])
    lo, hi = band_columns(x, lower, upper)
    np.testing.assert_array_equal(lo, [2.0, 1.0, 2.0, 3.0, 5.0, 5.0])
    np.testing.assert_array_equal(hi, [2.0, 3.0, 5.0, 7.0, 5.0, 5.0])
    # an edge with one of its two values missing is no value there
    lo, hi = band_columns(x[:3], np.array([1.0, 2.0, 3.0]), np.array([2.0, NAN, 4.0]))
    np.testing.assert_array_equal(lo, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(hi, [2.0, 3.0, 4.0])
    none = np.full(3, NAN)
    lo, hi = band_columns(x[:3], none, none)
    assert lo is none and hi is none
