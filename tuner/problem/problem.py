"""A Problem: plant, controller, scenarios, objective and space, and the loss of candidates.

A Problem evaluates K candidates over all S scenarios in one batched simulation
with rows ordered scenario-major (row ``s * K + k`` is candidate k in scenario s).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable

import numpy as np

from tuner.objectives.specs import (FALLEN, INFEASIBLE, VIOLATION_CAP, Assessment, Channel,
                                    Constraint, MetricSource, MetricTable, TraceMetrics, assess,
                                    wanted)
from tuner.analysis.frequency import LoopResponses, SampledPlant, loop_quantities, plants_of
from tuner.simulation.compiled import STREAMED, CompiledLoop, simulator
from tuner.analysis.stability import UNSTABLE_TOLERANCE, Screen, screen
from tuner.plants.contract import Plant, output_names
from tuner.controllers.loops import LoopController
from tuner.model.signals import Signal
from tuner.simulation.simulate import Schedule, Trace, simulate
from tuner.model.space import Space
from tuner.model.sections import CostTerm, FrequencyBound, ScenarioSpec, StabilitySpec

__all__ = ["Problem", "Objective", "NominalLoss", "RobustLoss", "StabilityScreen",
           "FrequencyConstraints", "penalised"]

@dataclass(frozen=True)
class Problem:
    """Everything one tuning run needs (``tuner.problem.build.build`` makes one from a spec).

    Attributes
    ----------
    name
        The problem's name (the spec's), for records.
    plant
        The plant with the spec's parameters (scenario overrides applied per row).
    controller
        The loop controller.
    space
        The tunable parameters.
    values
        Every controller parameter's spec value (a tunable's initial value or the
        middle of its range).
    schedule
        References and disturbances of the S scenarios on the sample grid.
    measured
        ``(L,)`` index of the plant output each loop measures.
    constraints
        Every scenario's constraints.
    variants
        The plants of the robust objective (``objective.robust``): ``(N + 1,)``
        values per uncertain parameter, the nominal plant first; empty without one.
    scenarios
        The S scenarios, in the order of the schedule's scenario axis.
    cost
        The cost terms the loss sums (besides constraint violations).
    margin
        The search scores constraints against ``bound - margin * |bound|``.
    objective
        The loss the optimisers minimise, as terms (`Objective`).
    stability
        Where to linearise, and whether the search screens out unstable candidates.
    backend_request
        The spec's ``simulation.backend``: ``auto``, ``numpy`` or ``compiled``.
    """

    name: str
    plant: Plant
    controller: LoopController
    space: Space
    values: dict[str, float]
    schedule: Schedule
    measured: np.ndarray
    constraints: tuple[Constraint, ...]
    variants: dict[str, np.ndarray]
    scenarios: tuple[ScenarioSpec, ...]
    cost: tuple[CostTerm, ...]
    margin: float
    objective: Objective
    stability: StabilitySpec
    backend_request: str

    @property
    def n_scenarios(self) -> int:
        return len(self.scenarios)

    def candidate_values(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Unit-cube batch ``(K, dim)`` to every controller parameter, ``(K,)`` each."""
        z = np.atleast_2d(z)
        out = {name: np.full(z.shape[0], v) for name, v in self.values.items()}
        out.update(self.space.decode(z))
        return out

    def simulate(self, values: dict[str, Any],
                 plant_values: dict[str, np.ndarray] | None = None) -> Trace:
        """Simulate K candidates (``(K,)`` arrays or scalars per parameter) on every scenario.

        ``plant_values`` gives candidate k its own plant parameters (``(K,)`` each).
        """
        plant, params, x0, schedule = self._batch(values, plant_values)
        return self.simulator(plant, self.controller, params, x0, self.measured, schedule)

    def scores(self, values: dict[str, Any],
               plant_values: dict[str, np.ndarray] | None = None) -> MetricSource:
        """What `assess` needs of K candidates on every scenario (arguments as ``simulate``),
        for the spec's constraints and cost terms (the search's loss).

        On the compiled backend the simulation computes these metrics as it runs and keeps
        no trace (``CompiledLoop.stream``), unless one of them is not among those it
        computes (``STREAMED``); otherwise they are computed on ``simulate``'s trace.
        """
        loop = getattr(self.simulator, "__self__", None)
        k = _batch_size({**values, **(plant_values or {})})
        channels, _ = self._channels(k, self.cost)
        keys = wanted(channels, self.constraints, self._cost_terms(self.cost))
        if isinstance(loop, CompiledLoop) and all(m in STREAMED for _, _, m in keys):
            probes = [[(channels[(sc, g)], m) for sc, g, m in keys if sc == scenario.name]
                      for scenario in self.scenarios]
            plant, params, x0, schedule = self._batch(values, plant_values)
            streamed = loop.stream(plant, self.controller, params, x0, self.measured, schedule,
                                   probes, [sc.duration for sc in self.scenarios],
                                   self.controller.dt)
            if streamed is not None:
                table, failed_at = streamed
                return MetricTable({(c.scenario, c.signal, m): table[c.rows, j]
                                    for pairs in probes for j, (c, m) in enumerate(pairs)},
                                   failed_at)
        return TraceMetrics(self.simulate(values, plant_values))

    @cached_property
    def simulator(self) -> Callable[..., Trace]:
        """``simulate`` or its compiled twin, as ``simulation.backend`` asks (built once)."""
        return simulator(self, self.backend_request)

    @property
    def backend(self) -> str:
        """What the simulations run on: ``"numpy"`` or ``"compiled"``."""
        return "numpy" if self.simulator is simulate else "compiled"

    def simulate_variants(self, values: dict[str, Any], variants: dict[str, np.ndarray]) -> Trace:
        """K candidates, each on N plant variants (``(N,)`` values per parameter).

        Candidate row ``n * K + k`` of the trace is candidate k on variant n.
        """
        return self.simulate(*self.variant_batch(values, variants))

    def variant_batch(self, values: dict[str, Any], variants: dict[str, np.ndarray]) -> tuple[
            dict[str, np.ndarray], dict[str, np.ndarray]]:
        """``simulate``'s arguments for K candidates, each on N plant variants (``(N,)``
        values per parameter): candidate row ``n * K + k`` is candidate k on variant n."""
        k = _batch_size(values)
        n = _batch_size(variants)
        tiled = {name: np.tile(np.broadcast_to(np.asarray(v, dtype=float), (k,)), n)
                 for name, v in values.items()}
        return tiled, {name: np.repeat(v, k) for name, v in variants.items()}

    def assess_variants(self, values: dict[str, Any], variants: dict[str, np.ndarray],
                        extra_metrics: tuple[str, ...] = (),
                        tightened: bool = False) -> Assessment:
        """``simulate_variants`` assessed: K N rows, row ``n * K + k`` is candidate k on
        variant n."""
        return self.assess(self.simulate_variants(values, variants), extra_metrics, tightened)

    def assess(self, trace: Trace | MetricSource, extra_metrics: tuple[str, ...] = (),
               tightened: bool = False, cost: tuple[CostTerm, ...] | None = None) -> Assessment:
        """Metrics, constraints and loss for the candidates of ``trace`` (or of `scores`,
        which holds the metrics of the spec's constraints and cost terms only).

        ``tightened`` scores against the bounds less the spec's margin (the search
        does); otherwise against the bounds as written. ``cost`` replaces the
        spec's cost terms.
        """
        k = trace.failed_at.shape[0] // self.n_scenarios
        terms = self.cost if cost is None else cost
        channels, scenarios = self._channels(k, terms)
        cost_terms = self._cost_terms(terms)
        margin = self.margin if tightened else 0.0
        constraints = tuple(dataclasses.replace(c, bound=c.bound - margin * abs(c.bound))
                            for c in self.constraints)
        return assess(trace, channels, constraints, cost_terms, scenarios,
                      self.controller.dt, extra_metrics)

    def evaluate(self, values: dict[str, Any],
                 extra_metrics: tuple[str, ...] = ()) -> tuple[Trace, Assessment]:
        trace = self.simulate(values)
        return trace, self.assess(trace, extra_metrics)

    def loss(self, z: np.ndarray) -> np.ndarray:
        """The optimisers' objective: unit-cube batch ``(K, dim)`` to losses ``(K,)``
        (`Objective`: a time-domain loss, then each screen)."""
        return self.objective(self, self.candidate_values(z))

    @cached_property
    def stability_screen(self) -> Screen | None:
        """Spectral radii of candidates on the linearisation (None: not available).

        Built on first use, for this problem's space and fixed values (a stage of a
        staged search has its own)."""
        return screen(self)

    @cached_property
    def frequency_plant(self) -> SampledPlant:
        """The sampled linearisation the frequency constraints read: the nominal plant,
        then the robust objective's variants (`Problem.variants`, nominal first) if any."""
        count = len(next(iter(self.variants.values()))) if self.variants else 1
        return plants_of(self, [dataclasses.replace(
            self.plant, **{n: float(v[i]) for n, v in self.variants.items()})
            for i in range(count)])

    def channels(self) -> dict[tuple[str, str], Channel]:
        """``(scenario, signal) -> Channel`` of every signal the metrics read, for K = 1."""
        return self._channels(1, self.cost)[0]

    def scenario_plant(self, index: int) -> Plant:
        """The plant with scenario ``index``'s parameter overrides."""
        return dataclasses.replace(self.plant, **self.scenarios[index].params)

    # --- internals ----------------------------------------------------------------------
    def _batch(self, values: dict[str, Any], plant_values: dict[str, np.ndarray] | None
               ) -> tuple[Plant, dict[str, np.ndarray], np.ndarray, Schedule]:
        """The plant, parameters, initial states and schedule of ``simulate``'s rows."""
        k = _batch_size({**values, **(plant_values or {})})
        s = self.n_scenarios
        rows = np.repeat(np.arange(s), k)
        params = {n: np.tile(np.broadcast_to(np.asarray(v, dtype=float), (k,)), s)
                  for n, v in values.items()}
        x0 = np.array([[sc.x0.get(name, 0.0) for name in self.plant.state_names]
                       for sc in self.scenarios])[rows]
        schedule = dataclasses.replace(self.schedule, rows=rows)
        plant = self._plant_rows(rows)
        if plant_values:
            plant = dataclasses.replace(plant, **{n: np.tile(v, s)
                                                  for n, v in plant_values.items()})
        return plant, params, x0, schedule

    def _cost_terms(self, terms: tuple[CostTerm, ...]) -> tuple[tuple[str, str, str, float], ...]:
        """``terms`` per scenario, as `assess` takes them: (scenario, signal, metric, weight)."""
        return tuple((sc.name, term.signal, term.metric, term.weight)
                     for term in terms for sc in self.scenarios
                     if term.scenario in (None, sc.name))

    def _plant_rows(self, rows: np.ndarray) -> Plant:
        overridden = sorted({p for sc in self.scenarios for p in sc.params})
        changes = {}
        for name in overridden:
            per_scenario = np.array([sc.params.get(name, getattr(self.plant, name))
                                     for sc in self.scenarios])
            changes[name] = per_scenario[rows]
        # without overrides, the plant itself (replacing would rebuild a linear plant's matrices)
        return dataclasses.replace(self.plant, **changes) if changes else self.plant

    def _channels(self, k: int, terms: tuple[CostTerm, ...]) -> tuple[
            dict[tuple[str, str], Channel], dict[str, tuple[slice, float]]]:
        dt = self.controller.dt
        measures = list(self.controller.measured)
        channels: dict[tuple[str, str], Channel] = {}
        scenarios: dict[str, tuple[slice, float]] = {}
        for s, sc in enumerate(self.scenarios):
            rows = slice(s * k, (s + 1) * k)
            end = int(round(sc.duration / dt)) + 1
            scenarios[sc.name] = (rows, sc.duration)
            given = {ch.signal: ch for ch in sc.channels}
            wanted = list(dict.fromkeys(
                [ch.signal for ch in sc.channels] + measures
                + list(self.plant.input_names)
                + [t.signal for t in terms if t.scenario in (None, sc.name)]))
            for signal in wanted:
                ch = given.get(signal)
                scale = ch.scale if ch else None
                band = ch.band if ch else 0.02
                target = ch.target if ch else "reference"
                if signal in self.plant.input_names:
                    a = self.plant.input_names.index(signal)
                    channels[(sc.name, signal)] = Channel(
                        sc.name, signal, rows, a, "input", None, slice(0, end),
                        limits=self.controller.input_limits[a])
                    continue
                ref = measures.index(signal) if signal in measures else None
                start = sc.references.get(signal, Signal.constant(0.0)).start
                begin = min(int(round(start / dt)), end - 2)
                channels[(sc.name, signal)] = Channel(
                    sc.name, signal, rows, output_names(self.plant).index(signal), "response",
                    ref, slice(begin, end), scale, band, target=target,
                    envelope=ch.envelope if ch else None)
        return channels, scenarios


@dataclass(frozen=True)
class NominalLoss:
    """The time-domain loss on the nominal plant, scored against the tightened bounds."""

    def __call__(self, problem: Problem, values: dict[str, np.ndarray]) -> np.ndarray:
        return problem.assess(problem.scores(values), tightened=True).loss


@dataclass(frozen=True)
class RobustLoss:
    """The time-domain loss over the robust objective's plant variants (`Problem.variants`).

    ``aggregate`` ``worst`` takes the largest loss of each candidate; ``mean`` the mean,
    moved up by ``INFEASIBLE`` unless the candidate is feasible on every variant, so that
    such a candidate stays behind every candidate that is.
    """

    aggregate: str

    def __call__(self, problem: Problem, values: dict[str, np.ndarray]) -> np.ndarray:
        scores = problem.scores(*problem.variant_batch(values, problem.variants))
        losses = problem.assess(scores, tightened=True).loss
        losses = losses.reshape(-1, _batch_size(values))
        worst = losses.max(axis=0)
        if self.aggregate == "worst":
            return worst
        mean = losses.mean(axis=0)
        return np.where(worst < INFEASIBLE, mean, INFEASIBLE + mean)


@dataclass(frozen=True)
class StabilityScreen:
    """Every feasible but linearly unstable candidate made infeasible (``stability.search``).

    The violation is the growth of the fastest growing mode over the longest scenario
    in e-folds, ``ln(radius) * duration / dt`` (capped at 1000), scored like a constraint
    violation. A closed loop with no linearisation (`Problem.stability_screen` None) is
    left as it is.
    """

    def __call__(self, problem: Problem, values: dict[str, np.ndarray],
                 losses: np.ndarray) -> np.ndarray:
        if not (losses < INFEASIBLE).any() or problem.stability_screen is None:
            return losses
        radius = problem.stability_screen.radii(values)
        unstable = (losses < INFEASIBLE) & ~(radius <= 1 + UNSTABLE_TOLERANCE)
        samples = max(sc.duration for sc in problem.scenarios) / problem.controller.dt
        with np.errstate(all="ignore"):
            growth = np.nan_to_num(np.log(radius) * samples, nan=1e3, posinf=1e3)
        return np.where(unstable, INFEASIBLE + 1e6 * np.clip(growth, 0, 1e3), losses)


@dataclass(frozen=True)
class FrequencyConstraints:
    """The spec's ``frequency:`` bounds, scored like the time-domain constraints.

    Each side of a bound is one constraint, named by its YAML path (``frequency.<loop>.
    <quantity>.min``, ``value >= bound``; ``.max``, ``value <= bound``), tightened by the
    search margin as the others are (``bound -+ margin * |bound|``). ``robust``: the
    worst value over the plants of `Problem.frequency_plant` (the robust objective's).
    A closed loop that is unstable on one of them leaves its values undefined (NaN),
    which violates every side at the cap (``VIOLATION_CAP``), as a non-finite metric does.
    """

    bounds: tuple[FrequencyBound, ...]
    robust: bool = False

    def sides(self) -> tuple[tuple[FrequencyBound, str, float], ...]:
        """``(bound, "min" or "max", value)`` of every side, in the spec's order."""
        return tuple((b, side, value) for b in self.bounds
                     for side, value in (("min", b.low), ("max", b.high)) if value is not None)

    def on_plants(self, problem: Problem, values: dict[str, Any],
                  plant: SampledPlant | None = None) -> np.ndarray:
        """``(V, K, B)`` each side's quantity of each candidate on each plant (NaN:
        undefined) of ``plant`` (default: `Problem.frequency_plant`, all of its plants
        if ``robust``, else the nominal one)."""
        k = _batch_size(values)
        if plant is None:
            plant = problem.frequency_plant
            v = plant.Ad.shape[0] if self.robust else 1
        else:
            v = plant.Ad.shape[0]
        tiled = {n: np.tile(np.broadcast_to(np.asarray(x, dtype=float), (k,)), v)
                 for n, x in values.items()}
        quantities = loop_quantities(LoopResponses.of(problem, tiled, plant,
                                                      np.repeat(np.arange(v), k)))
        names = [loop.name for loop in problem.controller.loops]
        return np.stack([quantities[bound.quantity][:, names.index(bound.loop)].reshape(v, k)
                         for bound, _, _ in self.sides()], axis=-1)

    def worst(self, per_plant: np.ndarray) -> np.ndarray:
        """``(..., B)`` each side's worst value over the plants of ``per_plant`` ``(V, ...,
        B)``: the least for a ``min``, the most for a ``max``, NaN if undefined on any."""
        out = np.empty(per_plant.shape[1:])
        for i, (_, side, _) in enumerate(self.sides()):
            column = per_plant[..., i]
            worst = column.min(axis=0) if side == "min" else column.max(axis=0)
            out[..., i] = np.where(np.isnan(column).any(axis=0), np.nan, worst)
        return out

    def values(self, problem: Problem, values: dict[str, Any]) -> np.ndarray:
        """``(K, B)`` each side's quantity (the worst over the plants; NaN: undefined)."""
        return self.worst(self.on_plants(problem, values))

    def violation(self, values: np.ndarray, margin: float) -> np.ndarray:
        """``(K,)`` summed relative violation of ``values`` ``(K, B)`` against the bounds
        tightened by ``margin`` (a fraction), each side capped at ``VIOLATION_CAP``."""
        total = np.zeros(values.shape[0])
        for i, (_, side, bound) in enumerate(self.sides()):
            sign = 1.0 if side == "max" else -1.0
            tight = bound - sign * margin * abs(bound)
            with np.errstate(invalid="ignore"):
                excess = sign * (values[:, i] - tight) / max(abs(bound), 1e-6)
            excess = np.where(np.isnan(excess), VIOLATION_CAP, excess)
            total += np.clip(excess, 0.0, VIOLATION_CAP)
        return total

    def __call__(self, problem: Problem, values: dict[str, np.ndarray],
                 losses: np.ndarray) -> np.ndarray:
        standing = losses < FALLEN
        if not standing.any():
            return losses
        violation = np.zeros(losses.shape)
        violation[standing] = self.violation(self.values(problem, {
            n: np.broadcast_to(np.asarray(x, dtype=float), losses.shape)[standing]
            for n, x in values.items()}), problem.margin)
        return penalised(losses, violation)


def penalised(losses: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """``losses`` with a further constraint ``violation`` ``(K,)``: a feasible candidate
    becomes infeasible (``INFEASIBLE + 1e6 violation``), an infeasible one moves up by
    ``1e6 violation``, one that fell stays (each violation capped at 1000, as in
    ``tuner.objectives.specs``)."""
    penalty = 1e6 * np.minimum(violation, 1e3)
    return np.where((losses >= FALLEN) | (violation <= 0), losses,
                    np.where(losses < INFEASIBLE, INFEASIBLE, losses) + penalty)


@dataclass(frozen=True)
class Objective:
    """What the optimisers minimise: a time-domain loss, then each screen in turn.

    Attributes
    ----------
    loss
        On the nominal plant, or over the robust objective's plant variants.
    screens
        Terms that move candidates up after the loss (the frequency constraints, the
        stability screen).
    """

    loss: NominalLoss | RobustLoss = NominalLoss()
    screens: tuple[FrequencyConstraints | StabilityScreen, ...] = ()

    def __call__(self, problem: Problem, values: dict[str, np.ndarray]) -> np.ndarray:
        losses = self.loss(problem, values)
        for term in self.screens:
            losses = term(problem, values, losses)
        return losses


def _batch_size(values: dict[str, Any]) -> int:
    sizes = {np.size(v) for v in values.values()} - {1}
    if len(sizes) > 1:
        raise ValueError(f"parameter arrays of different lengths: {sorted(sizes)}")
    return sizes.pop() if sizes else 1

