"""Markdown comparison report in the form of seed 001's Tables III and IV."""

from __future__ import annotations

import math
from typing import Any

from objectives.metrics import METRICS
from tuner.outcome import Outcome
from tuner.problem import REPORT_METRICS, Problem

__all__ = ["markdown_report", "format_value"]

_TITLES = {
    "rise_time": "Rise time (s)", "settling_time": "Settling time (s)",
    "overshoot": "Overshoot (%)", "peak_error": "Peak error",
    "steady_state_error": "Steady-state error (%)", "iae": "IAE", "itae": "ITAE",
    "ise": "ISE", "effort": "Effort ∫u² dt", "peak_abs": "Peak |u|",
    "saturation_time": "Time in saturation (s)",
}


def format_value(value: float) -> str:
    """A number for a table: 4 significant digits, ``∞`` for a settling that never comes."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if math.isinf(value):
        return "∞"
    return f"{value:.4g}"


def markdown_report(problem: Problem, outcomes: list[Outcome], run: dict[str, Any],
                    check_lines: list[str]) -> str:
    """The whole report: verdict, per-scenario tables, gains, and how the run went.

    Parameters
    ----------
    problem
        The problem the outcomes were evaluated on.
    outcomes
        Controllers to set side by side (baseline first, tuned last).
    run
        ``optimiser``, ``nfev``, ``wall_time_s``, ``seed``, ``run_id`` of the run.
    check_lines
        What the feasibility check found.
    """
    spec = problem.spec
    lines = [f"# {spec.name}: {' vs '.join(o.label for o in outcomes)}", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    note = getattr(problem.plant, "report_note", "")
    if note:
        lines += [f"**Plant parameters.** {note}", ""]
    lines += ["## Verdict", ""]
    for o in outcomes:
        met = int(o.assessment.passed[0].sum())
        total = len(o.assessment.constraints)
        fell = [f"{name} at {t:.2f} s" for name, t in o.failed_at().items()
                if t is not None]
        state = "meets every constraint" if o.feasible else (
            f"fails: falls ({', '.join(fell)})" if fell else f"fails {total - met} of {total} constraints")
        lines.append(f"- **{o.label}**: {state} ({met}/{total} constraints met).")
    lines.append("")
    if check_lines:
        lines += ["## Feasibility check (any controller, same actuator limits)", ""]
        lines += [f"- {line}" for line in check_lines] + [""]
    for sc in spec.scenarios:
        lines += _scenario_tables(problem, sc, outcomes)
    lines += _gains_table(problem, outcomes)
    lines += ["## Run", ""]
    for key in ("run_id", "optimiser", "seed", "nfev", "wall_time_s"):
        if key in run:
            lines.append(f"- {key}: {run[key]}")
    lines += ["", "Metric definitions: see README.md, section Metrics. ✓ = meets the spec, "
              "✗ = does not. A controller that falls has no meaningful response metrics "
              "in that scenario.", ""]
    return "\n".join(lines)


def _scenario_tables(problem: Problem, sc: Any, outcomes: list[Outcome]) -> list[str]:
    bounds = {(c.signal, c.metric): c.bound for c in problem.constraints if c.scenario == sc.name}
    signals = list(dict.fromkeys([ch.signal for ch in sc.channels]
                                 + list(problem.controller.measured)
                                 + list(problem.plant.input_names)))
    out = [f"## Scenario `{sc.name}` ({sc.duration:g} s)", ""]
    for signal in signals:
        is_input = signal in problem.plant.input_names
        metrics = [m for m in REPORT_METRICS
                   if (METRICS[m].kind == "input") == is_input
                   and any((sc.name, signal, m) in o.assessment.metrics for o in outcomes)]
        if not metrics:
            continue
        out += [f"### {signal}", "",
                "| Specification | Bound | " + " | ".join(o.label for o in outcomes) + " |",
                "|---|---|" + "---|" * len(outcomes)]
        for m in metrics:
            bound = bounds.get((signal, m))
            cells = []
            for o in outcomes:
                fell = o.failed_at()[sc.name] is not None
                value = float(o.assessment.metrics.get((sc.name, signal, m), [math.nan])[0])
                text = "fell" if fell else format_value(value)
                if bound is not None and not fell:
                    text += " ✓" if math.isfinite(value) and value <= bound else " ✗"
                cells.append(text)
            limit = f"≤ {bound:g}" if bound is not None else ""
            out.append(f"| {_TITLES.get(m, m)} | {limit} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def _gains_table(problem: Problem, outcomes: list[Outcome]) -> list[str]:
    ranges = {}
    for o in outcomes:  # the last (tuned) controller's search ranges win
        ranges.update({p.name: p for p in o.problem.space.parameters})
    names = list(dict.fromkeys(n for o in outcomes for n in o.values))
    out = ["## Parameters", "", "| Parameter | Search range | "
           + " | ".join(o.label for o in outcomes) + " |",
           "|---|---|" + "---|" * len(outcomes)]
    for name in names:
        p = ranges.get(name)
        rng = f"[{p.low:g}, {p.high:g}]" + (" log" if p.log else "") if p else "fixed"
        cells = [format_value(o.values[name]) if name in o.values else "" for o in outcomes]
        out.append(f"| {name} | {rng} | " + " | ".join(cells) + " |")
    return out + [""]
