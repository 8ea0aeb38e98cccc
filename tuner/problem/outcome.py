"""One controller evaluated on every scenario: its metrics, constraints and traces."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tuner.model.evaluation import ConstraintResult, Evaluation
from tuner.objectives.specs import VIOLATION_CAP, Assessment
from tuner.problem.problem import FrequencyConstraints, Problem, penalised
from tuner.objectives.metrics import reported
from tuner.simulation.simulate import Trace

__all__ = ["Outcome", "evaluate_outcome"]


@dataclass(frozen=True)
class Outcome:
    """A single controller (K = 1) evaluated on the problem.

    Attributes
    ----------
    problem
        The problem it was evaluated on (its own controller structure).
    label
        What it is: ``tuned``, ``paper (Ziegler-Nichols)``, ...
    values
        Every controller parameter, by name.
    trace, assessment
        Its simulation and scores.
    frequency
        Its frequency constraints (``frequency:``, on the nominal plant), after the
        time-domain ones: scenario ``frequency``, the loop as the signal, the quantity and
        its side as the metric (``phase_margin.min``: ``value >= bound``).
    """

    problem: Problem
    label: str
    values: dict[str, float]
    trace: Trace
    assessment: Assessment
    frequency: tuple[ConstraintResult, ...] = ()

    @property
    def feasible(self) -> bool:
        return bool(self.assessment.feasible[0]) and all(c.passed for c in self.frequency)

    @property
    def loss(self) -> float:
        violation = sum(min(max(-c.relative_margin, 0.0), VIOLATION_CAP)
                        for c in self.frequency)
        return float(penalised(self.assessment.loss[:1], np.array([violation]))[0])

    def failed_at(self) -> dict[str, float | None]:
        """Time each scenario failed, s (None if it did not fail within its duration)."""
        problem = self.problem
        out = {}
        k = self.trace.x.shape[0] // problem.n_scenarios
        for s, sc in enumerate(problem.scenarios):
            t = float(self.trace.failed_at[s * k])
            out[sc.name] = t if t <= sc.duration else None
        return out

    def evaluation(self) -> Evaluation:
        """What the controller achieved, as typed data (the API's ``Evaluation``)."""
        a = self.assessment
        metrics: dict[str, dict[str, dict[str, float]]] = {}
        for (scenario, signal, metric), value in a.metrics.items():
            metrics.setdefault(scenario, {}).setdefault(signal, {})[metric] = float(value[0])
        margins, relative = a.margins(), a.relative_margins()
        constraints = tuple(
            ConstraintResult(c.scenario, c.signal, c.metric, c.bound, float(a.values[0, i]),
                             float(margins[0, i]), float(relative[0, i]), bool(a.passed[0, i]))
            for i, c in enumerate(a.constraints)) + self.frequency
        return Evaluation(self.label, dict(self.values), self.feasible, self.loss,
                          float(a.cost[0]), bool(a.fell[0]), self.failed_at(), metrics,
                          constraints)


def evaluate_outcome(problem: Problem, values: dict[str, float], label: str) -> Outcome:
    """Simulate one controller and score it with the report's metrics."""
    batch = {name: np.array([v]) for name, v in values.items()}
    trace, assessment = problem.evaluate(batch, reported())
    return Outcome(problem, label, {k: float(v) for k, v in values.items()}, trace, assessment,
                   frequency_results(problem, batch))


def frequency_results(problem: Problem, values: dict[str, np.ndarray]) -> tuple[
        ConstraintResult, ...]:
    """One candidate's frequency constraints on the nominal plant, with the bounds as
    written (``value`` NaN, and the side unmet, where the closed loop is unstable)."""
    terms = [t for t in problem.objective.screens if isinstance(t, FrequencyConstraints)]
    if not terms:
        return ()
    nominal = FrequencyConstraints(terms[0].bounds)
    found = nominal.values(problem, values)[0]
    out = []
    for (bound, side, limit), value in zip(nominal.sides(), found):
        margin = float(value - limit if side == "min" else limit - value)
        relative = margin / max(abs(limit), 1e-6)
        passed = bool(margin >= 0)
        out.append(ConstraintResult(
            "frequency", bound.loop, f"{bound.quantity}.{side}", float(limit), float(value),
            margin, relative if math.isfinite(relative) or relative > 0 else -math.inf,
            passed))
    return tuple(out)
