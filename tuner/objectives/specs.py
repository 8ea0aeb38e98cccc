"""Constraints per scenario and signal, a cost, and the loss that ranks candidates.

A constraint is ``metric(signal) <= bound`` in one scenario. The loss puts every
candidate that stays up and meets every constraint before every one that does not:

- feasible: ``loss = min(cost, 1e6)``;
- standing but violating: ``loss = 1e7 + 1e6 * min(violation, 1000)``, where
  ``violation`` sums ``min((value - bound) / unit, 10)`` over the violated constraints
  (a non-finite value counts 10), ``unit`` the constraint's own scale where it has one
  (an envelope's size), else ``max(|bound|, 1e-6)``;
- fallen or diverged in any scenario: ``loss = 1e10 + 1e9 * (1 - survival)``, with
  ``survival`` the mean over scenarios of the fraction of the duration survived.

Every loss is finite, so a candidate that falls is a bad candidate, never an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from tuner.objectives.envelope import Envelope
from tuner.objectives.metrics import METRICS

__all__ = ["Constraint", "Channel", "Assessment", "assess", "FEASIBLE_CAP", "MetricSource",
           "MetricTable", "TraceMetrics", "wanted"]

FEASIBLE_CAP = 1e6
INFEASIBLE = 1e7
FALLEN = 1e10
VIOLATION_CAP = 10.0


@dataclass(frozen=True)
class Constraint:
    """``metric(signal) <= bound`` in ``scenario``.

    ``scale`` (the metric's unit) is what its excess is divided by, for a bound of 0
    that has a natural size (an envelope's); None: ``max(|bound|, 1e-6)``.
    """

    scenario: str
    signal: str
    metric: str
    bound: float
    scale: float | None = None

    @property
    def unit(self) -> float:
        """What the loss divides this constraint's excess by, the metric's unit."""
        return self.scale if self.scale is not None else max(abs(self.bound), 1e-6)


@dataclass(frozen=True)
class Channel:
    """How to read one signal of one scenario out of a batch of traces.

    Attributes
    ----------
    scenario
        Scenario name.
    signal
        Signal name (an output or an input of the plant).
    rows
        ``slice`` of the trace rows that belong to the scenario (one per candidate).
    column
        Index into the trace's outputs (``kind == "response"``) or inputs.
    kind
        ``"response"`` or ``"input"``.
    reference
        For a response: index into the trace's loop references, or None (reference 0).
    window
        ``slice`` of samples the metrics see (from the reference's first change to
        the scenario's end).
    scale, band
        Scale of the relative metrics (signal units; None = size of the move) and
        settling band (fraction of the scale).
    target
        For a response: what it must settle to, ``"reference"`` or ``"final"`` (its
        own last value: a lean held against a steady push). With ``"final"`` the
        response metrics see the last value as the reference.
    limits
        For an input: its actuator limits ``(low, high)``.
    envelope
        For a response: its envelope (times from the window's start), None without one.
    """

    scenario: str
    signal: str
    rows: slice
    column: int
    kind: str
    reference: int | None
    window: slice
    scale: float | None = None
    band: float = 0.02
    limits: tuple[float, float] = (-np.inf, np.inf)
    target: str = "reference"
    envelope: Envelope | None = None

    def metric(self, name: str, trace: Any, dt_hold: float) -> np.ndarray:
        """One metric of this channel for every candidate, ``(K,)``."""
        info = METRICS[name]
        t = trace.t[self.window]
        if self.kind == "input":
            u = trace.u[self.rows, self.window, self.column]
            return info.function(t, u, low=self.limits[0], high=self.limits[1],
                                 dt_hold=dt_hold)
        y = trace.outputs[self.rows, self.window, self.column]
        if self.target == "final":
            r = y[:, -1:]
        elif self.reference is None:
            r = np.zeros_like(y)
        else:
            r = trace.r[self.rows, self.window, self.reference]
        extra = {"envelope": self.envelope} if info.envelope else {}
        return info.function(t, y, r, scale=self.scale, band=self.band, **extra)


@runtime_checkable
class MetricSource(Protocol):
    """Where `assess` reads the metrics of K candidates x S scenarios and their failures.

    Attributes
    ----------
    failed_at
        ``(R,)`` time of each row's failure, s (inf, or any time after its scenario's
        duration, where it did not fail within it).
    """

    @property
    def failed_at(self) -> np.ndarray: ...

    def metric(self, channel: Channel, name: str, dt_hold: float) -> np.ndarray:
        """Metric ``name`` of ``channel`` for every candidate, ``(K,)``."""
        ...


@dataclass(frozen=True)
class TraceMetrics:
    """The metrics of a trace (``tuner.simulation.simulate.Trace``), computed on demand."""

    trace: Any

    @property
    def failed_at(self) -> np.ndarray:
        return self.trace.failed_at

    def metric(self, channel: Channel, name: str, dt_hold: float) -> np.ndarray:
        return channel.metric(name, self.trace, dt_hold)


@dataclass(frozen=True)
class MetricTable:
    """Metrics computed as the simulation ran (the compiled loop's probes).

    Attributes
    ----------
    values
        ``(scenario, signal, metric) -> (K,)`` values, in the metric's unit.
    failed_at
        As in `MetricSource`.
    """

    values: dict[tuple[str, str, str], np.ndarray]
    failed_at: np.ndarray

    def metric(self, channel: Channel, name: str, dt_hold: float) -> np.ndarray:
        return self.values[(channel.scenario, channel.signal, name)]


@dataclass(frozen=True)
class Assessment:
    """Metrics, constraint outcomes and the loss of K candidates.

    Attributes
    ----------
    metrics
        ``(scenario, signal, metric) -> (K,)`` values, in the metric's unit.
    constraints
        The constraints, in order; ``values[:, c]`` belongs to ``constraints[c]``.
    values
        ``(K, C)`` constraint metric values.
    passed
        ``(K, C)`` booleans.
    violation, survival, cost, loss
        ``(K,)``; see the module docstring.
    fell
        ``(K,)`` True where the plant failed in some scenario.
    feasible
        ``(K,)`` True where the candidate stayed up and met every constraint.
    """

    metrics: dict[tuple[str, str, str], np.ndarray]
    constraints: tuple[Constraint, ...]
    values: np.ndarray
    passed: np.ndarray
    violation: np.ndarray
    survival: np.ndarray
    fell: np.ndarray
    cost: np.ndarray
    feasible: np.ndarray
    loss: np.ndarray

    def margins(self) -> np.ndarray:
        """``(K, C)`` bound minus value (positive = met), in each metric's unit."""
        bounds = np.array([c.bound for c in self.constraints])
        return bounds[None, :] - self.values

    def relative_margins(self) -> np.ndarray:
        """``(K, C)`` (bound - value) / the constraint's ``unit``; -inf where the plant
        fell or the value is not finite."""
        bounds = np.array([c.bound for c in self.constraints])
        units = np.array([c.unit for c in self.constraints])
        with np.errstate(invalid="ignore"):
            m = (bounds - self.values) / units
        return np.where(np.isfinite(m) & ~self.fell[:, None], m, -np.inf)


def wanted(channels: dict[tuple[str, str], Channel], constraints: tuple[Constraint, ...],
           cost_terms: tuple[tuple[str, str, str, float], ...],
           extra_metrics: tuple[str, ...] = ()) -> list[tuple[str, str, str]]:
    """The ``(scenario, signal, metric)`` that `assess` reads, sorted (arguments as there)."""
    keys: set[tuple[str, str, str]] = {(c.scenario, c.signal, c.metric) for c in constraints}
    keys |= {(s, g, m) for s, g, m, _ in cost_terms}
    for (scenario, signal), channel in channels.items():
        for name in extra_metrics:
            if METRICS[name].kind == channel.kind:
                keys.add((scenario, signal, name))
    return sorted(keys)


def assess(source: MetricSource | Any, channels: dict[tuple[str, str], Channel],
           constraints: tuple[Constraint, ...],
           cost_terms: tuple[tuple[str, str, str, float], ...],
           scenarios: dict[str, tuple[slice, float]], dt_hold: float,
           extra_metrics: tuple[str, ...] = ()) -> Assessment:
    """Score a batch of K candidates x S scenarios (rows grouped by scenario).

    Parameters
    ----------
    source
        Its metrics (`MetricSource`), or its trace (read through `TraceMetrics`).
    channels
        ``(scenario, signal) -> Channel`` for every signal a constraint, a cost term or
        the report needs.
    constraints
        The constraints to check.
    cost_terms
        ``(scenario, signal, metric, weight)``: the cost is the weighted sum.
    scenarios
        Scenario name -> (its rows in the trace, its duration in s); a failure after
        a scenario's end does not count.
    dt_hold
        Controller sample time, s (for time in saturation).
    extra_metrics
        Further metrics to compute on every channel (for reports).
    """
    if not isinstance(source, MetricSource):
        source = TraceMetrics(source)
    metrics = {key: source.metric(channels[key[:2]], key[2], dt_hold)
               for key in wanted(channels, constraints, cost_terms, extra_metrics)}

    first = next(iter(scenarios.values()))[0]
    k = first.stop - first.start
    fell = np.zeros(k, dtype=bool)
    survival = np.zeros(k)
    for rows, duration in scenarios.values():
        failed_at = source.failed_at[rows]
        fell |= failed_at <= duration
        survival += np.minimum(failed_at, duration) / duration
    survival /= len(scenarios)

    values = np.column_stack([metrics[(c.scenario, c.signal, c.metric)] for c in constraints]) \
        if constraints else np.zeros((k, 0))
    bounds = np.array([c.bound for c in constraints])
    units = np.array([c.unit for c in constraints])
    finite = np.isfinite(values)
    passed = finite & (values <= bounds)
    with np.errstate(invalid="ignore"):
        excess = np.where(finite, (values - bounds) / units, VIOLATION_CAP)
    violation = np.where(passed, 0.0, np.minimum(excess, VIOLATION_CAP)).sum(axis=1)

    cost = np.zeros(k)
    for scenario, signal, metric, weight in cost_terms:
        cost = cost + weight * metrics[(scenario, signal, metric)]
    cost = np.where(np.isfinite(cost), cost, FEASIBLE_CAP)

    feasible = ~fell & passed.all(axis=1)
    loss = np.where(feasible, np.minimum(cost, FEASIBLE_CAP),
                    INFEASIBLE + 1e6 * np.minimum(violation, 1e3))
    loss = np.where(fell, FALLEN + 1e9 * (1.0 - survival), loss)
    return Assessment(metrics, constraints, values, passed, violation, survival, fell,
                      cost, feasible, loss)

