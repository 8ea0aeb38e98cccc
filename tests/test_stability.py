"""The stability screen agrees with the full linear check and steers the search."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from conftest import POSITION_CLAMP

from tuner import spec as spec_module
from tuner.linear import check_stability
from tuner.problem import build
from tuner.stability import UNSTABLE_TOLERANCE, stability_record

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "balancing_robot_pid.yaml"


def _problem(clamped: bool = True):
    text = CONFIG.read_text()
    return build(spec_module.load_text(text if clamped else text.replace(POSITION_CLAMP, ""),
                                       CONFIG))


def test_screen_radius_is_the_largest_closed_loop_pole_of_the_full_check() -> None:
    problem = _problem()
    base = dict(problem.values)
    rows = []
    for ki in (-0.5, 0.0, 0.4, 1.0):  # a positive position integral gives a slow growing mode
        rows.append({**base, "position.kp": -16.0, "position.kd": -42.9, "position.ki": ki,
                     "tilt.kp": -479.0, "tilt.ki": 32.7, "tilt.kd": -34.5})
    batch = {name: np.array([r[name] for r in rows]) for name in base}
    radii = problem.stability_screen.radii(batch)
    for row, radius in zip(rows, radii):
        poles = check_stability(problem, row, []).variants[0][1]
        assert radius == np.max(np.abs(poles.z)) or abs(radius - np.max(np.abs(poles.z))) < 1e-9
    assert radii[0] <= 1 + UNSTABLE_TOLERANCE and radii[2] > 1 + 1e-5 and radii[3] > radii[2]


def test_an_unstable_feasible_candidate_scores_as_infeasible() -> None:
    problem = _problem(clamped=False)
    gains = spec_module.read_gains_file(ROOT / "configs" / "gains" /
                                        "balancing_robot_pid_unclamped.yaml",
                                        problem.controller.parameter_names)
    z = problem.space.encode({name: gains[name] for name in problem.space.names})
    values = problem.candidate_values(np.atleast_2d(z))
    unscreened = problem.assess(problem.simulate(values)).loss
    assert unscreened[0] < 1e7  # meets every constraint as written ...
    assert problem.stability_screen.radii(values)[0] > 1 + 1e-5  # ... but drifts away
    record = stability_record(problem, {**problem.values, **gains})
    assert record["stable"] is False and "growing: position" in record["lines"][0]
    screened = problem._screened(values, unscreened)
    assert screened[0] >= 1e7
