"""The typed contents of ``summary.json``: how a run went, its scenarios' layout, its controllers.

``tuner tune``, ``tuner evaluate`` and their API twins build one `RunSummary` and write it
with `RunSummary.to_json`; ``tuner report`` and ``tuner compare`` read it back with
`RunSummary.from_json`, after `tuner.records.runs` has checked the file's shapes. The JSON
is flat: how the run went (`SearchRecord`, or the evaluated gains file), then the spec's
name and file, the package versions, the backend, the feasibility findings, the scenarios
and the controllers. Numbers that are not finite are ``null`` in the JSON (``metrics.csv``
spells out ``inf`` and ``nan``); they read back as nan, and an input limit that is absent
as an infinite one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Literal, Mapping, Union

from tuner.model.evaluation import ConstraintResult, Evaluation
from tuner.objectives.envelope import Envelope
from tuner.records.folder import plain

__all__ = ["Json", "SignalLayout", "ScenarioLayout", "SearchRange", "LoopMarginRecord",
           "FrequencyRecord", "FREQUENCY_HEADER", "RecordedController",
           "BaselineEntry", "StabilityRecord", "FirstFeasible", "SearchRecord", "RunSummary"]

#: Plain JSON data: what the fuzzy set records, the loop structure records and the LQR ratios
#: hold (their layouts are documented where they are made).
Json = Union[None, bool, int, float, str, list["Json"], dict[str, "Json"]]


def _number(value: float | None) -> float:
    """A recorded number; ``null`` (not finite when written) reads as nan."""
    return math.nan if value is None else float(value)


@dataclass(frozen=True)
class SignalLayout:
    """One signal a scenario's metrics read.

    Attributes
    ----------
    signal
        A measured plant output, or a plant input.
    kind
        ``response`` (an output) or ``input``.
    unit
        Its unit ("" or None where the plant gives none).
    bounds
        Metric -> the bound the spec sets on it, in the metric's unit.
    limits
        An input's actuator limits ``(low, high)``, input units (infinite where none).
    window_start
        A response's metrics window start, s.
    scale
        A response's move (signal units) that relative metrics divide by; None: the
        reference's own move.
    band
        A response's settling band, a fraction of the move.
    reference
        The trace column of the response's reference (``<signal>_ref``), None without one.
    envelope
        A response's envelope (its times from ``window_start``), None without one; in the
        JSON ``{"upper": [[t, v], ...], "lower": [...], "size": s}``, absent in records
        written before envelopes were kept.
    """

    signal: str
    kind: Literal["response", "input"]
    unit: str | None
    bounds: dict[str, float]
    limits: tuple[float, float] | None = None
    window_start: float | None = None
    scale: float | None = None
    band: float | None = None
    reference: str | None = None
    envelope: Envelope | None = None

    def to_json(self) -> dict[str, Json]:
        out: dict[str, Json] = {"signal": self.signal, "kind": self.kind, "unit": self.unit,
                                "bounds": dict(self.bounds)}
        if self.kind == "input":
            out["limits"] = list(self.limits or (-math.inf, math.inf))
        else:
            out.update(window_start=self.window_start, scale=self.scale, band=self.band,
                       reference=self.reference)
            if self.envelope is not None:
                e = self.envelope
                out["envelope"] = {"upper": [list(p) for p in e.upper],
                                   "lower": [list(p) for p in e.lower], "size": e.size}
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> SignalLayout:
        common = dict(signal=data["signal"], unit=data.get("unit"),
                      bounds={k: float(v) for k, v in data["bounds"].items()})
        if data["kind"] == "input":
            low, high = data["limits"]
            return cls(kind="input", limits=(-math.inf if low is None else float(low),
                                             math.inf if high is None else float(high)),
                       **common)
        e = data.get("envelope")
        envelope = None if e is None else Envelope(
            *(tuple((float(t), float(v)) for t, v in e[side]) for side in ("upper", "lower")),
            float(e["size"]))
        return cls(kind="response", window_start=float(data["window_start"]),
                   scale=None if data["scale"] is None else float(data["scale"]),
                   band=float(data["band"]), reference=data["reference"], envelope=envelope,
                   **common)


@dataclass(frozen=True)
class ScenarioLayout:
    """A scenario as the report lays it out: its name, duration (s) and signals."""

    name: str
    duration: float
    signals: tuple[SignalLayout, ...]

    def to_json(self) -> dict[str, Json]:
        return {"name": self.name, "duration": self.duration,
                "signals": [s.to_json() for s in self.signals]}

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> ScenarioLayout:
        return cls(data["name"], float(data["duration"]),
                   tuple(SignalLayout.from_json(s) for s in data["signals"]))


@dataclass(frozen=True)
class SearchRange:
    """A tuned parameter's search interval ``[low, high]``, searched on a log scale or not."""

    low: float
    high: float
    log: bool


#: Columns of a controller's frequency responses, ``frequency/<controller>.csv``: per loop
#: and frequency ``w`` (rad/s), the loop transfer ``L`` (real and imaginary parts), ``|S|``,
#: ``|T|`` and ``|R|``, the closed loop from the loop's reference to its measurement.
FREQUENCY_HEADER = ("loop", "w", "L_re", "L_im", "S_mag", "T_mag", "R_mag")


@dataclass(frozen=True)
class LoopMarginRecord:
    """One PID loop's margins, broken at its output with the other loops closed, on the
    linearisation at ``stability.state`` (``tuner.analysis.frequency.loop_quantities``).

    nan where a quantity does not exist: a margin and its crossover when ``L`` never
    crosses (the margin is then infinite), the bandwidth when ``|R|`` never falls 3 dB.

    Attributes
    ----------
    loop, signal
        The loop and the signal it measures.
    gain_margin_db
        Gain margin, dB, at the phase crossover ``phase_crossover`` (rad/s).
    phase_margin_deg
        Phase margin, degrees, at the gain crossover ``gain_crossover`` (rad/s).
    disk_margin
        Balanced disk margin alpha.
    peak_sensitivity, peak_complementary
        ``Ms = max |S|`` and ``Mt = max |T|``.
    bandwidth
        -3 dB bandwidth of the closed loop from the loop's reference to its
        measurement, rad/s.
    open_loop_unstable
        Poles of ``L`` outside the unit circle.
    """

    loop: str
    signal: str
    gain_margin_db: float
    phase_crossover: float
    phase_margin_deg: float
    gain_crossover: float
    disk_margin: float
    peak_sensitivity: float
    peak_complementary: float
    bandwidth: float
    open_loop_unstable: int

    def to_json(self) -> dict[str, Json]:
        return plain(vars(self))

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> LoopMarginRecord:
        return cls(data["loop"], data["signal"], open_loop_unstable=int(
            data["open_loop_unstable"]), **{
                f.name: _number(data[f.name]) for f in fields(cls)
                if f.name not in ("loop", "signal", "open_loop_unstable")})


@dataclass(frozen=True)
class FrequencyRecord:
    """A controller's loop margins and where its frequency responses are.

    Attributes
    ----------
    loops
        Each PID loop's margins (none when ``reason`` says why).
    file
        Its frequency responses (`FREQUENCY_HEADER`), relative to the run folder; None
        without margins.
    reason
        Why it has no margins: ``undefined (closed loop unstable)``, or ``not available:
        ...`` (a fuzzy loop, no equilibrium at the operating state); None when it has them.
    """

    loops: tuple[LoopMarginRecord, ...] = ()
    file: str | None = None
    reason: str | None = None

    def to_json(self) -> dict[str, Json]:
        return {"loops": [m.to_json() for m in self.loops], "file": self.file,
                "reason": self.reason}

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> FrequencyRecord:
        return cls(tuple(LoopMarginRecord.from_json(m) for m in data["loops"]),
                   data["file"], data["reason"])


@dataclass(frozen=True)
class RecordedController:
    """One controller of a run: its evaluation and where its records are.

    Attributes
    ----------
    evaluation
        Its gains, verdict, loss, metrics and constraints.
    traces
        Scenario -> its trace CSV, relative to the run folder.
    search_ranges
        Tuned parameter -> its search interval.
    fuzzy
        Fuzzy loop -> its sets and rules (``tuner.records.summary.fuzzy_records``).
    loops
        Loop -> its structure beyond its parameters (``tuner.records.summary.loop_records``);
        empty in records written before it was kept.
    frequency
        Its loops' margins and frequency responses; None in records written before they
        were kept.
    """

    evaluation: Evaluation
    traces: dict[str, str]
    search_ranges: dict[str, SearchRange]
    fuzzy: dict[str, Json]
    loops: dict[str, dict[str, Json]] = field(default_factory=dict)
    frequency: FrequencyRecord | None = None

    @property
    def label(self) -> str:
        return self.evaluation.label

    def to_json(self) -> dict[str, Json]:
        e = self.evaluation
        constraints = [{"scenario": c.scenario, "signal": c.signal, "metric": c.metric,
                        "bound": c.bound, "value": c.value, "margin": c.margin,
                        "relative_margin": c.relative_margin, "pass": c.passed}
                       for c in e.constraints]
        return plain({"label": e.label, "feasible": e.feasible, "loss": e.loss, "cost": e.cost,
                      "fell": e.fell, "failed_at": e.failed_at, "parameters": e.gains,
                      "metrics": e.metrics, "constraints": constraints,
                      "traces": self.traces,
                      "search_ranges": {n: {"low": r.low, "high": r.high, "log": r.log}
                                        for n, r in self.search_ranges.items()},
                      "fuzzy": self.fuzzy, "loops": self.loops,
                      "frequency": None if self.frequency is None else self.frequency.to_json()})

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> RecordedController:
        constraints = tuple(
            ConstraintResult(c["scenario"], c["signal"], c["metric"], _number(c["bound"]),
                             _number(c["value"]), _number(c["margin"]),
                             _number(c.get("relative_margin")), bool(c["pass"]))
            for c in data["constraints"])
        metrics = {scenario: {signal: {m: _number(v) for m, v in values.items()}
                              for signal, values in signals.items()}
                   for scenario, signals in data.get("metrics", {}).items()}
        evaluation = Evaluation(
            data["label"], {k: float(v) for k, v in data["parameters"].items()},
            bool(data["feasible"]), _number(data["loss"]), _number(data.get("cost")),
            bool(data.get("fell", False)),
            {k: None if v is None else float(v) for k, v in data["failed_at"].items()},
            metrics, constraints)
        return cls(evaluation, dict(data["traces"]),
                   {n: SearchRange(float(r["low"]), float(r["high"]), bool(r["log"]))
                    for n, r in data["search_ranges"].items()},
                   dict(data["fuzzy"]), dict(data.get("loops") or {}),
                   None if data.get("frequency") is None
                   else FrequencyRecord.from_json(data["frequency"]))


@dataclass(frozen=True)
class BaselineEntry:
    """A designed baseline of a tuning run (``baselines.report``).

    Attributes
    ----------
    method, label, command
        The design method, its label in the report, and the command that designs it alone.
    scored
        Whether it designed a controller and was scored with the others.
    lines
        Its findings, one per loop.
    gains_file
        The designed gains, relative to the run folder (scored only).
    stability
        The stability check of the designed controller (scored only).
    reason
        Why it was not scored (unscored only).
    """

    method: str
    label: str
    command: str
    scored: bool
    lines: tuple[str, ...]
    gains_file: str | None = None
    stability: tuple[str, ...] = ()
    reason: str | None = None

    def to_json(self) -> dict[str, Json]:
        out: dict[str, Json] = {"method": self.method, "label": self.label,
                                "command": self.command, "scored": self.scored,
                                "lines": list(self.lines)}
        if self.scored:
            out.update(gains_file=self.gains_file, stability=list(self.stability))
        else:
            out["reason"] = self.reason
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> BaselineEntry:
        return cls(data.get("method", ""), data["label"], data.get("command", ""),
                   bool(data["scored"]), tuple(data.get("lines", ())), data.get("gains_file"),
                   tuple(data.get("stability", ())), data.get("reason"))


@dataclass(frozen=True)
class StabilityRecord:
    """The tuned controller's stability check: its lines, and whether it is stable (None:
    not decided)."""

    lines: tuple[str, ...] = ()
    stable: bool | None = None


@dataclass(frozen=True)
class FirstFeasible:
    """When the search first met every constraint: simulations run, wall time (s)."""

    simulations: int
    wall_time_s: float


@dataclass(frozen=True)
class SearchRecord:
    """How a tuning run went.

    Attributes
    ----------
    optimiser, seed, budget
        The search asked for.
    nfev, nit, message
        What it did: simulations, iterations (generations), its last word.
    interrupted, missing
        Whether a signal cut it short, and what that left out.
    stability
        The tuned controller's stability check.
    lqr
        Scenario -> cost ratios to the LQR bound (``baselines.lqr``), None without.
    baselines
        The designed baselines.
    first_feasible
        When every constraint was first met (None: never).
    wall_time_s
        The run's wall time, s.
    """

    optimiser: str
    seed: int
    budget: int
    nfev: int
    nit: int
    message: str
    interrupted: bool = False
    missing: tuple[str, ...] = ()
    stability: StabilityRecord = StabilityRecord()
    lqr: dict[str, dict[str, Json]] | None = None
    baselines: tuple[BaselineEntry, ...] = ()
    first_feasible: FirstFeasible | None = None
    wall_time_s: float = 0.0

    def to_json(self) -> dict[str, Json]:
        return {"optimiser": self.optimiser, "seed": self.seed, "budget": self.budget,
                "nfev": self.nfev, "nit": self.nit, "message": self.message,
                "interrupted": self.interrupted, "missing": list(self.missing),
                "stability": {"lines": list(self.stability.lines),
                              "stable": self.stability.stable},
                "lqr": self.lqr, "baselines": [b.to_json() for b in self.baselines],
                "first_feasible": None if self.first_feasible is None else {
                    "simulations": self.first_feasible.simulations,
                    "wall_time_s": self.first_feasible.wall_time_s},
                "wall_time_s": self.wall_time_s}

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> SearchRecord:
        stability = data.get("stability") or {}
        first = data.get("first_feasible")
        return cls(data["optimiser"], int(data["seed"]), int(data.get("budget", 0)),
                   int(data["nfev"]), int(data.get("nit", 0)), data.get("message", ""),
                   bool(data.get("interrupted", False)), tuple(data.get("missing", ())),
                   StabilityRecord(tuple(stability.get("lines", ())), stability.get("stable")),
                   data.get("lqr"),
                   tuple(BaselineEntry.from_json(b) for b in data.get("baselines") or ()),
                   None if first is None else FirstFeasible(int(first["simulations"]),
                                                            float(first["wall_time_s"])),
                   float(data.get("wall_time_s", 0.0)))


@dataclass(frozen=True)
class RunSummary:
    """``summary.json`` of one run.

    Attributes
    ----------
    run_id
        The run folder's name.
    spec
        The spec's name.
    spec_file
        The spec file as given, resolved (None for a spec from the Python API).
    versions
        Package -> version of what ran.
    backend
        What the simulations ran on: ``numpy`` or ``compiled``.
    check
        The feasibility findings printed before the search.
    scenarios
        The scenarios as the report lays them out.
    controllers
        Every controller scored, the tuned one last.
    search_start
        For a tuning run, the fuzzy loops where the search began (``{"fuzzy": ...}``).
    plant_note
        The plant's note for every report that uses it.
    search
        How the search went (None for an evaluation).
    gains_file
        The gains file an evaluation scored (None for a mapping, or a tuning run).
    """

    run_id: str
    spec: str
    scenarios: tuple[ScenarioLayout, ...]
    controllers: tuple[RecordedController, ...]
    spec_file: str | None = None
    versions: dict[str, str] = field(default_factory=dict)
    backend: str = "numpy"
    check: tuple[str, ...] = ()
    search_start: dict[str, Json] | None = None
    plant_note: str = ""
    search: SearchRecord | None = None
    gains_file: str | None = None

    def to_json(self) -> dict[str, Json]:
        head: dict[str, Json] = {"run_id": self.run_id}
        if self.search is not None:
            head.update(self.search.to_json())
        else:
            head["gains_file"] = self.gains_file
        return plain({**head, "spec": self.spec, "spec_file": self.spec_file,
                      "versions": self.versions, "backend": self.backend,
                      "check": list(self.check),
                      "scenarios": [s.to_json() for s in self.scenarios],
                      "controllers": [c.to_json() for c in self.controllers],
                      "search_start": self.search_start, "plant_note": self.plant_note})

    @classmethod
    def from_json(cls, data: Mapping[str, Json]) -> RunSummary:
        """A summary read back; ``data`` has the shapes `tuner.records.runs` checks."""
        return cls(data.get("run_id", ""), data["spec"],
                   tuple(ScenarioLayout.from_json(s) for s in data["scenarios"]),
                   tuple(RecordedController.from_json(c) for c in data["controllers"]),
                   data.get("spec_file"), dict(data.get("versions") or {}),
                   data.get("backend", "numpy"), tuple(data.get("check") or ()),
                   data.get("search_start"), data.get("plant_note") or "",
                   SearchRecord.from_json(data) if "nfev" in data else None,
                   data.get("gains_file"))
