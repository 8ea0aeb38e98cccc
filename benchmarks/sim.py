"""Time per 10 s closed-loop simulation of the balancing robot with its two PID loops.

Run from the repository root::

    python benchmarks/sim.py           # full run: 10 s simulations
    python benchmarks/sim.py --quick   # smoke run: 1 s simulations

The work is the same for every method: the spec ``configs/balancing_robot_pid.yaml``
with ``simulation.dt`` and ``controller.dt`` set to 0.001 s (1 ms RK4 step, 1 ms
controller sample time), only its ``recover`` scenario (start tilt 0.2 rad), and a
fixed stabilising gain set. Methods:

* ``tuner numpy`` and ``tuner compiled``: ``Problem.simulate`` on K = 1, 64, 1024
  candidates in one batched call (candidate 0 has the exact gains, the others are
  perturbed by at most 0.5 %), on each ``simulation.backend`` (``tuner.simulation.compiled``:
  the same formulas as generated C, 8 rows per SIMD call, OpenMP threads over
  blocks of rows: ``OMP_NUM_THREADS``, else one per core). The notes give the CPU
  time of the process too (all threads), which a loaded machine inflates less
  than the wall time. On the compiled backend, ``Problem.scores`` is timed too: the same
  simulation computing the search's metrics as it runs, without traces.
* ``solve_ivp``: ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6, atol 1e-9) on the
  same plant dynamics (NumPy backend, one ``(1, n)`` row) between controller
  samples, with the tuner's own ``LoopController.step`` every 1 ms, so the control
  law is identical and only the integrator differs. One candidate.
* ``python-control``: ``control.input_output_response`` of a continuous closed loop
  (plant ``NonlinearIOSystem`` + a continuous PID ``NonlinearIOSystem``), because
  python-control cannot interconnect a continuous plant with a discrete-time
  controller ("Systems have incompatible timebases"). Skipped if ``control`` is
  not installed.

This is a benchmark, not a test: it prints a table and never fails on a timing.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import scipy
import yaml
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tuner.simulation.compiled import default_threads  # noqa: E402
from tuner.controllers.loops import mixing_name  # noqa: E402
from tuner.maths.ops import NUMPY  # noqa: E402
from tuner.problem.problem import Problem
from tuner.problem.build import build
from tuner.spec import load_text  # noqa: E402

CONFIG = ROOT / "configs" / "balancing_robot_pid.yaml"
DT = 0.001
SCENARIO = "recover"
#: Tuned, stabilising gains of the two loops (mixing weights stay the spec's).
GAINS = {"position.kp": -17.0, "position.ki": 0.41, "position.kd": -35.5,
         "tilt.kp": -436.4, "tilt.ki": 7.9, "tilt.kd": -31.3}
BATCHES = (1, 64, 1024)
BACKENDS = ("numpy", "compiled")
#: The targets per candidate at K = 1024: 1.5 ms, and the stricter 1.0 ms.
TARGETS_MS = (1.5, 1.0)
TARGET_K = 1024
AGREE = 1e-3  # |final state, tuner - solve_ivp| must be below this
RTOL, ATOL = 1e-6, 1e-9


def single_scenario_problem(config: Path, scenario: str, duration: float,
                            dt: float, backend: str = "numpy") -> Problem:
    """``config`` with one scenario of ``duration`` s, integrated and sampled every ``dt`` s."""
    document = yaml.safe_load(config.read_text())
    document["simulation"]["dt"] = dt
    document["simulation"]["backend"] = backend
    document["controller"]["dt"] = dt
    document["scenarios"] = [dict(sc, duration=duration) for sc in document["scenarios"]
                             if sc["name"] == scenario]
    return build(load_text(yaml.safe_dump(document, sort_keys=False), source=config))


def fixed_values(problem: Problem) -> dict[str, float]:
    return {**problem.values, **GAINS}


def batch_values(problem: Problem, k: int) -> dict[str, np.ndarray]:
    """K candidates: the fixed gains, perturbed by up to 0.5 % except candidate 0."""
    rng = np.random.default_rng(0)
    out = {}
    for name, v in fixed_values(problem).items():
        col = np.full(k, v)
        if name in GAINS:
            col[1:] *= 1.0 + rng.uniform(-0.005, 0.005, k - 1)
        out[name] = col
    return out


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """Least wall time and least CPU time of this process (all its threads) over
    ``repeats`` calls, s, and the last result."""
    wall, cpu, result = np.inf, np.inf, None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        result = fn()
        wall = min(wall, time.perf_counter() - w)
        cpu = min(cpu, time.process_time() - c)
    return wall, cpu, result


def best_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Least wall time over ``repeats`` calls, s, and the last result."""
    wall, _, result = timed(fn, repeats)
    return wall, result


# --- alternative (a): scipy solve_ivp between the tuner controller's samples ---------------

def run_solve_ivp(problem: Problem) -> np.ndarray:
    """One candidate; returns the final state ``(n,)``."""
    plant, controller, schedule = problem.plant, problem.controller, problem.schedule
    params = {n: np.array([v]) for n, v in fixed_values(problem).items()}
    measured = problem.measured
    sc = problem.scenarios[0]
    x = np.array([[sc.x0.get(name, 0.0) for name in plant.state_names]])
    t = schedule.t
    state = controller.initial_state(x[:, measured], schedule.references[0][[0]], NUMPY)
    for k in range(t.size - 1):
        u, state = controller.step(params, state, x[:, measured], schedule.references[k][[0]],
                                   NUMPY)
        d = schedule.disturbances[k, 0][[0]]  # (1, n_d), held over the sample

        def rhs(_t: float, z: np.ndarray, u: np.ndarray = u, d: np.ndarray = d) -> np.ndarray:
            return plant.dynamics(z[None, :], u, d, NUMPY)[0]

        sol = solve_ivp(rhs, (t[k], t[k + 1]), x[0], method="RK45", rtol=RTOL, atol=ATOL)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed at t = {t[k]:g} s: {sol.message}")
        x = sol.y[:, -1][None, :]
    return x[0]


# --- alternative (b): python-control, continuous closed loop ------------------------------

def build_control_system(problem: Problem) -> tuple[Any, np.ndarray]:
    """Plant and continuous PID as NonlinearIOSystems, interconnected; and its x0.

    The continuous PID mirrors the tuner's law: ``u_j = kp e + ki I + kd D`` with
    ``e = r - y``, ``D = (e - z) / tf`` and ``z' = D`` (first-order filtered
    derivative, ``z(0) = e(0)`` so ``D(0) = 0``), mixed into VL, VR and clipped to the
    input limits; ``I' = e`` except while the integrator's push ``ki e`` would deepen
    a saturated input (clamping anti-windup). References are those of the recover
    scenario (zero).
    """
    import control as ct

    plant, controller = problem.plant, problem.controller
    values = fixed_values(problem)
    loops = problem.controller.loops
    measures = problem.controller.measured
    n = len(plant.state_names)
    zero_d = np.zeros((1, len(plant.disturbance_names)))

    def plant_rhs(_t, x, u, _params):
        return plant.dynamics(x[None, :], u[None, :], zero_d, NUMPY)[0]

    plant_sys = ct.nlsys(plant_rhs, None, inputs=list(plant.input_names),
                         outputs=[f"y_{s}" for s in plant.state_names],
                         states=list(plant.state_names), name="plant")
    gains = [(values[f"{l.name}.kp"], values[f"{l.name}.ki"], values[f"{l.name}.kd"],
              l.derivative_filter) for l in loops]
    weights = np.array([[values.get(mixing_name(a, l.name), 0.0) for l in loops]
                        for a in plant.input_names])
    limits = np.array(controller.input_limits)

    def pid_parts(x, y):
        e = -y  # references are zero in the recover scenario
        integral, z = x[0::2], x[1::2]
        tf = np.array([g[3] for g in gains])
        deriv = (e - z) / tf
        out = np.array([kp * e[j] + ki * integral[j] + kd * deriv[j]
                        for j, (kp, ki, kd, _) in enumerate(gains)])
        total = weights @ out
        return e, deriv, total

    def pid_rhs(_t, x, y, _params):
        e, deriv, total = pid_parts(x, y)
        direction = (total > limits[:, 1]).astype(float) - (total < limits[:, 0])
        dx = np.empty_like(x)
        for j, (_, ki, _, _) in enumerate(gains):
            push = ki * e[j]
            blocked = np.any(direction * weights[:, j] * push > 0)
            dx[2 * j] = 0.0 if blocked else e[j]
            dx[2 * j + 1] = deriv[j]
        return dx

    def pid_out(_t, x, y, _params):
        return np.clip(pid_parts(x, y)[2], limits[:, 0], limits[:, 1])

    pid_states = [f"{l.name}_{c}" for l in loops for c in ("I", "z")]
    pid_sys = ct.nlsys(pid_rhs, pid_out, inputs=[f"m_{m}" for m in measures],
                       outputs=list(plant.input_names), states=pid_states, name="pid")
    connections = [[f"plant.{a}", f"pid.{a}"] for a in plant.input_names]
    connections += [[f"pid.m_{m}", f"plant.y_{m}"] for m in measures]
    closed = ct.interconnect([plant_sys, pid_sys], connections=connections, inplist=[],
                             outlist=[f"plant.y_{s}" for s in plant.state_names],
                             name="closed_loop")
    sc = problem.scenarios[0]
    x0_plant = np.array([sc.x0.get(name, 0.0) for name in plant.state_names])
    x0_pid = []
    for m in measures:
        e0 = -x0_plant[plant.state_names.index(m)]
        x0_pid += [0.0, e0]
    assert closed.nstates == n + len(x0_pid)
    return closed, np.concatenate([x0_plant, x0_pid])


def run_control(problem: Problem, system: Any, x0: np.ndarray) -> np.ndarray:
    import control as ct

    t = problem.schedule.t  # 1 ms output grid
    response = ct.input_output_response(
        system, t, 0.0, x0, solve_ivp_method="RK45",
        solve_ivp_kwargs={"rtol": RTOL, "atol": ATOL})
    return np.asarray(response.states)[:len(problem.plant.state_names), -1]


# --- report ---------------------------------------------------------------------------------

def print_environment() -> None:
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"scipy {scipy.__version__}, {os.cpu_count()} CPUs, {platform.machine()}")
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        print("threadpool info: threadpoolctl not installed "
              "(the simulation is elementwise NumPy, which does not use BLAS threads)")
    else:
        pools = threadpool_info()
        if not pools:
            print("threadpool info: no native thread pools loaded")
        for pool in pools:
            print(f"threadpool: {pool.get('user_api')} {pool.get('internal_api')} "
                  f"{pool.get('version')} num_threads={pool.get('num_threads')} "
                  f"{pool.get('filepath')}")
    if hasattr(os, "getloadavg"):
        print("load average (1, 5, 15 min): %.2f %.2f %.2f (other processes skew timings)"
              % os.getloadavg())
    for var in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                "MKL_NUM_THREADS"):
        if var in os.environ:
            print(f"note: {var}={os.environ[var]} is set")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="1 s simulations instead of 10 s (smoke run)")
    parser.add_argument("--dt", type=float, default=DT,
                        help="integration step and controller sample time, s (default 0.001; "
                             "the shipped config uses 0.01)")
    args = parser.parse_args(argv)
    duration = 1.0 if args.quick else 10.0
    problems = {backend: single_scenario_problem(CONFIG, SCENARIO, duration, args.dt, backend)
                for backend in BACKENDS}
    problem = problems["numpy"]
    ms = f"{args.dt * 1e3:g} ms"
    steps = problem.schedule.t.size - 1

    print_environment()
    print(f"work: {CONFIG.relative_to(ROOT)}, scenario {SCENARIO!r}, {duration:g} s, "
          f"integration step {ms}, controller sample time {ms} "
          f"({steps} samples); gains {GAINS}")
    print()

    rows: list[tuple[str, int, float, str]] = []  # method, K, seconds per candidate, note
    tuner_final = compiled_final = None
    for backend, candidate in problems.items():
        label = f"tuner {backend} (RK4 {ms})"
        if backend == "compiled":
            candidate.simulator  # compile (or load from the cache) before timing
            label = f"tuner compiled ({default_threads()} threads)"
        for k in BATCHES:
            values = batch_values(candidate, k)
            # a compiled K = 1024 call takes about 1 s: 5 of them damp the load's noise
            repeats = 3 if k < TARGET_K else (5 if backend == "compiled" else 2)
            seconds, cpu, trace = timed(lambda: candidate.simulate(values), repeats)
            failed = int(np.isfinite(trace.failed_at).sum())
            note = (f"best of {repeats}; CPU {cpu / k * 1e3:.3f} ms/candidate"
                    + (f"; {failed} of {k} rows fell" if failed else ""))
            rows.append((label, k, seconds / k, note))
            print(f"  {label} K={k}: {seconds:.3f} s per call", flush=True)
            if k == 1 and backend == "numpy":
                tuner_final = trace.x[0, -1]
            if k == 1 and backend == "compiled":
                compiled_final = trace.x[0, -1]
            if backend == "compiled":
                seconds, cpu, _ = timed(lambda: candidate.scores(values), repeats)
                rows.append(("tuner compiled, metrics streamed", k, seconds / k,
                             f"best of {repeats}; CPU {cpu / k * 1e3:.3f} ms/candidate; "
                             "Problem.scores, no trace"))
                print(f"  tuner compiled, metrics streamed K={k}: {seconds:.3f} s per call",
                      flush=True)

    seconds, ivp_final = best_time(lambda: run_solve_ivp(problem), 1)
    rows.append(("scipy solve_ivp RK45 (a)", 1, seconds, f"tuner controller step every {ms}"))
    print(f"  solve_ivp: {seconds:.3f} s", flush=True)

    control_final = None
    try:
        import control
    except ImportError:
        print("  python-control: skipped, the 'control' package is not installed")
    else:
        system, x0 = build_control_system(problem)
        seconds, control_final = best_time(lambda: run_control(problem, system, x0), 1)
        rows.append((f"python-control {control.__version__} (b)", 1, seconds,
                     "CONTINUOUS PID states (no sampled controller)"))
        print(f"  python-control: {seconds:.3f} s", flush=True)

    reference = next(r[2] for r in rows if r[0].startswith("tuner compiled") and r[1] == TARGET_K)
    print()
    header = f"{'method':<34} {'K':>5} {'ms/candidate':>13} {'x vs compiled@1024':>19}  note"
    print(header)
    print("-" * len(header))
    for method, k, per, note in rows:
        print(f"{method:<34} {k:>5} {per * 1e3:>13.3f} {per / reference:>18.1f}x  {note}")
    print()

    per_10s = reference * 10.0 / duration
    scale = "" if duration == 10.0 else (
        f" (EXTRAPOLATED x{10.0 / duration:g} from {duration:g} s runs; run without --quick)")
    for target in TARGETS_MS:
        met = per_10s * 1e3 <= target
        print(f"target: <= {target} ms per candidate at K = {TARGET_K} (10 s simulation, "
              f"compiled): {per_10s * 1e3:.3f} ms -> {'MET' if met else 'NOT MET'}{scale}")
    same = np.abs(compiled_final - tuner_final).max()
    print(f"agreement, final state compiled vs numpy: max |diff| = {same:.2e}")

    names = problem.plant.state_names
    diff = np.abs(tuner_final - ivp_final)
    agree = bool(np.all(diff <= AGREE))
    print(f"agreement, final state tuner vs solve_ivp: max |diff| = {diff.max():.2e} "
          f"({names[int(diff.argmax())]}) -> {'OK' if agree else 'MISMATCH'} "
          f"(tolerance {AGREE:g})")
    print(f"  tuner     x(T) = {np.array2string(tuner_final, precision=6)}")
    print(f"  solve_ivp x(T) = {np.array2string(ivp_final, precision=6)}")
    if control_final is not None:
        diff_c = np.abs(tuner_final - control_final)
        print(f"  python-control x(T) = {np.array2string(control_final, precision=6)} "
              f"(continuous PID, max |diff| vs tuner {diff_c.max():.2e}; informational)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
