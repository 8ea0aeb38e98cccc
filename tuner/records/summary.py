"""What a report needs from a run, written into its records; and a run rebuilt from them.

``tuner tune`` and ``tuner evaluate`` add to ``summary.json`` (`tuner.records.run_summary`):

- ``scenarios``: per scenario its name, duration (s) and every signal the metrics
  read (``kind`` response or input, its unit, the window start in s, scale, band,
  input limits, the trace column of its reference, its bounds and its envelope);
- per controller: its trace files, its search ranges, for fuzzy loops every set's
  shape parameters and the rule table, and for PID loops their margins and the file of
  their frequency responses (`write_frequency`);
- ``search_start``: the fuzzy loops where the search began (a tuning run only);

and write ``metrics.csv``, every report metric of every controller with ``inf``
(never reached) and ``nan`` (undefined) spelt out, which ``summary.json`` both
writes as ``null``. ``tuner.records.runs`` reads them back for ``tuner report``; ``load_run``
rebuilds a run's problem and tuned controller from its records.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from tuner.analysis.frequency import LoopResponses, loop_quantities, plants_of
from tuner.analysis.linear import frequency_grid
from tuner.controllers.pid import PIDLoop
from tuner.plants.contract import output_names, units as signal_units
from tuner.controllers.fuzzy.loop import VARIABLES, FuzzyLoop
from tuner.errors import SpecError
from tuner.problem.outcome import Outcome
from tuner.problem.problem import Problem
from tuner.problem.build import build
from tuner.records.filenames import file_stems
from tuner.records.runs import METRICS_HEADER
from tuner.records.folder import plain, write_csv, write_text, write_traces
from tuner.records.run_summary import (FREQUENCY_HEADER, FrequencyRecord, LoopMarginRecord,
                                       RecordedController, RunSummary, ScenarioLayout,
                                       SearchRange, SearchRecord, SignalLayout)
from tuner.spec import Spec, load_text, read_gains_file

__all__ = ["run_summary", "write_metrics", "write_noise", "write_outcome_traces",
           "write_frequency", "load_run", "NOISE_HEADER"]

#: Columns of ``noise.csv`` (`write_noise`): one row per scenario, random signal and time.
NOISE_HEADER = ["scenario", "signal", "kind", "t", "value"]

# --- writing --------------------------------------------------------------------------


def run_summary(problem: Problem, outcomes: list[Outcome], traces: list[list[Path]],
                run_dir: Path, *, spec_file: str | None, versions: dict[str, str],
                check: list[str], search: SearchRecord | None = None,
                gains_file: str | None = None,
                frequencies: list[FrequencyRecord] | None = None) -> RunSummary:
    """The `RunSummary` of a run that scored ``outcomes`` (a search's when ``search`` is
    given, else an evaluation's of ``gains_file``).

    ``plant_note`` is the plant's ``report_note`` (e.g. that its parameters are
    assumed), which every report that uses the plant prints as a paragraph with the
    marks of `tuner.report.document` (``*word*``, ``**word**``, ```code```; no other markup).

    Parameters
    ----------
    problem
        The run's problem (its scenarios and bounds are the report's).
    outcomes
        The controllers, each with the problem it was evaluated on.
    traces
        Per outcome, its trace file per scenario (as ``write_outcome_traces`` returns).
    run_dir
        The run directory; trace paths are recorded relative to it.
    spec_file, versions, check
        The spec file as given (resolved), the package versions, the feasibility findings.
    search, gains_file
        How the search went, or the gains file evaluated.
    frequencies
        Per outcome, its margins (as ``write_frequency`` returns); None: not recorded.
    """
    controllers = tuple(
        RecordedController(
            outcome.evaluation(),
            {sc.name: str(path.relative_to(run_dir))
             for sc, path in zip(problem.scenarios, paths)},
            {p.name: SearchRange(p.low, p.high, p.log) for p in outcome.problem.space.parameters},
            fuzzy_records(outcome.problem, outcome.values), loop_records(outcome.problem),
            frequency)
        for outcome, paths, frequency in zip(outcomes, traces,
                                             frequencies or [None] * len(outcomes)))
    start = {"fuzzy": fuzzy_records(problem, problem.values)} if search is not None else None
    return RunSummary(run_dir.name, problem.name, _layout(problem), controllers, spec_file,
                      versions, problem.backend, tuple(check), start,
                      getattr(problem.plant, "report_note", ""), search, gains_file)


def _layout(problem: Problem) -> tuple[ScenarioLayout, ...]:
    bounds: dict[tuple[str, str], dict[str, float]] = {}
    for c in problem.constraints:
        bounds.setdefault((c.scenario, c.signal), {})[c.metric] = c.bound
    dt = problem.controller.dt
    out = []
    for sc in problem.scenarios:
        signals = []
        for (scenario, signal), ch in problem.channels().items():
            if scenario != sc.name:
                continue
            units = signal_units(problem.plant, "input" if ch.kind == "input" else "output")
            common = dict(signal=signal, unit=units[ch.column],
                          bounds=bounds.get((scenario, signal), {}))
            if ch.kind == "input":
                signals.append(SignalLayout(kind="input", limits=tuple(ch.limits), **common))
            else:
                reference = (None if ch.reference is None
                             else f"{problem.controller.measured[ch.reference]}_ref")
                signals.append(SignalLayout(kind="response", window_start=ch.window.start * dt,
                                            scale=ch.scale, band=ch.band, reference=reference,
                                            envelope=ch.envelope, **common))
        out.append(ScenarioLayout(sc.name, sc.duration, tuple(signals)))
    return tuple(out)


def loop_records(problem: Problem) -> dict[str, dict[str, Any]]:
    """Per loop, what its structure is beyond its parameters: the type, the signal it
    measures, its sample time (s) and output limits (output units), and for a PID its
    form, parallel derivative filter (s) and fixed setpoint weights (None: tuned); for a
    fuzzy loop its form (PD-like, PD+I, PI-like) and inference (Mamdani, Sugeno)."""
    out: dict[str, dict[str, Any]] = {}
    for loop, measured in zip(problem.controller.loops, problem.controller.measured):
        entry: dict[str, Any] = {"measures": measured, "dt": loop.dt,
                                 "output_limits": list(loop.output_limits)}
        if isinstance(loop, FuzzyLoop):
            entry.update(type="flc", mode=loop.structure.mode, inference=loop.system.kind)
        else:
            entry.update(type="pid", form=loop.form, derivative_filter=loop.derivative_filter,
                         b=loop.b, c=loop.c)
        out[loop.name] = plain(entry, keep_infinite=True)
    return out


def fuzzy_records(problem: Problem, values: dict[str, float]) -> dict[str, Any]:
    """Per fuzzy loop: each variable's sets (shape parameters on [-1, 1]) and the rules.

    A variable is ``{shape, labels, parameters, open_left, open_right}`` with
    ``parameters[k][i]`` the k-th shape parameter of set i (``a, b, c`` of a
    triangle, ``a, b, c, d`` of a trapezoid, ``mean, sigma`` of a Gaussian); a
    Sugeno output is ``{shape: singleton, labels, parameters: [z]}``. ``rules[i][j]``
    is the output set fired by set i of e and set j of de (-1: no rule).
    """
    out = {}
    for loop in problem.controller.loops:
        if not isinstance(loop, FuzzyLoop):
            continue
        n, system = loop.name, loop.system
        parts = loop.one_candidate(values)
        variables = {}
        for var, partition in zip(VARIABLES, (system.first, system.second, system.output)):
            if var == "out" and system.kind == "sugeno":
                variables[var] = {"shape": "singleton", "labels": list(partition.labels),
                                  "parameters": [parts["singletons"].tolist()]}
                continue
            shape = partition.parameters(parts["centres"][var], parts["spreads"][var])
            variables[var] = {"shape": partition.shape, "labels": list(partition.labels),
                              "parameters": [np.asarray(row).tolist() for row in shape],
                              "open_left": partition.open_left.tolist(),
                              "open_right": partition.open_right.tolist()}
        table = parts["table"]
        out[n] = {"variables": variables, "rules": table.tolist(),
                  "tuned_rules": [list(cell) for cell in loop.structure.tuned_rules]}
    return plain(out)


def write_metrics(path: Path, outcomes: list[Outcome]) -> None:
    """``metrics.csv``: one row per controller, scenario, signal and metric."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(METRICS_HEADER)
    for o in outcomes:
        for (scenario, signal, metric), value in o.assessment.metrics.items():
            writer.writerow((o.label, scenario, signal, metric, repr(float(value[0]))))
    write_text(path, buffer.getvalue())


def write_outcome_traces(outcome: Outcome, folder: Path, tag: str) -> list[Path]:
    """One CSV per scenario of ``outcome``, ``<tag>_<scenario's file stem>.csv``
    (`tuner.records.filenames`): time, every state, every input, every output the plant
    defines apart from its states, every reference."""
    problem = outcome.problem
    paths = []
    k = outcome.trace.x.shape[0] // problem.n_scenarios
    plant = problem.plant
    dt = problem.controller.dt
    stems = file_stems(sc.name for sc in problem.scenarios)
    for s, (sc, stem) in enumerate(zip(problem.scenarios, stems)):
        row = s * k
        end = int(round(sc.duration / dt)) + 1
        columns = {name: outcome.trace.x[row, :end, i]
                   for i, name in enumerate(plant.state_names)}
        columns.update({name: outcome.trace.u[row, :end, i]
                        for i, name in enumerate(plant.input_names)})
        if outcome.trace.y is not None:
            columns.update({name: outcome.trace.y[row, :end, i]
                            for i, name in enumerate(output_names(plant))})
        columns.update({f"{name}_ref": outcome.trace.r[row, :end, i]
                        for i, name in enumerate(problem.controller.measured)})
        path = folder / f"{tag}_{stem}.csv"
        write_traces(path, outcome.trace.t[:end], columns)
        paths.append(path)
    return paths


def write_frequency(outcome: Outcome, folder: Path, tag: str, run_dir: Path,
                    points: int = 400) -> FrequencyRecord:
    """The margins of ``outcome``'s PID loops, with their frequency responses on ``points``
    frequencies written to ``<folder>/<tag>.csv`` (`FREQUENCY_HEADER`; the path is
    recorded relative to ``run_dir``).

    On the plant linearised at ``stability.state``, each loop broken at its output with
    the others closed: the quantities the spec's ``frequency:`` bounds read
    (``tuner.analysis.frequency.loop_quantities``, one account of them). No margins, and
    why, when a loop is fuzzy, the plant has no equilibrium there, or the closed loop is
    unstable.
    """
    problem, values = outcome.problem, outcome.values
    if not all(isinstance(loop, PIDLoop) for loop in problem.controller.loops):
        return FrequencyRecord(reason="not available: fuzzy loop")
    try:
        responses = LoopResponses.of(problem, values, plants_of(problem), np.zeros(1, int))
    except SpecError as exc:
        return FrequencyRecord(reason=f"not available: {exc.message}")
    quantities = {name: q[0] for name, q in loop_quantities(responses).items()}
    if np.isnan(quantities["disk_margin"]).all():
        return FrequencyRecord(reason="undefined (closed loop unstable)")
    w = frequency_grid(problem.controller.dt, points)
    on_grid = {name: r[0] for name, r in responses.responses(w[None, :], w).items()}
    loops = [loop.name for loop in responses.loops]
    rows = [[loop, float(w[i]), float(on_grid["L"][i, j].real), float(on_grid["L"][i, j].imag),
             float(abs(on_grid["S"][i, j])), float(abs(on_grid["T"][i, j])),
             float(abs(on_grid["R"][i, j]))]
            for j, loop in enumerate(loops) for i in range(w.size)]
    path = folder / f"{tag}.csv"
    write_csv(path, list(FREQUENCY_HEADER), rows)
    unstable = responses.open_loop_unstable()[0]
    margins = tuple(
        LoopMarginRecord(loop, problem.controller.measured[j], *(
            float(quantities[name][j]) for name in (
                "gain_margin", "phase_crossover", "phase_margin", "crossover", "disk_margin",
                "sensitivity_peak", "complementary_peak", "bandwidth")), int(unstable[j]))
        for j, loop in enumerate(loops))
    return FrequencyRecord(margins, str(path.relative_to(run_dir)))


def write_noise(path: Path, problem: Problem) -> bool:
    """``noise.csv``, the realisation every candidate was judged on (values written
    exactly): per scenario, the noise added to each noisy measured signal at each sample
    (kind ``measurement``), and each disturbance with a random part as applied, held over
    the RK4 step from ``t`` (kind ``disturbance``). Nothing (False) when nothing is random."""
    schedule = problem.schedule
    dt = problem.controller.dt
    substeps = schedule.disturbances.shape[1]
    measured = problem.controller.measured
    rows: list[list[Any]] = []
    for s, sc in enumerate(problem.scenarios):
        end = int(round(sc.duration / dt)) + 1
        for signal in dict.fromkeys(measured):
            noise = schedule.noise[:end, s, measured.index(signal)]
            if noise.any():
                rows += [[sc.name, signal, "measurement", float(t), float(v)]
                         for t, v in zip(schedule.t[:end], noise)]
        t_sub = (schedule.t[:end - 1, None] + np.arange(substeps) * (dt / substeps)).ravel()
        for i, name in enumerate(problem.plant.disturbance_names):
            if name in sc.disturbances and sc.disturbances[name].noise:
                values = schedule.disturbances[:end - 1, :, s, i].ravel()
                rows += [[sc.name, name, "disturbance", float(t), float(v)]
                         for t, v in zip(t_sub, values)]
    if rows:
        write_csv(path, NOISE_HEADER, rows)
    return bool(rows)


# --- reading --------------------------------------------------------------------------


def load_run(run: Path) -> tuple[Spec, Problem, dict[str, float]]:
    """A run's spec and problem, rebuilt from its spec file as given (``input.yaml``), and every
    parameter of its tuned controller (``gains.yaml`` over the spec's values).

    The spec's relative paths (baseline gains) resolve against the original spec
    file that ``summary.json`` names.
    """
    try:
        summary = json.loads((run / "summary.json").read_text())
        text = (run / "input.yaml").read_text()
    except (OSError, ValueError):
        raise SpecError(str(run), "not a run directory (no summary.json and input.yaml)") from None
    source = Path(summary["spec_file"]) if summary.get("spec_file") else None
    spec = load_text(text, source=source)
    problem = build(spec)
    return spec, problem, {**problem.values,
                     **read_gains_file(run / "gains.yaml", tuple(problem.values))}

