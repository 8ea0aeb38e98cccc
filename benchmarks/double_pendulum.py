"""Time the double-pendulum-payload plant (Almeshal et al.) on the NumPy backend.

Run from the repository root::

    python benchmarks/double_pendulum.py           # K = 1024
    python benchmarks/double_pendulum.py --k 256

Two measurements, both at K rows per batched call:

* ``dynamics``: one evaluation of ``plant.dynamics`` (the symbolically derived
  accelerations replayed on NumPy, ``tuner.maths.sx_numpy``), per call and per row;
* ``closed loop``: one simulation of every scenario of
  ``configs/double_pendulum_pdpid.yaml`` (6 s, 10 ms RK4 and controller) with the
  spec's initial gains, per candidate (7 scenario rows per candidate).

This is a benchmark, not a test: it prints the times and never fails on them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from timing import best_of  # noqa: E402

from tuner.plants.double_pendulum_payload import DoublePendulumPayload  # noqa: E402
from tuner.maths.ops import NUMPY  # noqa: E402
from tuner.problem.build import build
from tuner.spec import load  # noqa: E402

CONFIG = ROOT / "configs" / "double_pendulum_pdpid.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=1024, help="rows per batch (default 1024)")
    k = parser.parse_args().k
    rng = np.random.default_rng(0)
    plant = DoublePendulumPayload()
    x = rng.normal(0, 0.1, (k, 10))
    x[:, 4] += 0.2
    u, d = rng.normal(0, 50, (k, 4)), rng.normal(0, 50, (k, 4))
    plant.dynamics(x, u, d, NUMPY)
    t = best_of(lambda: plant.dynamics(x, u, d, NUMPY), 20)[0]
    print(f"dynamics, K = {k}: {t * 1e3:.2f} ms per call, {t / k * 1e6:.2f} us per row")

    problem = build(load(CONFIG))
    values = {name: np.full(k, v) for name, v in problem.values.items()}
    t = best_of(lambda: problem.simulate(values), 1)[0]
    print(f"closed loop ({problem.n_scenarios} scenarios x 6 s, 10 ms), K = {k} candidates: "
          f"{t:.1f} s, {t / k * 1e3:.1f} ms per candidate")


if __name__ == "__main__":
    main()
