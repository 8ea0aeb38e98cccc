"""Time a linear plant's exact step against RK4 of its dynamics, on the NumPy backend.

Run from the repository root::

    python benchmarks/linear_step.py            # K = 1024 rows
    python benchmarks/linear_step.py --k 256

One simulation of every scenario of a linear config with the spec's initial gains,
K candidates per batched call, twice: as tuner runs it (``advance``: the plant's
exact ``step``, one matrix product per step), and with the plant's ``step`` hidden
so that ``advance`` integrates ``dynamics`` by RK4 (four matrix products per step).
It prints both times and their ratio, and how far the RK4 outputs are from the exact
ones. This is a benchmark, not a test: it prints and never fails on the times.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from timing import best_of  # noqa: E402

from tuner.plants.linear import LinearPlant  # noqa: E402
from tuner.problem.build import build  # noqa: E402
from tuner.spec import load  # noqa: E402

CONFIGS = ("linear_third_order_pid.yaml", "mimo_transfer_matrix_pid.yaml")


@dataclasses.dataclass(frozen=True)
class _Integrated(LinearPlant):
    """The same plant without ``step``: ``advance`` takes RK4 of ``dynamics``."""

    def __getattribute__(self, name: str) -> object:
        if name == "step":
            raise AttributeError(name)
        return super().__getattribute__(name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=1024, help="candidates per call")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    for name in CONFIGS:
        problem = build(load(ROOT / "configs" / name))
        values = {key: np.full(args.k, value) for key, value in problem.values.items()}
        exact_time, exact = best_of(lambda: problem.simulate(values), args.repeats)
        fields = {f.name: getattr(problem.plant, f.name)
                  for f in dataclasses.fields(problem.plant)}
        integrated = dataclasses.replace(problem, plant=_Integrated(**fields))
        rk4_time, rk4 = best_of(lambda: integrated.simulate(values), args.repeats)
        error = float(np.nanmax(np.abs(rk4.outputs - exact.outputs)))
        print(f"{name}: K = {args.k}, exact step {exact_time:.3f} s, RK4 {rk4_time:.3f} s, "
              f"RK4 / exact = {rk4_time / exact_time:.2f}; largest output difference "
              f"{error:.2e}")


if __name__ == "__main__":
    main()
