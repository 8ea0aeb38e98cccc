"""Time per candidate of the shipped linear config and of the robot's main job, compiled,
and the wall time of tuning a 2-state servo (the DC motor example) for 1000 simulations.

Run from the repository root::

    python benchmarks/user_plants.py

* ``configs/linear_third_order_pid.yaml`` (1/(s+1)^3, a 15 s and a 20 s scenario at
  10 ms) and ``configs/balancing_robot_pid.yaml`` (two 10 s scenarios at 10 ms), each on
  ``simulation.backend: compiled``: ``Problem.simulate`` alone (the traces),
  ``Problem.scores`` alone (the search's metrics, computed as the simulation runs on the
  compiled backend), ``Problem.loss`` (scores, loss and stability screen: what a search
  pays) and the same loss computed on traces (``Problem.simulate``, as before the metrics
  were streamed) on one batch of K = 64 candidates drawn uniformly from the search space
  (seeded), best of 15 calls each after one warm-up call (which also builds the library),
  the calls of both configs taking turns so that a changing load slows them alike.
  It prints the times per candidate and per simulated second of a candidate (its
  scenarios' durations summed), the ratios of the robot's times per simulated second to
  the linear plant's (by wall time, and by the process's CPU time, which a loaded machine
  disturbs less), and how much faster each loss is than on traces; the linear config
  on ``numpy`` is timed too, for the ratios before the linear plant compiled.
* ``examples/dc_motor_pid.yaml`` with ``--plugin examples/dc_motor.py``: ``tuner.tune``
  with its budget of 1000 simulations (CMA-ES, popsize 32), without the feasibility check,
  the baselines or the report, after one warm-up run that builds the library; wall time
  of the best of 3 runs.

This is a benchmark, not a test: it prints a table and never fails on a timing.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import tuner  # noqa: E402
from tuner.objectives.specs import TraceMetrics  # noqa: E402
from tuner.simulation.compiled import default_threads  # noqa: E402
from tuner.plants.plugins import load_plugins  # noqa: E402
from tuner.spec import load_text  # noqa: E402

CONFIGS = {"linear": ROOT / "configs" / "linear_third_order_pid.yaml",
           "robot": ROOT / "configs" / "balancing_robot_pid.yaml"}
SERVO = ROOT / "examples" / "dc_motor_pid.yaml"
PLUGIN = ROOT / "examples" / "dc_motor.py"
K = 64
REPEATS = 15


def calls(config: Path, backend: str) -> tuple[list[Callable[[], object]], float, str]:
    """``Problem.simulate``, ``Problem.scores``, ``Problem.loss`` and the loss on traces of
    one batch, each warmed up; simulated s per candidate; the backend that runs."""
    document = yaml.safe_load(config.read_text())
    document["simulation"]["backend"] = backend
    problem = tuner.build_problem(load_text(yaml.safe_dump(document), source=config))
    traced = tuner.build_problem(load_text(yaml.safe_dump(document), source=config))
    # the loss as it was computed before the metrics were streamed: on traces
    object.__setattr__(traced, "scores", lambda values, plant_values=None: TraceMetrics(
        traced.simulate(values, plant_values)))
    z = np.random.default_rng(0).uniform(size=(K, problem.space.dim))
    values = problem.candidate_values(z)
    timed = [lambda: problem.simulate(values), lambda: problem.scores(values),
             lambda: problem.loss(z), lambda: traced.loss(z)]
    for call in timed:  # warm-up: builds (or loads) the compiled library, the stability screen
        call()
    return timed, sum(sc.duration for sc in problem.scenarios), problem.backend


def per_candidate(jobs: dict[str, tuple[Path, str]]) -> dict[tuple[str, str], tuple[
        list[float], list[float], float]]:
    """Best wall and CPU times (the process's, all threads) per candidate (s) of each job's
    ``calls``, and its simulated s per candidate, by (job, backend). The calls of all jobs
    take turns, REPEATS rounds, so a changing load slows them alike."""
    prepared = {name: calls(config, backend) for name, (config, backend) in jobs.items()}
    best = {name: [(np.inf, np.inf)] * len(timed) for name, (timed, _, _) in prepared.items()}
    for _ in range(REPEATS):
        for name, (timed, _, _) in prepared.items():
            best[name] = [tuple(map(min, b, _timed(call))) for b, call in zip(best[name], timed)]
    return {(name.split()[0], backend): ([w / K for w, _ in best[name]],
                                         [c / K for _, c in best[name]], simulated)
            for name, (_, simulated, backend) in prepared.items()}


def _timed(call: Callable[[], object]) -> tuple[float, float]:
    """Wall and CPU time of ``call()``, s."""
    start, cpu = time.perf_counter(), time.process_time()
    call()
    return time.perf_counter() - start, time.process_time() - cpu


def servo_tuning() -> tuple[float, int, str]:
    """Best wall time of tuning the DC motor for its budget, s; simulations; loss line."""
    load_plugins([str(PLUGIN)])
    times, result = [], None
    with tempfile.TemporaryDirectory() as folder:
        for run in range(1 + 3):
            start = time.perf_counter()
            result = tuner.tune(SERVO, out=Path(folder) / f"run{run}", check=False,
                                baselines=False, report=False)
            if run:
                times.append(time.perf_counter() - start)
    return min(times), result.nfev, f"{result.fun:.6g}"


def main() -> None:
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",) * 3
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"compiled threads {default_threads()}, load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f}")
    rows = {}
    print(f"\n{'config':<8} {'backend':<9} {'simulated s':>12} {'simulate ms':>12} "
          f"{'per sim. s':>11} {'scores ms':>10} {'per sim. s':>11} {'loss ms':>8} "
          f"{'per sim. s':>11} {'on traces':>10} {'per sim. s':>11}   (ms per candidate)")
    jobs = {**{name: (config, "compiled") for name, config in CONFIGS.items()},
            "linear numpy": (CONFIGS["linear"], "numpy")}
    cpu = {}
    for (name, backend), (times, cpu_times, simulated) in per_candidate(jobs).items():
        rows[name, backend] = tuple(time / simulated for time in times)
        cpu[name, backend] = tuple(time / simulated for time in cpu_times)
        print(f"{name:<8} {backend:<9} {simulated:>12.0f}"
              + "".join(f" {time * 1e3:>{width}.3f} {per * 1e3:>11.4f}"
                        for time, per, width in zip(times, rows[name, backend],
                                                    (12, 10, 8, 10))))
    for (name, backend), per in rows.items():
        print(f"{name} on {backend}: the loss is {per[3] / per[2]:.2f}x as fast as on traces")
    for what, i in (("simulation", 0), ("scores", 1), ("loss", 2), ("loss on traces", 3)):
        ratio = rows["robot", "compiled"][i] / rows["linear", "compiled"][i]
        before = rows["robot", "compiled"][i] / rows["linear", "numpy"][i]
        by_cpu = cpu["robot", "compiled"][i] / cpu["linear", "compiled"][i]
        print(f"{what} per simulated second, compiled: the linear plant is {ratio:.2f}x as fast "
              f"as the robot (by CPU time {by_cpu:.2f}x; target: at least 5x; linear on numpy: "
              f"{before:.2f}x)")
    wall, simulations, loss = servo_tuning()
    print(f"DC motor servo (2 states): {simulations} simulations tuned in {wall:.2f} s, "
          f"loss {loss} (target: under 2 s)")


if __name__ == "__main__":
    main()
