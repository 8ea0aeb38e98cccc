"""``tuner linearise``: the linearisation, and for a given controller its poles and margins.

Everything is gathered as plain data (written as YAML or JSON with ``--out``) and
printed as text: A, B, E, C, D and the open-loop eigenvalues at the operating
point; with gains, the sampled closed loop's poles, each PID loop's margins, the
stability check over the spec's parameter variations, and the time-domain
metrics of the same gains on the spec's scenarios.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tuner.controllers.pid import PIDLoop
from tuner.analysis.frequency import QUANTITIES, LoopResponses, loop_quantities, zoh_plants
from tuner.analysis.linear import check_stability, closed_loop_poles, linearise, loop_margins
from tuner.problem.problem import Problem
from tuner.records.folder import plain, write_text
from tuner.problem.outcome import evaluate_outcome
from tuner.objectives.metrics import METRICS
from tuner.plants.contract import Plant

__all__ = ["analyse", "format_text", "write"]


def _complex(values: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(values, dtype=complex)]


def analyse(problem: Problem, x: np.ndarray, values: dict[str, float] | None,
            plant: Plant | None = None) -> dict[str, Any]:
    """Plain data of the linear analysis at operating state ``x`` (with ``values``: closed loop)."""
    lin = linearise(problem, x, plant)
    out: dict[str, Any] = {
        "operating_state": dict(zip(lin.state_names, lin.x)),
        "equilibrium_input": dict(zip(lin.input_names, lin.u)),
        "states": list(lin.state_names), "inputs": list(lin.input_names),
        "disturbances": list(lin.disturbance_names), "outputs": list(lin.output_names),
        "A": lin.A, "B": lin.B, "E": lin.E, "C": lin.C, "D": lin.D,
        "eigenvalues": _complex(lin.eigenvalues()),
    }
    if values is None:
        return out
    if not all(isinstance(loop, PIDLoop) for loop in problem.controller.loops):
        out["closed_loop_note"] = ("closed-loop poles and margins need PID loops: fuzzy loops "
                                   "have no CasADi form yet")
        return out
    poles = closed_loop_poles(problem, values, lin.x, plant)
    out["closed_loop"] = {
        "verdict": poles.verdict, "max_abs_z": poles.radius, "dt": poles.dt,
        "poles": [{"z": [float(z.real), float(z.imag)], "s": [float(s.real), float(s.imag)],
                   "state": name} for z, s, name in zip(poles.z, poles.s, poles.states)]}
    out["margins"] = {m.loop: {k: v for k, v in vars(m).items() if k != "loop"}
                      for m in loop_margins(problem, values, lin)}
    found = loop_quantities(LoopResponses.of(problem, values, zoh_plants(
        [lin], problem.controller.dt), np.zeros(1, dtype=int)))
    out["frequency"] = {loop.name: {q: float(found[q][0, j]) for q in QUANTITIES}
                        for j, loop in enumerate(problem.controller.loops)}
    out["stability"] = check_stability(problem, values, x=lin.x).lines()
    evaluation = evaluate_outcome(problem, values, "analysed").evaluation()
    out["feasible"] = evaluation.feasible
    # the step response's shape (the relative metrics) beside the poles and margins
    out["metrics"] = {sc: {signal: {m: v for m, v in metrics.items() if METRICS[m].relative}
                           for signal, metrics in signals.items()
                           if signal in problem.controller.measured}
                      for sc, signals in evaluation.metrics.items()}
    return out


def _matrix(name: str, m: np.ndarray, rows: list[str], columns: list[str]) -> list[str]:
    if m.size == 0:
        return [f"{name}: empty"]
    width = max(11, *(len(c) + 1 for c in columns))
    label = max(len(r) for r in rows)
    lines = [f"{name}:", " " * (label + 2) + "".join(f"{c:>{width}}" for c in columns)]
    lines += [f"  {r:<{label}}" + "".join(f"{v + 0.0:>{width}.5g}" for v in row)
              for r, row in zip(rows, m)]
    return lines


def _format_complex(pair: list[float]) -> str:
    re, im = pair
    return f"{re:.6g}" if abs(im) < 1e-12 else f"{re:.6g}{im:+.6g}j"


def _format_metric(value: float | None) -> str:
    return "n/a" if value is None or np.isnan(value) else f"{value:.4g}"


def format_text(data: dict[str, Any]) -> str:
    """The analysis as text, as ``tuner linearise`` prints it."""
    states, inputs = data["states"], data["inputs"]
    lines = ["operating point: " + ", ".join(f"{k} = {v:.6g}"
                                             for k, v in data["operating_state"].items()),
             "equilibrium input: " + ", ".join(f"{k} = {v:.6g}"
                                               for k, v in data["equilibrium_input"].items())]
    lines += _matrix("A (1/s)", data["A"], states, states)
    lines += _matrix("B", data["B"], states, inputs)
    lines += _matrix("E (disturbance inputs)", data["E"], states, data["disturbances"])
    lines += _matrix("C", data["C"], data["outputs"], states)
    lines += _matrix("D", data["D"], data["outputs"], inputs)
    lines.append("open-loop eigenvalues (1/s): "
                 + ", ".join(_format_complex(e) for e in data["eigenvalues"]))
    if "closed_loop_note" in data:
        lines.append(data["closed_loop_note"])
    if "closed_loop" not in data:
        return "\n".join(lines) + "\n"
    loop = data["closed_loop"]
    lines.append(f"closed-loop poles (sampled every {loop['dt']:g} s): {loop['verdict']}, "
                 f"max |z| = {loop['max_abs_z']:.6f}")
    lines.append(f"  {'z':>26} {'s = log(z)/dt (1/s)':>28}  dominant state")
    for pole in loop["poles"]:
        lines.append(f"  {_format_complex(pole['z']):>26} {_format_complex(pole['s']):>28}  "
                     f"{pole['state']}")
    for name, m in data["margins"].items():
        lines.append(
            f"loop {name} (broken at its output, the others closed): gain margin "
            f"{m['gain_margin']:.4g} at {m['phase_crossover']:.4g} rad/s, phase margin "
            f"{m['phase_margin']:.4g} deg at {m['gain_crossover']:.4g} rad/s, disk margin "
            f"{m['disk_margin']:.4g} (gain x{m['disk_gain_margin']:.4g}, phase "
            f"{m['disk_phase_margin']:.4g} deg)"
            + (f"; open loop has {m['open_loop_unstable']} unstable poles"
               if m["open_loop_unstable"] else ""))
    units = {"dB": " dB", "deg": " deg", "rad/s": " rad/s"}
    for name, found in data["frequency"].items():
        lines.append(f"loop {name}, as the spec's frequency: section reads it: " + ", ".join(
            f"{q} {_format_metric(v)}{units.get(QUANTITIES[q], '') if v == v else ''}"
            for q, v in found.items()))
    lines.append("stability on the linearisation:")
    lines += [f"  {line}" for line in data["stability"]]
    lines.append("time-domain metrics (" + ("meets" if data["feasible"] else "does NOT meet")
                 + " the spec):")
    for sc, signals in data["metrics"].items():
        for signal, metrics in signals.items():
            lines.append(f"  {sc}.{signal}: " + ", ".join(
                f"{k} {_format_metric(v)}" for k, v in metrics.items()))
    return "\n".join(lines) + "\n"


def write(path: Path, data: dict[str, Any]) -> None:
    """``data`` as JSON (``.json``) or YAML (any other suffix); ``inf`` is YAML's ``.inf``."""
    if path.suffix == ".json":
        write_text(path, json.dumps(plain(data), indent=2, allow_nan=False) + "\n")
    else:
        write_text(path, yaml.safe_dump(plain(data, keep_infinite=True), sort_keys=False,
                                        default_flow_style=None))
