"""One tuning run: search, keep the best on disk as it goes, write the records.

Every generation appends a line to ``history.jsonl`` and rewrites ``best.yaml``
(the best gains so far), so an interrupted run (Ctrl-C, SIGTERM) keeps its best
result; the records are then written for that best-so-far. With a `Journal` it
also rewrites the resumable ``checkpoint.json`` (see `tuner.records.checkpoint`). A
generation's three records are written with signals held back, so they agree.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Literal

import control
import numpy as np
import yaml

from tuner.analysis.stability import stability_record
from tuner.baselines.compared import baseline_outcomes
from tuner.baselines.lqr import cost_ratios
from tuner.commands.verdict import verdict
from tuner.controllers.fuzzy.loop import FuzzyLoop
from tuner.controllers.pid import PIDLoop
from tuner.errors import SpecError
from tuner.model.space import Space
from tuner.objectives.specs import INFEASIBLE
from tuner.optimisers import NEEDS_PROBLEM, OPTIMISERS, OptimizeResult, get_optimiser
from tuner.model.evaluation import Evaluation
from tuner.problem.outcome import Outcome, evaluate_outcome
from tuner.problem.problem import Problem
from tuner.problem.references import reference_outcomes
from tuner.progress import Progress, moment
from tuner.records.checkpoint import CHECKPOINT, Journal, RunStart
from tuner.records.executors import Executor, WorkerLost, open_executor
from tuner.records.filenames import file_stems
from tuner.records.folder import (SIGN_CONVENTION, Interrupted, append_history, deferred_signals,
                                  package_versions, plain, read_history, signal_number, write_gains,
                                  write_json, write_text)
from tuner.records.run_summary import (BaselineEntry, FirstFeasible, RunSummary, SearchRecord,
                                       StabilityRecord)
from tuner.records.summary import (run_summary, write_frequency, write_metrics, write_noise,
                                   write_outcome_traces)
from tuner.report.pages import write_report
from tuner.spec import Spec, StageSpec, option_names
from tuner.spec.settings import ExecutorSpec

__all__ = ["Generation", "SearchResult", "search", "TuneResult", "TunedLoop", "Infeasible",
           "NotStarted",
           "start_run", "run", "first_feasible", "write_records", "write_spec", "trace_tags"]


@dataclass(frozen=True)
class Generation:
    """The search after one recorded generation (what ``tuner.tune``'s callback sees).

    Attributes
    ----------
    generation
        Generations (iterations) done, counted over every stage.
    simulations
        Simulations (candidates) done.
    best_loss
        The best loss so far (below ``INFEASIBLE`` once a candidate meets the spec).
    feasible
        Whether the best so far meets every constraint (with the search margin).
    gains
        Every controller parameter of the best so far.
    """

    generation: int
    simulations: int
    best_loss: float
    feasible: bool
    gains: dict[str, float]

@dataclass(frozen=True)
class SearchResult:
    """What a search found."""

    best: dict[str, float]
    result: OptimizeResult
    wall_time_s: float
    interrupted: int | None
    """The signal that stopped the search (SIGINT, SIGTERM), or None if it ran out its budget."""


def search(problem: Problem, run_dir: Path, budget: int, seed: int, optimiser: str,
           options: dict[str, Any], quiet: bool, executor: Executor | None = None,
           journal: Journal | None = None, stages: tuple[StageSpec, ...] = (),
           watch: Callable[[Generation], None] | None = None) -> SearchResult:
    """Search the problem's space, journaling each generation into ``run_dir``.

    With ``stages`` (the spec's ``optimiser.stages``) the budget is split into stages, each
    searching some parameters from the best values found so far (the start of
    each stage is evaluated, so a later stage never loses what an earlier found).
    A progress line goes to stderr when it is a terminal and ``quiet`` is false.
    ``executor`` simulates the batches (default: in this process); ``journal``
    checkpoints every generation, and replays the calls of a resumed run; ``watch``
    sees every recorded generation.
    """
    if problem.space.dim == 0:
        raise SpecError("controller", "nothing to tune: no parameter has bounds")
    minimize = get_optimiser(optimiser)
    rng = np.random.default_rng(seed)
    history = run_dir / "history.jsonl"
    executor = executor or Executor()
    resumed = journal.generations if journal else 0
    start = time.perf_counter() - (journal.wall_time_s if journal else 0.0)
    current = {**problem.values, **_decoded(problem.space, problem.space.start())}
    stages = stages or (StageSpec(1.0, None),)
    done = {"nfev": 0, "nit": 0}
    progress = Progress(budget, quiet)
    result = None
    #: the running stage's space and last reported result (what best.yaml holds)
    latest: dict[str, Any] = {"sub": None, "result": None}
    interrupted = None
    try:
        for index, stage in enumerate(stages):
            sub = _stage_space(problem.space, stage, current, index)
            stage_problem = dataclasses.replace(
                problem, space=sub, values={k: v for k, v in current.items()
                                            if k not in sub.names})
            share = (budget - done["nfev"] if index == len(stages) - 1
                     else round(stage.share * budget))

            def callback(r: OptimizeResult, sub: Space = sub, index: int = index) -> None:
                generation = done["nit"] + r.nit
                if generation <= resumed:  # replayed: already in history.jsonl
                    latest.update(sub=sub, result=r)
                    return
                with deferred_signals():   # the history line, best.yaml and checkpoint agree
                    best = {**current, **_decoded(sub, r.x)}
                    feasible = bool(r.fun < INFEASIBLE)
                    append_history(history, {"generation": generation, "stage": index,
                                             "simulations": done["nfev"] + r.nfev,
                                             "best_loss": r.fun, "best_feasible": feasible,
                                             "wall_time_s": time.perf_counter() - start})
                    write_gains(run_dir / "best.yaml", best,
                                f"best so far after {done['nfev'] + r.nfev} simulations "
                                f"(loss {r.fun:.6g})\n" + SIGN_CONVENTION,
                                problem.controller.parallel_equivalents(best))
                    if journal:
                        journal.save(generation, time.perf_counter() - start)
                    latest.update(sub=sub, result=r)
                progress.update(done["nfev"] + r.nfev, r.fun, feasible)
                if watch is not None:
                    watch(Generation(generation, done["nfev"] + r.nfev, float(r.fun), feasible,
                                     best))
                moment(f"generation={generation}")

            objective = executor.objective(stage_problem)
            if journal:
                objective = journal.wrap(objective)
            extra = {"problem": stage_problem} if optimiser in NEEDS_PROBLEM else {}
            try:
                result = minimize(objective, sub.dim, max(share, 1), rng, x0=sub.start(),
                                  callback=callback, steps=sub.steps(), **extra, **options)
            except TypeError as exc:
                raise SpecError("optimiser.options", str(exc)) from None
            with deferred_signals():   # the stage's result is folded in whole
                latest.update(sub=None, result=None)
                current.update(_decoded(sub, result.x))
                done["nfev"] += result.nfev
                done["nit"] += result.nit
        progress.finish()
    except KeyboardInterrupt as exc:
        interrupted = signal_number(exc)
        if journal:
            journal.save(journal.generations, time.perf_counter() - start)
        if latest["result"] is not None:   # the running stage's best so far
            r = latest["result"]
            current.update(_decoded(latest["sub"], r.x))
            done["nfev"] += r.nfev
            done["nit"] += r.nit
            result = r
        if result is None:   # not one generation reported: nothing found yet
            raise
        result = dataclasses.replace(result, message="interrupted")
    finally:
        progress.close()
    if journal:
        journal.save(journal.generations, time.perf_counter() - start)
    result = dataclasses.replace(result, nfev=done["nfev"], nit=done["nit"])
    return SearchResult(current, result, time.perf_counter() - start, interrupted)


def first_feasible(history: Path) -> FirstFeasible | None:
    """Simulations and wall time (s) when the best first met every constraint, from
    ``history.jsonl`` (None if it never did)."""
    for entry in read_history(history):
        if entry["best_feasible"]:
            return FirstFeasible(entry["simulations"], round(entry["wall_time_s"], 3))
    return None


def _decoded(space: Space, z: np.ndarray) -> dict[str, float]:
    return {k: float(v[0]) for k, v in space.decode(np.asarray(z)[None, :]).items()}


def _stage_space(space: Space, stage: StageSpec, current: dict[str, float], index: int) -> Space:
    """The stage's parameters, each starting from its current best value."""
    chosen = [p for p in space.parameters if stage.parameters is None
              or any(fnmatch.fnmatchcase(p.name, pattern) for pattern in stage.parameters)]
    if not chosen:
        raise SpecError(f"optimiser.stages[{index}].parameters",
                        "matches no tunable parameter")
    return Space(tuple(dataclasses.replace(p, initial=current[p.name]) for p in chosen))


def write_records(spec: Spec, problem: Problem, run_dir: Path, outcomes: list[Outcome],
                  check_lines: list[str], gains: dict[str, float] | None, header: str,
                  spec_text: str | None = None, search: SearchRecord | None = None,
                  gains_file: str | None = None) -> RunSummary:
    """``spec.yaml``, ``gains.yaml``, ``traces/``, ``frequency/`` (each controller's PID
    loops' frequency responses), ``metrics.csv``, ``noise.csv`` (when a sensor is noisy),
    then ``summary.json`` (returned), from which
    ``tuner.report.pages.write_report`` writes the report.

    ``spec_text`` is the spec's YAML as the run used it (``write_spec``); ``search`` how
    a tuning run went, ``gains_file`` the gains an evaluation scored."""
    write_spec(spec, run_dir, spec_text)
    if gains is not None:
        write_gains(run_dir / "gains.yaml", gains, header + "\n" + SIGN_CONVENTION,
                    problem.controller.parallel_equivalents(gains))
    tags = trace_tags([o.label for o in outcomes])
    traces = [write_outcome_traces(o, run_dir / "traces", tag) for o, tag in zip(outcomes, tags)]
    frequencies = [write_frequency(o, run_dir / "frequency", tag, run_dir)
                   for o, tag in zip(outcomes, tags)]
    write_metrics(run_dir / "metrics.csv", outcomes)
    write_noise(run_dir / "noise.csv", problem)
    summary = run_summary(problem, outcomes, traces, run_dir,
                          spec_file=str(spec.source.resolve()) if spec.source else None,
                          versions=package_versions(), check=check_lines, search=search,
                          gains_file=gains_file, frequencies=frequencies)
    write_json(run_dir / "summary.json", summary.to_json())
    return summary


def write_spec(spec: Spec, run_dir: Path, text: str | None = None) -> None:
    """``spec.yaml`` (the resolved spec) and ``input.yaml`` (the spec file as given).

    ``text`` is the spec's YAML as the run used it (a tuning run's, from its
    checkpoint); None reads the spec file now.
    """
    resolved = plain(dataclasses.asdict(spec), keep_infinite=True)
    write_text(run_dir / "spec.yaml", yaml.safe_dump(resolved, sort_keys=False))
    if text is not None:
        write_text(run_dir / "input.yaml", text)
    elif spec.source is not None:
        write_text(run_dir / "input.yaml", spec.source.read_text())


def trace_tags(labels: list[str]) -> list[str]:
    """A distinct file-name tag per label: the `tuner.records.filenames` stem of its words before
    `` (`` (``paper (A)``, ``paper (B)``, ``Paper`` -> ``paper``, ``paper-2``, ``paper-3``)."""
    return file_stems(text.split(" (")[0] for text in labels)


@dataclass(frozen=True)
class TunedLoop:
    """One loop of a tuned controller.

    Attributes
    ----------
    loop
        The loop as tuner runs it (``PIDLoop`` or ``FuzzyLoop``).
    gains
        Its parameters, by their names in the controller (``tilt.kp``, ...).
    """

    loop: PIDLoop | FuzzyLoop
    gains: dict[str, float]

    def as_control(self, path: Literal["feedback", "reference"] = "feedback"
                   ) -> control.TransferFunction:
        """The PID loop's ``C(z)`` as a discrete python-control transfer function
        (``dt`` set), its limits inactive, in any form (``PIDLoop.parallel``).

        The loop's output is ``u = C_r(z) r - C(z) y``: ``path="feedback"`` gives ``C``
        (``PIDLoop.transfer``, the map from the error when ``b = c = 1``, and the
        controller every linear analysis closes the loop with), ``path="reference"``
        gives ``C_r`` (``PIDLoop.reference_transfer``, kp and kd weighted by b and c).
        Its response from rest equals the loop's own steps while the error starts at 0
        (the loop's derivative starts from its first measurement).

        Raises
        ------
        TypeError
            For a fuzzy loop, which has no transfer function.
        ValueError
            For a ``path`` other than ``feedback`` and ``reference``.
        """
        if not isinstance(self.loop, PIDLoop):
            raise TypeError(f"loop {self.loop.name!r} is a fuzzy loop: it has no transfer "
                            "function")
        if path not in ("feedback", "reference"):
            raise ValueError(f"path is 'feedback' or 'reference', not {path!r}")
        numerator, denominator = (self.loop.transfer if path == "feedback"
                                  else self.loop.reference_transfer)(self.gains)
        lead = denominator[0]   # (tf + dt), made 1 so the coefficients read as usual
        source = "e" if path == "feedback" else "r"
        return control.tf(numerator / lead, denominator / lead, self.loop.dt,
                          inputs=f"{self.loop.name}_{source}", outputs=f"{self.loop.name}_u",
                          name=self.loop.name)


@dataclass(frozen=True)
class TuneResult:
    """What ``tuner.tune`` found, in scipy's vocabulary and tuner's.

    Attributes
    ----------
    x
        The tuned values of the searched parameters, in ``names`` order (their units).
    names
        The searched parameters (``problem.space.names``).
    fun
        The loss of the tuned controller as the search scored it (with the search margin).
    nfev, nit
        Simulations and generations (iterations) the search used.
    success
        Whether the optimiser's own convergence test ended the search (False when the
        budget ran out or a signal ended it, as in scipy).
    message
        Why the search ended.
    gains
        Every controller parameter of the tuned controller.
    evaluation
        The tuned controller scored against the spec's bounds as written.
    run_dir
        The run folder with its records.
    loops
        Loop name -> `TunedLoop` (``.as_control()`` for a PID loop).
    baselines
        Per ``baselines.report`` method: its record entry (label, lines, gains file or
        reason), as ``summary.json`` holds it.
    designed
        The scored baselines.
    stability
        The linear verdict on the nominal plant and the checked variations (``lines``;
        ``stable``: True, False or None when it cannot be linearised).
    check
        The feasibility check's findings (empty with ``check=False``).
    interrupted
        The signal that ended the run early (SIGINT, SIGTERM), else None.
    missing
        What the interrupt left out (the rest of the search, the baselines, the report).
    wall_time_s
        Wall time of the run, s.
    """

    x: np.ndarray
    names: tuple[str, ...]
    fun: float
    nfev: int
    nit: int
    success: bool
    message: str
    gains: dict[str, float]
    evaluation: Evaluation
    run_dir: Path
    loops: dict[str, TunedLoop]
    baselines: tuple[BaselineEntry, ...]
    designed: tuple[Evaluation, ...]
    stability: StabilityRecord
    check: tuple[str, ...]
    interrupted: int | None
    missing: tuple[str, ...]
    wall_time_s: float

    @property
    def stable(self) -> bool | None:
        """The linear verdict: True, False, or None when it could not be decided."""
        return self.stability.stable


class NotStarted(Interrupted):
    """A signal (SIGINT, SIGTERM) came before the search recorded a generation.

    Attributes
    ----------
    run_dir
        The run's folder.
    checkpoint
        Whether its checkpoint was written (``tuner tune --resume`` can continue it).
    """

    def __init__(self, signum: int, run_dir: Path, checkpoint: bool) -> None:
        super().__init__(signum)
        self.run_dir = run_dir
        self.checkpoint = checkpoint


class Infeasible(Exception):
    """The feasibility check proved that no controller within the actuator limits meets the
    spec (``lines`` are its findings)."""

    def __init__(self, lines: tuple[str, ...]) -> None:
        super().__init__("the spec is infeasible: no controller can meet it")
        self.lines = lines


def start_run(spec: Spec, problem: Problem, out: Path, *, seed: int | None = None,
              budget: int | None = None, optimiser: str | None = None, check: bool = True,
              log: Callable[[str], None] = lambda line: None,
              detail: Callable[[str], None] = lambda line: None,
              status: Callable[[str], None] = lambda line: None) -> Journal:
    """The journal of a new run in the locked, empty folder ``out``, after the feasibility
    check (``check``): its verdict goes to ``log`` in one line, its findings to
    ``detail``, and what is running now to ``status``.

    ``seed``, ``budget`` and ``optimiser`` replace the spec's (None keeps them); another
    optimiser keeps the spec's options it also takes (hybrid's CMA-ES stage reads
    cmaes's popsize).

    Raises
    ------
    SpecError
        For an unknown optimiser.
    Infeasible
        When the check proves the spec infeasible.
    """
    seed = spec.seed if seed is None else seed
    budget = spec.optimiser.budget if budget is None else budget
    name = spec.optimiser.name if optimiser is None else optimiser
    if name not in OPTIMISERS:
        raise SpecError("--optimiser", f"unknown optimiser {name!r}; known: "
                        + ", ".join(OPTIMISERS))
    options = {key: value for key, value in spec.optimiser.options.items()
               if key in option_names(name)}
    check_lines: list[str] = []
    if check:
        status("checking feasibility (any controller within the actuator limits) ...")
        verdicts = verdict(spec, problem, full=False)
        check_lines = [f"{v.scenario}: {line}" for v in verdicts for line in v.lines]
        for line in check_lines:
            detail(f"  {line}")
        if any(v.infeasible for v in verdicts):
            raise Infeasible(tuple(check_lines))
        open_question = [v.scenario for v in verdicts if not v.feasible]
        log(f"feasibility: {len(verdicts) - len(open_question)}/{len(verdicts)} scenarios "
            "can be met" + (f" (not determined: {', '.join(open_question)})"
                            if open_question else ""))
    source = str(spec.source.resolve()) if spec.source else None
    start = RunStart(spec.source.read_text() if spec.source else "", source, seed, budget,
                     name, options, check_lines)
    return Journal(out / CHECKPOINT, start)


def run(spec: Spec, problem: Problem, journal: Journal, out: Path, *, executor: ExecutorSpec,
        command: str, spec_file: str, started: float, quiet: bool = True,
        log: Callable[[str], None] = lambda line: None,
        watch: Callable[[Generation], None] | None = None, baselines: bool = True,
        report: bool = True) -> TuneResult:
    """Search, design the baselines, write the records and the report into ``out``.

    A signal (SIGINT, SIGTERM) at any moment ends the search or skips the baselines;
    the records of the best so far are then written with signals held back, and the
    report unless a signal comes again (``TuneResult.interrupted``, ``.missing``). A
    signal before the first recorded generation raises ``KeyboardInterrupt``.
    ``command`` is the command line the records name, ``spec_file`` the spec as it was
    given (the baselines' records name it in their commands); ``started`` the
    ``time.perf_counter()`` the run started at. ``baselines=False`` designs none and
    ``report=False`` writes no report (the records are whole either way).

    Raises
    ------
    NotStarted
        A signal came before a generation was recorded (a ``KeyboardInterrupt``).
    tuner.records.executors.WorkerLost
        A worker process died twice; the checkpoint is intact (its ``run_dir``).
    """
    seed, budget, name = journal.start.seed, journal.start.budget, journal.start.optimiser
    log(f"tuning {problem.space.dim} parameters with {name}, budget {budget} "
        f"simulations, seed {seed}, {executor.name} executor -> {out}")
    try:
        with open_executor(spec, executor) as pool:
            found = search(problem, out, budget, seed, name, journal.start.options, quiet,
                           pool, journal, spec.optimiser.stages, watch)
    except WorkerLost as exc:
        raise WorkerLost(str(exc), out) from None
    except KeyboardInterrupt as exc:   # before a generation was recorded
        raise NotStarted(signal_number(exc), out, (out / CHECKPOINT).exists()) from None
    stop = found.interrupted
    missing = ["the rest of the search"] if stop else []   # what an interrupt left out
    designed: list[Outcome] = []
    entries: tuple[BaselineEntry, ...] = ()
    if stop is None and baselines:
        try:
            moment("baselines")
            designed, entries = baseline_outcomes(problem, spec.baselines, out, spec_file)
        except KeyboardInterrupt as exc:
            stop = signal_number(exc)
            missing.append("the baselines")
    stability = StabilityRecord()
    tuned: Outcome | None = None
    summary: RunSummary | None = None
    try:
        with deferred_signals():   # gains, traces, metrics and summary of one best-so-far
            moment("records")
            tuned = evaluate_outcome(problem, found.best, "tuned")
            outcomes = designed + reference_outcomes(spec, problem) + [tuned]
            checked = stability_record(problem, found.best)
            stability = StabilityRecord(tuple(checked["lines"]), checked["stable"])
            lqr = (plain(cost_ratios(problem, found.best, spec.baselines.lqr))
                   if spec.baselines.lqr else None)
            record = SearchRecord(name, seed, budget, found.result.nfev, found.result.nit,
                                  found.result.message, bool(missing), tuple(missing),
                                  stability, lqr, entries, first_feasible(out / "history.jsonl"),
                                  round(time.perf_counter() - started, 3))
            summary = write_records(
                spec, problem, out, outcomes, journal.start.check, found.best,
                f"tuned by `{command}` ({name}, seed {seed}, {found.result.nfev} simulations)",
                journal.start.spec_text, search=record)
    except KeyboardInterrupt as exc:   # came while they were written: they are whole
        stop = stop or signal_number(exc)
    if tuned is None:   # a signal before the tuned controller was scored
        tuned = evaluate_outcome(problem, found.best, "tuned")
    if report:
        try:
            moment("report")
            write_report([out], out)
        except KeyboardInterrupt as exc:
            stop = stop or signal_number(exc)
            missing.append("the report")
    if "the report" in missing and summary is not None and summary.search is not None:
        with deferred_signals():
            search_record = dataclasses.replace(summary.search, interrupted=True,
                                                missing=tuple(missing))
            write_json(out / "summary.json",
                       dataclasses.replace(summary, search=search_record).to_json())
    best = found.best
    return TuneResult(
        x=np.array([best[n] for n in problem.space.names]), names=problem.space.names,
        fun=float(found.result.fun), nfev=found.result.nfev, nit=found.result.nit,
        success=bool(found.result.success) and stop is None, message=found.result.message,
        gains=dict(best), evaluation=tuned.evaluation(), run_dir=out,
        loops={loop.name: TunedLoop(loop, {n: best[n] for n in loop.parameter_names})
               for loop in problem.controller.loops},
        baselines=entries, designed=tuple(o.evaluation() for o in designed),
        stability=stability, check=tuple(journal.start.check), interrupted=stop,
        missing=tuple(missing), wall_time_s=round(time.perf_counter() - started, 3))
