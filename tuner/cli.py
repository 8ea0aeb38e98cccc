"""Command line: ``tuner tune | evaluate | report | compare | robust | pareto | export | check |
linearise | baseline | validate | check-plant | list | schema``.

Exit status: 0 success (the spec is met); 1 the spec is not met (or is infeasible),
or a run ended by an error (an internal error, a lost worker); 2 bad input, reported
as one line ``path: message`` on stderr; 130 interrupted by SIGINT (Ctrl-C), 143 by
SIGTERM (``128 + signal``), the records kept whole; 141 stdout closed early (a pipe
such as ``| head -1``), ended quietly.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Callable, NoReturn, Sequence

import numpy as np

from tuner import __version__
from tuner.baselines import METHODS
from tuner.errors import SpecError
from tuner.spec.settings import EXECUTORS
from tuner.records.folder import interrupts, signal_number

__all__ = ["main"]

EXIT_OK, EXIT_NOT_MET, EXIT_BAD_INPUT = 0, 1, 2
EXIT_ERROR = 1   # the run could not go on (an internal error, a lost worker)
EXIT_PIPE = 128 + int(signal.SIGPIPE) if hasattr(signal, "SIGPIPE") else 141


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (see the module's docstring)."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        with interrupts():
            from tuner import api   # here, so that Ctrl-C while it loads ends as one line

            api.load_plugins(args.plugin)
            return args.command(args)
    except SpecError as exc:
        print("error: " + " ".join(str(exc).splitlines()), file=sys.stderr)  # one line
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        print("interrupted", file=sys.stderr)
        return 128 + signal_number(exc)
    except BrokenPipeError:   # the reader of stdout went away (| head): end quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_PIPE
    except Exception as exc:   # the last wall: one line, unless debugging
        if os.environ.get("TUNER_DEBUG"):
            raise
        message = " ".join(str(exc).split())
        message = message if len(message) <= 80 else message[:77] + "..."
        print(f"error: internal error: {type(exc).__name__}: {message} "
              "(set TUNER_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_ERROR


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line, ``error: --seed: message``, exit status 2."""

    def error(self, message: str) -> NoReturn:
        message = message.removeprefix("argument ")
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see `{self.prog} --help`)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="tuner", description="Tune controllers by optimisation on nonlinear closed-loop "
                                  "simulations.")
    parser.add_argument("--version", action="version", version=f"tuner {__version__}")
    sub = parser.add_subparsers(dest="name", required=True, metavar="COMMAND")
    for name, (function, help_text, arguments) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        for flags, kwargs in (*arguments, _PLUGIN):
            p.add_argument(*flags, **kwargs)
        p.set_defaults(command=function)
    return parser


def _count(minimum: int) -> Callable[[str], int]:
    """An argparse type: a whole number of at least ``minimum``."""
    def count(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") \
                from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value

    return count


def _say(args: argparse.Namespace, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text, flush=True)


def _path(text: str | None) -> Path | None:
    return Path(text) if text else None


def cmd_validate(args: argparse.Namespace) -> int:
    from tuner import api

    spec = api.load_spec(args.spec)
    problem = api.build_problem(spec)
    print(f"ok: {spec.name}: plant {spec.plant.id}, {len(spec.controller.loops)} loops, "
          f"{problem.space.dim} tunable parameters, {len(spec.scenarios)} scenarios, "
          f"{len(problem.constraints)} constraints")
    return EXIT_OK


def cmd_check_plant(args: argparse.Namespace) -> int:
    from tuner import api

    for found in api.check_plants(args.plants, args.seed):
        print(f"{found.plant_id}: {found.class_name}")
        width = max(len(check) for check, _ in found.rows)
        for check, result in found.rows:
            print(f"  {check:<{width}}  {result}")
    return EXIT_OK


def cmd_list(args: argparse.Namespace) -> int:
    from tuner import api

    for title, entries in api.describe().items():
        print(f"{title}:")
        for name, text in entries.items():
            print(f"  {name:26s} {text}")
    return EXIT_OK


def cmd_schema(args: argparse.Namespace) -> int:
    from tuner import api

    sys.stdout.write(api.schema(markdown=args.markdown))
    return EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    from tuner import api

    verdicts = api.check(args.spec)
    for v in verdicts:
        print(f"scenario {v.scenario}:")
        for line in v.lines:
            print(f"  {line}")
    undetermined = [v.scenario for v in verdicts if not v.feasible and not v.infeasible]
    if any(v.infeasible for v in verdicts):
        print("verdict: INFEASIBLE: no controller can meet this spec within the actuator limits")
        return EXIT_NOT_MET
    if undetermined:
        print("verdict: not determined for " + ", ".join(undetermined)
              + " (no scenario is proven infeasible)")
    else:
        print("verdict: feasible")
    return EXIT_OK


def cmd_evaluate(args: argparse.Namespace) -> int:
    from tuner import api

    evaluation = api.evaluate(args.spec, args.gains, out=_path(args.out), records=True,
                              force=args.force)
    _print_evaluation(evaluation, args.verbose)
    print(f"records: {evaluation.run_dir}")
    return EXIT_OK if evaluation.feasible else EXIT_NOT_MET


def cmd_tune(args: argparse.Namespace) -> int:
    from tuner import api

    log = (lambda line: _say(args, line))
    detail = log if args.verbose else None
    executor = _executor(args)
    try:
        if args.resume:
            given = [flag for flag, value in (
                ("SPEC", args.spec), ("--seed", args.seed), ("--budget", args.budget),
                ("--optimiser", args.optimiser), ("--out", args.out)) if value is not None]
            if given:
                raise SpecError("--resume", "continues the run as it started: drop "
                                + ", ".join(given))
            result = api.resume(args.resume, executor=executor, quiet=args.quiet, log=log,
                                command=f"tuner tune --resume {args.resume}")
        else:
            if args.spec is None:
                raise SpecError("tune", "expected a SPEC file, or --resume RUN")
            result = api.tune(args.spec, budget=args.budget, seed=args.seed,
                              optimiser=args.optimiser, executor=executor,
                              out=_path(args.out), start=_path(args.start),
                              check=not args.skip_check, force=args.force, quiet=args.quiet,
                              log=log, detail=detail, status=_status(args),
                              command=f"tuner tune {args.spec}")
    except api.Infeasible:
        print("error: the spec is infeasible: no controller can meet it (see `tuner check "
              f"{args.spec}`); use --skip-check to tune anyway", file=sys.stderr)
        return EXIT_NOT_MET
    except api.WorkerLost as exc:
        print(f"error: {exc}; the checkpoint is intact: `tuner tune --resume {exc.run_dir}` "
              "continues the run", file=sys.stderr)
        return EXIT_ERROR
    except api.NotStarted as exc:
        kept = (f"the checkpoint is kept: `tuner tune --resume {exc.run_dir}` continues the run"
                if exc.checkpoint else "nothing was recorded")
        print(f"interrupted before a generation was recorded: {kept}", file=sys.stderr)
        raise
    if result.missing:
        print(f"interrupted: not done: {', '.join(result.missing)}; `tuner tune --resume "
              f"{result.run_dir}` completes the run", file=sys.stderr)
    if not args.quiet:
        _print_evaluation(result.evaluation, args.verbose)
        _print_baselines(result.baselines, result.designed)
        lines = result.stability.lines
        for line in lines if args.verbose else lines[:1]:
            print(f"linear stability, {line}")
    unstable = result.stable is False
    verdict = ("does NOT meet the spec" if not result.evaluation.feasible else
               "meets every constraint but is NOT shown stable on the linearisation" if unstable
               else "meets every constraint")
    print(f"{'interrupted: best so far' if result.interrupted else 'done'} in "
          f"{result.wall_time_s:.1f} s: tuned controller {verdict}; records in {result.run_dir}")
    if result.interrupted:
        return 128 + result.interrupted
    return EXIT_OK if result.evaluation.feasible and not unstable else EXIT_NOT_MET


def _status(args: argparse.Namespace) -> Callable[[str], None] | None:
    """What is running now, on stderr while it is a terminal (not part of the output)."""
    if args.quiet or not sys.stderr.isatty():
        return None
    return lambda line: print(line, file=sys.stderr, flush=True)


def _executor(args: argparse.Namespace):
    """The command line's executor choice, or None to keep the spec's."""
    from tuner import api

    if args.executor is None and args.workers is None and args.address is None:
        return None
    return api.ExecutorChoice(args.executor, args.workers, args.address)


def cmd_export(args: argparse.Namespace) -> int:
    from tuner import api

    for path in api.export(args.run, args.format, precision=args.precision, out=_path(args.out)):
        print(f"wrote {path}")
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    return _write_report([args.run], args.out or args.run)


def cmd_compare(args: argparse.Namespace) -> int:
    return _write_report(args.runs, args.out)


def _write_report(runs: list[str], out: str | None) -> int:
    from tuner import api

    page = api.report(runs, out)
    print(f"wrote {page.parent / 'report.md'} and {page}")
    return EXIT_OK


def _assignment(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` from the command line."""
    name, _, value = text.partition("=")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}") from None


def cmd_linearise(args: argparse.Namespace) -> int:
    from tuner import api

    result = api.linearise(args.spec, args.gains, state=dict(args.state or []),
                           scenario=args.scenario, out=_path(args.out))
    print(result.text, end="")
    if args.out:
        print(f"wrote {args.out}")
    return EXIT_OK


def cmd_baseline(args: argparse.Namespace) -> int:
    from tuner import api

    written = api.baseline(args.spec, args.method, gains=args.gains,
                           state=dict(args.state or []), out=_path(args.out),
                           command=f"tuner baseline {args.spec} --method {args.method}")
    print(f"{args.method}: {api.describe()['baselines (tuner baseline --method)'][args.method]}")
    for line in written.design.lines:
        print(f"  {line}")
    if written.gains_file:
        print("stability on the linearisation:")
        for line in written.stability:
            print(f"  {line}")
        print(f"gains: {written.gains_file} (score them with `tuner evaluate SPEC --gains "
              f"{written.gains_file}`)")
    print(f"records: {written.folder}")
    return EXIT_OK if written.ok else EXIT_NOT_MET


def cmd_robust(args: argparse.Namespace) -> int:
    from tuner import api

    done = api.robust(args.target, gains=args.gains, samples=args.samples, out=_path(args.out))
    for r in done.results:
        print(f"  {r.label}: meets every constraint on {100 * r.feasible.mean():.1f} % "
              f"of {done.samples} sampled plants, falls on {100 * r.assessment.fell.mean():.1f} %")
        for name, bound, _, value, _ in r.frequency_rows():
            worst = "undefined (closed loop unstable)" if value != value else f"{value:.4g}"
            print(f"    worst {name} over the samples: {worst} (bound {bound})")
    print(f"records: {done.run_dir}")
    return EXIT_OK if done.results[-1].feasible.all() else EXIT_NOT_MET


def cmd_pareto(args: argparse.Namespace) -> int:
    from tuner import api

    done = api.pareto(args.spec, budget=args.budget, popsize=args.popsize, seed=args.seed,
                      pick=args.pick, out=_path(args.out), force=args.force,
                      command=f"tuner pareto {args.spec}")
    front = done.front
    print(f"{len(front.costs)} non-dominated feasible points of {front.nfev} simulations")
    for name, i in done.picks.items():
        print(f"  {name}: {front.names[0]} {front.costs[i, 0]:.6g}, {front.names[1]} "
              f"{front.costs[i, 1]:.6g} -> {done.run_dir / 'gains' / (name + '.yaml')}")
    print(f"records: {done.run_dir}")
    return EXIT_OK if len(front.costs) else EXIT_NOT_MET


def _print_baselines(entries: tuple, designed: tuple) -> None:
    """One line per baseline of ``baselines.report``: its constraints met, or why it has none."""
    scored = {e.label: e for e in designed}
    for entry in entries:
        if entry.scored:
            e = scored[entry.label]
            print(f"baseline {entry.label}: {e.met}/{len(e.constraints)} "
                  f"constraints met, loss {e.loss:.6g} ({entry.gains_file})")
        else:
            print(f"baseline {entry.label}: not designed: {entry.reason}")


def _print_evaluation(evaluation, verbose: bool) -> None:
    """The controller's verdict line, then per scenario its tightest constraint (every
    constraint with ``verbose``)."""
    from tuner import api

    print(f"{evaluation.label}: {evaluation.met}/{len(evaluation.constraints)} constraints "
          f"met, loss {evaluation.loss:.6g}")
    if verbose:
        for c in evaluation.constraints:
            print(f"  {'pass' if c.passed else 'FAIL'}  {c.scenario}.{c.signal}.{c.metric} = "
                  f"{api.format_value(c.value)} (bound {c.bound:g})")
        return
    scenarios: dict[str, list] = {}
    for c in evaluation.constraints:
        scenarios.setdefault(c.scenario, []).append(c)
    for scenario, constraints in scenarios.items():
        tightest = min(constraints, key=lambda c: c.relative_margin)
        met = sum(c.passed for c in constraints)
        spare = tightest.relative_margin
        room = (f"{100 * spare:.0f} % to spare" if spare >= 0 else
                f"over by {100 * -spare:.0f} %" if np.isfinite(spare) else
                f"fell at {evaluation.failed_at[scenario]:.3g} s"
                if evaluation.failed_at.get(scenario) is not None else
                "not reached" if scenario != "frequency" else "undefined: closed loop unstable"
                if tightest.metric.split(".")[0] not in ("crossover", "bandwidth")
                else "undefined")
        print(f"  {scenario}: {met}/{len(constraints)} met; tightest {tightest.signal}."
              f"{tightest.metric} = {api.format_value(tightest.value)} (bound "
              f"{tightest.bound:g}, {room})")


_SPEC = (("spec",), {"help": "YAML spec file"})
_OUT = (("--out",), {"metavar": "DIR", "help": "run directory (default results/<name>-<time>)"})
_GAINS = (("--gains",), {"metavar": "FILE", "help": "gains YAML (default: the run's, or the "
                                                       "spec's start values)"})
_STATE = (("--state",), {"action": "append", "type": _assignment, "metavar": "NAME=VALUE",
                         "help": "operating state (default 0; repeat per state)"})
_SCENARIO = (("--scenario",), {"metavar": "NAME", "help": "operate at this scenario's initial "
                                                          "state and plant parameters"})
_PLUGIN = (("--plugin",), {"action": "append", "default": [], "metavar": "FILE_OR_MODULE",
                          "help": "import plant plugins from a .py file or a module declaring "
                                  "TUNER_PLANTS = {id: class} (repeatable; see docs/plugins.md)"})
_QUIET = (("--quiet",), {"action": "store_true", "help": "print only the result line"})
_VERBOSE = (("--verbose",), {"action": "store_true",
                             "help": "print every constraint, feasibility finding and "
                                     "stability line (the report has them all)"})
_FORCE = (("--force",), {"action": "store_true", "help": "replace the records of a run already "
                                                         "in --out (tuner's own files only)"})
_BUDGET = (("--budget",), {"type": _count(1), "metavar": "N", "help": "simulations (candidates)"})
_SEED = (("--seed",), {"type": _count(0), "metavar": "S",
                       "help": "random seed, an integer >= 0 (default: the spec's)"})

COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], int], str, list]] = {
    "tune": (cmd_tune, "search the controller's parameters and write gains and a report", [
        (("spec",), {"nargs": "?", "help": "YAML spec file (not with --resume)"}),
        (("--resume",), {"metavar": "RUN", "help": "continue the interrupted run in RUN"}),
        _BUDGET, _SEED,
        (("--optimiser",), {"metavar": "NAME", "help": "cmaes | de | nelder-mead | ipopt | hybrid"}),
        (("--start",), {"metavar": "GAINS", "help": "start the search from a gains file "
                                                    "(e.g. a baseline's)"}),
        _OUT, _FORCE,
        (("--skip-check",), {"action": "store_true", "help": "do not run the feasibility check "
                                                             "(tune even an infeasible spec)"}),
        (("--executor",), {"choices": EXECUTORS, "help": "where the simulations run "
                                                         "(default: the spec's, else serial)"}),
        (("--workers",), {"type": _count(1), "metavar": "N", "help": "worker processes "
                                                             "(processes, dask LocalCluster)"}),
        (("--address",), {"metavar": "ADDR", "help": "dask scheduler, e.g. tcp://host:8786"}),
        _QUIET, _VERBOSE]),
    "evaluate": (cmd_evaluate, "score a gains file against the spec; write metrics and traces", [
        _SPEC, (("--gains",), {"required": True, "metavar": "FILE", "help": "gains YAML"}),
        _OUT, _FORCE, _VERBOSE]),
    "export": (cmd_export, "write a run's tuned controller to deploy: .fis files, C99 code with "
                           "test vectors, a MATLAB script, python-control transfer functions", [
        (("run",), {"metavar": "RUN", "help": "run directory (results/<run-id>)"}),
        (("--format",), {"choices": ["fis", "c", "matlab", "control"], "default": "fis",
                         "help": "fis: each fuzzy loop as a MATLAB .fis file (default); c: "
                                 "tuner_controller.h/.c, test_vectors.csv, test_main.c; matlab: "
                                 "tuner_controller.m (pid/pidstd objects, mixing matrix); "
                                 "control: tuner_control.yaml (transfer functions, gains)"}),
        (("--precision",), {"choices": ["double", "float"], "default": "double",
                            "help": "the C code's number type (default double)"}),
        (("--out",), {"metavar": "DIR", "help": "folder (default RUN/export)"})]),
    "report": (cmd_report, "write a run's report (report.md, report.html) from its records", [
        (("run",), {"metavar": "RUN", "help": "run directory (results/<run-id>)"}),
        (("--out",), {"metavar": "DIR", "help": "folder (default RUN)"})]),
    "compare": (cmd_compare, "set the controllers of several runs side by side in one report", [
        (("runs",), {"nargs": "+", "metavar": "RUN", "help": "run directories"}),
        (("--out",), {"metavar": "DIR", "help": "folder for the report (default "
                                                "results/comparison-<time>)"})]),
    "robust": (cmd_robust, "simulate a controller on plants sampled from the spec's "
                           "uncertainty; report the fraction meeting each constraint", [
        (("target",), {"metavar": "RUN|SPEC", "help": "run directory, or spec file with --gains"}),
        (("--gains",), {"metavar": "FILE", "help": "gains YAML (with a spec file)"}),
        (("--samples",), {"type": int, "metavar": "N",
                          "help": "sampled plants (default: the spec's uncertainty.samples)"}),
        (("--out",), {"metavar": "DIR", "help": "folder (default RUN, or "
                                                "results/<name>-robust-<time>)"})]),
    "pareto": (cmd_pareto, "search the front of the spec's two objective.pareto costs "
                           "(NSGA-II, pymoo); write it with gains files for chosen points", [
        _SPEC, _BUDGET,
        (("--popsize",), {"type": _count(2), "metavar": "P", "default": 40,
                          "help": "candidates per generation (default 40)"}),
        _SEED,
        (("--pick",), {"type": _count(0), "metavar": "N", "default": 0,
                       "help": "also write gains for N points spread along the front "
                               "(its ends counted; none next to one already picked)"}),
        _OUT, _FORCE]),
    "check": (cmd_check, "ask whether any admissible input can meet each scenario", [_SPEC]),
    "linearise": (cmd_linearise, "A, B, C, D at an operating point; with gains, closed-loop "
                                 "poles, loop margins and stability", [
        (("spec",), {"help": "YAML spec file or a run directory"}), _GAINS, _STATE, _SCENARIO,
        (("--out",), {"metavar": "FILE", "help": "write the analysis as YAML (.json: JSON)"})]),
    "baseline": (cmd_baseline, "design a baseline controller: zn | relay | convex | lqr", [
        (("spec",), {"help": "YAML spec file or a run directory"}),
        (("--method",), {"required": True, "choices": list(METHODS), "help": "baseline method"}),
        _GAINS, _STATE, _OUT]),
    "validate": (cmd_validate, "load and check a spec without running it", [_SPEC]),
    "check-plant": (cmd_check_plant, "check plant classes against the plant contract: shapes, "
                                     "units, rest, ops only, Jacobians against central "
                                     "differences (for plugin authors)", [
        (("plants",), {"nargs": "*", "metavar": "ID",
                       "help": "plant ids (default: every plant of the --plugin files)"}),
        (("--seed",), {"type": _count(0), "metavar": "S", "default": 0,
                       "help": "seed of the random point of the Jacobian check (default 0)"})]),
    "list": (cmd_list, "list plants, controllers, optimisers and metrics", []),
    "schema": (cmd_schema, "print the JSON Schema of a spec (tuner schema > tuner.schema.json)",
               [(("--markdown",), {"action": "store_true",
                                   "help": "print the spec reference as Markdown instead"})]),
}


if __name__ == "__main__":
    sys.exit(main())
