"""tuner's Python API: what the command line does, as functions.

>>> import tuner
>>> spec = tuner.load_spec("configs/balancing_robot_pid.yaml")
>>> result = tuner.tune(spec, budget=200, seed=1)            # doctest: +SKIP
>>> result.fun, result.gains["tilt.kp"]                       # doctest: +SKIP
>>> result.loops["tilt"].as_control()                          # doctest: +SKIP
TransferFunction(..., dt=0.01)

Every function takes a loaded spec (`load_spec`: a file, or a mapping shaped like the
YAML). Bad input raises `tuner.errors.SpecError` (a YAML path and a message); the command
line turns it into one line and exit status 2. The command line (`tuner.cli`) calls these
functions and prints what they return.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import control
import numpy as np
import yaml

from tuner import optimisers, plants
from tuner.analysis.linear import closed_loop_system, linearise as linearise_at
from tuner.analysis.linear import operating_point, operating_state
from tuner.baselines import METHODS
from tuner.baselines.record import Written
from tuner.commands.baseline import run as run_baseline
from tuner.commands.linearise import analyse
from tuner.commands.pareto import Front, pareto_search, write_front
from tuner.commands.robust import RobustResult, controllers_of, run_robust
from tuner.commands.spec_reference import render
from tuner.commands.linearise import format_text, write as write_analysis
from tuner.commands.tune import (Generation, Infeasible, NotStarted, TunedLoop, TuneResult, run,
                                 start_run, write_records, write_spec)
from tuner.commands.verdict import ScenarioVerdict, verdict
from tuner.commands.export import FORMATS as EXPORT_FORMATS, PRECISIONS, write_export
from tuner.controllers.fuzzy.fis import write_fis
from tuner.controllers.fuzzy.loop import FuzzyLoop
from tuner.controllers.pid import PIDLoop
from tuner.errors import SpecError
from tuner.objectives.metrics import METRICS
from tuner.problem.build import build
from tuner.model.evaluation import Evaluation
from tuner.problem.outcome import evaluate_outcome
from tuner.commands import plant_check
from tuner.commands.plant_check import PlantCheck
from tuner.plants.plugins import declared_ids, load_plugins
from tuner.problem.problem import Problem
from tuner.records.checkpoint import resume as resume_journal
from tuner.records.executors import WorkerLost, override
from tuner.records.folder import (clear_records, deferred_signals, open_run, output_file,
                                  run_records, write_text)
from tuner.records.summary import load_run
from tuner.registry import descriptions
from tuner.report.pages import format_value, write_report
from tuner.spec import LOOP_TYPES, Spec, json_schema, load, load_text, read_gains_file
from tuner.spec.files import read_transfer_file
from tuner.spec.matrices import plant_document
from tuner.spec.settings import EXECUTORS, ExecutorSpec

__all__ = ["load_spec", "build_problem", "tune", "resume", "evaluate", "check", "check_plants",
           "linearise", "baseline", "robust", "pareto", "report", "export_fis", "export",
           "control_loops", "describe", "schema", "load_plugins", "format_value", "Evaluation", "ExecutorChoice", "Generation",
           "Infeasible", "Linearised", "NotStarted", "ParetoRun", "PlantCheck", "RobustRun",
           "TuneResult", "TunedLoop", "WorkerLost", "Written"]


@dataclass(frozen=True)
class ExecutorChoice:
    """Where the simulations run, over the spec's ``simulation.executor``: a name
    (``serial``, ``processes``, ``dask``; None keeps the spec's), worker processes and a dask
    scheduler address (None: the spec's, or the chosen executor's default)."""

    name: str | None = None
    workers: int | None = None
    address: str | None = None

def load_spec(source: str | os.PathLike[str] | Mapping[str, Any] | Spec) -> Spec:
    """A spec, read and checked: from a YAML file, or from a mapping shaped like one.

    Relative paths in a mapping (gains files, ``.fis`` files) resolve against the
    working directory; in a file, against the file's folder. A `Spec` is returned as
    it is. In a mapping, ``plant`` may be a python-control ``StateSpace`` or
    ``TransferFunction`` (continuous or discrete), or ``{"system": sys,
    "input_limits": ...}``: a linear plant with the system's signal names
    (``tuner.spec.matrices``).

    Raises
    ------
    tuner.errors.SpecError
        If the spec is not valid (the message names the YAML path).
    """
    if isinstance(source, Spec):
        return source
    if isinstance(source, Mapping):
        document = dict(source)
        if "plant" in document:  # a python-control system becomes its plain data
            document["plant"] = plant_document(document["plant"])
        try:
            text = yaml.safe_dump(document, sort_keys=False)
        except yaml.YAMLError as exc:
            raise SpecError("spec", f"not plain data (numbers, text, lists, mappings): "
                                    f"{type(exc).__name__}") from None
        return load_text(text)
    return load(Path(source))


def build_problem(spec: Spec | str | os.PathLike[str] | Mapping[str, Any]) -> Problem:
    """The problem a spec poses: plant, controller, scenarios, objective and search space."""
    return build(load_spec(spec))


def tune(spec: Spec | str | os.PathLike[str] | Mapping[str, Any], *, budget: int | None = None,
         seed: int | None = None, optimiser: str | None = None,
         executor: str | ExecutorChoice | ExecutorSpec | None = None,
         out: str | os.PathLike[str] | None = None,
         callback: Callable[[Generation], None] | None = None,
         start: str | os.PathLike[str] | Mapping[str, float] | None = None,
         check: bool = True, baselines: bool = True, report: bool = True, force: bool = False,
         quiet: bool = True, log: Callable[[str], None] | None = None,
         detail: Callable[[str], None] | None = None,
         status: Callable[[str], None] | None = None, command: str | None = None) -> TuneResult:
    """Tune the spec's controller and write the run's records (and report) into ``out``.

    Parameters
    ----------
    spec
        A spec, or what `load_spec` reads.
    budget, seed, optimiser
        Replace the spec's ``optimiser.budget`` (simulations), ``seed`` and
        ``optimiser.name`` (None keeps them).
    executor
        ``serial``, ``processes``, ``dask``, an `ExecutorChoice` over the spec's, or an
        `ExecutorSpec` (default: the spec's).
    out
        The run folder (default ``results/<name>-<time>``). It must hold no run's
        records unless ``force``, which replaces tuner's own files there.
    callback
        Called after every recorded generation with a `Generation` (best loss and gains
        so far).
    start
        Start the search from these gains (a gains file or a mapping), e.g. a baseline's.
    check
        Run the feasibility check first and refuse (`Infeasible`) a spec it proves
        infeasible.
    baselines, report
        Design the spec's ``baselines.report`` methods; write ``report.md``/``.html``.
    quiet
        Draw no progress line on a terminal's stderr.
    log, detail, status
        Receive, while it works, the lines the command line prints (the feasibility
        verdict, the search's settings), the check's findings, and what is running now
        (default: none).
    command
        The command line the records name (default ``tuner.tune(<spec>)``).

    Returns
    -------
    TuneResult
        ``x, fun, nfev, nit, success, message`` as scipy names them, ``gains``,
        ``evaluation``, ``run_dir``, ``loops`` (``.as_control()``) and what the records hold.

    Raises
    ------
    tuner.errors.SpecError
        Bad input, a folder that holds another run, an unknown optimiser.
    Infeasible
        The feasibility check proved that no controller can meet the spec.
    NotStarted
        A signal came before the first generation was recorded (a ``KeyboardInterrupt``).
    WorkerLost
        A worker process died twice; the checkpoint in ``run_dir`` is intact.
    """
    started = time.perf_counter()

    def tune_in(folder: Path, loaded: Spec) -> TuneResult:
        problem = build(loaded)
        if start is not None:
            problem = _start_from(problem, start)
        journal = start_run(loaded, problem, folder, seed=seed, budget=budget,
                            optimiser=optimiser, check=check, log=log or _silent,
                            detail=detail or _silent, status=status or _silent)
        return run(loaded, problem, journal, folder, executor=_executor(loaded, executor),
                   command=command or f"tuner.tune({loaded.source or loaded.name})",
                   spec_file=str(spec) if isinstance(spec, (str, os.PathLike)) else str(
                       loaded.source or loaded.name),
                   started=started, quiet=quiet, log=log or _silent, watch=callback,
                   baselines=baselines, report=report)

    if out is None:
        loaded = load_spec(spec)
        with open_run(None, loaded.name) as folder:
            return tune_in(folder, loaded)
    inputs = tuple(Path(p) for p in (spec, start) if isinstance(p, (str, os.PathLike)))
    with open_run(Path(out)) as folder:   # a folder in use or holding a run is refused first
        _fresh(folder, force, inputs)
        return tune_in(folder, load_spec(spec))


def resume(run_dir: str | os.PathLike[str], *,
           executor: str | ExecutorChoice | ExecutorSpec | None = None,
           callback: Callable[[Generation], None] | None = None, quiet: bool = True,
           log: Callable[[str], None] | None = None, command: str | None = None) -> TuneResult:
    """Continue the interrupted run in ``run_dir`` from its checkpoint, as it started
    (spec text, seed, budget, optimiser): the replayed generations give the same search.

    Raises
    ------
    tuner.errors.SpecError
        If ``run_dir`` holds no intact checkpoint or is in use.
    """
    started = time.perf_counter()
    with open_run(Path(run_dir), option="--resume", create=False) as folder:
        spec, problem, journal = resume_journal(folder)
        n = journal.generations
        (log or _silent)(f"resuming: the checkpoint replays {n} generation{'s' * (n != 1)} "
                         f"({journal.replayed} simulations); the search goes on from there")
        return run(spec, problem, journal, folder, executor=_executor(spec, executor),
                   command=command or f"tuner.resume({folder})",
                   spec_file=journal.start.source or spec.name, started=started,
                   quiet=quiet, log=log or _silent, watch=callback)


def evaluate(spec: Spec | str | os.PathLike[str] | Mapping[str, Any],
             gains: str | os.PathLike[str] | Mapping[str, float], *, label: str | None = None,
             out: str | os.PathLike[str] | None = None, records: bool = False,
             force: bool = False) -> Evaluation:
    """Score a controller (every searched gain given) on every scenario of the spec.

    With ``records`` (or an ``out``), the run's records and report go into ``out``
    (default ``results/<name>-eval-<time>``), as ``tuner evaluate`` writes them; the
    evaluation's ``run_dir`` names the folder.

    Raises
    ------
    tuner.errors.SpecError
        Bad input, a gain missing or unknown.
    """
    spec = load_spec(spec)
    problem = build(spec)
    values = _gains(problem, gains, required=True)
    name = label or (Path(gains).stem if not isinstance(gains, Mapping) else "evaluated")
    outcome = evaluate_outcome(problem, {**problem.values, **values}, name)
    if not records and out is None:
        return outcome.evaluation()
    given = () if isinstance(gains, Mapping) else (Path(gains),)
    inputs = given + ((spec.source,) if spec.source else ())
    with open_run(Path(out) if out is not None else None, f"{spec.name}-eval") as folder:
        _fresh(folder, force, inputs)
        with deferred_signals():
            write_records(spec, problem, folder, [outcome], [], None, "",
                          gains_file=None if isinstance(gains, Mapping) else str(gains))
        write_report([folder], folder)
    return dataclasses.replace(outcome.evaluation(), run_dir=folder)


def check(spec: Spec | str | os.PathLike[str] | Mapping[str, Any]) -> list[ScenarioVerdict]:
    """Can any controller within the actuator limits meet each scenario? (``tuner check``)

    Each `ScenarioVerdict` is ``feasible`` (a controller meets it in simulation),
    ``infeasible`` (a certificate that none can) or neither, with its findings.
    """
    spec = load_spec(spec)
    return verdict(spec, build(spec), full=True)


@dataclass(frozen=True)
class Linearised:
    """The linearisation at an operating point, and with gains the sampled closed loop.

    Attributes
    ----------
    plant
        Continuous ``dx' = A dx + [B E] [du; dd]``, ``dy = C dx + [D 0] [du; dd]`` with
        named states, inputs (then disturbances) and the loops' measured outputs.
    closed_loop
        The sampled closed loop of every PID loop (from the references' deviations to the
        measurements), or None without gains or with a fuzzy loop.
    analysis
        Everything ``tuner linearise`` prints (plain data): matrices, eigenvalues, and
        with gains the closed-loop poles, each loop's margins and the stability check.
    """

    plant: control.StateSpace
    closed_loop: control.StateSpace | None
    analysis: dict[str, Any]

    @property
    def text(self) -> str:
        """The analysis as ``tuner linearise`` prints it."""
        return format_text(self.analysis)


def check_plants(plant_ids: Sequence[str] = (), seed: int = 0) -> list[PlantCheck]:
    """Check plant classes against the plant contract, as ``tuner check-plant`` does.

    Parameters
    ----------
    plant_ids
        The plants to check (default: every plant the loaded ``--plugin`` targets declare,
        `load_plugins`).
    seed
        Seed of the random point the Jacobians are checked at.

    Raises
    ------
    SpecError
        One line saying what is wrong with the first plant that fails (or that there is
        no plant to check).
    """
    ids = list(plant_ids) or list(declared_ids())
    if not ids:
        raise SpecError("check-plant", "name the plant ids to check, or --plugin files "
                                       "declaring them")
    return [plant_check.check(plant_id, seed) for plant_id in ids]


def linearise(target: Spec | str | os.PathLike[str] | Mapping[str, Any],
              gains: str | os.PathLike[str] | Mapping[str, float] | None = None, *,
              state: Mapping[str, float] | None = None, scenario: str | None = None,
              out: str | os.PathLike[str] | None = None) -> Linearised:
    """The plant linearised at an operating state (the spec's ``stability.state``, else 0,
    updated by ``state``; a ``scenario``'s initial state and parameters if named) and, with
    ``gains`` (or a run folder's tuned gains, or a spec that tunes nothing), the closed
    loop, its poles and margins. ``out`` writes the analysis there (YAML; ``.json``: JSON)."""
    file = output_file(Path(out), "--out") if out is not None else None
    _, problem, values = _controller(target, gains)
    x, plant = operating_point(problem, dict(state or {}), scenario)
    lin = linearise_at(problem, x, plant)
    zeros = np.zeros((lin.C.shape[0], lin.E.shape[1]))
    system = control.ss(lin.A, np.hstack([lin.B, lin.E]), lin.C, np.hstack([lin.D, zeros]),
                        states=list(lin.state_names),
                        inputs=list(lin.input_names + lin.disturbance_names),
                        outputs=list(lin.output_names))
    closed = None
    if values is not None and all(isinstance(l, PIDLoop) for l in problem.controller.loops):
        closed = closed_loop_system(problem, values, lin)
    result = Linearised(system, closed, analyse(problem, x, values, plant))
    if file is not None:
        write_analysis(file, result.analysis)
    return result


def baseline(target: Spec | str | os.PathLike[str] | Mapping[str, Any], method: str, *,
             gains: str | os.PathLike[str] | Mapping[str, float] | None = None,
             state: Mapping[str, float] | None = None, out: str | os.PathLike[str] | None = None,
             command: str | None = None) -> Written:
    """Design one baseline (``zn``, ``relay``, ``convex``, ``lqr``; ``tuner list``) from the
    spec's start values (or ``gains``; or a run folder's tuned gains) at an operating state,
    and write its records into ``out`` (default ``results/<name>-<method>-<time>``)."""
    spec, problem, values = _controller(target, gains)
    x = operating_state(problem, dict(state or {}))
    where = Path(out) if out is not None else None
    with open_run(where, f"{problem.name}-{method}") as folder:
        return run_baseline(problem, method, values or dict(problem.values), x, folder,
                            command or f"tuner.baseline({spec.source or spec.name}, {method})",
                            spec.baselines)


@dataclass(frozen=True)
class RobustRun:
    """Controllers simulated on plants drawn from the spec's uncertainty.

    Attributes
    ----------
    results
        One per controller: the spec's baseline and compared ones, then the target's.
    samples
        Plants drawn.
    run_dir
        Where the records went.
    """

    results: tuple[RobustResult, ...]
    samples: int
    run_dir: Path


def robust(target: str | os.PathLike[str], *, gains: str | os.PathLike[str] | None = None,
           samples: int | None = None, out: str | os.PathLike[str] | None = None) -> RobustRun:
    """``tuner robust``: a run folder's tuned controller (records go into the run and its
    report gains the fractions), or a spec file's with ``gains``, on ``samples`` plants
    (default the spec's ``uncertainty.samples``)."""
    spec, problem, controllers, folder = controllers_of(Path(target),
                                                        Path(gains) if gains else None)
    samples = samples if samples is not None else (
        spec.uncertainty.samples if spec.uncertainty else 0)
    where = Path(out) if out is not None else folder
    with open_run(where, f"{problem.name}-robust") as folder:
        results, folder = run_robust(spec, problem, controllers, samples, folder)
        if folder == Path(target):   # into the run: its report shows the fractions too
            write_report([folder], folder)
    return RobustRun(tuple(results), samples, folder)


@dataclass(frozen=True)
class ParetoRun:
    """``tuner pareto``: the non-dominated feasible front of the spec's two costs.

    Attributes
    ----------
    front
        Its points (costs, unit-cube points) and what was evaluated.
    picks
        Pick name (``knee``, the two ends, ``point_<i>``) -> row of the front.
    run_dir
        Where the records went (``gains/<pick>.yaml`` among them).
    """

    front: Front
    picks: dict[str, int]
    run_dir: Path


def pareto(spec: Spec | str | os.PathLike[str] | Mapping[str, Any], *, budget: int | None = None,
           popsize: int = 40, seed: int | None = None, pick: int = 0,
           out: str | os.PathLike[str] | None = None, force: bool = False,
           command: str | None = None) -> ParetoRun:
    """NSGA-II over the spec's ``objective.pareto`` costs, its constraints kept as
    constraints; ``pick`` more points spread along the front get gains files too."""
    started = time.perf_counter()
    spec = load_spec(spec)
    problem = build(spec)
    seed = spec.seed if seed is None else seed
    budget = spec.optimiser.budget if budget is None else budget
    inputs = (spec.source,) if spec.source else ()
    with open_run(Path(out) if out is not None else None, f"{spec.name}-pareto") as folder:
        _fresh(folder, force, inputs)
        front = pareto_search(problem, spec.pareto, budget, popsize, seed)
        record = {"run_id": folder.name, "seed": seed, "budget": budget, "popsize": popsize,
                  "wall_time_s": round(time.perf_counter() - started, 3)}
        with deferred_signals():
            write_spec(spec, folder)
            picks = write_front(problem, spec.pareto, front, folder, pick, record,
                                f"`{command or f'tuner.pareto({spec.source or spec.name})'}` "
                                f"(nsga2, seed {seed}, {front.nfev} simulations)")
    return ParetoRun(front, picks, folder)


def report(runs: list[str | os.PathLike[str]], out: str | os.PathLike[str] | None = None) -> Path:
    """Write ``report.md`` and ``report.html`` of one run (into it, by default) or a
    comparison of several (by default into ``results/comparison-<time>``); returns the
    HTML page."""
    folders = [Path(r) for r in runs]
    target = Path(out) if out is not None else folders[0] if len(folders) == 1 else None
    with open_run(target, "comparison") as folder:
        return write_report(folders, folder)


def export_fis(run: str | os.PathLike[str],
               out: str | os.PathLike[str] | None = None) -> list[Path]:
    """Each fuzzy loop of a run's tuned controller as a MATLAB ``.fis`` file, into ``out``
    (default ``<run>/export``)."""
    folder = Path(run)
    _, problem, values = load_run(folder)
    loops = [loop for loop in problem.controller.loops if isinstance(loop, FuzzyLoop)]
    if not loops:
        raise SpecError(str(folder), "the run's controller has no fuzzy loop to export")
    written = []
    with open_run(Path(out) if out is not None else folder / "export") as target:
        for loop in loops:
            path = target / f"{loop.name}.fis"
            write_text(path, write_fis(loop, values, f"{problem.name}_{loop.name}"))
            written.append(path)
    return written


def export(run: str | os.PathLike[str], format: str = "fis", *, precision: str = "double",
           out: str | os.PathLike[str] | None = None) -> list[Path]:
    """A run's tuned controller as files to deploy, into ``out`` (default ``<run>/export``);
    the paths written (`tuner.commands.export`, [Exports](export.md)).

    Parameters
    ----------
    run
        The run folder.
    format
        ``fis`` (each fuzzy loop as a MATLAB ``.fis`` file, `export_fis`), ``c``
        (``tuner_controller.h`` / ``.c``, ``test_vectors.csv``, ``test_main.c``), ``matlab``
        (``tuner_controller.m``: the PID loops as ``pid`` / ``pidstd`` objects and the
        mixing) or ``control`` (``tuner_control.yaml``: the PID loops' discrete transfer
        functions and parallel gains, a gains file too; `control_loops` reads it).
    precision
        ``double`` or ``float``: the C code's ``tuner_real``.

    Raises
    ------
    tuner.errors.SpecError
        Not a run folder; a format or precision tuner does not write; ``matlab`` or
        ``control`` for a controller without a PID loop.
    """
    if format == "fis":
        return export_fis(run, out)
    if format not in EXPORT_FORMATS:
        raise SpecError("--format", f"{format!r} is not one of {', '.join(EXPORT_FORMATS)}")
    if precision not in PRECISIONS:
        raise SpecError("--precision", f"{precision!r} is not one of {', '.join(PRECISIONS)}")
    folder = Path(run)
    _, problem, values = load_run(folder)
    with open_run(Path(out) if out is not None else folder / "export") as target:
        try:
            return write_export(problem, values, format, target, precision)
        except ValueError as error:
            raise SpecError("--format", str(error)) from None


def control_loops(path: str | os.PathLike[str]
                  ) -> dict[str, tuple[control.TransferFunction, control.TransferFunction]]:
    """Per PID loop of a ``tuner export --format control`` file, its discrete ``C(z)`` and
    ``C_r(z)`` as python-control transfer functions (``dt`` set), the loop's output being
    ``u = C_r(z) r - C(z) y`` while its limits are inactive.

    Raises
    ------
    tuner.errors.SpecError
        When the file is no such export.
    """
    loops = {}
    for name, t in read_transfer_file(Path(path)).items():
        loops[name] = (control.tf(t.numerator, t.denominator, t.dt, name=f"{name}_C"),
                       control.tf(t.reference_numerator, t.reference_denominator, t.dt,
                                  name=f"{name}_Cr"))
    return loops


def describe() -> dict[str, dict[str, str]]:
    """What tuner knows, by section: plants, loop types, optimisers, baselines, executors,
    metrics."""
    return {
        "plants": plants.describe(),
        "controllers (loop types)": descriptions(LOOP_TYPES),
        "optimisers": optimisers.describe(),
        "baselines (tuner baseline --method)": descriptions(METHODS),
        "executors (--executor)": descriptions(EXECUTORS),
        "metrics": {name: f"[{info.unit}] {info.description}" for name, info in METRICS.items()},
    }


def schema(markdown: bool = False) -> str:
    """The spec's declared schema as JSON Schema text, or as the Markdown reference."""
    return render(json_schema()) if markdown else json.dumps(json_schema(), indent=2) + "\n"


# --- internals --------------------------------------------------------------------------

def _controller(target: Spec | str | os.PathLike[str] | Mapping[str, Any],
                gains: str | os.PathLike[str] | Mapping[str, float] | None) -> tuple[
        Spec, Problem, dict[str, float] | None]:
    """The spec, its problem and the controller to analyse: a run folder's, ``gains`` on
    the spec's, or the spec's own values when it tunes nothing (None otherwise)."""
    if isinstance(target, (str, os.PathLike)) and Path(target).is_dir():
        spec, problem, values = load_run(Path(target))
    else:
        spec = load_spec(target)
        problem = build(spec)
        values = dict(problem.values) if problem.space.dim == 0 else None
    if gains is not None:
        values = {**problem.values, **_gains(problem, gains)}
    return spec, problem, values

def _silent(line: str) -> None:
    """A log that keeps the lines to itself."""


def _executor(spec: Spec, executor: str | ExecutorChoice | ExecutorSpec | None) -> ExecutorSpec:
    if isinstance(executor, ExecutorSpec):
        return executor
    choice = ExecutorChoice(executor) if isinstance(executor, str) else (
        executor or ExecutorChoice())
    return override(spec.optimiser.executor, choice.name, choice.workers, choice.address)


def _gains(problem: Problem, gains: str | os.PathLike[str] | Mapping[str, float],
           required: bool = False) -> dict[str, float]:
    """A gains file or mapping, checked against the problem's parameters."""
    source = gains if isinstance(gains, Mapping) else Path(gains)
    return read_gains_file(source, tuple(problem.values),
                           required=problem.space.names if required else ())


def _start_from(problem: Problem, start: str | os.PathLike[str] | Mapping[str, float]) -> Problem:
    """The problem with its search starting from ``start`` (inside the bounds)."""
    gains = _gains(problem, start, required=True)
    where = "start" if isinstance(start, Mapping) else str(start)
    for p in problem.space.parameters:
        if p.name in gains and not p.low <= gains[p.name] <= p.high:
            raise SpecError(f"{where}: {p.name}", f"{gains[p.name]:g} is outside its bounds "
                                                  f"[{p.low:g}, {p.high:g}]")
    return dataclasses.replace(problem, space=problem.space.starting_at(gains))


def _fresh(out: Path, force: bool, inputs: tuple[Path, ...]) -> None:
    """Make ``out`` hold no run's records: refuse (SpecError) unless ``force``, which
    removes tuner's own records (but never the run's ``inputs``)."""
    held = run_records(out)
    if held and not force:
        raise SpecError("--out", f"{out} holds the records of a run ({', '.join(held)}); "
                                 "choose another folder, or --force to replace them")
    if held:
        clear_records(out, keep=inputs)
