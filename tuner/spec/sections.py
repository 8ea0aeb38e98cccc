"""Second pass over validated sections: values, signals, executor, stability, uncertainty,
baselines. Each turns a `tuner.spec.schema` model into its domain dataclass and makes
the checks that need the plant or another section; errors name their dotted path."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from tuner import plants
from tuner.spec.settings import (BaselineOptions, ConvexOptions, LQROptions, RelayOptions)
from tuner.errors import SpecError, listed
from tuner.spec.settings import ExecutorSpec
from tuner.model.signals import Signal
from tuner.spec import schema
from tuner.spec.safe_yaml import child_path
from tuner.model.sections import FrequencyBound, StabilitySpec
from tuner.maths.ops import NUMPY
from tuner.plants.contract import failed_state
from tuner.plants.linear import LinearPlant
from tuner.model.uncertainty import Distribution, RobustObjective, Uncertainty
from tuner.model.values import Tunable, Value

if TYPE_CHECKING:
    from tuner.plants.contract import Plant

__all__ = ["read_value", "read_signal", "read_executor", "read_stability", "read_frequency",
           "read_uncertainty", "read_robust", "read_baselines"]


def read_value(model: float | schema.TunableModel, path: str) -> Value:
    """A fixed number, or a Tunable from ``{bounds, initial, log, step}``."""
    if not isinstance(model, schema.TunableModel):
        return float(model)
    low, high = model.bounds
    if model.log and not (low > 0 or high < 0):
        raise SpecError(child_path(path, "bounds"),
                        "a log scale needs bounds of one sign, not spanning 0")
    if model.initial is not None and not low <= model.initial <= high:
        raise SpecError(child_path(path, "initial"), f"outside the bounds [{low:g}, {high:g}]")
    return Tunable(low, high, model.initial, model.log, step=model.step)


def read_signal(model: object, path: str, end: float = math.inf,
                nyquist: float = math.inf) -> Signal:
    """A signal from a number, a part (``{type: step, ...}``) or a list of those (summed).

    ``end`` is the scenario's duration, s: a change at or after it is refused.
    ``nyquist`` (Hz) is the most a noise part's bandwidth may be.
    """
    if isinstance(model, list):
        signals = [read_signal(item, child_path(path, i), end, nyquist)
                   for i, item in enumerate(model)]
        return Signal(tuple(p for s in signals for p in s.parts),
                      tuple(n for s in signals for n in s.noise))
    if isinstance(model, (int, float)):
        return Signal.constant(model)
    if isinstance(model, schema.ConstantSignal):
        return Signal.constant(model.value)
    if isinstance(model, schema.NoiseSignal):
        if model.bandwidth is not None and model.bandwidth > nyquist:
            raise SpecError(child_path(path, "bandwidth"), "above the Nyquist frequency of "
                                                           f"simulation.dt ({nyquist:g} Hz)")
        return Signal((), ((model.std, model.bandwidth),))
    if model.at >= end:
        raise SpecError(child_path(path, "at"), f"after the scenario's end ({end:g} s)")
    if isinstance(model, schema.StepSignal):
        return Signal((("step", model.at, model.value, math.inf, 0.0),))
    if isinstance(model, schema.PulseSignal):
        return Signal((("pulse", model.at, model.value, model.duration, 0.0),))
    if not model.duration > 0:
        raise SpecError(child_path(path, "duration"), "expected a positive duration")
    return Signal((("ramp", model.at, 0.0, model.duration, model.slope),))


def read_executor(model: str | schema.ExecutorModel, path: str) -> ExecutorSpec:
    """``optimiser.executor``: a name, or ``{name, workers, address}``."""
    if isinstance(model, str):
        return ExecutorSpec(model)
    if model.address is not None and model.name != "dask":
        raise SpecError(child_path(path, "address"),
                        "only the dask executor connects to an address")
    if model.workers is not None and model.name == "serial":
        raise SpecError(child_path(path, "workers"), "the serial executor has no workers")
    return ExecutorSpec(model.name, model.workers, model.address)


def read_stability(model: schema.StabilityModel, plant: Plant, path: str) -> StabilitySpec:
    """``stability:``: the operating state must name the plant's states and not be one the
    plant counts as failed; variations name its numeric parameters."""
    for key in model.state:
        if key not in plant.state_names:
            raise SpecError(child_path(child_path(path, "state"), key),
                            "unknown state; states: " + listed(plant.state_names))
    state = dict(model.state)
    if state and failed_state(plant, state):
        raise SpecError(child_path(path, "state"), "the plant counts this state as failed (an "
                                                   "end stop or a fall); give a state it "
                                                   "operates at")
    numeric = [f for f in plant.__dataclass_fields__ if type(getattr(plant, f)) is float]
    for i, params in enumerate(model.variations):
        for key in params:
            if key not in numeric:
                raise SpecError(child_path(child_path(child_path(path, "variations"), i), key),
                                "unknown numeric plant parameter; known: " + listed(numeric))
    return StabilitySpec(model.search, state, tuple(dict(v) for v in model.variations))


def read_frequency(models: dict[str, schema.FrequencyLoopModel],
                   loops: dict[str, str | None], delays: dict[str, int],
                   path: str) -> tuple[FrequencyBound, ...]:
    """``frequency:``: per loop, bounds ``{min, max}`` on its frequency-response quantities.

    ``loops`` maps each loop's name to its type (``pid``, ``fuzzy``); ``delays`` each
    loop's sensor delay in samples. A fuzzy loop has no transfer function and a
    sensor's delay is not in the linear loop, so both are refused.
    """
    out = []
    for name, model in models.items():
        where = child_path(path, name)
        if name not in loops:
            raise SpecError(where, "unknown loop; loops: " + listed(list(loops)))
        fuzzy = [loop for loop, kind in loops.items() if kind != "pid"]
        if fuzzy:
            raise SpecError(where, f"needs every loop a PID: a fuzzy loop ({fuzzy[0]}) is "
                                   "nonlinear and has no frequency response")
        if delays.get(name, 0):
            raise SpecError(where, "its sensor's delay is not in the linear loop; drop the "
                                   "delay or the bounds")
        for quantity in type(model).model_fields:
            bound = getattr(model, quantity)
            if bound is None:
                continue
            if bound.min is None and bound.max is None:
                raise SpecError(child_path(where, quantity), "expected min, max or both")
            if bound.min is not None and bound.max is not None and bound.min > bound.max:
                raise SpecError(child_path(child_path(where, quantity), "min"),
                                f"above max ({bound.max:g})")
            out.append(FrequencyBound(name, quantity, bound.min, bound.max))
        if not any(getattr(model, q) is not None for q in type(model).model_fields):
            raise SpecError(where, "expected at least one bound, e.g. phase_margin: {min: 45}")
    return tuple(out)


def read_uncertainty(model: schema.UncertaintyModel, plant_cls: type,
                     nominal: dict[str, object], overridden: dict[str, str],
                     path: str) -> Uncertainty:
    """``uncertainty:``: distributions of numeric plant parameters.

    ``nominal`` holds the spec's plant parameters (the class defaults fill in);
    ``overridden`` maps each parameter a scenario sets to that scenario's path,
    since a parameter cannot be both.
    """
    known = [name for name in plants.parameter_names(plant_cls)
             if not isinstance(getattr(plant_cls, name), str)]
    parameters = {}
    for name, distribution in model.parameters.items():
        where = child_path(child_path(path, "parameters"), name)
        if name not in known:
            raise SpecError(where, f"unknown numeric plant parameter; known: {listed(known)}")
        if name in overridden:
            raise SpecError(where, f"also set by {overridden[name]}; a parameter is either "
                                   "fixed per scenario or uncertain")
        value = nominal.get(name, getattr(plant_cls, name))
        parameters[name] = _distribution(distribution, float(value), where)
    return Uncertainty(parameters, model.samples)


def _distribution(model: schema.DistributionModel, nominal: float, path: str) -> Distribution:
    if model.range is not None:
        return Distribution("uniform", *model.range)
    if model.relative is not None:
        low, high = sorted((nominal * (1 - model.relative), nominal * (1 + model.relative)))
        if low == high:
            raise SpecError(child_path(path, "relative"),
                            "the nominal value is 0: give a range instead")
        return Distribution("uniform", low, high)
    kind = "normal" if model.normal is not None else "lognormal"
    moments = model.normal or model.lognormal
    mean = nominal if moments.mean is None else moments.mean
    if kind == "lognormal" and mean <= 0:
        raise SpecError(child_path(child_path(path, kind), "mean"),
                        "a lognormal parameter needs a positive mean")
    return Distribution(kind, mean, moments.std)


def read_robust(model: schema.RobustModel, uncertainty: Uncertainty | None,
                path: str) -> RobustObjective:
    """``objective.robust``: needs the uncertainty section it samples."""
    if uncertainty is None:
        raise SpecError(path, "needs an uncertainty section (the parameters to sample)")
    return RobustObjective(model.samples, model.aggregate)


def _weighable_outputs(plant: Plant) -> tuple[str, ...]:
    """The outputs an LQR weight may name: those of a linear plant that are no state and
    have no feedthrough (``y = C x``, so a weight ``q`` on y is ``q C' C`` on the states)."""
    if not isinstance(plant, LinearPlant):
        return ()
    feedthrough = np.asarray(plant.outputs(np.zeros((1, len(plant.state_names))),
                                           np.eye(len(plant.input_names)), NUMPY))
    return tuple(name for i, name in enumerate(plant.output_names)
                 if name not in plant.state_names and not np.any(feedthrough[:, i]))


def read_baselines(model: schema.BaselinesModel, plant: Plant, path: str) -> BaselineOptions:
    """``baselines:``: LQR weights name the plant's states (or a linear plant's outputs
    without feedthrough) and inputs, every input weighted."""
    relay = RelayOptions(model.relay.amplitude, model.relay.hysteresis, model.relay.duration)
    convex = ConvexOptions(model.convex.ms, model.convex.mt, model.convex.points,
                           model.convex.iterations)
    lqr = None
    if model.lqr is not None:
        where = child_path(path, "lqr")
        for key, names in (("Q", plant.state_names + _weighable_outputs(plant)),
                           ("R", plant.input_names)):
            for name in getattr(model.lqr, key):
                if name not in names:
                    raise SpecError(child_path(child_path(where, key), name),
                                    f"unknown name; expected one of: {listed(names)}")
        missing = [name for name in plant.input_names if name not in model.lqr.R]
        if missing:
            raise SpecError(child_path(where, "R"), "every input needs a positive weight; "
                                                    f"missing: {listed(missing)}")
        lqr = LQROptions(dict(model.lqr.Q), dict(model.lqr.R))
    report = model.report
    for i, name in enumerate(report):
        if name in report[:i]:
            raise SpecError(child_path(child_path(path, "report"), i), f"{name} is listed twice")
    return BaselineOptions(relay, convex, lqr, tuple(report))
