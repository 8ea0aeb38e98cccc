"""The report's figures, drawn from run records with matplotlib's Agg (`png` gives their
PNG bytes).

matplotlib is imported when a figure is drawn, not when this module is. Each
controller keeps one colour of a colour-blind-safe palette (`colour`, by its place in
the comparison) in every figure; the search's start is dashed. Each figure has one
legend, above its axes, so no legend covers data.
"""

from __future__ import annotations

import io
import math
import textwrap
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from tuner.controllers.fuzzy.inference import membership
from tuner.objectives.specs import FALLEN, INFEASIBLE
from tuner.report.document import literal, plain_text
from tuner.records.run_summary import LoopMarginRecord, ScenarioLayout, SignalLayout
from tuner.records.runs import Comparison, ControllerRecord

if TYPE_CHECKING:
    from matplotlib.figure import Figure as MplFigure

__all__ = ["png", "colour", "drawn_signals", "responses", "convergence", "memberships", "rules",
           "frequency_loops", "bode", "nyquist"]

_DPI = 100
_START_COLOUR = "0.45"  # the search's start, when no controller has its sets
_LIMIT_STYLE = {"color": "tab:red", "linestyle": ":", "linewidth": 1.2}
_ENVELOPE_COLOUR = "tab:purple"
_RISE_LEVELS = (0.1, 0.9)  # fractions of the move marked for the rise time
#: Okabe and Ito's colour-blind-safe palette, without its black (the references) and
#: its yellow (faint on white).
_PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00", "#56B4E9")


def colour(index: int) -> str:
    """The colour of the controller in column ``index`` of a comparison (cycling)."""
    return _PALETTE[index % len(_PALETTE)]


def _figure(width: float, height: float, margins: tuple[float, float, float, float],
            **spacing: float) -> MplFigure:
    """A figure of ``width`` x ``height`` inches with ``margins`` (left, right, top,
    bottom) in inches around its axes; ``spacing`` is ``wspace``/``hspace``.

    Fixed margins, not a layout engine: drawing twice as fast keeps a run's report quick.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=_DPI)
    FigureCanvasAgg(figure)
    _margins(figure, margins, **spacing)
    return figure


def _margins(figure: MplFigure, margins: tuple[float, float, float, float],
             **spacing: float) -> None:
    """Set ``margins`` (left, right, top, bottom), in inches, around a figure's axes."""
    width, height = figure.get_size_inches()
    left, right, top, bottom = margins
    figure.subplots_adjust(left=left / width, right=1 - right / width, top=1 - top / height,
                           bottom=bottom / height, **spacing)


def _legend_above(figure: MplFigure, margins: tuple[float, float, float, float],
                  title: str | None = None, **spacing: float) -> None:
    """A ``title`` on top of the figure, then one legend for the whole figure of every
    labelled artist (the first of each label), above the axes: in as many columns as
    fit the figure's width, labels wrapped to it. The figure grows by their height, so
    the axes keep their size and margins."""
    entries: dict[str, Any] = {}
    for ax in figure.axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    width, height = figure.get_size_inches()
    renderer = figure.canvas.get_renderer()
    heading = 0.0
    if title is not None:
        text = figure.suptitle(textwrap.fill(title, int(width * 9)), fontsize=11, va="top")
        heading = text.get_window_extent(renderer).height / _DPI + 0.1
    legend = None
    labels = [textwrap.fill(label, max(20, int(width * 11))) for label in entries]
    for columns in range(min(len(labels), 4), 0, -1):
        legend = figure.legend(list(entries.values()), labels, loc="upper center",
                               ncols=columns, fontsize=8, frameon=False)
        if legend.get_window_extent(renderer).width <= (width - 0.1) * _DPI or columns == 1:
            break
        legend.remove()
    grow = heading + (legend.get_window_extent(renderer).height / _DPI if legend else 0.0)
    figure.set_size_inches(width, height + grow)
    total = height + grow
    if title is not None:
        text.set_y(1 - 0.05 / total)
    if legend is not None:
        legend.set_bbox_to_anchor((0.5, 1 - heading / total), transform=figure.transFigure)
    left, right, top, bottom = margins
    _margins(figure, (left, right, top + grow, bottom), **spacing)


def _text(text: str) -> str:
    """A name from a record as matplotlib text, shown as it is: control characters as
    spaces (`tuner.report.document.pieces`), ``$`` escaped so it starts no mathtext."""
    return plain_text(literal(text)).replace("$", r"\$")


def png(draw: Callable[..., MplFigure], *args: object) -> bytes:
    """The PNG of the figure ``draw(*args)`` returns (one of this module's figures)."""
    buffer = io.BytesIO()
    draw(*args).savefig(buffer, format="png")
    return buffer.getvalue()


def responses(comparison: Comparison, index: int, summary: bool = False) -> MplFigure:
    """Scenario ``index``: every controlled signal, then every plant input, against time;
    ``summary``: only the signals with a bound in the spec, in small panels three abreast.

    Responses carry their reference and the spec of the last controller's move
    (overshoot limit; settling band, with the settling-time bound as a vertical
    line when it falls within the scenario; 10 % and 90 % levels with each
    controller's crossings; the envelope's sides, and the region between them
    shaded, to the axes' edge where one side is absent); inputs carry their limits. A controller that falls is
    drawn up to its fall, marked ×. A signal without bounds that stays at 0 for
    every controller is left out.
    """
    sc = comparison.scenarios[index]
    channels = drawn_signals(comparison, sc)
    if summary:
        channels = [ch for ch in channels if ch.bounds] or channels
    columns = min(3, len(channels)) if summary else 1
    rows = -(-len(channels) // columns)
    spacing = {"hspace": 0.35, "wspace": 0.45} if summary else {"hspace": 0.12}
    margins = (0.75, 0.15, 0.35, 0.5)
    figure = _figure(8.0 if columns == 1 else 9.0,
                     0.85 + (1.9 if columns == 1 else 1.45) * rows, margins, **spacing)
    grid = figure.subplots(rows, columns, sharex=True, squeeze=False)
    axes = list(grid.ravel())
    for ax in axes[len(channels):]:
        ax.set_visible(False)
    for ax, ch in zip(axes, channels):
        standing = []
        for i, c in enumerate(comparison.controllers):
            trace = c.traces[sc.name]
            fell = c.failed_at(sc.name)
            keep = trace["t"] <= fell if fell is not None else slice(None)
            t, y = trace["t"][keep], trace[ch.signal][keep]
            label = _text(c.label) + (f" (falls at {fell:.2f} s)" if fell is not None else "")
            ax.plot(t, y, color=colour(i), linewidth=1.4, label=label)
            if fell is not None:
                ax.plot(t[-1:], y[-1:], "x", color=colour(i), markersize=8)
            else:
                standing.append(y)
            if ch.kind == "response" and fell is None:
                _rise_marks(ax, ch, trace, colour(i))
        last = comparison.controllers[-1].traces[sc.name]
        extra = (_limits(ax, ch) if ch.kind == "input"
                 else _response_spec(ax, ch, last, sc.duration))
        _frame(ax, standing + extra)
        if ch.kind == "response" and ch.envelope is not None:
            _shade_envelope(ax, ch, last["t"])
        unit = f" ({ch.unit})" if ch.unit else ""
        ax.set_ylabel(_text(ch.signal + unit), fontsize=9 if summary else None)
        ax.grid(True, alpha=0.3)
        if summary:
            ax.tick_params(labelsize=8)
    axes[0].set_xlim(0.0, sc.duration)
    for ax in axes[max(0, len(channels) - columns):len(channels)]:  # the lowest of each column
        ax.set_xlabel("t (s)")
        ax.xaxis.set_tick_params(labelbottom=True)
    _legend_above(figure, margins, _text(f"scenario {sc.name}"), **spacing)
    return figure


def drawn_signals(comparison: Comparison, sc: ScenarioLayout) -> list[SignalLayout]:
    """The signals of scenario record ``sc`` that its figure draws: every response but
    those without bounds that stay at 0 for every controller, then every input."""
    return [ch for ch in sc.signals if ch.kind == "response"
            and (ch.bounds or not _all_zero(comparison, sc.name, ch))] + \
           [ch for ch in sc.signals if ch.kind == "input"]


def _all_zero(comparison: Comparison, scenario: str, ch: SignalLayout) -> bool:
    """Whether a signal and its reference stay at 0 for every controller (not drawn)."""
    return all(not np.any(c.traces[scenario][name])
               for c in comparison.controllers
               for name in (ch.signal, ch.reference) if name in c.traces[scenario])


def _response_spec(ax: Any, ch: SignalLayout, trace: dict[str, np.ndarray],
                   duration: float) -> list[np.ndarray]:
    """Draw the reference and the spec; returns the values drawn (for the y range)."""
    r, y0, rf = _move(ch, trace)
    ax.plot(trace["t"], r, color="black", linestyle="--", linewidth=1.0, label="reference")
    start = ch.window_start
    move = rf - y0
    scale = ch.scale if ch.scale is not None else abs(move)
    drawn = [r]
    bounds = ch.bounds
    if "settling_time" in bounds and scale > 0:
        half = ch.band * scale
        ax.axhspan(rf - half, rf + half, xmin=start / duration, color="tab:green", alpha=0.15,
                   linewidth=0)
        if start + bounds["settling_time"] < duration:
            ax.axvline(start + bounds["settling_time"], color="tab:green", linestyle=":",
                       linewidth=1.2)
        drawn.append(np.array([rf - half, rf + half]))
    if "overshoot" in bounds and scale > 0:
        direction = -1.0 if move < 0 else 1.0
        limit = rf + direction * bounds["overshoot"] / 100.0 * scale
        ax.plot([start, duration], [limit, limit], **_LIMIT_STYLE)
        drawn.append(np.array([limit]))
    if move != 0:
        for level in _RISE_LEVELS:
            ax.axhline(y0 + level * move, color="0.6", linestyle=":", linewidth=0.8)
    if ch.envelope is not None:
        for points in (ch.envelope.upper, ch.envelope.lower):
            if points:
                times, values = np.array(points).T
                ax.plot(start + times, values, color=_ENVELOPE_COLOUR, linewidth=1.0)
                drawn.append(values)
    return drawn


def _shade_envelope(ax: Any, ch: SignalLayout, t: np.ndarray) -> None:
    """Shade the region an envelope allows at the times ``t`` (s) it bounds: between its
    sides, to the axes' edge where one is absent (so it is drawn after `_frame`)."""
    start = ch.window_start
    upper, lower = ch.envelope.limits(t - start)
    bottom, top = ax.get_ylim()
    bounded = (t >= start) & (np.isfinite(upper) | np.isfinite(lower))
    ax.fill_between(t, np.where(np.isfinite(lower), lower, bottom),
                    np.where(np.isfinite(upper), upper, top), where=bounded,
                    color=_ENVELOPE_COLOUR, alpha=0.12, linewidth=0, label="envelope")
    ax.set_ylim(bottom, top)


def _move(ch: SignalLayout, trace: dict[str, np.ndarray]) -> tuple[np.ndarray, float, float]:
    """A response's reference, its value y0 at the window start and the final reference.

    A controller without a loop on the signal has no reference column: it is 0.
    """
    t = trace["t"]
    r = trace.get(ch.reference, np.zeros_like(t))
    y0 = trace[ch.signal][min(np.searchsorted(t, ch.window_start - 1e-9), t.size - 1)]
    return r, float(y0), float(r[-1])


def _rise_marks(ax: Any, ch: SignalLayout, trace: dict[str, np.ndarray], colour: str) -> None:
    """Dots where the response first reaches 10 % and 90 % of its move (rise time)."""
    _, y0, rf = _move(ch, trace)
    move = rf - y0
    if move == 0:
        return
    window = trace["t"] >= ch.window_start - 1e-9
    t, y = trace["t"][window], trace[ch.signal][window]
    progress = np.sign(move) * (y - y0)
    for level in _RISE_LEVELS:
        reached = np.flatnonzero(progress >= level * abs(move))
        if reached.size:
            ax.plot(t[reached[0]], y[reached[0]], "o", color=colour, markersize=4)


def _limits(ax: Any, ch: SignalLayout) -> list[np.ndarray]:
    low, high = ch.limits
    drawn = []
    for value in (low, high):
        if math.isfinite(value):  # an absent limit is infinite
            ax.axhline(value, **_LIMIT_STYLE)
            drawn.append(np.array([value]))
    return drawn


def _frame(ax: Any, values: list[np.ndarray]) -> None:
    """y range over what is drawn of the standing controllers and the spec, padded."""
    finite = np.concatenate([np.ravel(v) for v in values]) if values else np.zeros(0)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return
    low, high = finite.min(), finite.max()
    pad = 0.08 * (high - low) if high > low else max(abs(high), 1.0) * 0.1
    ax.set_ylim(low - pad, high + pad)


def convergence(comparison: Comparison) -> MplFigure:
    """Each run's best loss against simulations, in the colour of its tuned controller,
    in two panels: before its first feasible point, the constraint violation of the
    best candidate (its loss ``1e7 + 1e6 violation``, `tuner.objectives.specs`), with ×
    along the top while the best still falls; from then on, the loss (the cost). Dotted
    lines mark the stages."""
    runs = [r for r in comparison.runs if r.history]
    phases = []
    for run in runs:
        sims = np.array([h["simulations"] for h in run.history])
        loss = np.array([h["best_loss"] for h in run.history])
        feasible = np.array([h["best_feasible"] for h in run.history])
        phases.append((run, sims, loss, feasible))
    searching = any(not f.all() for _, _, _, f in phases)
    found = any(f.any() for _, _, _, f in phases)
    panels = searching + found
    margins = (0.9, 0.15, 0.35, 0.5)
    figure = _figure(8.0, 0.85 + 2.4 * panels, margins, hspace=0.35)
    axes = list(figure.subplots(panels, 1, sharex=True, squeeze=False)[:, 0])
    violation_ax = axes.pop(0) if searching else None
    loss_ax = axes.pop(0) if found else None
    for run, sims, loss, feasible in phases:
        c = colour(comparison.tuned(run))
        search = run.summary.search
        label = _text(f"{run.name} ({search.optimiser}, seed {search.seed})" if search
                      else run.name)
        stages = [h.get("stage", 0) for h in run.history]
        for ax in (violation_ax, loss_ax):
            if ax is None:
                continue
            for k in range(1, len(stages)):
                if stages[k] != stages[k - 1]:
                    ax.axvline(sims[k - 1], color=c, linestyle=":", linewidth=1.0)
        if violation_ax is not None and not feasible.all():
            standing = loss < FALLEN
            violation = np.where(standing & ~feasible, (loss - INFEASIBLE) / 1e6, np.nan)
            violation_ax.step(sims, violation, where="post", color=c, label=label)
            violation_ax.plot(sims, violation, "o", color=c, markerfacecolor="none",
                              markersize=3)
            fell = ~standing & ~feasible
            violation_ax.plot(sims[fell], np.full(fell.sum(), 0.97), "x", color=c,
                              markersize=5, transform=violation_ax.get_xaxis_transform())
        if loss_ax is not None and feasible.any():
            after = np.flatnonzero(feasible)
            loss_ax.step(sims[after], loss[after], where="post", color=c, label=label)
            loss_ax.plot(sims[after], loss[after], "o", color=c, markersize=3)
    if violation_ax is not None:
        violation_ax.set_yscale("log")
        violation_ax.set_ylabel("constraint violation")
        violation_ax.set_title("before the first feasible point (×: the best still falls)",
                               fontsize=9)
        violation_ax.grid(True, which="major", alpha=0.3)
    if loss_ax is not None:
        values = np.concatenate([loss[f] for _, _, loss, f in phases])
        if values.min() > 0 and values.max() > 10 * values.min():
            loss_ax.set_yscale("log")
        loss_ax.set_ylabel("best loss (cost)")
        loss_ax.set_title("feasible: every constraint met", fontsize=9)
        loss_ax.grid(True, which="major", alpha=0.3)
    figure.axes[-1].set_xlabel("simulations")
    figure.axes[-1].xaxis.set_tick_params(labelbottom=True)
    _legend_above(figure, margins, hspace=0.35)
    return figure


def _rounded(value: Any) -> Any:
    """Plain data with floats to 9 significant digits, to compare recorded versions."""
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return float(f"{value:.9g}") if isinstance(value, float) else value


def _distinct(versions: list[tuple[str, dict, int | None]], part: str
              ) -> list[tuple[str, dict, int | None, bool]]:
    """Versions whose ``part`` differs, equal ones joined (``a = b``): each with the first
    controller's column among them (None: only the search's start) and whether the
    search's start is among them."""
    groups: list[tuple[list[str], dict, list[int | None]]] = []
    for label, record, index in versions:
        for labels, first, indices in groups:
            if _rounded(first[part]) == _rounded(record[part]):
                labels.append(label)
                indices.append(index)
                break
        else:
            groups.append(([label], record, [index]))
    return [(" = ".join(dict.fromkeys(labels)), record,
             next((i for i in indices if i is not None), None),
             None in indices) for labels, record, indices in groups]


def memberships(comparison: Comparison, loop: str) -> MplFigure:
    """One axes per variable (e, de, output) with every distinct version's sets overlaid:
    each controller solid in its colour, the search's start dashed (grey, or in the
    colour of the controller whose sets are the same)."""
    versions = _distinct(comparison.fuzzy_versions()[loop], "variables")
    names = list(versions[0][1]["variables"])
    margins = (0.6, 0.15, 0.3, 0.5)
    figure = _figure(4.0 * len(names), 3.2, margins, wspace=0.15)
    axes = figure.subplots(1, len(names), squeeze=False)[0]
    x = np.linspace(-1.0, 1.0, 801)
    for ax, var in zip(axes, names):
        for label, record, index, start in versions:
            v = record["variables"][var]
            style = {"color": _START_COLOUR if index is None else colour(index),
                     "linestyle": "--" if start else "-", "linewidth": 1.2 if start else 1.4}
            if v["shape"] == "singleton":
                z = np.array(v["parameters"][0])
                ax.vlines(z, 0.0, 1.0, label=_text(label), **style)
                peaks = z
            else:
                params = tuple(np.array(row) for row in v["parameters"])
                mu = membership(v["shape"], x[:, None], params, np.array(v["open_left"]),
                                np.array(v["open_right"]))
                lines = ax.plot(x, mu, **style)
                lines[0].set_label(_text(label))
                peaks = params[0] if v["shape"] == "gaussian" else params[1]
        for label_text, peak in zip(v["labels"], peaks):  # the last version's labels
            ax.text(float(np.clip(peak, -0.97, 0.97)), 1.04, _text(label_text), ha="center",
                    fontsize=7)
        ax.set_xlim(-1.05, 1.05)
        ax.set_ylim(0.0, 1.15)
        ax.set_title({"e": "e (scaled error)", "de": "de (scaled rate)",
                      "out": "output"}.get(var, var), fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("membership")
    _legend_above(figure, margins, wspace=0.15)
    return figure


def rules(comparison: Comparison, loop: str) -> MplFigure:
    """Each distinct rule table as a grid: columns the sets of e, rows those of de; above
    each, its versions' labels, wrapped to its width."""
    versions = _distinct(comparison.fuzzy_versions()[loop], "rules")
    panel = 3.2
    titles = [textwrap.fill(_text(label), int(panel * 9)) for label, _, _, _ in versions]
    lines = max(t.count("\n") + 1 for t in titles)
    figure = _figure(panel * len(versions), 3.25 + 0.16 * lines,
                     (0.55, 0.1, 0.15 + 0.16 * lines, 0.55), wspace=0.4)
    axes = figure.subplots(1, len(versions), squeeze=False)[0]
    for ax, (_, record, _, _), title in zip(axes, versions, titles):
        table = np.array(record["rules"]).T  # rows: de, columns: e
        out_labels = record["variables"]["out"]["labels"]
        grid = np.ma.masked_less(table.astype(float), 0)
        ax.imshow(grid, cmap="RdBu_r", vmin=0, vmax=len(out_labels) - 1)
        middle = (len(out_labels) - 1) / 2
        for (row, column), k in np.ndenumerate(table):
            if k >= 0:  # white on the dark ends of the colour map
                dark = abs(k - middle) > 0.6 * middle
                ax.text(column, row, _text(out_labels[k]), ha="center", va="center", fontsize=7,
                        color="white" if dark else "black")
        ax.set_xticks(range(table.shape[1]),
                      [_text(t) for t in record["variables"]["e"]["labels"]], fontsize=7)
        ax.set_yticks(range(table.shape[0]),
                      [_text(t) for t in record["variables"]["de"]["labels"]], fontsize=7)
        ax.set_xlabel("e")
        ax.set_ylabel("de")
        ax.set_title(title, fontsize=9)
    return figure


# --- frequency responses --------------------------------------------------------------

def frequency_loops(comparison: Comparison) -> list[str]:
    """The loops that some controller of the comparison has frequency responses of."""
    return list(dict.fromkeys(loop for c in comparison.controllers for loop in c.frequency))


def _margins_of(c: ControllerRecord, loop: str) -> LoopMarginRecord:
    """The controller's recorded margins of ``loop``."""
    return next(m for m in c.summary.frequency.loops if m.loop == loop)


def _at(w: np.ndarray, values: np.ndarray, frequency: float) -> float:
    """``values`` at ``frequency`` (rad/s), interpolated in log frequency."""
    return float(np.interp(np.log10(frequency), np.log10(w), values))


def _frequency_bound(comparison: Comparison, loop: str, metric: str) -> float | None:
    """The spec's ``frequency:`` bound ``metric`` (e.g. ``sensitivity_peak.max``) of
    ``loop``, as the controllers' records hold it (None if none does)."""
    return next((k.bound for c in comparison.controllers
                 for k in c.summary.evaluation.constraints
                 if (k.scenario, k.signal, k.metric) == ("frequency", loop, metric)), None)


def bode(comparison: Comparison, loop: str) -> MplFigure:
    """Loop ``loop``'s responses against frequency, one colour per controller: the Bode
    magnitude and phase of ``L`` with the gain margin (a bar from ``|L|`` up to 0 dB at
    the phase crossover) and the phase margin (a bar from -180° to the phase at the gain
    crossover); ``|S|`` (solid) and ``|T|`` (dashed) with the spec's bounds on their
    peaks in black; the closed loop from the loop's reference to its measurement, a dot
    at its -3 dB bandwidth."""
    margins = (0.85, 0.15, 0.35, 0.5)
    figure = _figure(8.0, 0.85 + 1.9 * 4, margins, hspace=0.15)
    magnitude, phase, peaks, tracking = figure.subplots(4, 1, sharex=True)
    for i, c in enumerate(comparison.controllers):
        if loop not in c.frequency:
            continue
        data, m, style = c.frequency[loop], _margins_of(c, loop), {"color": colour(i)}
        w = data["w"]
        transfer = data["L_re"] + 1j * data["L_im"]
        with np.errstate(divide="ignore", invalid="ignore"):   # a recorded 0 (or worse)
            gain = 20 * np.log10(np.abs(transfer))
            sensitivity, complementary, closed = (20 * np.log10(data[k])
                                                  for k in ("S_mag", "T_mag", "R_mag"))
        angle = np.degrees(np.unwrap(np.angle(transfer)))
        if 0 < m.gain_crossover < math.inf:   # the phase at the gain crossover in (-360, 0]
            angle -= 360.0 * np.ceil(_at(w, angle, m.gain_crossover) / 360.0)
        magnitude.semilogx(w, gain, linewidth=1.4, label=_text(c.label), **style)
        phase.semilogx(w, angle, linewidth=1.4, **style)
        peaks.semilogx(w, sensitivity, linewidth=1.4, **style)
        peaks.semilogx(w, complementary, linewidth=1.2, linestyle="--", **style)
        tracking.semilogx(w, closed, linewidth=1.4, **style)
        if math.isfinite(m.phase_crossover) and math.isfinite(m.gain_margin_db):
            magnitude.plot([m.phase_crossover] * 2, [-m.gain_margin_db, 0.0], linewidth=2.5,
                           marker="o", markersize=3, alpha=0.7, **style)
        if math.isfinite(m.gain_crossover) and math.isfinite(m.phase_margin_deg):
            phase.plot([m.gain_crossover] * 2, [-180.0, -180.0 + m.phase_margin_deg],
                       linewidth=2.5, marker="o", markersize=3, alpha=0.7, **style)
        if math.isfinite(m.bandwidth):
            tracking.plot([m.bandwidth], [_at(w, closed, m.bandwidth)], "o", markersize=5,
                          **style)
    magnitude.axhline(0.0, color="0.4", linewidth=0.8)
    phase.axhline(-180.0, color="0.4", linewidth=0.8)
    peaks.axhline(0.0, color="0.4", linewidth=0.8)
    for metric, style in (("sensitivity_peak.max", "-"), ("complementary_peak.max", "--")):
        bound = _frequency_bound(comparison, loop, metric)
        if bound is not None and bound > 0:   # the spec's Ms and Mt bounds, in black
            peaks.axhline(20 * np.log10(bound), color="black", linewidth=1.0,
                          linestyle=style, alpha=0.8)
    for ax, label in ((magnitude, "|L| (dB)"), (phase, "phase of L (°)"),
                      (peaks, "|S| solid, |T| dashed (dB)"),
                      (tracking, "|R|, reference to\nmeasurement (dB)")):
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, which="major", alpha=0.3)
    for ax in (magnitude, peaks, tracking):
        low, high = ax.get_ylim()
        ax.set_ylim(max(low, -80.0), min(high, 60.0))
    drawn = [c.frequency[loop]["w"] for c in comparison.controllers if loop in c.frequency]
    tracking.set_xlim(min(w[0] for w in drawn), max(w[-1] for w in drawn))
    tracking.set_xlabel("frequency (rad/s)")
    _legend_above(figure, margins, _text(f"loop {loop}: L = C G, the other loops closed"),
                  hspace=0.15)
    return figure


def nyquist(comparison: Comparison, loop: str) -> MplFigure:
    """The Nyquist curve of loop ``loop``'s ``L`` (positive frequencies), one colour per
    controller, with the unit circle, the critical point -1 and, dotted around -1 in
    each controller's colour, the circle of radius ``1/Ms`` that the curve touches; in
    black, the circle of the spec's bound on Ms, which a design that meets it stays out
    of."""
    margins = (0.75, 0.2, 0.35, 0.6)
    figure = _figure(6.0, 5.4, margins)
    ax = figure.subplots()
    circle = np.exp(1j * np.linspace(0.0, 2 * np.pi, 361))
    ax.plot(circle.real, circle.imag, color="0.6", linewidth=0.8, label="unit circle")
    for i, c in enumerate(comparison.controllers):
        if loop not in c.frequency:
            continue
        data, m = c.frequency[loop], _margins_of(c, loop)
        ax.plot(data["L_re"], data["L_im"], color=colour(i), linewidth=1.4,
                label=_text(c.label))
        if 0 < m.peak_sensitivity < math.inf:
            disk = -1.0 + circle / m.peak_sensitivity
            ax.plot(disk.real, disk.imag, color=colour(i), linestyle=":", linewidth=1.2)
    bound = _frequency_bound(comparison, loop, "sensitivity_peak.max")
    if bound is not None and bound > 0:
        disk = -1.0 + circle / bound
        ax.plot(disk.real, disk.imag, color="black", linewidth=1.0,
                label=_text(f"Ms bound {bound:g}: the curve stays outside"))
    ax.plot([-1.0], [0.0], "+", color="black", markersize=10, markeredgewidth=1.5,
            label="-1")
    ax.set_xlim(-3.0, 1.5)
    ax.set_ylim(-2.5, 1.5)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.grid(True, alpha=0.3)
    _legend_above(figure, margins, _text(f"loop {loop}: Nyquist curve of L (dotted: radius "
                                         "1/Ms around -1)"))
    return figure
