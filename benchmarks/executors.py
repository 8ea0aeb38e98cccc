"""Throughput of the serial and processes executors on the main job, in simulations/s.

Run from the repository root::

    python benchmarks/executors.py               # popsize 64 and 256, 2 workers
    python benchmarks/executors.py --workers 4 --popsizes 64 --repeats 5

The work is one generation of ``configs/balancing_robot_pid.yaml`` as tuning
sees it: K candidates (K = the popsize) drawn as CMA-ES draws its first
generation (the start plus 0.3 standard normal steps, clipped into the unit
cube), each simulated on both 10 s scenarios and scored (`Problem.loss`). A
simulation is one candidate on every scenario, as the budget counts them. The
processes pool is started and warmed up (every worker has built the problem)
before timing; each executor's time is the best of ``--repeats`` calls. The
script also checks that both executors return bit-identical losses.

On a shared machine the wall-clock ratio says more about the other processes than
about tuner, so the script also prints the ratio the split can reach on free cores:
the CPU time of the whole batch over the CPU time of one worker's chunk, both
measured in this process (``time.process_time``). Every chunk pays the simulation's
per-step Python overhead in full, so this bound is below the number of workers.

This is a benchmark, not a test: it prints a table and never fails on a timing.
The machine may be shared, so it prints the load average beside the numbers.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sim import ROOT, best_time, print_environment  # noqa: E402  (also puts ROOT on sys.path)

from tuner.executors import ExecutorSpec, open_executor  # noqa: E402
from tuner.problem import build  # noqa: E402
from tuner.spec import load  # noqa: E402

CONFIG = ROOT / "configs" / "balancing_robot_pid.yaml"


def cpu_time(fn, repeats: int) -> float:
    """Least CPU time of this process over ``repeats`` calls of ``fn``, s."""
    times = []
    for _ in range(repeats):
        start = time.process_time()
        fn()
        times.append(time.process_time() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--popsizes", type=int, nargs="+", default=[64, 256])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    spec = load(CONFIG)
    problem = build(spec)
    rng = np.random.default_rng(spec.seed)
    start = problem.space.start()
    print_environment()
    print(f"{CONFIG.name}: {problem.n_scenarios} scenarios of "
          f"{max(s.duration for s in spec.scenarios):g} s at {spec.controller.dt * 1e3:g} ms")
    print(f"{'popsize':>8} {'serial sims/s':>14} {'processes sims/s':>17} {'ratio':>6} "
          f"{'free-core bound':>15} {'identical':>9}")
    with open_executor(spec, ExecutorSpec("processes", args.workers)) as pool:
        parallel = pool.objective(problem)
        parallel(np.tile(start, (args.workers, 1)))  # every worker has built the problem
        for k in args.popsizes:
            Z = np.clip(start + 0.3 * rng.standard_normal((k, problem.space.dim)), 0.0, 1.0)
            t_serial, serial_losses = best_time(lambda: problem.loss(Z), args.repeats)
            t_pool, pool_losses = best_time(lambda: parallel(Z), args.repeats)
            chunk = Z[: -(-k // args.workers)]
            bound = cpu_time(lambda: problem.loss(Z), args.repeats) / cpu_time(
                lambda: problem.loss(chunk), args.repeats)
            print(f"{k:8d} {k / t_serial:14.1f} {k / t_pool:17.1f} {t_serial / t_pool:6.2f} "
                  f"{bound:15.2f} {str(np.array_equal(serial_losses, pool_losses)):>9}")
    print(f"processes: {args.workers} workers (target: ratio >= 1.7 on 2 cores); "
          f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
