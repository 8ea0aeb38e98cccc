"""A run's records read back for its report: checked field by field, every path inside the run.

``tuner report`` and ``tuner compare`` read only these records (``summary.json``,
``metrics.csv``, the traces); ``tuner.records.summary`` writes them.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Union

import numpy as np

from tuner.errors import SpecError
from tuner.objectives.envelope import Envelope
from tuner.records.folder import read_journal
from tuner.records.run_summary import (FREQUENCY_HEADER, RecordedController, RunSummary,
                                       ScenarioLayout)
from tuner.spec.safe_yaml import parse

__all__ = ["ControllerRecord", "RunRecord", "Comparison", "read_run", "compare_runs",
           "same_controller"]

#: The header of ``metrics.csv``.
METRICS_HEADER = ("controller", "scenario", "signal", "metric", "value")


@dataclass(frozen=True, eq=False)
class ControllerRecord:
    """One controller of a run, as recorded.

    Attributes
    ----------
    label
        Its label, unique within a comparison.
    run
        The run it comes from.
    summary
        Its entry in ``summary.json``.
    metrics
        ``(scenario, signal, metric) -> value`` in the metric's unit (inf, nan kept).
    traces
        Per scenario, every trace column (time ``t`` in s, states, inputs,
        ``<signal>_ref``) by name.
    frequency
        Per PID loop with margins, its frequency responses by column of
        `tuner.records.run_summary.FREQUENCY_HEADER` (``w`` in rad/s) but ``loop``.
    """

    label: str
    run: "RunRecord"
    summary: RecordedController
    metrics: dict[tuple[str, str, str], float]
    traces: dict[str, dict[str, np.ndarray]]
    frequency: dict[str, dict[str, np.ndarray]] = dataclasses.field(default_factory=dict)

    def failed_at(self, scenario: str) -> float | None:
        """When it fell in ``scenario``, s (None if it stayed up)."""
        return self.summary.evaluation.failed_at[scenario]


@dataclass(frozen=True, eq=False)
class RunRecord:
    """A run directory read back: ``summary.json``, the history, the resolved spec, and
    ``robust.json`` when ``tuner robust RUN`` has checked it (else None);
    ``torn_history``: the last line of ``history.jsonl`` was torn and is left out."""

    path: Path
    summary: RunSummary
    description: str
    history: tuple[dict[str, Any], ...]
    robust: dict[str, Any] | None
    torn_history: bool = False

    @property
    def name(self) -> str:
        """The spec's name."""
        return self.summary.spec

    @property
    def scenarios(self) -> tuple[ScenarioLayout, ...]:
        return self.summary.scenarios


@dataclass(frozen=True)
class Comparison:
    """Controllers of one or more runs, to set side by side on the first run's scenarios.

    A controller recorded in several runs (the same loops and parameters, under any
    labels) is one column; ``columns`` maps each ``(run folder, recorded label)`` to its
    column, the place in ``controllers``.
    """

    runs: tuple[RunRecord, ...]
    controllers: tuple[ControllerRecord, ...]
    columns: dict[tuple[Path, str], int]

    def tuned(self, run: RunRecord) -> int:
        """The column of ``run``'s tuned controller (the last it records)."""
        return self.columns[(run.path, run.summary.controllers[-1].label)]

    @property
    def scenarios(self) -> tuple[ScenarioLayout, ...]:
        """The first run's scenarios: names, durations, signals and bounds."""
        return self.runs[0].scenarios

    def fuzzy_versions(self) -> dict[str, list[tuple[str, dict[str, Any], int | None]]]:
        """Per fuzzy loop: ``(label, record, index)`` of each version of it to draw.

        The search's start in each run comes first (index None), then each
        controller with that loop (index: its place in ``controllers``).
        """
        out: dict[str, list[tuple[str, dict[str, Any], int | None]]] = {}
        for run in self.runs:
            start = (run.summary.search_start or {}).get("fuzzy", {})
            label = "search start" + (f" ({run.name})" if len(self.runs) > 1 else "")
            for loop, record in start.items():
                out.setdefault(loop, []).append((label, record, None))
        for index, c in enumerate(self.controllers):
            for loop, record in c.summary.fuzzy.items():
                out.setdefault(loop, []).append((c.label, record, index))
        return out


def read_run(path: Path) -> RunRecord:
    """Read a run directory's records, checked against the shapes the report reads.

    A torn last line of ``history.jsonl`` (a write cut short: the journal is
    append-only) is left out, and ``torn_history`` says so. Anything else that is
    missing, torn or of the wrong shape is a SpecError naming its file.
    """
    if not (path / "summary.json").is_file() and not (path / "spec.yaml").is_file():
        raise SpecError(str(path), "not a run directory (no summary.json and spec.yaml)")
    summary = _read_json(path / "summary.json")
    if isinstance(summary, dict) and "scenarios" not in summary:
        raise SpecError(str(path / "summary.json"), "written by an older tuner without "
                                                    "report records; run it again")
    _check(summary, _SUMMARY, path / "summary.json", "")
    _check_consistent(summary, path / "summary.json")
    spec = parse(_read_text(path / "spec.yaml"), str(path / "spec.yaml"))
    _check(spec, {"description": _Optional(_Nullable(str))}, path / "spec.yaml", "")
    history, torn = _read_history(path / "history.jsonl")
    robust_file = path / "robust.json"
    robust = _read_json(robust_file) if robust_file.is_file() else None
    if robust is not None:
        _check(robust, _ROBUST, robust_file, "")
    return RunRecord(path, RunSummary.from_json(summary), spec.get("description") or "",
                     history, robust, torn)


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(str(path), "missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(str(path), f"cannot read: {type(exc).__name__}") from None


def _read_json(path: Path) -> object:
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise SpecError(str(path), f"not valid JSON (line {exc.lineno}, column {exc.colno})") \
            from None
    except RecursionError:
        raise SpecError(str(path), "nested too deeply") from None


def _read_history(path: Path) -> tuple[tuple[dict[str, Any], ...], bool]:
    """``history.jsonl``'s entries (`tuner.records.folder.read_journal`), each checked to have the
    shape the report reads, and whether a torn last line was left out."""
    entries, torn = read_journal(path)
    for n, entry in enumerate(entries, 1):
        _check(entry, _HISTORY_ENTRY, path, f"line {n}")
    return tuple(entries), torn


# --- the shapes of the records, as the report reads them ------------------------------
@dataclass(frozen=True)
class _Map:
    """A JSON object of any keys, each value of shape ``values``."""

    values: "Shape"


@dataclass(frozen=True)
class _Nullable:
    """``null`` or ``shape``."""

    shape: "Shape"


@dataclass(frozen=True)
class _Optional:
    """A key that may be absent; if present, of ``shape``."""

    shape: "Shape"


@dataclass(frozen=True)
class _OneOf:
    """One of these values."""

    values: tuple[str | bool, ...]


@dataclass(frozen=True)
class _Where:
    """``shape``, and ``test`` holds of it (``what`` says what it means)."""

    shape: "Shape"
    test: Callable[[Any], bool]
    what: str


@dataclass(frozen=True)
class _ByKey:
    """An object whose shape depends on the value of its ``key``."""

    key: str
    shapes: dict[str | bool, "Shape"]


#: ``str``, ``bool``, ``int``, ``float`` (any finite number, |x| < 1e300), ``object``
#: (anything), a list ``[shape]``, a fixed-length list ``(shape, ...)``, an object
#: ``{key: shape}`` (more keys allowed), or one of the classes above.
Shape = Union[type, list, tuple, dict, _Map, _Nullable, _Optional, _OneOf, _Where, _ByKey]

_TYPES = {str: "text", bool: "true or false", int: "an integer", float: "a finite number",
          object: "anything"}


def _check(value: object, shape: Shape, file: Path, where: str) -> None:
    """SpecError naming ``file`` and the dotted ``where`` in it unless ``value`` has ``shape``."""
    def fail(what: str) -> SpecError:
        return SpecError(str(file), f"{where}: expected {what}" if where else f"expected {what}")

    if isinstance(shape, _Nullable):
        if value is not None:
            _check(value, shape.shape, file, where)
    elif isinstance(shape, _Optional):
        _check(value, shape.shape, file, where)
    elif isinstance(shape, _OneOf):
        if not any(value == v and type(value) is type(v) for v in shape.values):
            raise fail("one of " + ", ".join(map(str, shape.values)))
    elif isinstance(shape, _Where):
        _check(value, shape.shape, file, where)
        if not shape.test(value):
            raise fail(shape.what)
    elif isinstance(shape, _ByKey):
        _check(value, {shape.key: _OneOf(tuple(shape.shapes))}, file, where)
        _check(value, shape.shapes[value[shape.key]], file, where)  # type: ignore[index]
    elif isinstance(shape, type):
        if not _is(value, shape):
            raise fail(_TYPES[shape])
    elif isinstance(shape, (list, tuple)):
        if not isinstance(value, list) or (isinstance(shape, tuple)
                                           and len(value) != len(shape)):
            raise fail(f"a list of {len(shape)}" if isinstance(shape, tuple) else "a list")
        for i, item in enumerate(value):
            _check(item, shape[i] if isinstance(shape, tuple) else shape[0], file,
                   f"{where}[{i}]")
    else:
        if not isinstance(value, dict):
            raise fail("an object")
        items = ([(k, shape.values) for k in value] if isinstance(shape, _Map)
                 else list(shape.items()))
        for key, inner in items:
            inside = f"{where}.{_short(key)}" if where else _short(key)
            if key in value:
                _check(value[key], inner, file, inside)
            elif not isinstance(inner, _Optional):
                raise SpecError(str(file), f"{inside}: missing")


def _is(value: object, kind: type) -> bool:
    if kind is object:
        return True
    if kind is float:
        return (isinstance(value, (int, float)) and not isinstance(value, bool)
                and abs(value) < 1e300)  # also false for nan
    return isinstance(value, kind) and (kind is bool or not isinstance(value, bool))


def _short(text: str) -> str:
    """``text`` as it is if it is short and plain, else quoted and cut to 60 characters
    (an error message echoes no more)."""
    if len(text) <= 60 and text.isprintable() and "'" not in text:
        return text
    return repr(text if len(text) <= 60 else text[:57] + "...")


_NONEMPTY = "a non-empty list"
_SET_PARAMETERS = {"triangle": 3, "trapezoid": 4, "gaussian": 2, "singleton": 1}


def _sets_agree(v: dict[str, Any]) -> bool:
    """Whether a fuzzy variable has its shape's parameters for every label (and, but for
    singletons, open_left and open_right)."""
    n = len(v["labels"])
    sides = () if v["shape"] == "singleton" else ("open_left", "open_right")
    return (len(v["parameters"]) == _SET_PARAMETERS[v["shape"]]
            and all(len(row) == n for row in v["parameters"])
            and all(len(v.get(side, ())) == n for side in sides))


def _rules_agree(f: dict[str, Any]) -> bool:
    """Whether a fuzzy loop has a rule (an output set, or -1) per set of e and de."""
    e, de, out = (len(f["variables"][v]["labels"]) for v in ("e", "de", "out"))
    return len(f["rules"]) == e and all(len(row) == de and all(-1 <= k < out for k in row)
                                        for row in f["rules"])


_VARIABLE = _Where({"shape": _OneOf(tuple(_SET_PARAMETERS)),
                    "labels": _Where([str], bool, _NONEMPTY), "parameters": [[float]],
                    "open_left": _Optional([bool]), "open_right": _Optional([bool])},
                   _sets_agree, "the shape's parameters for every label")
_FUZZY = _Where({"variables": {"e": _VARIABLE, "de": _VARIABLE, "out": _VARIABLE},
                 "rules": [[int]]}, _rules_agree, "a rule (or -1) per set of e and de")
def _envelope_holds(e: dict[str, Any]) -> bool:
    """Whether recorded envelope sides and size make an `Envelope`."""
    try:
        Envelope(tuple(map(tuple, e["upper"])), tuple(map(tuple, e["lower"])), e["size"])
    except ValueError:
        return False
    return True


_ENVELOPE = _Where({"upper": [(float, float)], "lower": [(float, float)], "size": float},
                   _envelope_holds, "an envelope: sides of two or more points in time order, "
                                    "lower below upper, a positive size")
_SIGNAL = {"signal": str, "unit": _Optional(_Nullable(str)), "bounds": _Map(float)}
_CHANNEL = _ByKey("kind", {
    "response": {**_SIGNAL, "window_start": float, "scale": _Nullable(float), "band": float,
                 "reference": _Nullable(str), "envelope": _Optional(_ENVELOPE)},
    "input": {**_SIGNAL, "limits": (_Nullable(float), _Nullable(float))}})
_MARGINS = {"loop": str, "signal": str, "open_loop_unstable": int,
            **{key: _Nullable(float) for key in (
                "gain_margin_db", "phase_crossover", "phase_margin_deg", "gain_crossover",
                "disk_margin", "peak_sensitivity", "peak_complementary", "bandwidth")}}
_FREQUENCY = _Where({"loops": [_MARGINS], "file": _Nullable(str), "reason": _Nullable(str)},
                    lambda f: (f["reason"] is None) == (f["file"] is not None),
                    "a file of responses, or a reason (not both)")
_CONTROLLER = {"label": str, "feasible": bool, "loss": _Nullable(float),
               "cost": _Optional(_Nullable(float)), "fell": _Optional(bool),
               "failed_at": _Map(_Nullable(float)), "parameters": _Map(float),
               "metrics": _Optional(_Map(_Map(_Map(_Nullable(float))))),
               "constraints": [{"scenario": str, "signal": str, "metric": str,
                                "bound": _Nullable(float), "value": _Nullable(float),
                                "margin": _Nullable(float),
                                "relative_margin": _Optional(_Nullable(float)), "pass": bool}],
               "traces": _Map(str),
               "search_ranges": _Map({"low": float, "high": float, "log": bool}),
               "fuzzy": _Map(_FUZZY), "loops": _Optional(_Map(_Map(object))),
               "frequency": _Optional(_Nullable(_FREQUENCY))}
_BASELINE = _ByKey("scored", {
    True: {"method": _Optional(str), "label": str, "lines": [str], "stability": [str],
           "gains_file": str, "command": str},
    False: {"method": _Optional(str), "label": str, "command": _Optional(str),
            "lines": _Optional([str]), "reason": str}})
_LQR = _Where(_Map(_Nullable(_Where(object, lambda v: isinstance(v, str) or _is(v, float),
                                    "a number or text"))),
              lambda r: "ratio" not in r or all(_is(r.get(k), float) or r.get(k) is None
                                                for k in ("cost", "lqr_bound", "ratio")),
              "cost, lqr_bound and ratio, numbers or null")
_SUMMARY = {
    "spec": str,
    "scenarios": _Where([{"name": str, "duration": _Where(float, lambda v: v > 0,
                                                          "a positive number"),
                          "signals": [_CHANNEL]}], bool, _NONEMPTY),
    "controllers": _Where([_CONTROLLER], bool, _NONEMPTY),
    "search_start": _Optional(_Nullable({"fuzzy": _Map(_FUZZY)})),
    "plant_note": _Optional(_Nullable(str)),
    "spec_file": _Optional(_Nullable(str)), "versions": _Optional(_Map(str)),
    "backend": _Optional(str), "gains_file": _Optional(_Nullable(str)),
    "check": _Optional(_Nullable([str])),
    "stability": _Optional(_Nullable({"lines": [str], "stable": _Optional(_Nullable(bool))})),
    "lqr": _Optional(_Nullable(_Map(_LQR))),
    "baselines": _Optional(_Nullable([_BASELINE])),
    # how the run went (a search's runs; an evaluation records its run_id and gains file)
    "run_id": _Optional(str), "optimiser": _Optional(str), "seed": _Optional(int),
    "budget": _Optional(int), "nfev": _Optional(int), "nit": _Optional(int),
    "message": _Optional(str), "interrupted": _Optional(bool), "missing": _Optional([str]),
    "first_feasible": _Optional(_Nullable({"simulations": int, "wall_time_s": float})),
    "wall_time_s": _Optional(float)}
_HISTORY_ENTRY = {"simulations": int, "best_loss": float, "best_feasible": bool,
                  "stage": _Optional(int)}
_ROBUST = {"samples": int, "seed": int, "parameters": _Map(object),
           "controllers": _Where([{"label": str, "fraction_feasible": float,
                                   "fraction_fell": float,
                                   "constraints": [{"scenario": str, "signal": str,
                                                    "metric": str, "fraction_met": float}]}],
                                 bool, _NONEMPTY)}


def _check_consistent(summary: dict[str, Any], file: Path) -> None:
    """What the shapes cannot say: every controller has a fall time and a trace file
    inside the run folder for every scenario, and its frequency responses' file is inside
    it too."""
    names = [sc["name"] for sc in summary["scenarios"]]
    for i, c in enumerate(summary["controllers"]):
        for key in ("failed_at", "traces"):
            missing = [n for n in names if n not in c[key]]
            if missing:
                raise SpecError(str(file), f"controllers[{i}].{key}: no entry for scenario "
                                           f"{_short(missing[0])}")
        inside = [(f"controllers[{i}].traces", c["traces"][name]) for name in names]
        if (c.get("frequency") or {}).get("file") is not None:
            inside.append((f"controllers[{i}].frequency.file", c["frequency"]["file"]))
        for where, record in inside:
            if "\0" in record or not (file.parent / record).resolve().is_relative_to(
                    file.parent.resolve()):
                raise SpecError(str(file), f"{where}: {_short(record)} is not inside the "
                                           "run folder")


def _controllers(run: RunRecord,
                 scenarios: tuple[ScenarioLayout, ...]) -> list[ControllerRecord]:
    """The run's controllers with their metrics and traces (each with the columns of
    ``scenarios``' signals); SpecError naming the file that is missing or malformed."""
    file = run.path / "metrics.csv"
    metrics: dict[str, dict[tuple[str, str, str], float]] = {}
    rows = list(csv.reader(io.StringIO(_read_text(file), newline="")))
    if not rows or tuple(rows[0]) != METRICS_HEADER:
        raise SpecError(str(file), "line 1: expected the header " + ",".join(METRICS_HEADER))
    for n, row in enumerate(rows[1:], 2):
        try:
            controller, scenario, signal, metric, value = row
            metrics.setdefault(controller, {})[(scenario, signal, metric)] = float(value)
        except ValueError:
            raise SpecError(str(file), f"line {n}: expected {len(METRICS_HEADER)} fields, "
                                       "the last a number") from None
    signals = {sc.name: ["t"] + [ch.signal for ch in sc.signals] for sc in scenarios}
    return [ControllerRecord(entry.label, run, entry, metrics.get(entry.label, {}),
                             {scenario: _read_trace(run.path / entry.traces[scenario], columns)
                              for scenario, columns in signals.items()},
                             _read_frequency(run.path, entry))
            for entry in run.summary.controllers]


def _read_frequency(folder: Path, entry: RecordedController) -> dict[str, dict[str, np.ndarray]]:
    """A controller's frequency responses (`FREQUENCY_HEADER`) by loop, none without a
    file; SpecError naming the file unless it has the header and, for every loop with
    margins, at least two rows of numbers (finite positive frequencies, increasing)."""
    if entry.frequency is None or entry.frequency.file is None:
        return {}
    path = folder / entry.frequency.file
    rows = list(csv.reader(io.StringIO(_read_text(path), newline="")))
    if not rows or tuple(rows[0]) != FREQUENCY_HEADER:
        raise SpecError(str(path), "line 1: expected the header " + ",".join(FREQUENCY_HEADER))
    columns: dict[str, list[list[float]]] = {}
    for n, row in enumerate(rows[1:], 2):
        try:
            loop, *numbers = row
            if len(numbers) != len(FREQUENCY_HEADER) - 1:
                raise ValueError
            columns.setdefault(loop, []).append([float(v) for v in numbers])
        except ValueError:
            raise SpecError(str(path), f"line {n}: expected a loop and "
                                       f"{len(FREQUENCY_HEADER) - 1} numbers") from None
    out = {}
    for m in entry.frequency.loops:
        data = np.array(columns.get(m.loop, []))
        if (data.shape[0] < 2 or not np.all(np.isfinite(data[:, 0]) & (data[:, 0] > 0))
                or np.any(np.diff(data[:, 0]) <= 0)):
            raise SpecError(str(path), f"loop {_short(m.loop)}: expected at least two rows, "
                                       "at increasing positive frequencies")
        out[m.loop] = {name: data[:, k] for k, name in enumerate(FREQUENCY_HEADER[1:])}
    return out


def _read_trace(path: Path, columns: list[str]) -> dict[str, np.ndarray]:
    """A trace CSV's columns by name: a header, then rows of as many numbers (inf and
    nan allowed, finite ones below 1e300 in magnitude); SpecError naming the file unless
    it holds at least one row and every one of ``columns``."""
    lines = _read_text(path).splitlines()
    header = lines[0].split(",") if lines else []
    try:
        data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    except ValueError:
        raise SpecError(str(path), "expected rows of numbers below the header") from None
    if data.ndim != 2 or data.shape[1] != len(header) or len(set(header)) != len(header):
        raise SpecError(str(path), "expected a header of distinct names and at least one "
                                   "row, each with a number per name")
    if np.any(np.isfinite(data) & (np.abs(data) >= 1e300)):
        raise SpecError(str(path), "expected numbers below 1e300 in magnitude (or inf, nan)")
    missing = [name for name in columns if name not in header]
    if missing:
        raise SpecError(str(path), f"no column {_short(missing[0])}")
    return {name: data[:, i] for i, name in enumerate(header)}


def compare_runs(paths: list[Path]) -> Comparison:
    """Read runs and merge their controllers; every run must have the same scenarios.

    A controller is one column however many runs carry it, under whatever labels: two
    records are one controller when they have the same parameters, each value equal to
    1e-12 relative (`same_controller`). Its column takes the first record's traces and
    joins its labels, ``a = b``. A label that two columns carry gets its run's spec
    name appended, or the run folder's name when those runs share a spec.
    """
    runs = tuple(read_run(Path(p)) for p in paths)
    names = [sc.name for sc in runs[0].scenarios]
    for run in runs[1:]:
        if [sc.name for sc in run.scenarios] != names:
            raise SpecError(str(run.path), "expected the same scenarios as "
                            f"{runs[0].path}, in order: {', '.join(names)}")
    groups: list[list[ControllerRecord]] = []
    for run in runs:
        for c in _controllers(run, runs[0].scenarios):
            group = next((g for g in groups if same_controller(g[0].summary, c.summary)), None)
            if group is None:
                groups.append([c])
            else:
                group.append(c)
    columns = {}
    controllers = []
    for index, group in enumerate(groups):
        labels = []
        for c in group:
            columns[(c.run.path, c.label)] = index
            clashing = [k for g in groups if g is not group for k in g if k.label == c.label]
            if clashing:  # by its spec's name, or by its run's folder for the same spec
                one_per_spec = all(k.run.name != c.run.name for k in clashing)
                labels.append(f"{c.label} ({c.run.name if one_per_spec else c.run.path.name})")
            else:
                labels.append(c.label)
        controllers.append(dataclasses.replace(group[0],
                                               label=" = ".join(dict.fromkeys(labels))))
    return Comparison(runs, tuple(controllers), columns)


def same_controller(a: RecordedController, b: RecordedController) -> bool:
    """Whether two controller records (entries of ``summary.json``) are one controller:
    the same loops (parameter names; the same structure, ``loops``, where both records
    have it; for fuzzy loops the same sets' shapes and labels and the same rule tables)
    and every parameter and set position equal to 1e-12 relative."""
    return (_close(a.evaluation.gains, b.evaluation.gains)
            and _close(a.fuzzy, b.fuzzy)
            and (not a.loops or not b.loops or _close(a.loops, b.loops)))


def _close(a: object, b: object) -> bool:
    """Whether two pieces of record data are equal, numbers to 1e-12 relative."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(map(_close, a, b))
    if isinstance(a, float) or isinstance(b, float):
        return (isinstance(a, (int, float)) and isinstance(b, (int, float))
                and math.isclose(a, b, rel_tol=1e-12))
    return a == b and type(a) is type(b)
