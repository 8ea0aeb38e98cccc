"""One controller's result on every scenario of a spec, as plain typed data.

`tuner.problem.outcome.Outcome.evaluation` makes one from a simulation; a run's records
(`tuner.records.run_summary`) hold one per controller and read it back, so the report
reads the same type the API returns.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["ConstraintResult", "Evaluation"]


@dataclass(frozen=True)
class ConstraintResult:
    """One constraint of one scenario, as a controller met it or not.

    Attributes
    ----------
    scenario, signal, metric
        Which constraint: ``metric(signal) <= bound`` in ``scenario``.
    bound
        The bound as the spec writes it (the metric's unit).
    value
        The controller's value of the metric (inf: never reached; nan: undefined).
    margin
        ``bound - value``, in the metric's unit: >= 0 when met.
    relative_margin
        ``margin`` over the constraint's unit (``max(|bound|, 1e-6)``, or an envelope's
        size); -inf where the plant fell or the value is not finite.
    passed
        Whether it is met.
    """

    scenario: str
    signal: str
    metric: str
    bound: float
    value: float
    margin: float
    relative_margin: float
    passed: bool


@dataclass(frozen=True)
class Evaluation:
    """One controller evaluated on every scenario of a spec.

    Attributes
    ----------
    label
        What it is: ``tuned``, a gains file's name, ...
    gains
        Every controller parameter, by name.
    feasible
        Whether it stays up and meets every constraint.
    loss
        The loss that ranks candidates (``tuner.objectives.specs``; with the bounds as
        written, no search margin).
    cost
        The spec's cost terms, summed.
    fell
        Whether the plant failed in some scenario.
    failed_at
        Scenario -> time it failed (s), None where it did not.
    metrics
        Scenario -> signal -> metric -> value, for every metric the report shows.
    constraints
        Every constraint, in the spec's order.
    run_dir
        The run folder its records went into, if they were written.
    """

    label: str
    gains: dict[str, float]
    feasible: bool
    loss: float
    cost: float
    fell: bool
    failed_at: dict[str, float | None]
    metrics: dict[str, dict[str, dict[str, float]]]
    constraints: tuple[ConstraintResult, ...]
    run_dir: Path | None = None

    @property
    def met(self) -> int:
        """How many constraints it meets."""
        return sum(c.passed for c in self.constraints)
