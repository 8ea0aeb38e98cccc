"""The robot's closed loop in tuner's compiled backend against a hand-written C reference.

Run from the repository root::

    python benchmarks/reference.py           # full run: 10 s simulations
    python benchmarks/reference.py --quick   # smoke run: 1 s simulations, 2 repeats

The work: ``configs/balancing_robot_pid.yaml`` with ``simulation.dt`` and ``controller.dt``
set to 0.001 s (one RK4 step per controller sample), only its ``recover`` scenario (start
tilt 0.2 rad, 10 s), K = 1024 candidates: the tuned gains
(``configs/gains/balancing_robot_pid_tuned.yaml``) for candidate 0, each gain of the others
scaled by a seeded uniform factor within 2 %.

* The reference, ``benchmarks/reference_loop.c``: the same closed loop written by hand,
  structure of arrays, blocks of lanes in a vectorisable inner loop, an online cost (ITAE
  of theta and x, peak |theta|) instead of traces. It is built with the system ``cc`` in
  a temporary folder twice: ``-O3 -march=native -ffast-math`` (the reference every
  benchmark reports its ratio to) and ``-O3 -march=native -ffp-contract=off`` (IEEE
  semantics, no fused multiply-add), and called through ctypes on one thread.
* tuner: ``Problem.scores`` (the search's metrics computed as the simulation runs, no
  traces) and ``Problem.simulate`` (the traces), on the compiled backend with 1 and with 2
  OpenMP threads.

Each call is timed in rounds in which every call takes its turn (a changing load slows
them alike), after one warm-up call; the least wall and CPU time (the process's, all
threads) over the rounds is kept. It prints the CPU and wall time per candidate, the
ratios of tuner's CPU time to each reference's, and the wall time per candidate on 2
threads, against the targets: tuner's CPU time per candidate at most 2x the fast-math
reference on one thread, and at most 0.2 ms wall time per candidate on 2 threads.

Before timing it checks that the reference computes tuner's closed loop: its final
states and costs for the first candidates against tuner's NumPy simulation of the same
gains (the costs computed on the trace by the same rectangle rule), and prints the
largest differences.

This is a benchmark, not a test: it prints a table and never fails on a timing.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from sim import ROOT, print_environment, single_scenario_problem, timed  # noqa: E402  (also puts ROOT on sys.path)
from tuner.controllers.loops import mixing_name
from tuner.controllers.pid import PIDLoop
from tuner.plants.balancing_robot import BalancingRobot
from tuner.problem.problem import Problem

CONFIG = ROOT / "configs" / "balancing_robot_pid.yaml"
GAINS = ROOT / "configs" / "gains" / "balancing_robot_pid_tuned.yaml"
SOURCE = Path(__file__).resolve().parent / "reference_loop.c"
SCENARIO = "recover"
DT = 0.001
K = 1024
SPREAD = 0.02       # the candidates' gains within 2 % of the tuned ones
CHECKED = 4         # candidates checked against tuner's NumPy simulation
LOOPS = ("position", "tilt")
TERMS = ("kp", "ki", "kd")
#: The reference's builds: name -> the flags besides -shared -fPIC.
BUILDS = {"C fast-math": ("-O3", "-march=native", "-ffast-math"),
          "C IEEE": ("-O3", "-march=native", "-ffp-contract=off")}
#: The plant's fields, by the macro the C reads them as.
PLANT_MACROS = {"P_D": "D", "P_G": "g", "P_JP": "Jp", "P_JP_DELTA": "Jp_delta", "P_JW": "Jw",
                "P_JWD": "Jwd", "P_KE": "ke", "P_KM": "km", "P_L": "l", "P_MP": "Mp",
                "P_MW": "Mw", "P_R": "R", "P_RW": "r"}
TARGET_RATIO = 2.0      # tuner's CPU time per candidate / the fast-math reference's
TARGET_WALL_MS = 0.2    # tuner's wall time per candidate on 2 threads, ms
THREADS = (1, 2)


def candidate_values(problem: Problem, k: int) -> dict[str, np.ndarray]:
    """Every controller parameter for k candidates: the tuned gains for candidate 0, the
    others' gains scaled by a seeded factor within ``SPREAD``."""
    tuned = yaml.safe_load(GAINS.read_text())["gains"]
    rng = np.random.default_rng(0)
    out = {name: np.full(k, float(tuned.get(name, v))) for name, v in problem.values.items()}
    for loop in LOOPS:
        for term in TERMS:
            out[f"{loop}.{term}"][1:] *= 1.0 + rng.uniform(-SPREAD, SPREAD, k - 1)
    return out


class Reference:
    """One build of ``reference_loop.c`` for the problem's plant and controller."""

    def __init__(self, problem: Problem, flags: tuple[str, ...], folder: Path) -> None:
        plant = problem.plant
        if not (type(plant) is BalancingRobot and plant.back_emf == "axle"):
            raise ValueError("the reference is written for BalancingRobot with axle back-EMF")
        loops = problem.controller.loops
        if ([loop.name for loop in loops] != list(LOOPS)
                or not all(isinstance(loop, PIDLoop) and loop.form == "parallel"
                           and loop.b == 1.0 and loop.c == 1.0 for loop in loops)):
            raise ValueError("the reference is written for parallel PID loops position, tilt")
        defines = [f"-D{macro}={float(getattr(plant, field))!r}"
                   for macro, field in PLANT_MACROS.items()]
        library = folder / f"reference{len(list(folder.iterdir()))}.so"
        subprocess.run(["cc", *flags, "-shared", "-fPIC", *defines, str(SOURCE), "-o",
                        str(library), "-lm"], check=True)
        self.function = ctypes.CDLL(str(library)).reference_loop
        self.function.restype = None
        self.function.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double] + [
            np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")] * 7
        largest = np.finfo(float).max   # stands for an infinite limit (finite-math builds)
        self.loop = np.clip([v for loop in loops for v in (loop.derivative_filter,
                                                          *loop.output_limits)],
                            -largest, largest)
        self.mix = np.array([problem.values[mixing_name(a, loop)]
                             for a in problem.controller.inputs for loop in LOOPS])
        limits = set(problem.controller.input_limits)
        if len(limits) != 1:
            raise ValueError("the reference takes one limit for both motors")
        self.input = np.clip(np.array(limits.pop(), dtype=float), -largest, largest)
        scenario = problem.scenarios[0]
        self.x0 = np.array([scenario.x0.get(name, 0.0) for name in plant.state_names])
        self.samples = round(scenario.duration / problem.controller.dt)
        self.dt = problem.controller.dt

    def __call__(self, values: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Final states ``(K, 6)`` and costs ``(K, 3)`` (ITAE theta, ITAE x, peak |theta|)."""
        gains = np.ascontiguousarray([values[f"{loop}.{term}"] for loop in LOOPS
                                      for term in TERMS])
        k = gains.shape[1]
        final, cost = np.empty((6, k)), np.empty((3, k))
        self.function(k, self.samples, self.dt, self.x0, gains, self.loop, self.mix,
                      self.input, final, cost)
        return final.T, cost.T


def trace_costs(problem: Problem, values: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """tuner's NumPy simulation: final states ``(K, 6)`` and the reference's costs on the
    trace, by its rectangle rule."""
    trace = problem.simulate(values)
    t, xs = trace.t, trace.x
    dt = problem.controller.dt
    theta, x = np.abs(xs[..., 2]), np.abs(xs[..., 0])
    costs = np.stack([(t * theta).sum(axis=1) * dt, (t * x).sum(axis=1) * dt,
                      theta.max(axis=1)], axis=1)
    return xs[:, -1], costs


def compiled_problem(duration: float, threads: int) -> Problem:
    """The problem on the compiled backend, its loop on ``threads`` OpenMP threads."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    problem = single_scenario_problem(CONFIG, SCENARIO, duration, DT, "compiled")
    if problem.backend != "compiled" or problem.simulator.__self__.threads != threads:
        raise RuntimeError(f"no compiled loop on {threads} threads")
    return problem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="1 s simulations, 2 repeats")
    parser.add_argument("--repeats", type=int, default=5, help="timing rounds")
    args = parser.parse_args()
    duration = 1.0 if args.quick else 10.0
    repeats = 2 if args.quick else args.repeats
    print_environment()
    with open("/proc/loadavg") as file:
        print(f"/proc/loadavg: {file.read().strip()}")

    numpy_problem = single_scenario_problem(CONFIG, SCENARIO, duration, DT, "numpy")
    values = candidate_values(numpy_problem, K)
    with tempfile.TemporaryDirectory() as folder:
        references = {name: Reference(numpy_problem, flags, Path(folder))
                      for name, flags in BUILDS.items()}
        checked = {name: value[:CHECKED] for name, value in values.items()}
        final, costs = trace_costs(numpy_problem, checked)
        print(f"\nagreement with tuner's NumPy simulation, {CHECKED} candidates, {duration:g} s:")
        for name, reference in references.items():
            c_final, c_costs = reference(checked)
            print(f"  {name:<12} largest |final state difference| "
                  f"{np.max(np.abs(c_final - final)):.2e}, largest relative cost difference "
                  f"{np.max(np.abs(c_costs / costs - 1.0)):.2e}")

        problems = {threads: compiled_problem(duration, threads) for threads in THREADS}
        jobs: dict[str, Callable[[], object]] = {
            name: (lambda reference=reference: reference(values))
            for name, reference in references.items()}
        for threads, problem in problems.items():
            jobs[f"tuner scores, {threads} thread{'s' * (threads > 1)}"] = (
                lambda problem=problem: problem.scores(values))
            jobs[f"tuner simulate, {threads} thread{'s' * (threads > 1)}"] = (
                lambda problem=problem: problem.simulate(values))
        failed = np.isfinite(problems[1].simulate(values).failed_at).sum()
        best = {name: (np.inf, np.inf) for name in jobs}
        for name, job in jobs.items():   # warm-up
            job()
        for _ in range(repeats):
            for name, job in jobs.items():
                best[name] = tuple(map(min, best[name], timed(job, 1)[:2]))

    print(f"\nK = {K} candidates, {duration:g} s at {DT * 1e3:g} ms ({failed} fell over in "
          f"tuner's simulation), best of {repeats} rounds, ms per candidate:")
    fast, ieee = (best[name][1] for name in BUILDS)
    print(f"{'':<26} {'CPU':>8} {'wall':>8} {'CPU / C fast-math':>18} {'CPU / C IEEE':>13}")
    for name, (wall, cpu) in best.items():
        print(f"{name:<26} {cpu / K * 1e3:>8.4f} {wall / K * 1e3:>8.4f} "
              f"{cpu / fast:>18.2f} {cpu / ieee:>13.2f}")
    scale = 10.0 / duration    # the targets are for a 10 s candidate
    for what in ("scores", "simulate"):
        ratio = best[f"tuner {what}, 1 thread"][1] / fast
        wall = best[f"tuner {what}, 2 threads"][0] / K * 1e3 * scale
        print(f"tuner {what}: CPU time on 1 thread {ratio:.2f}x the fast-math reference's "
              f"(target <= {TARGET_RATIO:g}x: {'met' if ratio <= TARGET_RATIO else 'not met'});"
              f" wall time on 2 threads {wall:.4f} ms per 10 s candidate (target <= "
              f"{TARGET_WALL_MS:g} ms: {'met' if wall <= TARGET_WALL_MS else 'not met'})")


if __name__ == "__main__":
    main()
