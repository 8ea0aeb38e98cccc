"""``tuner baseline SPEC --method NAME``: run one baseline and write what it found.

The run folder gets ``gains.yaml`` (the same format ``tune`` writes, so ``tuner
evaluate --gains`` scores it and a spec's ``baseline: {gains: ...}`` compares
against it) and ``baseline.json`` (the method's findings, e.g. ultimate gains and
periods, the LQR gain and bounds, and the design's stability check). ``lqr``
designs no PID gains and writes only ``baseline.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tuner.baselines import METHODS, design
from tuner.linear import check_stability
from tuner.problem import Problem
from tuner.records import new_run_dir, write_gains, write_json
from tuner.tune import SIGN_CONVENTION

__all__ = ["run"]


def run(problem: Problem, method: str, values: dict[str, float], x: np.ndarray,
        out: Path | None, command: str) -> bool:
    """Run ``method`` from ``values`` at operating state ``x``, print and write to ``out``.

    ``out`` None makes ``results/<spec>-<method>-<time>`` once there is something
    to write. Returns whether the design is complete (every loop designed) and,
    for a gains design, stable on the linearisation.
    """
    found = design(method, problem, values, x)
    out = out or new_run_dir(Path("results"), f"{problem.spec.name}-{method}")
    print(f"{method}: {METHODS[method][1]}")
    for line in found.lines:
        print(f"  {line}")
    record = {"method": method, "spec": problem.spec.name, "command": command,
              "start": values, "complete": found.complete, "lines": list(found.lines),
              "data": found.data}
    stable = True
    if found.gains:
        check = check_stability(problem, found.gains, x=x)
        stable = check.stable
        print("stability on the linearisation:")
        for line in check.lines():
            print(f"  {line}")
        record["gains"] = found.gains
        record["stability"] = check.lines()
        gains_file = out / "gains.yaml"
        write_gains(gains_file, found.gains,
                    f"Baseline by `{command}`: {METHODS[method][1]}.\n"
                    + "\n".join(found.lines) + "\n" + SIGN_CONVENTION)
        print(f"gains: {gains_file} (score them with `tuner evaluate SPEC --gains "
              f"{gains_file}`)")
    write_json(out / "baseline.json", record)
    print(f"records: {out}")
    return found.complete and stable
