"""Time the batched frequency constraints against python-control and the simulation.

Run from the repository root::

    python benchmarks/frequency.py            # K = 32
    python benchmarks/frequency.py --k 64

For each margins config, at K random unit-cube candidates:

* ``batched``: every loop's margins, peaks, crossover and bandwidth of the K candidates in
  one call (``tuner.analysis.frequency``, the term the search's loss adds);
* ``python-control``: ``tuner.analysis.linear.loop_margins`` (gain, phase and disk margins
  only) for the same candidates one at a time, and the ratio of the two;
* ``simulation``: the spec's time-domain loss of the same batch, and the batched term's
  time over it.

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

from tuner.analysis.linear import linearise, loop_margins, operating_state  # noqa: E402
from tuner.problem.build import build  # noqa: E402
from tuner.problem.problem import FrequencyConstraints  # noqa: E402
from tuner.spec import load  # noqa: E402

CONFIGS = ("linear_third_order_margins.yaml", "balancing_robot_pid_margins.yaml")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=32, help="candidates per batch")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    for name in CONFIGS:
        problem = build(load(ROOT / "configs" / name))
        term = next(t for t in problem.objective.screens if isinstance(t, FrequencyConstraints))
        z = np.random.default_rng(0).random((args.k, problem.space.dim))
        values = problem.candidate_values(z)
        term.values(problem, values)                  # the plant's linearisation, once
        batched = best_of(lambda: term.values(problem, values), args.repeats)[0]
        lin = linearise(problem, operating_state(problem))
        single = [{n: float(v[k]) for n, v in values.items()} for k in range(args.k)]
        one_by_one = best_of(lambda: [loop_margins(problem, v, lin) for v in single], 1)[0]
        simulation = best_of(lambda: problem.objective.loss(problem, values), args.repeats)[0]
        print(f"{name}: K = {args.k}: batched {batched * 1e3:.1f} ms, python-control "
              f"{one_by_one * 1e3:.0f} ms ({one_by_one / batched:.1f}x), simulation "
              f"{simulation * 1e3:.1f} ms (batched term / simulation "
              f"{batched / simulation:.2f})")


if __name__ == "__main__":
    main()
