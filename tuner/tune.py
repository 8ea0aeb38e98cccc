"""One tuning run: search, keep the best on disk as it goes, write the records.

Every generation appends a line to ``history.jsonl`` and rewrites ``best.yaml``
(the best gains so far), so an interrupted run (Ctrl-C) keeps its best result;
the records are then written for that best-so-far.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from objectives.specs import INFEASIBLE
from tuner.errors import SpecError
from tuner.optimisers import NEEDS_PROBLEM, OptimizeResult, get_optimiser
from tuner.outcome import Outcome, evaluate_outcome
from tuner.problem import Problem, build
from tuner.records import (append_history, package_versions, write_gains, write_json,
                           write_text)
from tuner.report import markdown_report
from tuner.space import Space
from tuner.spec import StageSpec, load, read_gains_file

__all__ = ["TuneResult", "tune", "write_records", "reference_outcomes", "SIGN_CONVENTION"]

SIGN_CONVENTION = ("Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;\n"
                   "mix.<input>.<loop> is the weight of a loop's output in a plant input.")


@dataclass(frozen=True)
class TuneResult:
    """What a run found."""

    best: dict[str, float]
    result: OptimizeResult
    wall_time_s: float
    interrupted: bool


def tune(problem: Problem, run_dir: Path, budget: int, seed: int, optimiser: str,
         options: dict[str, Any], quiet: bool) -> TuneResult:
    """Search the problem's space, journaling each generation into ``run_dir``.

    With ``optimiser.stages`` in the spec the budget is split into stages, each
    searching some parameters from the best values found so far (the start of
    each stage is evaluated, so a later stage never loses what an earlier found).
    """
    if problem.space.dim == 0:
        raise SpecError("controller", "nothing to tune: no parameter has bounds")
    minimize = get_optimiser(optimiser)
    rng = np.random.default_rng(seed)
    history = run_dir / "history.jsonl"
    start = time.perf_counter()
    current = {**problem.values, **_decoded(problem.space, problem.space.start())}
    stages = problem.spec.optimiser.stages or (StageSpec(1.0, None),)
    done = {"nfev": 0, "nit": 0}
    result = None
    interrupted = False
    for index, stage in enumerate(stages):
        sub = _stage_space(problem.space, stage, current, index)
        stage_problem = dataclasses.replace(
            problem, space=sub, values={k: v for k, v in current.items() if k not in sub.names})
        share = budget - done["nfev"] if index == len(stages) - 1 else round(stage.share * budget)
        latest: dict[str, Any] = {"result": None}

        def callback(r: OptimizeResult, sub: Space = sub, latest: dict = latest,
                     index: int = index) -> None:
            latest["result"] = r
            best = {**current, **_decoded(sub, r.x)}
            feasible = bool(r.fun < INFEASIBLE)
            append_history(history, {"generation": done["nit"] + r.nit, "stage": index,
                                     "simulations": done["nfev"] + r.nfev,
                                     "best_loss": r.fun, "best_feasible": feasible,
                                     "wall_time_s": time.perf_counter() - start})
            write_gains(run_dir / "best.yaml", best,
                        f"best so far after {done['nfev'] + r.nfev} simulations "
                        f"(loss {r.fun:.6g})\n" + SIGN_CONVENTION)
            if not quiet:
                print(f"  gen {done['nit'] + r.nit:4d}  sims {done['nfev'] + r.nfev:6d}  "
                      f"best loss {r.fun:.6g}  {'feasible' if feasible else 'infeasible'}",
                      flush=True)

        extra = {"problem": stage_problem} if optimiser in NEEDS_PROBLEM else {}
        try:
            result = minimize(stage_problem.loss, sub.dim, max(share, 1), rng, x0=sub.start(),
                              callback=callback, steps=sub.steps(), **extra, **options)
        except TypeError as exc:
            raise SpecError("optimiser.options", str(exc)) from None
        except KeyboardInterrupt:
            interrupted = True
            if latest["result"] is None:  # nothing found in this stage yet
                if result is None:
                    raise
                result = dataclasses.replace(result, message="interrupted")
                break
            result = dataclasses.replace(latest["result"], message="interrupted")
        current.update(_decoded(sub, result.x))
        done["nfev"] += result.nfev
        done["nit"] += result.nit
        if interrupted:
            break
    result = dataclasses.replace(result, nfev=done["nfev"], nit=done["nit"])
    return TuneResult(current, result, time.perf_counter() - start, interrupted)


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


def write_records(problem: Problem, run_dir: Path, outcomes: list[Outcome],
                  run: dict[str, Any], check_lines: list[str], gains: dict[str, float] | None,
                  header: str) -> None:
    """``spec.yaml``, ``gains.yaml``, ``summary.json``, ``report.md`` and ``traces/``."""
    write_text(run_dir / "spec.yaml", yaml.safe_dump(problem.spec.to_dict(), sort_keys=False))
    if problem.spec.source is not None:
        write_text(run_dir / "input.yaml", problem.spec.source.read_text())
    if gains is not None:
        write_gains(run_dir / "gains.yaml", gains, header + "\n" + SIGN_CONVENTION)
    for o in outcomes:
        o.write_traces(run_dir / "traces", _slug(o.label))
    write_json(run_dir / "summary.json", {
        **run, "spec": problem.spec.name,
        "spec_file": str(problem.spec.source.resolve()) if problem.spec.source else None,
        "versions": package_versions(),
        "check": check_lines, "controllers": [o.summary() for o in outcomes]})
    write_text(run_dir / "report.md", markdown_report(problem, outcomes, run, check_lines))


def reference_outcomes(problem: Problem) -> list[Outcome]:
    """The spec's baseline and ``compare`` controllers, each evaluated on its own spec.

    A controller from another spec must face the same scenarios, so the report can
    set it beside this one.
    """
    out = []
    names = [sc.name for sc in problem.spec.scenarios]
    references = [problem.spec.baseline] if problem.spec.baseline else []
    references += list(problem.spec.compare)
    for i, item in enumerate(references):
        other = problem if item.spec is None else build(load(item.spec))
        if [sc.name for sc in other.spec.scenarios] != names:
            raise SpecError(str(item.spec), "expected the same scenarios as the tuned spec, "
                            "in order: " + ", ".join(names))
        values = {**other.values, **read_gains_file(item.gains, tuple(other.values))}
        out.append(evaluate_outcome(other, values, item.label))
    return out


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label.split(" (")[0]).strip("_") or "run"
