"""The feasibility verdict of a spec: can any admissible input meet each scenario?

Each scenario becomes an optimal-control question (``tuner.feasibility``): from the
scenario's initial state, with the plant's actuator limits and the scenario's
disturbances, can the plant be brought to rest with every signal that has a
settling-time constraint inside its settling band, within that settling time
(the scenario's duration when no settling time is constrained)? A signal that
settles to its own final value (``target: final``) is left free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plants.contract import initial_output
from tuner import feasibility
from tuner.problem import Problem
from tuner.signals import Signal, sample

__all__ = ["ScenarioVerdict", "recovery_problem", "verdict"]


@dataclass(frozen=True)
class ScenarioVerdict:
    """The check's answer for one scenario."""

    scenario: str
    feasible: bool
    lines: tuple[str, ...]


def recovery_problem(problem: Problem, index: int) -> feasibility.RecoveryProblem:
    """The optimal-control question of scenario ``index``."""
    sc = problem.spec.scenarios[index]
    plant = problem.scenario_plant(index)
    horizon = sc.duration
    targets = {}
    for ch in sc.channels:
        if ch.signal in plant.input_names or ch.target == "final":
            continue  # a signal settling to its own final value has no fixed target
        ref = sc.references.get(ch.signal, Signal.constant(0.0))
        final = float(ref(np.array([sc.duration]))[0])
        if "settling_time" in ch.bounds:
            horizon = min(horizon, ch.bounds["settling_time"])
        scale = ch.scale if ch.scale is not None else abs(
            final - initial_output(plant, sc.x0, ch.signal))
        targets[ch.signal] = (final, ch.band * scale)
    x0 = np.array([sc.x0.get(name, 0.0) for name in plant.state_names])
    low = np.array([problem.spec.plant.input_limits[a][0] for a in plant.input_names])
    high = np.array([problem.spec.plant.input_limits[a][1] for a in plant.input_names])

    def disturbance(t: np.ndarray) -> np.ndarray:
        return sample(sc.disturbances, plant.disturbance_names, t)

    return feasibility.RecoveryProblem(plant=plant, x0=x0, input_low=low, input_high=high,
                                       targets=targets, horizon=horizon,
                                       disturbance=disturbance)


def verdict(problem: Problem, full: bool) -> list[ScenarioVerdict]:
    """Check every scenario.

    Parameters
    ----------
    full
        True: also the minimum settling time, and for an infeasible scenario the
        largest recoverable initial offset and the actuator limits it would need
        (``tuner check``). False: feasibility only (the quick check ``tune`` runs).
    """
    out = []
    for i, sc in enumerate(problem.spec.scenarios):
        rp = recovery_problem(problem, i)
        if full:
            report = feasibility.check(rp)
            out.append(ScenarioVerdict(sc.name, report.feasible, tuple(report.lines())))
        else:
            result = feasibility.solve(rp)
            word = "feasible" if result.feasible else "infeasible"
            out.append(ScenarioVerdict(sc.name, result.feasible, (
                f"{word}: " + ("some input within the actuator limits meets it"
                               if result.feasible else
                               "no input within the actuator limits meets it; "
                               "run `tuner check` for how far off it is"),)))
    return out
