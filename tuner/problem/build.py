"""A loaded spec built into a Problem: the one place where the spec and the problem meet."""

from __future__ import annotations

from typing import Any

import numpy as np

from tuner.controllers.fuzzy.loop import FuzzyLoop
from tuner.controllers.loops import LoopController, mixing_name
from tuner.controllers.pid import TERMS, PIDLoop
from tuner.model.plant import make_plant
from tuner.model.signals import DISTURBANCE, MEASUREMENT, Signal, noise, noise_generator, sample
from tuner.model.space import Parameter, Space
from tuner.model.uncertainty import TUNING
from tuner.objectives.metrics import METRICS
from tuner.objectives.specs import Constraint
from tuner.plants.contract import output_names
from tuner.problem.problem import (FrequencyConstraints, NominalLoss, Objective, Problem,
                                   RobustLoss, StabilityScreen)
from tuner.simulation.compiled import check_backend, varied_fields
from tuner.simulation.simulate import Schedule
from tuner.spec import LoopSpec, Spec, Tunable

__all__ = ["build", "measurement_noise", "random_disturbances"]


def build(spec: Spec) -> Problem:
    """Turn a loaded spec into a Problem."""
    plant = make_plant(spec.plant)
    cs = spec.controller
    loops = tuple(_loop(l, cs.dt) for l in cs.loops)
    mixing = tuple((a, loop) for a in plant.input_names for loop in cs.mixing.get(a, {}))
    controller = LoopController(
        dt=cs.dt, loops=loops, measured=tuple(l.measure for l in cs.loops),
        inputs=plant.input_names, mixing=mixing,
        input_limits=tuple(spec.plant.input_limits[a] for a in plant.input_names),
        feedforward=tuple(cs.feedforward.get(a, 0.0) for a in plant.input_names),
        **_hardware(spec, plant.input_names))
    uncertain = list(spec.uncertainty.parameters) if spec.uncertainty is not None else []
    check_backend(spec.backend, plant, controller,
                  varied_fields(plant, [sc.params for sc in spec.scenarios]) + uncertain)

    declared: dict[str, Any] = {}
    for l in cs.loops:
        for g, v in l.parameters.items():
            declared[f"{l.name}.{g}"] = v
    for a, loop in mixing:
        declared[mixing_name(a, loop)] = cs.mixing[a][loop]
    parameters = []
    values = {}
    for name, v in declared.items():
        if isinstance(v, Tunable):
            p = Parameter(name, v.low, v.high, v.log, v.initial, v.integer, v.step)
            parameters.append(p)
            start = p.decode(np.array(0.5)) if v.initial is None else v.initial
            values[name] = float(start if v.value is None else v.value)
        else:
            values[name] = float(v)

    dt = cs.dt
    substeps = int(round(dt / spec.dt))
    n = int(round(max(sc.duration for sc in spec.scenarios) / dt))
    t = np.arange(n + 1) * dt
    refs = np.stack([np.stack([sc.references.get(l.measure, Signal.constant(0.0))(t)
                               for l in cs.loops], axis=-1) for sc in spec.scenarios], axis=1)
    t_sub = (t[:-1, None] + np.arange(substeps)[None, :] * spec.dt)
    dist = np.stack([sample(sc.disturbances, plant.disturbance_names, t_sub)
                     for sc in spec.scenarios], axis=2) + random_disturbances(
        spec, plant.disturbance_names, t_sub.shape)
    measured = np.array([output_names(plant).index(l.measure) for l in cs.loops])
    schedule = Schedule(t, refs, dist, np.zeros(0, dtype=int),
                        measurement_noise(spec, output_names(plant), n + 1))
    constraints = tuple(Constraint(sc.name, ch.signal, metric, bound,
                                   ch.envelope.size if METRICS[metric].envelope else None)
                        for sc in spec.scenarios for ch in sc.channels
                        for metric, bound in ch.bounds.items())
    variants = {}
    if spec.robust is not None:
        drawn = spec.uncertainty.sample(spec.robust.samples, spec.seed, TUNING)
        variants = {name: np.concatenate([[getattr(plant, name)], v]) for name, v in drawn.items()}
    return Problem(spec.name, plant, controller, Space(tuple(parameters)), values, schedule,
                   measured, constraints, variants, spec.scenarios, spec.cost, spec.margin,
                   _objective(spec), spec.stability, spec.backend)


def random_disturbances(spec: Spec, names: tuple[str, ...],
                        grid: tuple[int, int]) -> np.ndarray:
    """``grid + (S, d)``: the random parts of the scenarios' disturbances (``type: noise``)
    on the ``(N, substeps)`` grid of RK4 steps, each held over its step, drawn from the
    spec's seed: one stream per scenario and disturbance (``noise_generator``)."""
    out = np.zeros(grid + (len(spec.scenarios), len(names)))
    for s, sc in enumerate(spec.scenarios):
        for name, signal in sc.disturbances.items():
            if signal.noise:
                rng = noise_generator(spec.seed, DISTURBANCE, s, names.index(name))
                out[:, :, s, names.index(name)] = sum(
                    noise(std, bandwidth, spec.dt, grid[0] * grid[1], rng).reshape(grid)
                    for std, bandwidth in signal.noise)
    return out


def measurement_noise(spec: Spec, outputs: tuple[str, ...], samples: int) -> np.ndarray:
    """``(samples, S, L)`` the noise on each loop's measurement, drawn from the spec's seed:
    one stream per scenario and measured signal (``noise_generator``), so loops that
    measure one signal see the same noise, and every candidate the same realisation."""
    loops = spec.controller.loops
    out = np.zeros((samples, len(spec.scenarios), len(loops)))
    for s in range(len(spec.scenarios)):
        for name, sensor in spec.sensors.items():
            if sensor.noise == 0:
                continue
            rng = noise_generator(spec.seed, MEASUREMENT, s, outputs.index(name))
            drawn = noise(sensor.noise, sensor.bandwidth, spec.controller.dt, samples, rng)
            for j, loop in enumerate(loops):
                if loop.measure == name:
                    out[:, s, j] = drawn
    return out


def _hardware(spec: Spec, inputs: tuple[str, ...]) -> dict[str, Any]:
    """The controller's sensor quanta and delays and its inputs' rate limits, if the spec
    has any (``LoopController``)."""
    out: dict[str, Any] = {}
    sensors = [spec.sensors.get(loop.measure) for loop in spec.controller.loops]
    if any(s is not None for s in sensors):
        out["quanta"] = tuple(0.0 if s is None else s.quantum for s in sensors)
        out["delays"] = tuple(0 if s is None else s.delay for s in sensors)
    if spec.rate_limits:
        out["rate_limits"] = tuple(spec.rate_limits.get(a, np.inf) for a in inputs)
    return out


def _objective(spec: Spec) -> Objective:
    """The spec's objective: over the robust objective's variants if it has one, then its
    frequency constraints (over the same plants), screened for linear stability if
    ``stability.search``."""
    loss = NominalLoss() if spec.robust is None else RobustLoss(spec.robust.aggregate)
    screens: tuple[FrequencyConstraints | StabilityScreen, ...] = ()
    if spec.frequency:
        screens += (FrequencyConstraints(spec.frequency, spec.robust is not None),)
    if spec.stability.search:
        screens += (StabilityScreen(),)
    return Objective(loss, screens)


def _loop(spec: LoopSpec, dt: float) -> PIDLoop | FuzzyLoop:
    if spec.fuzzy is None:
        return PIDLoop(spec.name, dt, spec.derivative_filter, spec.output_limits, spec.form,
                       tuple(t for t in TERMS[spec.form] if t in spec.parameters),
                       spec.b, spec.c)
    return FuzzyLoop(spec.name, dt, spec.fuzzy, spec.output_limits)
