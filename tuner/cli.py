"""Command line: ``tuner tune | evaluate | export | check | validate | list``.

Exit status: 0 success (the spec is met), 1 the spec is not met (or is infeasible),
2 bad input, reported as one line ``path: message`` on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

from tuner.errors import SpecError

__all__ = ["main"]

EXIT_OK, EXIT_NOT_MET, EXIT_BAD_INPUT = 0, 1, 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return args.command(args)
    except SpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tuner", description="Tune controllers by optimisation on nonlinear closed-loop "
                                  "simulations.")
    sub = parser.add_subparsers(dest="name", required=True, metavar="COMMAND")
    for name, (function, help_text, arguments) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        for flags, kwargs in arguments:
            p.add_argument(*flags, **kwargs)
        p.set_defaults(command=function)
    return parser


def _load(path: str):
    from tuner import spec
    from tuner.problem import build

    return build(spec.load(path))


def _say(args: argparse.Namespace, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text, flush=True)


def cmd_validate(args: argparse.Namespace) -> int:
    problem = _load(args.spec)
    s = problem.spec
    print(f"ok: {s.name}: plant {s.plant.id}, {len(s.controller.loops)} loops, "
          f"{problem.space.dim} tunable parameters, {len(s.scenarios)} scenarios, "
          f"{len(problem.constraints)} constraints")
    return EXIT_OK


def cmd_list(args: argparse.Namespace) -> int:
    import plants
    from objectives.metrics import METRICS
    from tuner import optimisers
    from tuner.spec import LOOP_TYPES

    sections = {
        "plants": plants.describe(),
        "controllers (loop types)": LOOP_TYPES,
        "optimisers": optimisers.describe(),
        "metrics": {name: f"[{info.unit}] {info.description}" for name, info in METRICS.items()},
    }
    for title, entries in sections.items():
        print(f"{title}:")
        for name, text in entries.items():
            print(f"  {name:26s} {text}")
    return EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    from tuner.verdict import verdict

    problem = _load(args.spec)
    feasible = True
    for v in verdict(problem, full=True):
        print(f"scenario {v.scenario}:")
        for line in v.lines:
            print(f"  {line}")
        feasible &= v.feasible
    print("verdict: " + ("feasible" if feasible else "INFEASIBLE: no controller can meet "
                         "this spec within the actuator limits"))
    return EXIT_OK if feasible else EXIT_NOT_MET


def cmd_evaluate(args: argparse.Namespace) -> int:
    from tuner.outcome import evaluate_outcome
    from tuner.records import new_run_dir
    from tuner.spec import read_gains_file
    from tuner.tune import write_records

    problem = _load(args.spec)
    gains = read_gains_file(Path(args.gains), tuple(problem.values))
    outcome = evaluate_outcome(problem, {**problem.values, **gains}, Path(args.gains).stem)
    out = Path(args.out) if args.out else new_run_dir(Path("results"), f"{problem.spec.name}-eval")
    write_records(problem, out, [outcome], {"run_id": out.name, "gains_file": args.gains},
                  [], None, "")
    _print_constraints(outcome)
    print(f"records: {out}")
    return EXIT_OK if outcome.feasible else EXIT_NOT_MET


def cmd_tune(args: argparse.Namespace) -> int:
    from tuner.outcome import evaluate_outcome
    from tuner.records import new_run_dir
    from tuner.tune import reference_outcomes, tune, write_records
    from tuner.verdict import verdict

    started = time.perf_counter()
    problem = _load(args.spec)
    spec = problem.spec
    seed = spec.seed if args.seed is None else args.seed
    budget = spec.optimiser.budget if args.budget is None else args.budget
    name = spec.optimiser.name if args.optimiser is None else args.optimiser
    options = spec.optimiser.options if args.optimiser in (None, spec.optimiser.name) else {}
    if budget < 1:
        raise SpecError("--budget", "expected a positive number of simulations")
    from tuner.optimisers import OPTIMISERS
    if name not in OPTIMISERS:
        raise SpecError("--optimiser", f"unknown optimiser {name!r}; known: "
                        + ", ".join(OPTIMISERS))
    check_lines = []
    if not args.skip_check:
        _say(args, "checking feasibility (any controller within the actuator limits) ...")
        verdicts = verdict(problem, full=False)
        check_lines = [f"{v.scenario}: {line}" for v in verdicts for line in v.lines]
        for line in check_lines:
            _say(args, f"  {line}")
        if not all(v.feasible for v in verdicts) and not args.force:
            print("error: the spec is infeasible: no controller can meet it (see `tuner check "
                  f"{args.spec}`); use --force to tune anyway", file=sys.stderr)
            return EXIT_NOT_MET
    out = Path(args.out) if args.out else new_run_dir(Path("results"), spec.name)
    out.mkdir(parents=True, exist_ok=True)
    _say(args, f"tuning {problem.space.dim} parameters with {name}, budget {budget} "
               f"simulations, seed {seed} -> {out}")
    found = tune(problem, out, budget, seed, name, options, args.quiet)
    tuned = evaluate_outcome(problem, found.best, "tuned")
    outcomes = reference_outcomes(problem) + [tuned]
    run = {"run_id": out.name, "optimiser": name, "seed": seed, "budget": budget,
           "nfev": found.result.nfev, "nit": found.result.nit,
           "message": found.result.message, "interrupted": found.interrupted,
           "wall_time_s": round(time.perf_counter() - started, 3)}
    write_records(problem, out, outcomes, run, check_lines, found.best,
                  f"tuned by `tuner tune {args.spec}` ({name}, seed {seed}, "
                  f"{found.result.nfev} simulations)")
    _print_constraints(tuned)
    print(f"{'interrupted: best so far' if found.interrupted else 'done'} in "
          f"{run['wall_time_s']:.1f} s: tuned controller "
          f"{'meets every constraint' if tuned.feasible else 'does NOT meet the spec'}; "
          f"records in {out}")
    return EXIT_OK if tuned.feasible else EXIT_NOT_MET


def cmd_export(args: argparse.Namespace) -> int:
    import json

    from tuner.controllers.fuzzy_loop import FuzzyLoop
    from tuner.fis import write_fis
    from tuner.problem import build
    from tuner.records import write_text
    from tuner.spec import load_text, read_gains_file

    run = Path(args.run)
    try:
        summary = json.loads((run / "summary.json").read_text())
        text = (run / "input.yaml").read_text()
    except (OSError, ValueError):
        raise SpecError(str(run), "not a run directory (no summary.json and input.yaml)") from None
    source = Path(summary["spec_file"]) if summary.get("spec_file") else None
    problem = build(load_text(text, source=source))
    values = {**problem.values, **read_gains_file(run / "gains.yaml", tuple(problem.values))}
    loops = [loop for loop in problem.controller.loops if isinstance(loop, FuzzyLoop)]
    if not loops:
        raise SpecError(str(run), "the run's controller has no fuzzy loop to export")
    out = Path(args.out) if args.out else run / "export"
    for loop in loops:
        path = out / f"{loop.name}.fis"
        write_text(path, write_fis(loop, values, f"{problem.spec.name}_{loop.name}"))
        print(f"wrote {path}")
    return EXIT_OK


def _print_constraints(outcome) -> None:
    a = outcome.assessment
    from tuner.report import format_value

    for i, c in enumerate(a.constraints):
        mark = "pass" if a.passed[0, i] else "FAIL"
        print(f"  {mark}  {c.scenario}.{c.signal}.{c.metric} = {format_value(a.values[0, i])}"
              f" (bound {c.bound:g})")


_SPEC = (("spec",), {"help": "YAML spec file"})
_OUT = (("--out",), {"metavar": "DIR", "help": "run directory (default results/<name>-<time>)"})
_QUIET = (("--quiet",), {"action": "store_true", "help": "print only the result"})

COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], int], str, list]] = {
    "tune": (cmd_tune, "search the controller's parameters and write gains and a report", [
        _SPEC,
        (("--budget",), {"type": int, "metavar": "N", "help": "simulations (candidates)"}),
        (("--seed",), {"type": int, "metavar": "S", "help": "random seed (default: the spec's)"}),
        (("--optimiser",), {"metavar": "NAME", "help": "cmaes | de | nelder-mead | ipopt | hybrid"}),
        _OUT,
        (("--force",), {"action": "store_true", "help": "tune even if the check says infeasible"}),
        (("--skip-check",), {"action": "store_true", "help": "do not run the feasibility check"}),
        _QUIET]),
    "evaluate": (cmd_evaluate, "score a gains file against the spec; write metrics and traces", [
        _SPEC, (("--gains",), {"required": True, "metavar": "FILE", "help": "gains YAML"}),
        _OUT]),
    "export": (cmd_export, "write a run's tuned fuzzy loops as MATLAB .fis files", [
        (("run",), {"metavar": "RUN", "help": "run directory (results/<run-id>)"}),
        (("--format",), {"choices": ["fis"], "default": "fis", "help": "file format"}),
        (("--out",), {"metavar": "DIR", "help": "folder (default RUN/export)"})]),
    "check": (cmd_check, "ask whether any admissible input can meet each scenario", [_SPEC]),
    "validate": (cmd_validate, "load and check a spec without running it", [_SPEC]),
    "list": (cmd_list, "list plants, controllers, optimisers and metrics", []),
}


if __name__ == "__main__":
    sys.exit(main())
