"""The declared schema of a spec: every key, its type, range and default (pydantic v2).

`SpecModel` validates a whole parsed document in one pass. Every model forbids
unknown keys and coerces nothing (``strict``: ``"1"`` is not a number, ``1.0``
is not an integer, ``true`` is neither), so what passes has exactly the types
the second pass (``tuner.spec.build``) reads. `validate` turns the first
pydantic error into a `SpecError` naming its dotted path
(``controller.loops[1].kp``). What needs the plant (state, input and output
names, metric kinds, ...) is checked by the second pass.

Numbers are finite and at most `MAX_MAGNITUDE` in size, so sums and products
of a few of them stay finite; where an infinite value means "no limit"
(``.inf`` in an interval, a ramp's duration) it is said so. ``tuner schema``
prints `json_schema()`, the JSON Schema of the same models.
"""

from __future__ import annotations

import difflib
import functools
import re
import sys
from typing import Annotated, Any, Callable, Literal, Optional, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag, TypeAdapter,
                      ValidationError, create_model, model_validator)
from pydantic_core import PydanticCustomError

from tuner.spec.settings import EXECUTORS, REPORTABLE
from tuner.errors import SpecError, listed, shown
from tuner.objectives.metrics import METRICS
from tuner.spec.safe_yaml import child_path

__all__ = ["MAX_MAGNITUDE", "SAFE_NAME", "IDENTIFIER", "SpecModel", "GainsModel",
           "OPTIONS", "validate", "json_schema", "kind_of", "is_safe_name", "check_set_label"]

#: Largest magnitude of a finite number in a spec.
MAX_MAGNITUDE = 1e9
#: Names that become parts of file names: the spec's and the scenarios' (no ``..`` either).
SAFE_NAME = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
#: Loop names, costs' names, plant names of states and inputs of a linear plant.
IDENTIFIER = r"^[A-Za-z_][A-Za-z0-9_]{0,63}$"
#: Fuzzy set labels.
SET_LABEL = r"^[A-Za-z0-9_]{1,16}$"
_PATTERNS = {
    SAFE_NAME: "expected at most 64 letters, digits, '_', '.', '-', starting with a letter or "
               "digit",
    IDENTIFIER: "expected at most 64 letters, digits and '_', not starting with a digit",
    SET_LABEL: "expected at most 16 letters, digits and '_'",
}


def is_safe_name(text: str) -> bool:
    """Whether ``text`` may name a spec or a scenario (`SAFE_NAME`, no ``..``)."""
    return re.fullmatch(SAFE_NAME, text) is not None and ".." not in text


def check_set_label(text: str) -> str | None:
    """None when ``text`` may label a fuzzy set (`SET_LABEL`), else what is expected."""
    return None if re.fullmatch(SET_LABEL, text) else _PATTERNS[SET_LABEL]


def _fail(message: str) -> PydanticCustomError:
    return PydanticCustomError("spec", message)


# --- scalar types ---------------------------------------------------------------------------

def _extended(value: float) -> float:
    """An infinite value is allowed (no limit); a finite one is at most MAX_MAGNITUDE."""
    if value != value:
        raise _fail("expected a number, got nan")
    if abs(value) != float("inf") and abs(value) > MAX_MAGNITUDE:
        raise _fail(f"expected a number of magnitude at most {MAX_MAGNITUDE:g} (or .inf), "
                    f"got {value:g}")
    return value


def _no_dots(value: str) -> str:
    if ".." in value:
        raise _fail("a name may not contain '..'")
    return value


def _printable(value: str) -> str:
    if not value.isprintable():
        raise _fail("expected printable text on one line")
    return value


def _reportable(name: str) -> str:
    if name == "lqr":
        raise _fail("lqr designs no PID gains to score; with baselines.lqr the report gives "
                    "its bound per scenario")
    if name not in REPORTABLE:
        close = difflib.get_close_matches(name, REPORTABLE, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise _fail(f"unknown value {shown(name)}{hint}; expected one of: "
                    + listed(REPORTABLE))
    return name


def _ordered(pair: list[float]) -> list[float]:
    if not pair[0] < pair[1]:
        raise _fail(f"lower bound {pair[0]:g} is not below upper bound {pair[1]:g}")
    return pair


Number = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE)]
Positive = Annotated[float, Field(allow_inf_nan=False, gt=0, le=MAX_MAGNITUDE)]
NonNegative = Annotated[float, Field(allow_inf_nan=False, ge=0, le=MAX_MAGNITUDE)]
Extended = Annotated[float, AfterValidator(_extended)]
Interval = Annotated[list[Extended], Field(min_length=2, max_length=2), AfterValidator(_ordered)]
FiniteInterval = Annotated[list[Number], Field(min_length=2, max_length=2),
                           AfterValidator(_ordered)]
SafeName = Annotated[str, Field(pattern=SAFE_NAME), AfterValidator(_no_dots)]
Identifier = Annotated[str, Field(pattern=IDENTIFIER)]
Label = Annotated[str, Field(min_length=1, max_length=80), AfterValidator(_printable)]
SetLabel = Annotated[str, Field(pattern=SET_LABEL)]
Text = Annotated[str, Field(max_length=10_000)]
Name = Annotated[str, Field(max_length=64)]
FilePath = Annotated[str, Field(min_length=1, max_length=1024), AfterValidator(_printable)]
Popsize = Annotated[int, Field(le=100_000)]


def _by_shape(value: object) -> str:
    """``<table>`` for a mapping, ``<list>`` for a list, ``<scalar>`` for anything else."""
    return "<table>" if isinstance(value, dict) else "<list>" if isinstance(value, list) \
        else "<scalar>"


#: The tag `_by_key` gives a mapping without the key (and no default).
_MISSING = "<missing key>"


def _by_key(key: str, default: str | None = None) -> Callable[[object], str | None]:
    """Tag a mapping ``<value>`` by the value of its ``key`` (`_MISSING` when absent and
    there is no default). Every tag is written ``<...>``, so paths can leave tags out."""

    def pick(value: object) -> str | None:
        if not isinstance(value, dict):
            return None
        chosen = value.get(key, default)
        if chosen is None:
            return _MISSING
        return f"<{chosen if isinstance(chosen, str) else shown(chosen)}>"

    pick.__name__ = key
    return pick


class Base(BaseModel):
    """A section of the spec: unknown keys are refused, nothing is coerced, frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True,
                              use_attribute_docstrings=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: object) -> object:
        """Name the first unknown (or non-string) key, with its path and the known keys."""
        if isinstance(data, dict):
            known = [field.alias or name for name, field in cls.model_fields.items()]
            for key in data:
                if not isinstance(key, str):
                    raise PydanticCustomError("key_type", "keys must be strings", {"key": key})
                if key not in known:
                    raise PydanticCustomError("unknown_key", "unknown key",
                                              {"key": key, "known": known})
        return data


# --- values, signals ------------------------------------------------------------------------

class TunableModel(Base):
    """A parameter the optimiser searches within ``bounds``."""

    bounds: FiniteInterval
    """The search range ``[low, high]``, in the parameter's unit."""
    initial: Number | None = None
    """Where the search starts (absent: the middle of the range)."""
    log: bool = False
    """Search the magnitude on a log scale (bounds of one sign)."""
    step: Positive = 1.0
    """Scales the optimiser's first steps along this parameter."""


#: A fixed number, or a range the optimiser searches.
Value = Annotated[Union[Annotated[Number, Tag("<scalar>")],
                        Annotated[TunableModel, Tag("<table>")]], Discriminator(_by_shape)]


class ConstantSignal(Base):
    """``value`` at all times."""

    type: Literal["constant"]
    """Selects a constant."""
    value: Number = 0.0
    """The value, signal units."""


class StepSignal(Base):
    """``value`` from ``at`` (s) on."""

    type: Literal["step"]
    """Selects a step."""
    at: NonNegative = 0.0
    """When it steps, s."""
    value: Number = 0.0
    """The value from ``at`` on (0 before), signal units."""


class PulseSignal(Base):
    """``value`` during ``[at, at + duration)`` (s)."""

    type: Literal["pulse"]
    """Selects a pulse."""
    at: NonNegative = 0.0
    """When it starts, s."""
    value: Number = 0.0
    """The value during the pulse (0 outside), signal units."""
    duration: Positive
    """How long it lasts, s."""


class RampSignal(Base):
    """``slope * (t - at)`` from ``at`` on, held after ``duration`` (s; .inf: never)."""

    type: Literal["ramp"]
    """Selects a ramp."""
    at: NonNegative = 0.0
    """When it starts, s."""
    slope: Number
    """Signal units per second."""
    duration: Extended = float("inf")
    """How long it ramps before it is held, s (``.inf``: never held)."""


class NoiseSignal(Base):
    """Zero-mean Gaussian noise of standard deviation ``std``, drawn once from the spec's
    seed (a disturbance only)."""

    type: Literal["noise"]
    """Selects noise."""
    std: NonNegative
    """The standard deviation, signal units."""
    bandwidth: Positive | None = None
    """Corner of the first-order low-pass that shapes it, Hz, at most the Nyquist frequency
    ``1 / (2 simulation.dt)`` (absent: white at simulation.dt)."""


def _signal(*parts: Any) -> Any:
    """A number, a part (one of ``parts``, chosen by its ``type``), or a list of those."""
    part = Annotated[Union[parts], Discriminator(_by_key("type"))]
    return Annotated[Union[Annotated[Number, Tag("<scalar>")],
                           Annotated[part, Tag("<table>")],
                           Annotated[list[Annotated[Union[Annotated[Number, Tag("<scalar>")],
                                                          Annotated[part, Tag("<table>")]],
                                                    Discriminator(_by_shape)]],
                                     Field(min_length=1, max_length=100), Tag("<list>")]],
                     Discriminator(_by_shape)]


_PARTS = (Annotated[ConstantSignal, Tag("<constant>")], Annotated[StepSignal, Tag("<step>")],
          Annotated[PulseSignal, Tag("<pulse>")], Annotated[RampSignal, Tag("<ramp>")])
#: A number, a signal part, or a list of those (summed).
Signal = _signal(*_PARTS)
#: A signal whose parts may also be random (``type: noise``).
Disturbance = _signal(*_PARTS, Annotated[NoiseSignal, Tag("<noise>")])


# --- plant ----------------------------------------------------------------------------------

Coefficients = Annotated[list[Number], Field(min_length=1, max_length=21)]
#: One polynomial (a SISO transfer function), or one per output (rows) and input (columns).
Polynomials = Annotated[
    Union[Annotated[Coefficients, Tag("<polynomial>")],
          Annotated[list[Annotated[list[Coefficients], Field(min_length=1, max_length=10)]],
                    Field(min_length=1, max_length=10), Tag("<matrix>")]],
    Discriminator(lambda v: "<matrix>" if isinstance(v, list) and v and isinstance(v[0], list)
                  else "<polynomial>")]
Signals = Annotated[list[Identifier], Field(min_length=1, max_length=10)]


class TransferFunction(Base):
    """``numerator(s) / denominator(s)``, coefficients from the highest power down; one
    polynomial each (SISO), or a matrix of them (one row per output, one column per
    input); or from a ``.mat``/``.npz`` file's ``num`` and ``den``."""

    numerator: Polynomials | None = None
    """Numerator coefficients, from the highest power of s down; or a matrix of them."""
    denominator: Polynomials | None = None
    """Denominator coefficients; a matrix of them, or one polynomial common to every entry."""
    file: FilePath | None = None
    """A ``.mat`` or ``.npz`` file (relative to the spec) holding ``num`` and ``den``."""
    input: Identifier | None = None
    """The name of the input of a SISO transfer function (absent: u)."""
    output: Identifier | None = None
    """The name of the output of a SISO transfer function (absent: y)."""
    inputs: Signals | None = None
    """Input names of a transfer matrix, one per column (absent: u1, u2, ...)."""
    outputs: Signals | None = None
    """Output names of a transfer matrix, one per row (absent: y1, y2, ...)."""
    dt: Positive | None = None
    """Sample time of a discrete-time transfer function in z, s (must be controller.dt)."""


Root = Annotated[Union[Annotated[Number, Tag("<real>")],
                       Annotated[list[Number], Field(min_length=2, max_length=2),
                                 Tag("<complex>")]],
                 Discriminator(lambda v: "<complex>" if isinstance(v, list) else "<real>")]


class ZeroPoleGain(Base):
    """``gain * prod(s - zero) / prod(s - pole)``, SISO; a complex root is ``[re, im]``
    and brings its conjugate."""

    zeros: Annotated[list[Root], Field(max_length=20)] = Field(default_factory=list)
    """Zeros, 1/s: real numbers, or ``[re, im]`` for a conjugate pair."""
    poles: Annotated[list[Root], Field(min_length=1, max_length=20)]
    """Poles, 1/s: real numbers, or ``[re, im]`` for a conjugate pair."""
    gain: Number
    """The factor in front of the products."""
    input: Identifier = "u"
    """The name of the plant's input."""
    output: Identifier = "y"
    """The name of the plant's output."""
    dt: Positive | None = None
    """Sample time of a discrete-time model in z, s (must be controller.dt)."""


Row = Annotated[list[Number], Field(max_length=50)]
#: A list of rows, or one flat row.
Matrix = Annotated[Union[Annotated[list[Row], Field(max_length=50), Tag("<rows>")],
                         Annotated[Row, Tag("<row>")]],
                   Discriminator(lambda m: "<rows>" if isinstance(m, list) and m
                                 and isinstance(m[0], list) else "<row>")]


class StateSpace(Base):
    """``x' = A x + B u``, ``y = C x + D u`` with optional names (default x1.., u, y);
    the matrices written here or read from a ``.mat``/``.npz`` file."""

    A: Matrix | None = None
    """The state matrix, n x n: a list of rows (a single row may be written flat)."""
    B: Matrix | None = None
    """The input matrix, n x m."""
    C: Matrix | None = None
    """The output matrix, p x n."""
    D: Matrix | None = None
    """The feedthrough matrix, p x m (absent: zero)."""
    file: FilePath | None = None
    """A ``.mat`` or ``.npz`` file (relative to the spec) holding ``A``, ``B``, ``C`` (and
    ``D``), instead of writing them here."""
    states: Annotated[list[Identifier], Field(max_length=50)] | None = None
    """State names, n of them (absent: x1, x2, ...)."""
    inputs: Annotated[list[Identifier], Field(max_length=50)] | None = None
    """Input names, m of them (absent: u, or u1, u2, ... for several)."""
    outputs: Annotated[list[Identifier], Field(max_length=50)] | None = None
    """Output names, p of them (absent: y, or y1, y2, ... for several)."""
    dt: Positive | None = None
    """Sample time of a discrete-time model ``x[k+1] = A x[k] + B u[k]``, s (must be
    controller.dt)."""


PlantParam = Annotated[Union[Annotated[Number, Tag("<number>")], Annotated[bool, Tag("<bool>")],
                             Annotated[Name, Tag("<text>")]],
                       Discriminator(lambda v: "<bool>" if isinstance(v, bool) else
                                     "<text>" if isinstance(v, str) else "<number>")]


class PlantModel(Base):
    """A registered plant (``tuner list``) by ``id``; ``linear`` takes its model here."""

    id: SafeName
    """A registered plant (``tuner list``), or ``linear``."""
    params: dict[Name, PlantParam] = Field(default_factory=dict)
    """Overrides of the plant class's parameters, typed as their defaults."""
    input_limits: dict[Name, Interval] = Field(default_factory=dict)
    """Actuator limits ``[low, high]`` per input, input units (absent: none)."""
    transfer_function: TransferFunction | None = None
    """A ``linear`` plant's model as a transfer function."""
    state_space: StateSpace | None = None
    """A ``linear`` plant's model in state-space form."""
    zpk: ZeroPoleGain | None = None
    """A ``linear`` plant's model as zeros, poles and gain."""
    input_delay: NonNegative | None = None
    """A linear plant's input delay, s: exact (a buffer) when it is whole controller
    samples and no pade_order is given, else a Padé approximation."""
    pade_order: Annotated[int, Field(ge=0, le=10)] | None = None
    """Order of the delay's Padé approximation (default 3 with a delay that is not whole
    samples)."""
    output_delay: NonNegative | None = None
    """A linear plant's output delay, s: whole controller samples (an exact buffer)."""


# --- controller -----------------------------------------------------------------------------

class PidLoop(Base):
    """PID in parallel, standard or series form, setpoint weights, clamping anti-windup."""

    name: Identifier
    """The loop's name: its parameters are ``name.kp`` etc."""
    type: Literal["pid"] = "pid"
    """Selects a PID loop (the default type)."""
    measure: Name
    """The plant output (or state) the loop measures."""
    form: Literal["parallel", "standard", "series"] = "parallel"
    """Which parameters the loop has: ``kp, ki, kd`` (parallel), ``kp, ti, td, n``
    (standard, ``Kp (1 + 1/(Ti s) + Td s/(Td/N s + 1))``) or ``kp, ti, td, n`` (series,
    ``Kp' (1 + 1/(Ti' s)) (1 + Td' s)``)."""
    kp: Value = 0.0
    """Proportional gain, loop output units per signal unit (series: Kp')."""
    ki: Value | None = None
    """Parallel form: integral gain, output units per signal unit second (absent: 0)."""
    kd: Value | None = None
    """Parallel form: derivative gain, output units s per signal unit (absent: 0)."""
    ti: Value | None = None
    """Standard and series forms: integral time, s, positive (absent: no integral action)."""
    td: Value | None = None
    """Standard and series forms: derivative time, s (absent: 0)."""
    n: Value | None = None
    """Standard and series forms: derivative filter divisor N, positive; the filter's time
    constant is td / n, s (absent: no filter)."""
    derivative_filter: NonNegative | None = None
    """Parallel form: time constant of the derivative's first-order filter, s (absent: 0)."""
    b: Value | None = None
    """Setpoint weight of the proportional term, which acts on b r - y (absent: 1)."""
    c: Value | None = None
    """Setpoint weight of the derivative term, which acts on c r - y (absent: 1, or 0 with
    ``derivative_on: measurement``)."""
    derivative_on: Literal["error", "measurement"] | None = None
    """What the derivative acts on: the error (c = 1), or the measurement (c = 0: no kick
    on reference steps). A synonym of ``c``; give one or the other."""
    output_limits: Interval | None = None
    """Clamp on the loop's own output, output units."""


class FuzzyVariable(Base):
    """Sets of one fuzzy variable on ``[-1, 1]``: labels, shape, centres, what is tuned."""

    sets: Annotated[list[SetLabel], Field(min_length=2, max_length=21)]
    """The sets' labels, from the most negative set to the most positive."""
    shape: Literal["triangle", "trapezoid", "gaussian"] = "triangle"
    """The sets' membership functions (the end sets are shoulders)."""
    spread: Value | None = None
    """Gaussian width (a factor of the centres' gap) or trapezoid plateau fraction; absent: 0.5."""
    centres: Annotated[list[Number], Field(max_length=21)] | None = None
    """Increasing centres within [-1, 1], one per set (absent: evenly spaced)."""
    symmetric: bool = False
    """Mirror the tuned centres about 0 (an odd number of sets, placed symmetrically)."""
    tune: bool = False
    """Search the centres as positive gaps (parameters ``<loop>.<var>.gap<k>``)."""
    singletons: Annotated[list[Value], Field(max_length=21)] | None = None
    """A Sugeno output's value per set, fixed or tuned (parameters ``<loop>.z.<label>``)."""


class FuzzyInputs(Base):
    """The error ``e`` and its rate ``de``."""

    e: FuzzyVariable
    """The error e = r - y, scaled into [-1, 1] by ``ge``."""
    de: FuzzyVariable
    """The error's rate de/dt, scaled into [-1, 1] by ``gde``."""


class RuleTuning(Base):
    """Which rule cells are tuned, from where, with what odd symmetry and step."""

    cells: Literal["existing", "all"] = "existing"
    """Tune the cells that have a rule, or every cell (-1: no rule)."""
    start: Literal["table", "generated"] = "table"
    """Start from the spec's table, or from the generated (diagonal) table."""
    symmetric: bool = False
    """Odd symmetry: cell (n-1-i, n-1-j) takes the mirrored set of cell (i, j)."""
    step: Positive = 1.0
    """Scales the optimiser's first steps on the rules (small: nudge the table)."""


RuleTable = Annotated[list[Annotated[list[Annotated[str, Field(max_length=16)] | None],
                                     Field(max_length=21)]], Field(max_length=21)]


class FuzzyLoop(Base):
    """A fuzzy PD-like, PD+I or PI-like loop; ``from_fis`` takes its sets and rules from a file."""

    name: Identifier
    """The loop's name: its parameters are ``name.ge`` etc."""
    type: Literal["flc"]
    """Selects a fuzzy loop."""
    measure: Name
    """The plant output (or state) the loop measures."""
    output_limits: Interval | None = None
    """Clamp on the loop's own output, output units."""
    mode: Literal["pd", "pd+i", "pi"] = "pd"
    """``pd``: u = gu f; ``pd+i``: plus gi times the integral of e; ``pi``: u += gu f dt."""
    from_fis: FilePath | None = None
    """A MATLAB ``.fis`` file (relative to the spec's folder): the sets, rules, methods and
    the scaling gains' defaults (from its ranges)."""
    inference: Literal["mamdani", "sugeno"] = "mamdani"
    """Mamdani output sets, or Sugeno singletons (weighted average)."""
    and_: Literal["min", "product"] = Field("min", alias="and")
    """The t-norm that joins a rule's two antecedents."""
    implication: Literal["min", "product"] = "min"
    """How a rule's strength shapes its output set."""
    defuzzification: Literal["centroid", "bisector", "mom"] = "centroid"
    """How a Mamdani output set becomes a number."""
    resolution: Annotated[int, Field(ge=3, le=100_001)] = 201
    """Output grid points (bisector, mom, non-triangle centroid)."""
    inputs: FuzzyInputs | None = None
    """The sets of e and de (absent: from ``from_fis``)."""
    output: FuzzyVariable | None = None
    """The output's sets (absent: from ``from_fis``)."""
    rules: Annotated[Union[Annotated[Literal["generated"], Tag("<scalar>")],
                           Annotated[RuleTable, Tag("<list>")]],
                     Discriminator(lambda v: "<list>" if isinstance(v, list)
                                   else "<scalar>")] = "generated"
    """Output set per cell, a row per set of de (``~``: none), or ``generated`` (diagonal)."""
    tune_rules: Annotated[Union[Annotated[bool, Tag("<scalar>")],
                                Annotated[RuleTuning, Tag("<table>")]],
                          Discriminator(_by_shape)] = False
    """Tune the consequents (``<loop>.rule.<i>.<j>``); ``true``: the cells that have a rule."""
    ge: Value | None = None
    """Error scaling gain (default and search start from ``from_fis``)."""
    gde: Value | None = None
    """Error-rate scaling gain (default and search start from ``from_fis``)."""
    gu: Value | None = None
    """Output scaling gain (default and search start from ``from_fis``)."""
    gi: Value | None = None
    """Integral gain of a ``pd+i`` loop."""


Loop = Annotated[Union[Annotated[PidLoop, Tag("<pid>")], Annotated[FuzzyLoop, Tag("<flc>")]],
                 Discriminator(_by_key("type", "pid"))]


class ControllerModel(Base):
    """Loops sampled every ``dt`` (s), mixed into the plant's inputs."""

    dt: Positive
    """Sample time, s (a whole multiple of simulation.dt)."""
    loops: Annotated[list[Loop], Field(min_length=1, max_length=64)]
    """The loops, PID (``type: pid``) or fuzzy (``type: flc``)."""
    mixing: dict[Name, dict[Name, Value]] | None = None
    """Per plant input: the weight of each loop's output in it. May be left out with one
    loop and one plant input: the loop then drives the input with weight 1."""
    feedforward: dict[Name, Number] = Field(default_factory=dict)
    """Per plant input: a constant added to it, input units."""


# --- sensors, actuators ---------------------------------------------------------------------

class SensorModel(Base):
    """What stands between a measured signal and the loops that measure it: noise, then
    quantisation, then a delay. Metrics are measured on the plant's own, noise-free signal."""

    noise: NonNegative = 0.0
    """Standard deviation of the Gaussian noise added at each sample, signal units."""
    bandwidth: Positive | None = None
    """Corner of the first-order low-pass that shapes the noise, Hz, at most the Nyquist
    frequency ``1 / (2 controller.dt)`` (absent: white)."""
    quantum: NonNegative = 0.0
    """Step the noisy measurement is rounded to (an encoder count, an ADC bit), signal units."""
    delay: NonNegative = 0.0
    """How long the measurement takes to reach the loops, s (a whole multiple of
    controller.dt)."""


class ActuatorModel(Base):
    """How fast a plant input can change."""

    rate_limit: Positive
    """Largest change of the input per second, input units per second (applied after its
    ``input_limits``)."""


# --- scenarios, objective -------------------------------------------------------------------

class _ChannelBase(Base):
    scale: Positive | None = None
    """The signal's scale, signal units (absent: the size of its move)."""
    band: Annotated[float, Field(allow_inf_nan=False, gt=0, le=1)] = 0.02
    """The settling band, a fraction of the scale."""
    target: Literal["reference", "final"] = "reference"
    """What the signal settles to: its reference, or its own final value."""


#: One side of an envelope: ``[time, value]`` points, s and signal units.
EnvelopeSide = Annotated[list[Annotated[list[Number], Field(min_length=2, max_length=2)]],
                         Field(min_length=2, max_length=1000)]


class EnvelopeModel(Base):
    """Piecewise-linear bounds of a response in time: each side ``[time, value]`` points,
    times in s from the start of the metrics window (the reference's move), values in
    signal units; times never decrease (a repeated time is a vertical step, where the
    tighter value applies) and a side bounds nothing outside its times."""

    upper: EnvelopeSide | None = None
    """The upper bound's points (absent: no upper bound)."""
    lower: EnvelopeSide | None = None
    """The lower bound's points (absent: no lower bound)."""


def _bound_field(name: str) -> tuple[Any, Any]:
    """A channel's key for metric ``name``: a number, or for the envelope its bounds."""
    info = METRICS[name]
    if info.envelope:
        return (Optional[EnvelopeModel],
                Field(None, description=f"The signal's envelope, met where ``{name}`` "
                                        f"<= 0: {info.description} ({info.unit})."))
    return (Optional[Number], Field(None, description=f"Upper bound on ``{name}``: "
                                                      f"{info.description} ({info.unit})."))


#: One signal's constraints ``metric <= bound`` (one optional key per metric).
Channel = create_model(
    "Channel", __base__=_ChannelBase,
    __doc__="Constraints ``metric <= bound`` on one signal, with its scale (signal units), "
            "the settling band (a fraction of the scale) and what the signal settles to.",
    **{name: _bound_field(name) for name in METRICS})


class ScenarioModel(Base):
    """One closed-loop experiment of ``duration`` seconds."""

    name: SafeName
    """The scenario's name, used in file names."""
    duration: Positive
    """Simulated time, s."""
    x0: dict[Name, Number] = Field(default_factory=dict)
    """Initial state by name, state units (the others 0)."""
    references: dict[Name, Signal] = Field(default_factory=dict)
    """Reference signal per measured output."""
    disturbances: dict[Name, Disturbance] = Field(default_factory=dict)
    """Disturbance signal per plant disturbance input."""
    params: dict[Name, Number] = Field(default_factory=dict)
    """Plant parameters of this scenario only."""
    specs: dict[Name, Channel] = Field(default_factory=dict)
    """Constraints per signal (output or input)."""


class CostModel(Base):
    """``weight * metric(signal)``, summed over the named scenario (absent: every one)."""

    metric: Literal[tuple(n for n, i in METRICS.items()  # type: ignore[valid-type]
                          if not i.envelope)]
    """The metric (``tuner list``; an envelope is a constraint, no cost)."""
    signal: Name
    """The output or input it is measured on."""
    weight: NonNegative = 1.0
    """The term's weight in the sum."""
    scenario: Name | None = None
    """The one scenario it is measured on (absent: summed over every one)."""


class RobustModel(Base):
    """Tune on the nominal plant and ``samples`` sampled ones: their mean or worst loss."""

    samples: Annotated[int, Field(ge=1, le=1000)]
    """Sampled plants beside the nominal one, drawn once when the spec is built."""
    aggregate: Literal["mean", "worst"] = "worst"
    """The loss over the plants: their mean, or the worst."""


class ObjectiveModel(Base):
    """The cost summed over scenarios; its margin, robust form and Pareto pair."""

    cost: Annotated[list[CostModel], Field(max_length=100)] = Field(default_factory=list)
    """The cost terms, summed."""
    margin: Annotated[float, Field(allow_inf_nan=False, ge=0, lt=1)] = 0.0
    """Fraction by which the search tightens every bound."""
    robust: RobustModel | None = None
    """Tune on plants sampled from ``uncertainty`` too."""
    pareto: dict[Identifier, Annotated[list[CostModel], Field(min_length=1, max_length=100)]] \
        | None = None
    """Two named costs for ``tuner pareto``, each a list of cost terms."""


# --- optimiser ------------------------------------------------------------------------------

def _default() -> Any:
    """An option the spec may leave out: the optimiser's own default (its ``minimize``
    keyword's) applies, and the option is not passed."""
    return Field(default=None)


def _mutation_range(value: float | list[float]) -> float | list[float]:
    low, high = (value, value) if isinstance(value, float) else value
    if not (0 <= low and high < 2):
        raise _fail("expected a number in [0, 2), or [low, high] within it")
    return value


#: A fraction of the budget, in (0, 1].
BudgetFraction = Annotated[float, Field(allow_inf_nan=False, gt=0, le=1)]


class CmaesOptions(Base):
    """CMA-ES: candidates per generation, initial step on the unit cube, restarts (IPOP)."""

    popsize: Annotated[Popsize, Field(ge=2)] = _default()
    """Candidates per generation of the first run (absent: pycma's 4 + floor(3 ln n), n
    parameters); each restart doubles it."""
    sigma0: Positive = _default()
    """The initial step size of every run, on the unit cube."""
    restarts: Annotated[int, Field(ge=0, le=100)] = _default()
    """The most restarts from the best point so far (0: one run of plain CMA-ES)."""
    restart_after: BudgetFraction = _default()
    """A run restarts after this fraction of the budget without a gain of more than
    0.1 % (and at least ten generations), or when pycma's own tests end it (absent: 1,
    only the latter)."""
    stall: BudgetFraction = _default()
    """The search ends after this fraction of the budget without a gain of more than
    0.1 % (absent: 1, it uses its budget)."""


class DeOptions(Base):
    """Differential evolution: population, mutation constant (or dither range), crossover."""

    popsize: Annotated[Popsize, Field(ge=5)] = _default()
    """The population size (absent: max(15, 5 n), n parameters)."""
    mutation: Annotated[Union[Annotated[Number, Tag("<scalar>")],
                              Annotated[FiniteInterval, Tag("<list>")]],
                        Discriminator(_by_shape),
                        AfterValidator(_mutation_range)] = _default()
    """The mutation constant, or a dither range ``[low, high]``, within [0, 2)."""
    recombination: Annotated[float, Field(allow_inf_nan=False, ge=0, le=1)] = _default()
    """The crossover probability."""


class NelderMeadOptions(Base):
    """Nelder-Mead: initial simplex size on the unit cube and the stopping tolerances."""

    initial_simplex_scale: Annotated[float, Field(allow_inf_nan=False, gt=0, le=0.5)] = _default()
    """The edge of the initial simplex, on the unit cube."""
    xatol: Positive = _default()
    """Convergence tolerance on the simplex, unit cube."""
    fatol: Positive = _default()
    """Convergence tolerance on the losses."""


class IpoptOptions(Base):
    """IPOPT on the smooth closed loop: compile first, surrogate sharpness, tolerance, cap."""

    jit: bool = _default()
    """Compile the NLP with the C compiler before solving."""
    temperature: Positive = _default()
    """Temperature of the smooth maxima (log-sum-exp)."""
    abs_smoothing: Positive = _default()
    """Smoothing of the smooth absolute value, a fraction of the scale."""
    width: Positive = _default()
    """Width of the sigmoids of the rise and saturation times."""
    tol: Positive = _default()
    """IPOPT's tolerance."""
    max_iter: Annotated[int, Field(ge=1, le=100_000)] = _default()
    """IPOPT's iteration cap per start (the budget may lower it)."""


class HybridOptions(IpoptOptions):
    """CMA-ES on a share of the budget, then IPOPT from its best distinct points."""

    global_share: Annotated[float, Field(allow_inf_nan=False, gt=0, lt=1)] = _default()
    """The share of the budget CMA-ES spends before the polish."""
    starts: Annotated[int, Field(ge=1, le=1000)] = _default()
    """How many of CMA-ES's best distinct points IPOPT polishes."""
    popsize: Annotated[Popsize, Field(ge=2)] = _default()
    """CMA-ES's candidates per generation (absent: pycma's 4 + floor(3 ln n), n parameters)."""
    sigma0: Positive = _default()
    """CMA-ES's initial step size, on the unit cube."""


#: Each optimiser's options.
OPTIONS: dict[str, type[Base]] = {"cmaes": CmaesOptions, "de": DeOptions,
                                  "nelder-mead": NelderMeadOptions, "ipopt": IpoptOptions,
                                  "hybrid": HybridOptions}


class StageModel(Base):
    """A share of the budget over the parameters matching ``parameters`` (absent: all)."""

    share: Annotated[float, Field(allow_inf_nan=False, gt=0, le=1)]
    """The stage's share of the budget."""
    parameters: Annotated[list[Annotated[str, Field(min_length=1, max_length=200)]],
                          Field(max_length=100)] | None = None
    """Shell patterns of the names of the parameters it tunes (absent: every one)."""


class ExecutorModel(Base):
    """Where the simulations run, with its workers or dask scheduler address."""

    name: Literal[tuple(EXECUTORS)]  # type: ignore[valid-type]
    """One process, a local pool, or a dask cluster."""
    workers: Annotated[int, Field(ge=1, le=4096)] | None = None
    """Worker processes (absent: one per core)."""
    address: Annotated[str, Field(max_length=200), AfterValidator(_printable)] | None = None
    """A running dask scheduler, ``tcp://host:port`` (absent: a local cluster)."""


Executor = Annotated[Union[Annotated[Literal[tuple(EXECUTORS)], Tag("<scalar>")],
                           Annotated[ExecutorModel, Tag("<table>")]],
                     Discriminator(_by_shape)]


class _Optimiser(Base):
    budget: Annotated[int, Field(ge=1, le=10_000_000)] = 1000
    """Simulations (candidates) the search may spend."""
    stages: Annotated[list[StageModel], Field(max_length=20)] = Field(default_factory=list)
    """Budget stages, each starting from the best point so far (absent: one stage)."""
    executor: Executor = "serial"
    """Where the simulations run: a name, or a mapping with the executor's settings."""


class CmaesOptimiser(_Optimiser):
    """CMA-ES (the default optimiser)."""

    name: Literal["cmaes"] = "cmaes"
    """Selects CMA-ES (the default optimiser)."""
    options: CmaesOptions = Field(default_factory=CmaesOptions)
    """CMA-ES's options (absent: its defaults)."""


class DeOptimiser(_Optimiser):
    """Differential evolution."""

    name: Literal["de"]
    """Selects differential evolution."""
    options: DeOptions = Field(default_factory=DeOptions)
    """Differential evolution's options (absent: its defaults)."""


class NelderMeadOptimiser(_Optimiser):
    """Nelder-Mead simplex."""

    name: Literal["nelder-mead"]
    """Selects Nelder-Mead."""
    options: NelderMeadOptions = Field(default_factory=NelderMeadOptions)
    """Nelder-Mead's options (absent: its defaults)."""


class IpoptOptimiser(_Optimiser):
    """IPOPT on the smooth closed loop."""

    name: Literal["ipopt"]
    """Selects IPOPT."""
    options: IpoptOptions = Field(default_factory=IpoptOptions)
    """IPOPT's options (absent: its defaults)."""


class HybridOptimiser(_Optimiser):
    """CMA-ES, then IPOPT."""

    name: Literal["hybrid"]
    """Selects CMA-ES followed by IPOPT."""
    options: HybridOptions = Field(default_factory=HybridOptions)
    """The hybrid's options (absent: its defaults)."""


Optimiser = Annotated[Union[Annotated[CmaesOptimiser, Tag("<cmaes>")],
                            Annotated[DeOptimiser, Tag("<de>")],
                            Annotated[NelderMeadOptimiser, Tag("<nelder-mead>")],
                            Annotated[IpoptOptimiser, Tag("<ipopt>")],
                            Annotated[HybridOptimiser, Tag("<hybrid>")]],
                      Discriminator(_by_key("name", "cmaes"))]


# --- other sections -------------------------------------------------------------------------

class SimulationModel(Base):
    """The RK4 step (s) and how the batched simulation runs."""

    dt: Positive
    """RK4 step, s."""
    backend: Literal["auto", "numpy", "compiled"] = "auto"
    """``auto``: compiled C when a compiler is present, else NumPy; or either one."""


class ReferenceModel(Base):
    """A controller to set beside the tuned one: its gains, its spec (absent: this one)."""

    gains: FilePath
    """Gains file, relative to the spec's folder."""
    spec: FilePath | None = None
    """The spec that defines its structure (absent: this one)."""
    label: Label | None = None
    """Its name in the report (printable, at most 80 characters)."""


class RelayModel(Base):
    """Relay experiment: output amplitude, hysteresis, duration (s)."""

    amplitude: Positive = 1.0
    """The relay's output amplitude, loop output units."""
    hysteresis: NonNegative = 0.0
    """The relay's hysteresis, signal units."""
    duration: Annotated[float, Field(allow_inf_nan=False, gt=0, le=1e5)] = 40.0
    """How long the experiment runs, s."""


class ConvexModel(Base):
    """Convex-concave PID design: sensitivity bounds (> 1), frequencies, rounds."""

    ms: Annotated[float, Field(allow_inf_nan=False, gt=1, le=MAX_MAGNITUDE)] = 1.4
    """Bound on the sensitivity peak, max |S|."""
    mt: Annotated[float, Field(allow_inf_nan=False, gt=1, le=MAX_MAGNITUDE)] = 1.4
    """Bound on the complementary sensitivity peak, max |T|."""
    points: Annotated[int, Field(ge=10, le=100_000)] = 400
    """Frequencies on the grid the bounds are imposed on."""
    iterations: Annotated[int, Field(ge=1, le=10_000)] = 30
    """Most convex-concave rounds."""


class LqrModel(Base):
    """LQR weights: ``Q`` per state or output (>= 0), ``R`` per input (> 0, every input)."""

    Q: dict[Name, NonNegative] = Field(default_factory=dict)
    """Weights per state, or per output of a linear plant without feedthrough (adding
    ``q C' C`` for ``y = C x``), 1/unit^2 (absent: 0)."""
    R: dict[Name, Positive]
    """Input weights, per input (every input), 1/unit^2."""


class BaselinesModel(Base):
    """Settings of ``tuner baseline`` and the baselines ``tuner tune`` reports."""

    relay: RelayModel = Field(default_factory=RelayModel)
    """The relay experiment's settings."""
    convex: ConvexModel = Field(default_factory=ConvexModel)
    """The convex-concave design's settings."""
    lqr: LqrModel | None = None
    """The LQR bound's weights (absent: no LQR bound)."""
    report: Annotated[list[Annotated[str, AfterValidator(_reportable),
                                     Field(json_schema_extra={"enum": list(REPORTABLE)})]],
                      Field(max_length=3)] = Field(default_factory=list)
    """Baselines ``tuner tune`` designs after its search and sets in its report."""


class NormalModel(Base):
    """Mean (absent: the nominal value) and standard deviation, in the parameter's unit."""

    mean: Number | None = None
    """The mean (absent: the nominal value), in the parameter's unit."""
    std: Positive
    """The standard deviation, in the parameter's unit."""


class DistributionModel(Base):
    """Exactly one of: a uniform ``range``, a uniform ``relative`` spread, normal, lognormal."""

    range: FiniteInterval | None = None
    """Uniform on ``[low, high]``, in the parameter's unit."""
    relative: Annotated[float, Field(allow_inf_nan=False, gt=0, lt=1)] | None = None
    """Uniform on nominal x (1 +- relative)."""
    normal: NormalModel | None = None
    """Normal."""
    lognormal: NormalModel | None = None
    """Lognormal, given by the values' own mean and standard deviation."""

    @model_validator(mode="after")
    def _one(self) -> "DistributionModel":
        if len(self.model_fields_set) != 1:
            raise _fail("expected exactly one of: range, relative, normal, lognormal")
        return self


class UncertaintyModel(Base):
    """Uncertain plant parameters and how many plants ``tuner robust`` samples."""

    parameters: Annotated[dict[Name, DistributionModel], Field(min_length=1, max_length=100)]
    """The distribution of each uncertain plant parameter."""
    samples: Annotated[int, Field(ge=1, le=100_000)] = 100
    """How many plants ``tuner robust`` samples by default."""


class StabilityModel(Base):
    """Screen the search, where to linearise, which plant variations to check."""

    search: bool = True
    """Screen every feasible candidate on the linearisation during the search."""
    state: dict[Name, Number] = Field(default_factory=dict)
    """The operating state, by state name, state units (the others 0)."""
    variations: Annotated[list[dict[Name, Number]], Field(max_length=100)] = \
        Field(default_factory=list)
    """Plant parameter overrides screened and checked beside the nominal plant."""


class Range(Base):
    """``min <= value <= max``: one side or both."""

    min: Number | None = None
    """Lower bound (absent: none)."""
    max: Number | None = None
    """Upper bound (absent: none)."""


class PositiveRange(Base):
    """``min <= value <= max`` on a positive quantity: one side or both."""

    min: Positive | None = None
    """Lower bound (absent: none)."""
    max: Positive | None = None
    """Upper bound (absent: none)."""


class FrequencyLoopModel(Base):
    """Bounds on one PID loop's linear frequency response, broken at its output with every
    other loop closed (``docs/frequency.md``)."""

    gain_margin: PositiveRange | None = None
    """Gain margin at the phase crossover nearest 0 dB, dB: how far the loop gain may move
    (up, or down around an unstable plant) before the closed loop is unstable."""
    phase_margin: Range | None = None
    """Phase margin at the gain crossover, degrees."""
    disk_margin: PositiveRange | None = None
    """Balanced (symmetric) disk margin alpha."""
    sensitivity_peak: PositiveRange | None = None
    """Ms, the largest ``|S|`` (``S = 1 / (1 + L)``)."""
    complementary_peak: PositiveRange | None = None
    """Mt, the largest ``|T|`` (``T = L / (1 + L)``)."""
    crossover: PositiveRange | None = None
    """The gain crossover frequency of the phase margin, rad/s."""
    bandwidth: PositiveRange | None = None
    """Where the closed loop from the loop's reference to its measurement falls 3 dB below
    its zero-frequency gain, rad/s."""


class SpecModel(Base):
    """A tuning job: plant, controller, scenarios, objective, optimiser and references."""

    name: SafeName | None = None
    """The job's name, used in file names (absent: the file's stem)."""
    description: Text = ""
    """Free text."""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    """Random seed of the search, the robust objective's plants and the noise (sensors,
    random disturbances)."""
    plant: PlantModel
    """The plant."""
    simulation: SimulationModel
    """How the closed loop is simulated."""
    controller: ControllerModel
    """The controller's structure: its loops and their mixing."""
    sensors: dict[Name, SensorModel] = Field(default_factory=dict)
    """Per measured signal: its sensor's noise, quantisation and delay, the same in every
    scenario (the noise drawn from ``seed``, once per scenario)."""
    actuators: dict[Name, ActuatorModel] = Field(default_factory=dict)
    """Per plant input: its rate limit."""
    scenarios: Annotated[list[ScenarioModel], Field(min_length=1, max_length=100)]
    """The closed-loop experiments every candidate runs."""
    objective: ObjectiveModel = Field(default_factory=ObjectiveModel)
    """What the search minimises."""
    optimiser: Optimiser = Field(default_factory=CmaesOptimiser)
    """How the parameters are searched (absent: CMA-ES with its defaults)."""
    baseline: ReferenceModel | None = None
    """The controller the tuned one replaces, set beside it in the report."""
    compare: Annotated[list[ReferenceModel], Field(max_length=20)] = Field(default_factory=list)
    """Further controllers set beside the tuned one in the report."""
    baselines: BaselinesModel = Field(default_factory=BaselinesModel)
    """Settings of the classical baseline designs."""
    uncertainty: UncertaintyModel | None = None
    """Uncertain plant parameters, for ``tuner robust`` and ``objective.robust``."""
    stability: StabilityModel = Field(default_factory=StabilityModel)
    """The linear stability screen and check."""
    frequency: dict[Name, FrequencyLoopModel] = Field(default_factory=dict)
    """Per PID loop: bounds on its margins, peaks, crossover and bandwidth, on the
    linearisation at ``stability.state`` (and over ``objective.robust``'s plants)."""


class ParallelEquivalent(Base):
    """A PID loop as the parallel PID that steps the same numbers."""

    form: Literal["parallel", "standard", "series"]
    """The form the loop's parameters are in."""
    kp: Annotated[float, Field(allow_inf_nan=False)]
    """Proportional gain, output units per signal unit."""
    ki: Annotated[float, Field(allow_inf_nan=False)]
    """Integral gain, output units per signal unit second."""
    kd: Annotated[float, Field(allow_inf_nan=False)]
    """Derivative gain, output units s per signal unit."""
    derivative_filter: Annotated[float, Field(allow_inf_nan=False)]
    """Time constant of the derivative's filter, s."""
    b: Annotated[float, Field(allow_inf_nan=False)]
    """Setpoint weight of the proportional term."""
    c: Annotated[float, Field(allow_inf_nan=False)]
    """Setpoint weight of the derivative term."""


Coefficients = Annotated[list[Number], Field(min_length=1, max_length=8)]


class DiscreteTransfer(Base):
    """A PID loop's discrete transfer functions with its limits inactive, ``u = C_r(z) r -
    C(z) y``: coefficients from the highest power of z down."""

    dt: Positive
    """Sample time, s."""
    numerator: Coefficients
    """Numerator of ``C(z)``, the feedback path."""
    denominator: Coefficients
    """Denominator of ``C(z)``."""
    reference_numerator: Coefficients
    """Numerator of ``C_r(z)``, the reference's path."""
    reference_denominator: Coefficients
    """Denominator of ``C_r(z)``."""


class GainsModel(Base):
    """A gains file: ``gains: {loop.parameter: value}``, and what tuner writes beside it."""

    gains: dict[Annotated[str, Field(max_length=200)], Number]
    """The value of each parameter, by name (``loop.parameter``)."""
    parallel: dict[Name, ParallelEquivalent] | None = None
    """Per PID loop, its parallel equivalent (written by tuner; reading uses ``gains``)."""
    transfer: dict[Name, DiscreteTransfer] | None = None
    """Per PID loop, its discrete transfer functions (``tuner export --format control``;
    reading uses ``gains``)."""


# --- errors ---------------------------------------------------------------------------------

def kind_of(value: object, echo: bool = True) -> str:
    """What a value is, for a message: ``a string ('fast')``, ``a number (1e+400)``, ...

    ``echo=False`` names the kind only (for files whose content must not be shown).
    """
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"a boolean ({value})" if echo else "a boolean"
    if isinstance(value, int):
        if abs(value) > sys.float_info.max:
            return "an integer too large for a number"
        return f"an integer ({shown(value)})" if echo else "an integer"
    if isinstance(value, float):
        return f"a number ({value:g})" if echo else "a number"
    if isinstance(value, str):
        return f"a string ({shown(value)})" if echo else "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def _choices(expected: str) -> list[str]:
    return re.findall(r"'([^']*)'", expected)


def _message(error: dict, echo: bool) -> tuple[tuple, str]:
    """The path (as loc) and message of one pydantic error."""
    kind, loc, ctx, value = error["type"], error["loc"], error.get("ctx") or {}, error["input"]
    got = kind_of(value, echo)
    bound = next((ctx[k] for k in ("gt", "ge", "lt", "le") if k in ctx), None)
    if kind == "unknown_key":
        known = ctx["known"]
        close = difflib.get_close_matches(ctx["key"], known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return loc + (ctx["key"],), f"unknown key{hint}; known keys: {listed(known)}"
    if kind == "key_type":
        return loc + (ctx["key"],), "keys must be strings"
    if "[key]" in loc:  # the key itself is wrong: name it, not its value
        loc = loc[:loc.index("[key]")]
        if kind == "string_type":
            return loc, "keys must be strings"
    if kind == "missing":
        return loc, "required key is missing"
    if kind == "union_tag_invalid":
        key = ctx["discriminator"].rstrip("()")
        if ctx["tag"] == _MISSING:
            return loc + (key,), "required key is missing"
        tags = [tag[1:-1] for tag in _choices(ctx["expected_tags"])]
        close = difflib.get_close_matches(ctx["tag"][1:-1], tags, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return loc + (key,), f"unknown value {shown(ctx['tag'][1:-1], 30)}{hint}; expected one of: " \
                             + listed(tags)
    if kind in ("union_tag_not_found", "model_type", "model_attributes_type", "dict_type"):
        return loc, f"expected a mapping, got {got}"
    if kind == "literal_error":
        choices = _choices(ctx["expected"])
        if not isinstance(value, str):
            return loc, f"expected one of: {listed(choices)}; got {got}"
        close = difflib.get_close_matches(value, choices, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return loc, f"unknown value {shown(value, 30) if echo else ''}{hint}; expected one " \
                    f"of: {listed(choices)}"
    if kind in ("float_type", "float_parsing"):
        return loc, f"expected a number, got {got}"
    if kind == "finite_number":
        return loc, "expected a finite number"
    if kind in ("int_type", "int_from_float", "int_parsing"):
        return loc, f"expected an integer, got {got}"
    if kind == "bool_type":
        return loc, f"expected true or false, got {got}"
    if kind == "string_type":
        return loc, f"expected a string, got {got}"
    if kind == "list_type":
        return loc, f"expected a list, got {got}"
    if kind == "string_pattern_mismatch":
        return loc, _PATTERNS.get(ctx["pattern"], "not an allowed name") \
            + (f", got {shown(value, 30)}" if echo else "")
    if kind == "string_too_long":
        return loc, f"expected at most {ctx['max_length']} characters, got {len(value)}"
    if kind == "string_too_short":
        return loc, "expected a non-empty string"
    if kind == "too_short":
        return loc, f"expected at least {ctx['min_length']} entries, got {ctx['actual_length']}"
    if kind == "too_long":
        return loc, f"expected at most {ctx['max_length']} entries" + (
            f", got {ctx['actual_length']}" if ctx.get("actual_length") is not None else "")
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        what = "an integer" if isinstance(value, int) else "a number"
        if kind == "greater_than" and bound == 0:
            return loc, f"expected a positive number, got {_number(value)}"
        sign = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<",
                "less_than_equal": "<="}[kind]
        return loc, f"expected {what} {sign} {bound:g}, got {_number(value)}"
    if kind == "spec":
        return loc, error["msg"]
    return loc, error["msg"]


def _number(value: float) -> str:
    if isinstance(value, int):
        return shown(value)
    return f"{value:g}"


def _path(loc: tuple, prefix: str = "") -> str:
    """``('controller', 'loops', 1, '<pid>', 'kp')`` -> ``controller.loops[1].kp`` (after
    ``prefix``): union tags (``<...>``) and pydantic's ``[key]`` marker are left out."""
    path = prefix
    for item in loc:
        if isinstance(item, str) and (item == "[key]" or item.startswith("<")
                                      and item.endswith(">")):
            continue
        path = child_path(path, item)
    return path


@functools.lru_cache(maxsize=None)
def _adapter(kind: object) -> TypeAdapter:
    return TypeAdapter(kind)


def validate(kind: object, document: object, where: str = "", prefix: str = "",
             echo: bool = True) -> Any:
    """``document`` validated as ``kind`` (a model, or a type such as `Signal`); the first
    error as a SpecError.

    ``where`` names the file (``where: path: message``), ``prefix`` is the dotted path
    of ``document`` in it; ``echo=False`` keeps the file's values out of the message.
    """
    try:
        return _adapter(kind).validate_python(document)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        loc, message = _message(first, echo)
        path = _path(loc, prefix)
        raise SpecError(f"{where}: {path}" if where and path else where or path,
                        message) from None


def json_schema() -> dict:
    """The JSON Schema of a spec (for editors and ``tuner schema``).

    It is declared draft-07, the draft the YAML language server fully supports; the
    keywords pydantic writes mean the same there (``$defs`` is reached by its JSON
    pointer, and what stands beside a ``$ref`` is only an annotation).
    """
    schema = SpecModel.model_json_schema()
    schema["$schema"] = "http://json-schema.org/draft-07/schema#"
    schema["title"] = "tuner spec"
    return schema
