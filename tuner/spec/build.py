"""Second pass: validated models -> the frozen dataclasses the rest of tuner reads.

`load` reads a spec file with the safe reader (``tuner.spec.safe_yaml``),
validates the whole document against the declared schema (``tuner.spec.schema``)
and then makes every check that needs the plant or another section (state,
input and output names, metric kinds, step counts, files the spec names), so a
spec that loads can be built and run. Every error is one `SpecError` naming its
dotted path.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tuner import plants
from tuner.spec.settings import BaselineOptions
from tuner.controllers.fuzzy.loop import FuzzyStructure
from tuner.controllers.pid import TERMS
from tuner.errors import SpecError, listed, shown
from tuner.spec.settings import ExecutorSpec
from tuner.objectives.envelope import Envelope
from tuner.objectives.metrics import METRICS
from tuner.model.plant import PlantSpec
from tuner.plants.contract import Plant, initial_output, output_names
from tuner.model.signals import Signal
from tuner.model.sections import ChannelSpec, CostTerm, ScenarioSpec, SensorSpec
from tuner.spec import schema
from tuner.spec.files import check_gains_text, referenced_file
from tuner.spec.fuzzy import read_fuzzy
from tuner.spec.plant import finite_at_rest, read_plant
from tuner.spec.safe_yaml import child_path, parse, read_text
from tuner.spec.sections import (read_baselines, read_executor, read_robust, read_signal,
                                 read_frequency, read_stability, read_uncertainty,
                                 read_value)
from tuner.model.sections import FrequencyBound, StabilitySpec
from tuner.model.uncertainty import RobustObjective, Uncertainty
from tuner.model.values import Tunable, Value
from tuner.registry import Entry

__all__ = ["Tunable", "LoopSpec", "ControllerSpec", "PlantSpec", "StageSpec", "OptimiserSpec",
           "CompareSpec", "Spec", "load", "load_text", "option_names", "LOOP_TYPES", "BACKENDS",
           "MAX_STEPS"]

#: ``controller.loops[].type`` -> the loop class built for it (`tuner.problem.build`).
LOOP_TYPES: dict[str, Entry] = {
    "pid": Entry("tuner.controllers.pid:PIDLoop",
                 "PID in parallel, standard or series form, setpoint weights, filtered "
                 "derivative, clamping anti-windup"),
    "flc": Entry("tuner.controllers.fuzzy.loop:FuzzyLoop",
                 "fuzzy PD-like, PD+I or PI-like; Mamdani or Sugeno; tunable gains, sets, rules"),
}
#: A PID term's value when the spec leaves it out (``ti`` and ``n``: the term is absent).
PID_DEFAULTS = {"kp": 0.0, "ki": 0.0, "kd": 0.0, "td": 0.0}
#: ``simulation.backend``: compiled C when a compiler is present ("auto"), or either one.
BACKENDS = ("auto", "numpy", "compiled")
#: Most integration steps in one scenario (1000 s at 1 ms); more would not fit in memory.
MAX_STEPS = 1_000_000


@dataclass(frozen=True)
class LoopSpec:
    """One feedback loop: measures the plant output ``measure`` against its reference.

    ``parameters`` maps each parameter's name within the loop to a value or a
    Tunable: for a PID the terms of its ``form`` (``tuner.controllers.pid.TERMS``:
    ``kp``, ``ki``, ``kd`` in parallel form; ``kp``, ``ti`` (s), ``td`` (s), ``n`` in
    standard and series form) and a tuned setpoint weight ``b`` or ``c``; for a fuzzy
    loop see ``tuner.controllers.fuzzy.loop``. ``derivative_filter`` is the parallel
    PID derivative's first-order time constant, s; ``output_limits`` clamp the loop's
    own output (output units); ``fuzzy`` is a fuzzy loop's structure. ``b`` and ``c``
    are a PID's fixed setpoint weights (None: tuned, in ``parameters``).
    """

    name: str
    type: str
    measure: str
    parameters: dict[str, Value]
    derivative_filter: float
    output_limits: tuple[float, float]
    fuzzy: FuzzyStructure | None = None
    form: str = "parallel"
    b: float | None = 1.0
    c: float | None = 1.0


@dataclass(frozen=True)
class ControllerSpec:
    """Named loops sampled every ``dt`` (s), mixed into the plant's inputs.

    ``mixing[input][loop]`` is the weight of the loop's output in that input;
    ``feedforward[input]`` is a constant added to it (input units), such as the
    force that holds a payload's weight.
    """

    dt: float
    loops: tuple[LoopSpec, ...]
    mixing: dict[str, dict[str, Value]]
    feedforward: dict[str, float] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class StageSpec:
    """One stage of a staged search: a share of the budget, over some parameters.

    ``parameters`` are shell-style patterns (``tilt.*``, ``*.rule.*``) of the
    parameters searched in this stage (None: all); the others stay at the best
    values found so far.
    """

    share: float
    parameters: tuple[str, ...] | None


@dataclass(frozen=True)
class OptimiserSpec:
    """Optimiser name, budget in simulations (candidates), options, stages, executor."""

    name: str
    budget: int
    options: dict[str, Any]
    stages: tuple[StageSpec, ...] = ()
    executor: ExecutorSpec = ExecutorSpec()


@dataclass(frozen=True)
class CompareSpec:
    """A controller to set beside the tuned one in the report: the baseline, or others.

    ``spec`` is the spec that defines its structure (None: this spec); it must
    have the same scenarios (names, in order). ``gains`` are its parameter values
    (the spec's own values fill in the rest).
    """

    spec: Path | None
    gains: Path
    label: str


@dataclass(frozen=True)
class Spec:
    """A whole tuning job.

    ``margin`` is the fraction by which the search tightens every bound
    (``bound - margin * |bound|``) so the tuned design keeps some slack; the
    verdict always uses the bounds as written. ``backend`` is how the batched
    simulation runs (``BACKENDS``; see ``tuner.simulation.compiled``). ``baselines`` holds the
    settings of ``tuner baseline`` (``tuner.spec.settings``). ``uncertainty``
    holds the uncertain plant parameters (``tuner robust``), ``robust`` the robust
    objective built on them, and ``pareto`` the two named costs of ``tuner pareto``
    (empty: none). ``sensors`` maps a measured signal to its sensor, ``rate_limits`` a
    plant input to its largest change per second (input units per second). ``frequency``
    holds the bounds on the PID loops' frequency responses (``tuner.analysis.frequency``).
    """

    name: str
    description: str
    seed: int
    plant: PlantSpec
    dt: float
    backend: str
    controller: ControllerSpec
    scenarios: tuple[ScenarioSpec, ...]
    cost: tuple[CostTerm, ...]
    margin: float
    optimiser: OptimiserSpec
    baseline: CompareSpec | None
    compare: tuple[CompareSpec, ...]
    source: Path | None
    baselines: BaselineOptions
    uncertainty: Uncertainty | None
    robust: RobustObjective | None
    pareto: dict[str, tuple[CostTerm, ...]]
    stability: StabilitySpec
    sensors: dict[str, SensorSpec] = dataclasses.field(default_factory=dict)
    rate_limits: dict[str, float] = dataclasses.field(default_factory=dict)
    frequency: tuple[FrequencyBound, ...] = ()


def load(path: str | Path) -> Spec:
    """Read a spec file; raises SpecError (``path: message``) on any bad input."""
    path = Path(path)
    return load_text(read_text(path), source=path)


def load_text(text: str, source: Path | None = None) -> Spec:
    """Read a spec from YAML text; ``source`` is its file (relative paths resolve
    against its folder; None: the working directory)."""
    where = str(source or "spec")
    document = parse(text, where)
    if not isinstance(document, dict):
        got = "an empty document" if document is None else schema.kind_of(document)
        raise SpecError(where, "expected a mapping of sections (plant, controller, "
                               f"scenarios, ...), got {got}")
    model = schema.validate(schema.SpecModel, document)
    base_dir = source.parent if source is not None else Path.cwd()
    plant, dynamics = read_plant(model.plant, sample_time=model.controller.dt,
                                 step=model.simulation.dt, base_dir=base_dir)
    controller = _controller(model.controller, dynamics, base_dir)
    scenarios = tuple(_scenario(s, f"scenarios[{i}]", dynamics, controller, raw,
                                0.5 / model.simulation.dt)
                      for i, (s, raw) in enumerate(zip(model.scenarios, document["scenarios"])))
    _unique([s.name for s in scenarios], "scenarios", "scenario")
    dt = model.simulation.dt
    _check_step(dt, dynamics, scenarios)
    if controller.dt < dt * (1 - 1e-9) or abs(controller.dt / dt
                                              - round(controller.dt / dt)) > 1e-6:
        raise SpecError("controller.dt", f"expected a whole multiple of simulation.dt "
                                         f"({dt:g} s)")
    for i, scenario in enumerate(scenarios):
        if controller.dt > scenario.duration:
            raise SpecError(f"scenarios[{i}].duration", "shorter than the controller's sample "
                                                        f"time ({controller.dt:g} s)")
    longest = max(s.duration for s in scenarios)
    if longest / dt > MAX_STEPS:
        raise SpecError("simulation.dt", f"{dt:g} s gives {longest / dt:.3g} steps in a "
                                         f"scenario of {longest:g} s; at most {MAX_STEPS:.0e}")
    signals = _signal_names(dynamics)
    objective = model.objective
    cost = tuple(_cost(term, f"objective.cost[{i}]", signals, scenarios)
                 for i, term in enumerate(objective.cost))
    overridden = {p: f"scenarios[{i}].params" for i, sc in enumerate(scenarios)
                  for p in sc.params}
    uncertainty = None if model.uncertainty is None else read_uncertainty(
        model.uncertainty, type(dynamics), plant.params, overridden, "uncertainty")
    robust = None if objective.robust is None else read_robust(
        objective.robust, uncertainty, "objective.robust")
    pareto = {}
    if objective.pareto is not None:
        if len(objective.pareto) != 2:
            raise SpecError("objective.pareto", "expected two costs named by letters, digits "
                                                "and underscores, e.g. {itae: [...], effort: "
                                                "[...]}")
        for name, terms in objective.pareto.items():
            where_terms = child_path("objective.pareto", name)
            pareto[name] = tuple(_cost(term, child_path(where_terms, i), signals, scenarios)
                                 for i, term in enumerate(terms))
    sensors = _sensors(model.sensors, controller)
    frequency = read_frequency(
        model.frequency, {loop.name: loop.type for loop in controller.loops},
        {loop.name: sensors[loop.measure].delay for loop in controller.loops
         if loop.measure in sensors}, "frequency")
    baseline = None if model.baseline is None else _reference(
        model.baseline, "baseline", base_dir, "baseline")
    compare = tuple(_reference(item, f"compare[{i}]", base_dir, "compared")
                    for i, item in enumerate(model.compare))
    return Spec(
        name=model.name if model.name is not None else _default_name(source),
        description=model.description, seed=model.seed, plant=plant, dt=dt,
        backend=model.simulation.backend, controller=controller, scenarios=scenarios,
        cost=cost, margin=objective.margin,
        optimiser=_optimiser(model.optimiser, document.get("optimiser")),
        baseline=baseline, compare=compare, source=source,
        baselines=read_baselines(model.baselines, dynamics, "baselines"),
        uncertainty=uncertainty, robust=robust, pareto=pareto,
        stability=read_stability(model.stability, dynamics, "stability"),
        sensors=sensors, rate_limits=_rate_limits(model.actuators, dynamics),
        frequency=frequency,
    )


#: Longest measurement delay, in controller samples (each is a controller state).
MAX_DELAY = 1000


def _sensors(models: dict[str, schema.SensorModel],
             controller: ControllerSpec) -> dict[str, SensorSpec]:
    """``sensors:``: each keyed by a signal a loop measures, its delay a whole number of
    samples, its noise's bandwidth at most the Nyquist frequency."""
    measured = [loop.measure for loop in controller.loops]
    dt = controller.dt
    out = {}
    for key, model in models.items():
        where = child_path("sensors", key)
        if key not in measured:
            raise SpecError(where, f"no loop measures this; measured: {listed(measured)}")
        samples = model.delay / dt
        if abs(samples - round(samples)) > 1e-6 * max(1.0, samples):
            raise SpecError(child_path(where, "delay"), f"expected a whole multiple of "
                                                        f"controller.dt ({dt:g} s)")
        if round(samples) > MAX_DELAY:
            raise SpecError(child_path(where, "delay"), f"at most {MAX_DELAY} samples of "
                                                        f"controller.dt ({MAX_DELAY * dt:g} s)")
        if model.bandwidth is not None:
            if model.noise == 0:
                raise SpecError(child_path(where, "bandwidth"), "shapes the noise, which is 0")
            if model.bandwidth > 0.5 / dt:
                raise SpecError(child_path(where, "bandwidth"), "above the Nyquist frequency "
                                f"of controller.dt ({0.5 / dt:g} Hz)")
        out[key] = SensorSpec(model.noise, model.bandwidth, model.quantum, int(round(samples)))
    return out


def _rate_limits(models: dict[str, schema.ActuatorModel], plant: Plant) -> dict[str, float]:
    """``actuators:``: each keyed by a plant input."""
    for key in models:
        if key not in plant.input_names:
            raise SpecError(child_path("actuators", key),
                            f"unknown input; inputs: {listed(plant.input_names)}")
    return {key: model.rate_limit for key, model in models.items()}


def _default_name(source: Path | None) -> str:
    """The spec file's stem when it is a safe name, else ``spec``."""
    if source is None:
        return "spec"
    return source.stem if schema.is_safe_name(source.stem) else "spec"


def option_names(optimiser: str) -> list[str]:
    """The options an optimiser takes (``tuner.spec.schema.OPTIONS``)."""
    return list(schema.OPTIONS[optimiser].model_fields)


# --- sections ---------------------------------------------------------------------------

def _controller(model: schema.ControllerModel, plant: Plant, base_dir: Path) -> ControllerSpec:
    loops = tuple(_loop(loop, f"controller.loops[{i}]", plant, base_dir)
                  for i, loop in enumerate(model.loops))
    _unique([loop.name for loop in loops], "controller.loops", "loop")
    names = [loop.name for loop in loops]
    mixing: dict[str, dict[str, Value]] = {}
    for actuator, row in _mixing(model, plant, names).items():
        where = child_path("controller.mixing", actuator)
        if actuator not in plant.input_names:
            raise SpecError(where, f"unknown input; inputs: {listed(plant.input_names)}")
        mixing[actuator] = {}
        for loop_name, weight in row.items():
            if loop_name not in names:
                raise SpecError(child_path(where, loop_name),
                                f"unknown loop; loops: {listed(names)}")
            mixing[actuator][loop_name] = read_value(weight, child_path(where, loop_name))
    for loop in loops:
        if not any(loop.name in row for row in mixing.values()):
            raise SpecError("controller.mixing", f"loop {loop.name!r} drives no input")
    for actuator in model.feedforward:
        if actuator not in plant.input_names:
            raise SpecError(child_path("controller.feedforward", actuator),
                            f"unknown input; inputs: {listed(plant.input_names)}")
    return ControllerSpec(model.dt, loops, mixing, dict(model.feedforward))


def _mixing(model: schema.ControllerModel, plant: Plant,
            loops: list[str]) -> dict[str, dict[str, Value]]:
    """``controller.mixing`` as given, or, left out with one loop and one plant input,
    that loop driving that input with weight 1."""
    if model.mixing is not None:
        return model.mixing
    if len(loops) == 1 and len(plant.input_names) == 1:
        return {plant.input_names[0]: {loops[0]: 1.0}}
    raise SpecError("controller.mixing", f"required with {len(loops)} loops and "
                    f"{len(plant.input_names)} plant inputs ({listed(plant.input_names)}): "
                    "say which loop drives which input")


def _loop(model: schema.PidLoop | schema.FuzzyLoop, path: str, plant: Plant,
          base_dir: Path) -> LoopSpec:
    measures = output_names(plant)
    if model.measure not in measures:
        raise SpecError(child_path(path, "measure"), f"unknown output "
                        f"{shown(model.measure)}; outputs: {listed(measures)}")
    limits = (-math.inf, math.inf) if model.output_limits is None else tuple(model.output_limits)
    if isinstance(model, schema.FuzzyLoop):
        parameters, fuzzy = read_fuzzy(model, path, base_dir)
        return LoopSpec(model.name, "flc", model.measure, parameters, 0.0, limits, fuzzy)
    return _pid(model, path, limits)


def _pid(model: schema.PidLoop, path: str, limits: tuple[float, float]) -> LoopSpec:
    """A PID loop: its form's terms (the others refused), the setpoint weights (a fixed
    weight is structure, a tuned one a parameter) and ``derivative_on`` as ``c``."""
    form, terms = model.form, TERMS[model.form]
    for key in ("ki", "kd", "ti", "td", "n", "derivative_filter"):
        if getattr(model, key) is not None and key not in terms + (
                ("derivative_filter",) if form == "parallel" else ()):
            takes = "kp, ki, kd, derivative_filter" if form == "parallel" else "kp, ti, td, n"
            raise SpecError(child_path(path, key), f"the {form} form takes {takes}"
                            + (" (its derivative filter's time constant is td / n)"
                               if key == "derivative_filter" else ""))
    if model.derivative_on is not None and model.c is not None:
        raise SpecError(child_path(path, "derivative_on"), "give c or derivative_on, not both "
                        "(derivative_on: measurement is c = 0, error is c = 1)")
    parameters: dict[str, Value] = {}
    for term in terms:
        given = getattr(model, term)
        if given is None and term not in PID_DEFAULTS:
            continue
        where = child_path(path, term)
        value = read_value(PID_DEFAULTS[term] if given is None else given, where)
        if term in ("ti", "n"):
            _positive(value, where)
        parameters[term] = value
    weights: dict[str, float | None] = {}
    for weight in ("b", "c"):
        given = getattr(model, weight)
        if isinstance(given, schema.TunableModel):
            parameters[weight] = read_value(given, child_path(path, weight))
            weights[weight] = None
        elif given is not None:
            weights[weight] = float(given)
        else:
            weights[weight] = 0.0 if weight == "c" and model.derivative_on == "measurement" \
                else 1.0
    return LoopSpec(model.name, "pid", model.measure, parameters,
                    model.derivative_filter or 0.0, limits, form=form, **weights)


def _positive(value: Value, path: str) -> None:
    """A time or divisor that divides: a positive number, or bounds above 0."""
    if isinstance(value, Tunable):
        if not value.low > 0:
            raise SpecError(child_path(path, "bounds"), f"expected a positive lower bound "
                            f"(it divides), got {value.low:g}")
    elif not value > 0:
        raise SpecError(path, f"expected a positive number (it divides), got {value:g}")


def _scenario(model: schema.ScenarioModel, path: str, plant: Plant, controller: ControllerSpec,
              given: dict[str, Any], nyquist: float) -> ScenarioSpec:
    """One scenario; ``given`` is its validated document, whose order of metrics in each
    channel is the order of the constraints; ``nyquist`` that of simulation.dt, Hz."""
    for key in model.x0:
        if key not in plant.state_names:
            raise SpecError(child_path(child_path(path, "x0"), key),
                            f"unknown state; states: {listed(plant.state_names)}")
    measured = [loop.measure for loop in controller.loops]
    references = {}
    for key, signal in model.references.items():
        where = child_path(child_path(path, "references"), key)
        if key not in measured:
            raise SpecError(where, f"no loop measures this; measured: {listed(measured)}")
        references[key] = read_signal(signal, where, model.duration)
    disturbances = {}
    for key, signal in model.disturbances.items():
        where = child_path(child_path(path, "disturbances"), key)
        if key not in plant.disturbance_names:
            raise SpecError(where, "unknown disturbance; disturbances: "
                            + (listed(plant.disturbance_names) or "none"))
        disturbances[key] = read_signal(signal, where, model.duration, nyquist)
    known = plants.parameter_names(type(plant))
    for key, value in model.params.items():
        where = child_path(child_path(path, "params"), key)
        if key not in known or type(getattr(plant, key)) is not float:
            numeric = [k for k in known if type(getattr(plant, k)) is float]
            raise SpecError(where, "unknown numeric plant parameter; known: "
                            + (listed(numeric) or "none"))
        if getattr(plant, key) > 0 and not value > 0:
            raise SpecError(where, f"expected a positive number, got {value:g}")
    if model.params:
        try:
            variant = dataclasses.replace(plant, **model.params)
        except (TypeError, ValueError) as exc:
            raise SpecError(child_path(path, "params"), f"cannot make the plant: {exc}") \
                from None
        if not finite_at_rest(variant):
            raise SpecError(child_path(path, "params"), "the plant's dynamics are not finite "
                                                        "at rest with these parameters")
    signals = _signal_names(plant)
    channels = []
    x0 = dict(model.x0)
    for key, channel in model.specs.items():
        where = child_path(child_path(path, "specs"), key)
        if key not in signals:
            raise SpecError(where, f"unknown signal; signals: {listed(signals)}")
        channels.append(_channel(key, channel, tuple(given["specs"][key]), where, plant, x0,
                                 references))
    return ScenarioSpec(model.name, model.duration, x0, references, disturbances,
                        dict(model.params), tuple(channels))


def _channel(signal: str, model: schema.Base, order: tuple[str, ...], path: str, plant: Plant,
             x0: dict[str, float], references: dict[str, Signal]) -> ChannelSpec:
    """One signal's constraints, in the spec's ``order`` of keys."""
    is_input = signal in plant.input_names
    if model.target == "final" and is_input:
        raise SpecError(child_path(path, "target"),
                        "an input has no target; it applies to a response")
    bounds = {}
    envelope = None
    for key in order:
        if key not in METRICS:
            continue
        if (METRICS[key].kind == "input") != is_input:
            raise SpecError(child_path(path, key), f"metric {key!r} does not apply to "
                            + ("an input" if is_input else "a response"))
        bound = getattr(model, key)
        if METRICS[key].envelope:
            envelope, bound = _envelope(bound, model.scale, child_path(path, key)), 0.0
        elif bound is None:
            raise SpecError(child_path(path, key), "expected a number, got nothing")
        bounds[key] = bound
    if model.scale is None and not is_input and any(METRICS[k].relative for k in bounds):
        if model.target == "final":
            raise SpecError(path, "a signal that settles to its final value needs 'scale' "
                                  "(signal units) for its relative metrics")
        ref = references.get(signal, Signal.constant(0.0))
        move = float(ref(np.array([1e9]))[0]) - initial_output(plant, x0, signal)
        if move == 0.0:
            raise SpecError(path, "the signal neither steps nor starts off its reference: "
                                  "give 'scale' (signal units) for its relative metrics")
    return ChannelSpec(signal, bounds, model.scale, model.band, model.target, envelope)


def _envelope(model: schema.EnvelopeModel | None, scale: float | None, path: str) -> Envelope:
    """A channel's envelope, its excess measured in ``scale`` (signal units) if given."""
    if model is None:
        raise SpecError(path, "expected a table of 'upper', 'lower' or both, got nothing")
    sides = [tuple((t, v) for t, v in points or ()) for points in (model.upper, model.lower)]
    try:
        return Envelope.for_signal(sides[0], sides[1], scale)
    except ValueError as exc:
        raise SpecError(path, str(exc)) from None


def _check_step(dt: float, plant: Plant, scenarios: tuple[ScenarioSpec, ...]) -> None:
    """Reject an RK4 step that would make a decaying mode of the plant grow, for a plant
    that knows its longest stable step (``max_stable_step()``, s; a linear plant)."""
    if not hasattr(plant, "max_stable_step"):
        return
    longest = min(dataclasses.replace(plant, **sc.params).max_stable_step() for sc in scenarios)
    if dt > longest:
        raise SpecError("simulation.dt", "RK4 is unstable on the plant's fastest decaying mode "
                                         f"at this step; use at most {longest:.3g} s (a short "
                                         "input delay with a high pade_order makes fast modes)")


def _signal_names(plant: Plant) -> tuple[str, ...]:
    """What specs and costs may name: the plant's outputs and inputs."""
    return output_names(plant) + tuple(plant.input_names)


def _cost(model: schema.CostModel, path: str, signals: tuple[str, ...],
          scenarios: tuple[ScenarioSpec, ...]) -> CostTerm:
    if model.signal not in signals:
        raise SpecError(child_path(path, "signal"), f"unknown signal "
                        f"{shown(model.signal)}; signals: {listed(signals)}")
    names = [s.name for s in scenarios]
    if model.scenario is not None and model.scenario not in names:
        raise SpecError(child_path(path, "scenario"), f"unknown scenario "
                        f"{shown(model.scenario)}; scenarios: {listed(names)}")
    return CostTerm(model.metric, model.signal, model.weight, model.scenario)


def _optimiser(model: schema.Base, given: object) -> OptimiserSpec:
    """``optimiser:``; options keep the order the spec gives them in (``given``)."""
    options = model.options.model_dump(exclude_unset=True)
    order = list(given.get("options", {})) if isinstance(given, dict) else []
    options = {key: options[key] for key in order}
    if isinstance(options.get("mutation"), list):
        options["mutation"] = tuple(options["mutation"])
    popsize = options.get("popsize")
    if popsize is not None and popsize > model.budget:
        raise SpecError("optimiser.options.popsize", f"{popsize} candidates per generation "
                                                     f"exceed the budget ({model.budget})")
    stages = tuple(StageSpec(s.share, None if s.parameters is None else tuple(s.parameters))
                   for s in model.stages)
    if stages and abs(sum(s.share for s in stages) - 1.0) > 1e-9:
        raise SpecError("optimiser.stages", "the stages' shares must add up to 1")
    executor = read_executor(model.executor, "optimiser.executor")
    return OptimiserSpec(model.name, model.budget, options, stages, executor)


def _reference(model: schema.ReferenceModel, path: str, base_dir: Path,
               label: str) -> CompareSpec:
    """``{gains: FILE, spec: FILE (optional), label: text}``: the files must be readable
    and the gains file well formed."""
    other = None
    if model.spec is not None:
        _, other = referenced_file(model.spec, base_dir, child_path(path, "spec"))
    where = child_path(path, "gains")
    text, gains = referenced_file(model.gains, base_dir, where)
    check_gains_text(text, f"{where}: {shown(model.gains, 60)}")
    return CompareSpec(other, gains, model.label if model.label is not None else label)


def _unique(names: list[str], path: str, what: str) -> None:
    for i, name in enumerate(names):
        if name in names[:i]:
            raise SpecError(f"{path}[{i}].name", f"duplicate {what} name {name!r}")
