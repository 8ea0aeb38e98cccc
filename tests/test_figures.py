"""The report's figures measured in matplotlib's own window extents: no legend covers a
data point, every text fits in its figure, one colour per controller in every figure."""

from __future__ import annotations

import json
from typing import Any
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.figure import Figure
from matplotlib.text import Text

from test_report import small_spec
from tuner.cli import main
from tuner.records.runs import Comparison, compare_runs
from tuner.report import plots

ROOT = Path(__file__).resolve().parents[1]
FLC = ROOT / "configs" / "balancing_robot_flc.yaml"
#: A search's history: a fall, two violations, then two feasible losses.
HISTORY = [(16, 1.05e10, False), (32, 1e7 + 3e6, False), (48, 1e7 + 2e5, False),
           (64, 12.0, True), (80, 9.5, True)]


@pytest.fixture(scope="module")
def comparison(tmp_path_factory: pytest.TempPathFactory) -> Comparison:
    """A short PID run with a known history beside a short FLC run (fuzzy sets, a search
    start, the paper's FLC and the tuned PID of its spec)."""
    folder = tmp_path_factory.mktemp("figures")
    pid, flc = folder / "pid", folder / "flc"
    assert main(["tune", str(small_spec(folder)), "--out", str(pid), "--skip-check",
                 "--quiet"]) in (0, 1)
    assert main(["tune", str(FLC), "--budget", "8", "--out", str(flc), "--skip-check",
                 "--quiet"]) in (0, 1)
    (pid / "history.jsonl").write_text("".join(
        json.dumps({"simulations": n, "best_loss": loss, "best_feasible": ok, "stage": 0})
        + "\n" for n, loss, ok in HISTORY))
    return compare_runs([pid, flc])


def every_figure(comparison: Comparison) -> dict[str, Figure]:
    figures = {"convergence": plots.convergence(comparison)}
    for index, sc in enumerate(comparison.scenarios):
        figures[f"responses {sc.name}"] = plots.responses(comparison, index)
        figures[f"summary {sc.name}"] = plots.responses(comparison, index, True)
    for loop in comparison.fuzzy_versions():
        figures[f"sets {loop}"] = plots.memberships(comparison, loop)
        figures[f"rules {loop}"] = plots.rules(comparison, loop)
    return figures


def data_points(figure: Figure) -> np.ndarray:
    """Every plotted point of every line, in display pixels, where it shows in its axes."""
    points = []
    for ax in figure.axes:
        inside = ax.get_window_extent()
        for line in ax.get_lines():
            xy = line.get_transform().transform(np.asarray(line.get_xydata(), float))
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            points.append(xy[[inside.contains(x, y) for x, y in xy]])
    return np.concatenate(points) if points else np.zeros((0, 2))


def texts_outside(figure: Figure, renderer: Any) -> list[tuple[str, Any]]:
    """Every text of a drawn figure (titles, labels, legends, each axis's ticks) whose box
    leaves the figure: tick labels count where matplotlib draws them (ticks within the
    view), through their axis' extent; every other text on its own."""
    frame = figure.bbox
    ticks = {id(label) for ax in figure.axes for axis in (ax.xaxis, ax.yaxis)
             for tick in axis.get_major_ticks() + axis.get_minor_ticks()
             for label in (tick.label1, tick.label2)}
    boxes = [(text.get_text(), text.get_window_extent(renderer))
             for text in figure.findobj(Text) if id(text) not in ticks
             and text.get_visible() and text.get_text().strip()]
    boxes += [(f"ticks of {axis.axis_name}", axis.get_tightbbox(renderer))
              for ax in figure.axes if ax.get_visible() for axis in (ax.xaxis, ax.yaxis)
              if axis.get_tightbbox(renderer) is not None]
    return [(what, box) for what, box in boxes
            if not (box.x0 >= frame.x0 - 1 and box.x1 <= frame.x1 + 1
                    and box.y0 >= frame.y0 - 1 and box.y1 <= frame.y1 + 1)]


def test_no_legend_covers_data_and_every_text_fits_its_figure(comparison) -> None:
    figures = every_figure(comparison)
    assert len(figures) == 1 + 2 * 2 + 2 * 3  # convergence, 2 scenarios, 3 fuzzy loops
    for name, figure in figures.items():
        renderer = figure.canvas.get_renderer()
        figure.draw(renderer)
        points = data_points(figure)
        legends = list(figure.legends) + [ax.get_legend() for ax in figure.axes
                                          if ax.get_legend() is not None]
        # rule grids are images with their labels written in, and no legend
        assert (len(points) > 0 and len(legends) == 1) or name.startswith("rules"), name
        for legend in legends:
            box = legend.get_window_extent(renderer)
            covered = [p for p in points if box.contains(*p)]
            assert covered == [], (name, covered[:3])
        assert texts_outside(figure, renderer) == [], name


def line_colours(figure: Figure) -> dict[str, str]:
    """Each labelled line's colour, by its label (the legend's entries)."""
    return {line.get_label(): to_hex(line.get_color()) for ax in figure.axes
            for line in ax.get_lines() if not line.get_label().startswith("_")}


def test_each_controller_keeps_one_colour_in_every_figure(comparison) -> None:
    labels = [c.label for c in comparison.controllers]
    assert len(labels) == 5 and labels[-1] == "tuned (balancing_robot_flc)"
    drawn = line_colours(plots.responses(comparison, 0))
    # a controller that falls is labelled with its fall
    responses = {label: next(c for name, c in drawn.items() if name == label
                             or name.startswith(f"{label} (falls at ")) for label in labels}
    colours = [responses[label] for label in labels]
    assert len(set(colours)) == len(colours) and "#000000" not in colours
    # the convergence draws each run in its tuned controller's colour
    convergence = line_colours(plots.convergence(comparison))
    searched = [run for run in comparison.runs if run.history]
    assert searched
    for run in searched:
        tuned = comparison.controllers[comparison.tuned(run)].label
        lines = [c for label, c in convergence.items() if label.startswith(run.name)]
        assert lines and set(lines) == {responses[tuned]}
    for loop in comparison.fuzzy_versions():
        for label, c in line_colours(plots.memberships(comparison, loop)).items():
            named = [k for k in labels if k in label.split(" = ")]
            assert c == (responses[named[0]] if named else "#737373"), (loop, label)


def test_the_search_start_is_dashed_and_the_controllers_solid(comparison) -> None:
    for loop in comparison.fuzzy_versions():
        lines = [line for ax in plots.memberships(comparison, loop).axes
                 for line in ax.get_lines()]
        labelled = [line for line in lines if not line.get_label().startswith("_")]
        assert labelled
        for line in labelled:
            start = "search start" in line.get_label()
            assert line.get_linestyle() == ("--" if start else "-"), line.get_label()


def test_convergence_shows_the_violation_then_the_loss(comparison) -> None:
    figure = plots.convergence(comparison)
    violation, loss = figure.axes
    assert violation.get_yscale() == "log" and "violation" in violation.get_ylabel()

    def drawn(ax) -> set[tuple[float, float]]:
        return {(float(x), float(y)) for line in ax.get_lines()
                for x, y in line.get_xydata() if line.get_transform() == ax.transData
                and np.isfinite(y)}

    # loss = 1e7 + 1e6 violation while standing (tuner.objectives.specs)
    assert {(32.0, 3.0), (48.0, 0.2)} <= drawn(violation)
    assert {(64.0, 12.0), (80.0, 9.5)} <= drawn(loss)
    assert all(y < 1e3 for _, y in drawn(loss)) and all(y < 1e4 for _, y in drawn(violation))
    fell = [line for line in violation.get_lines() if line.get_marker() == "x"]
    assert [tuple(line.get_xdata()) for line in fell if len(line.get_xdata())] == [(16,)]
