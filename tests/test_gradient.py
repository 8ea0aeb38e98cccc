"""The gradient-based optimisers: exact gradients, smooth surrogates, ipopt and hybrid runs."""

from __future__ import annotations

import dataclasses

from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import POSITION_CLAMP
from objectives.smooth import Smoothing
from tuner import spec as spec_module
from tuner.cli import main
from tuner.errors import SpecError
from tuner.optimisers import get_optimiser
from tuner.optimisers.gradient import smooth_problem
from tuner.problem import build

ROOT = Path(__file__).resolve().parents[1]
PID = ROOT / "configs" / "balancing_robot_pid.yaml"
# the surrogates are checked on the loops without the position clamp, at the design tuned so
TUNED = ROOT / "configs" / "gains" / "balancing_robot_pid_unclamped.yaml"


def pid_problem(duration: float = 10.0):
    text = PID.read_text().replace("duration: 10", f"duration: {duration:g}")
    text = text.replace(POSITION_CLAMP, "")
    return build(spec_module.load_text(text, PID))


def tuned_point(problem) -> np.ndarray:
    gains = yaml.safe_load(TUNED.read_text())["gains"]
    return problem.space.encode({name: gains[name] for name in problem.space.names})


FLC = ROOT / "configs" / "balancing_robot_flc_smooth.yaml"


@pytest.mark.parametrize("config", ["pid", pytest.param("flc", marks=pytest.mark.slow)])
def test_gradients_match_central_finite_differences(config: str) -> None:
    import casadi as ca

    problem = pid_problem() if config == "pid" else build(spec_module.load(FLC))
    smooth = smooth_problem(problem, Smoothing())
    outputs = ca.vertcat(smooth.cost, smooth.constraints)
    f = ca.Function("f", [smooth.z], [outputs, ca.jacobian(outputs, smooth.z)])
    z0 = tuned_point(problem) if config == "pid" else problem.space.start()
    # the tilt step saturates the motors: the gradient is exact on each side of the clip
    assert problem.simulate(problem.candidate_values(z0[None])).u.max() == 20
    value, jac = (np.array(v) for v in f(z0))
    h = 1e-6
    for i in range(z0.size):
        up, down = z0.copy(), z0.copy()
        up[i] += h
        down[i] -= h
        fd = (np.array(f(up)[0]) - np.array(f(down)[0])).ravel() / (2 * h)
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-5,
                                   atol=1e-7 * max(1.0, np.abs(value).max()))


def test_smooth_surrogates_track_the_exact_metrics() -> None:
    problem = pid_problem()
    smoothing = Smoothing()
    smooth = smooth_problem(problem, smoothing)
    import casadi as ca

    f = ca.Function("f", [smooth.z], [smooth.cost, smooth.constraints])
    z0 = tuned_point(problem)
    cost, g = (np.array(v).ravel() for v in f(z0))
    exact = problem.assess(problem.simulate(problem.candidate_values(z0[None])), tightened=True)
    assert cost[0] == pytest.approx(exact.cost[0], rel=2e-3)
    margin = problem.spec.margin
    for c, value, gc in zip(problem.constraints, exact.values[0], g):
        bound = c.bound - margin * abs(c.bound)
        if c.metric in ("overshoot", "steady_state_error"):
            # log-sum-exp and the smooth |.| bound the exact values from above
            smooth_value = bound + gc * bound
            assert value <= smooth_value + 1e-9
            assert smooth_value - value < 0.1 * np.log(1001) + 0.2
        # the surrogate says "met" only where the exact constraint is met
        if gc <= 0:
            assert value <= bound, f"{c}: surrogate {gc}, exact {value}"


def test_ipopt_tunes_through_the_cli(tmp_path: Path) -> None:
    # short scenarios and the cost alone: the exact loss is then the cost, which
    # IPOPT must lower from the start within a small budget
    data = yaml.safe_load(PID.read_text())
    for sc in data["scenarios"]:
        sc["duration"] = 3
        del sc["specs"]
    data["baseline"]["gains"] = str(TUNED)
    cfg = tmp_path / "short.yaml"
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    status = main(["tune", str(cfg), "--optimiser", "ipopt", "--budget", "80", "--skip-check",
                   "--quiet", "--out", str(out)])
    assert status == 0
    history = [yaml.safe_load(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert len(history) == 2  # the start, then IPOPT's end point
    summary = yaml.safe_load((out / "summary.json").read_text())
    assert summary["optimiser"] == "ipopt" and 2 < summary["nfev"] <= 80 + 20
    problem = build(spec_module.load(cfg))
    gains = yaml.safe_load((out / "gains.yaml").read_text())["gains"]
    tuned = problem.space.encode(gains)
    assert problem.loss(tuned[None])[0] == pytest.approx(history[-1]["best_loss"], rel=1e-6)
    assert history[-1]["best_loss"] < 0.9 * history[0]["best_loss"]  # IPOPT improved


def test_ipopt_rejects_integer_parameters() -> None:
    cfg = ROOT / "configs" / "balancing_robot_flc.yaml"
    problem = build(spec_module.load(cfg))
    if not any(p.integer for p in problem.space.parameters):
        pytest.skip("the FLC config tunes no rule consequents")
    with pytest.raises(SpecError) as info:
        get_optimiser("ipopt")(problem.loss, problem.space.dim, 10, np.random.default_rng(0),
                               problem=problem)
    assert "integer" in str(info.value)


@pytest.mark.parametrize("optimiser", ["ipopt", "hybrid"])
def test_non_smooth_fuzzy_loops_are_a_one_line_error(optimiser: str, tmp_path: Path,
                                                     capsys) -> None:
    cfg = ROOT / "configs" / "balancing_robot_flc.yaml"  # and: min, implication: min
    status = main(["tune", str(cfg), "--optimiser", optimiser, "--skip-check", "--quiet",
                   "--out", str(tmp_path / "run")])
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: controller.loops[0]: fuzzy loop")


@pytest.mark.slow
def test_ipopt_tunes_smooth_flc_gains_and_sets() -> None:
    problem = build(spec_module.load(FLC))
    # the time-domain loss only: the stability screen has its own tests
    problem = dataclasses.replace(problem, spec=dataclasses.replace(
        problem.spec, stability=dataclasses.replace(problem.spec.stability, search=False)))
    start = problem.space.start()
    result = get_optimiser("ipopt")(problem.loss, problem.space.dim, 1500,
                                    np.random.default_rng(0), x0=start, problem=problem)
    assert result.fun < problem.loss(start[None])[0] < 1e7  # feasible start, lower loss


def test_hybrid_answer_is_ranked_by_the_exact_loss() -> None:
    problem = pid_problem(duration=4.0)
    rows: list[np.ndarray] = []
    losses: list[np.ndarray] = []

    def exact(Z: np.ndarray) -> np.ndarray:
        rows.append(Z.copy())
        losses.append(problem.loss(Z))
        return losses[-1]

    result = get_optimiser("hybrid")(exact, problem.space.dim, 100, np.random.default_rng(1),
                                     problem=problem, popsize=10, starts=1)
    every = np.concatenate(losses)
    assert result.fun == every.min()
    assert result.fun == pytest.approx(problem.loss(result.x[None])[0], rel=1e-12)
    # the polished point was scored by the exact loss: one row after the CMA-ES batches
    assert len(rows[-1]) == 1
    assert result.nfev >= every.size
