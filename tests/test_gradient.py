"""The gradient-based optimisers: exact gradients, smooth surrogates, ipopt and hybrid runs."""

from __future__ import annotations

import dataclasses

from pathlib import Path

import numpy as np
import pytest
import yaml

from support import POSITION_CLAMP
from tuner.objectives.smooth import Smoothing
from tuner import spec as spec_module
from tuner.cli import main
from tuner.errors import SpecError
from tuner.optimisers import get_optimiser
from tuner.optimisers.gradient import Polisher, smooth_problem
from tuner.problem.build import build

ROOT = Path(__file__).resolve().parents[1]
PID = ROOT / "configs" / "balancing_robot_pid.yaml"
# the surrogates are checked on the loops without the position clamp, at the design tuned so
TUNED = ROOT / "configs" / "gains" / "balancing_robot_pid_unclamped.yaml"


def pid_problem(duration: float = 10.0):
    text = PID.read_text().replace("duration: 10", f"duration: {duration:g}")
    text = text.replace(POSITION_CLAMP, "")
    return build(spec_module.load_text(text, PID))


def tuned_point(problem, gains_file: Path = TUNED) -> np.ndarray:
    gains = yaml.safe_load(gains_file.read_text())["gains"]
    return problem.space.encode({name: gains[name] for name in problem.space.names})


FLC = ROOT / "configs" / "balancing_robot_flc_smooth.yaml"
DPP_PID = ROOT / "configs" / "double_pendulum_pdpid.yaml"
DPP_FLC = ROOT / "configs" / "double_pendulum_flc.yaml"
DPP_TUNED = ROOT / "configs" / "gains" / "double_pendulum_pdpid_tuned.yaml"
LINEAR = ROOT / "configs" / "linear_third_order_pid.yaml"
LINEAR_TUNED = ROOT / "configs" / "gains" / "linear_third_order_pid_tuned.yaml"

#: Steps (unit-cube units) of the finite-difference sweep, a factor sqrt(10) apart. The
#: stiffest entries of the double pendulum's Jacobian are truncation-bound (a central
#: difference is 1.8e-4 off at h = 1e-5 for theta2.kd), the smallest round-off-bound below
#: 1e-6, so no single step reaches 1e-5 on every entry (2e-5 at best, at 3e-6; 1e-4 at 1e-6).
STEPS = 10.0 ** -np.arange(2.5, 6.01, 0.5)


def dpp_spec(config: Path = DPP_PID, scenarios: tuple[str, ...] = (),
             duration: float | None = None) -> dict:
    """A double-pendulum spec as data: only ``scenarios`` (all if empty), each ``duration`` s
    long (the config's if None)."""
    data = yaml.safe_load(config.read_text())
    data["scenarios"] = [sc for sc in data["scenarios"] if not scenarios or sc["name"] in scenarios]
    for sc in data["scenarios"]:
        sc["duration"] = sc["duration"] if duration is None else duration
    return data


def smooth_dpp_flc(data: dict) -> dict:
    """configs/double_pendulum_flc.yaml made smooth: Sugeno loops with product AND.

    The output singletons are the Mamdani sets' centres times 0.69, the slope of the
    config's min/min centroid surface at the origin, so the scaling gains keep their
    meaning near zero; link 2's Gaussian sets (gaps and spreads) are tuned too.
    """
    for loop in data["controller"]["loops"]:
        loop.update({"inference": "sugeno", "and": "product",
                     "output": {"sets": ["NB", "NS", "ZE", "PS", "PB"],
                                "singletons": [-0.69, -0.345, 0.0, 0.345, 0.69]}})
        del loop["implication"], loop["defuzzification"]
    tuned = {"sets": ["NB", "NS", "ZE", "PS", "PB"], "shape": "gaussian", "tune": True,
             "symmetric": True, "spread": {"bounds": [0.3, 1.0], "initial": 0.5}}
    data["controller"]["loops"][3]["inputs"] = {"e": tuned, "de": dict(tuned)}
    return data


def load_data(data: dict, source: Path):
    """The Problem of a spec given as data (relative paths resolved from ``source``)."""
    return build(spec_module.load_text(yaml.safe_dump(data, sort_keys=False), source))


def richardson_jacobian(f, z: np.ndarray,
                        steps: np.ndarray = STEPS) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of ``f`` at ``z``, Richardson-extrapolated, the step chosen per entry.

    Along each coordinate, D(h) = f'(z) + c h^2 + O(h^4) at every step of the sweep
    (ratio q); R(h) = (q^2 D(h / q) - D(h)) / (q^2 - 1) cancels the h^2 term. Each
    entry takes the R that changes least from the one before it: large steps are
    truncation-bound, small ones round-off-bound, and where one turns into the other
    differs from entry to entry.

    Returns
    -------
    jacobian, error
        ``(M, P)``: the extrapolated derivatives, and the change between the two
        successive extrapolations at the chosen step (the reference's own error).
    """
    q2 = (steps[0] / steps[1]) ** 2
    columns, errors = [], []
    for i in range(z.size):
        central = []
        for h in steps:
            up, down = z.copy(), z.copy()
            up[i] += h
            down[i] -= h
            central.append((f(up) - f(down)) / (2 * h))
        D = np.array(central)
        R = (q2 * D[1:] - D[:-1]) / (q2 - 1)
        change = np.abs(np.diff(R, axis=0))
        best = np.argmin(change, axis=0)[None]
        columns.append(np.take_along_axis(R[1:], best, 0)[0])
        errors.append(np.take_along_axis(change, best, 0)[0])
    return np.array(columns).T, np.array(errors).T


def assert_gradients_match(problem, z0: np.ndarray) -> None:
    """The AD Jacobian of the smooth cost and constraints against `richardson_jacobian`.

    Forward mode (one sweep per parameter) and reverse mode (one per output) must
    agree to round-off, and both with the converged differences to 1e-5 relative.
    Entries below 1e-8 of the output's size (at least 1) per unit of the cube are
    compared absolutely at that level: f's round-off (up to 5e-13 of its size on the
    double pendulum) divided by the step leaves nothing finer to resolve there.
    """
    import casadi as ca

    smooth = smooth_problem(problem, Smoothing())
    outputs = ca.vertcat(smooth.cost, smooth.constraints)
    n, m = smooth.z.numel(), outputs.numel()
    f = ca.Function("f", [smooth.z], [outputs])
    forward = ca.Function("forward", [smooth.z], [ca.jtimes(outputs, smooth.z, ca.DM.eye(n))])
    reverse = ca.Function("reverse", [smooth.z],
                          [ca.jtimes(outputs, smooth.z, ca.DM.eye(m), True).T])
    value = np.array(f(z0)).ravel()
    size = np.maximum(np.abs(value), 1.0)[:, None]
    jac_forward, jac_reverse = np.array(forward(z0)), np.array(reverse(z0))
    assert np.all(np.abs(jac_forward - jac_reverse) <= 1e-10 * size)
    reference, error = richardson_jacobian(lambda z: np.array(f(z)).ravel(), z0)
    tolerance = 1e-5 * np.abs(reference) + 1e-8 * size
    assert np.all(error <= tolerance), "the differences did not converge"
    np.testing.assert_array_less(np.abs(jac_reverse - reference), tolerance)


@pytest.mark.parametrize("config", [
    "robot-pid", "dpp-pid-short",
    pytest.param("robot-flc", marks=pytest.mark.slow),
    pytest.param("dpp-pid", marks=pytest.mark.slow),
    pytest.param("dpp-flc", marks=pytest.mark.slow)])
def test_gradients_match_converged_finite_differences(config: str) -> None:
    if config == "robot-pid":
        problem = pid_problem()
        z0 = tuned_point(problem)
        # the tilt step saturates the motors: the gradient is exact on each side of the clip
        assert problem.simulate(problem.candidate_values(z0[None])).u.max() == 20
    elif config == "robot-flc":
        problem = build(spec_module.load(FLC))
        z0 = problem.space.start()
    else:
        data = {"dpp-pid-short": lambda: dpp_spec(scenarios=("held1", "lift"), duration=3),
                "dpp-pid": dpp_spec,
                "dpp-flc": lambda: smooth_dpp_flc(dpp_spec(DPP_FLC))}[config]()
        problem = load_data(data, DPP_PID)
        z0 = problem.space.start()
    assert_gradients_match(problem, z0)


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
    margin = problem.margin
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


def test_smooth_surrogates_honour_the_target() -> None:
    import casadi as ca

    # an 80 N push held on link 1 from 1 s: the links settle to the lean that holds it,
    # which "target: final" accepts and "target: reference" (upright) does not
    itae = {}
    for target in ("final", "reference"):
        data = dpp_spec(scenarios=("held1",))
        specs = data["scenarios"][0]["specs"]
        for signal in ("theta1", "theta2", "deltaL", "deltaR"):
            specs[signal] = {**specs[signal], "target": target}
        data["objective"]["cost"] = [{"metric": "itae", "signal": "theta1", "weight": 1}]
        problem = load_data(data, DPP_PID)
        z = tuned_point(problem, DPP_TUNED)
        smooth = smooth_problem(problem, Smoothing())
        cost, g = (np.array(v).ravel() for v in
                   ca.Function("f", [smooth.z], [smooth.cost, smooth.constraints])(z))
        exact = problem.assess(problem.simulate(problem.candidate_values(z[None])),
                               tightened=True)
        itae[target] = exact.cost[0]
        assert cost[0] == pytest.approx(exact.cost[0], rel=2e-3)
        for c, passed, gc in zip(problem.constraints, exact.passed[0], g):
            assert (gc <= 0) == passed, f"{target} {c}: surrogate {gc}, exact passed {passed}"
        settles = {c.signal: p for c, p in zip(problem.constraints, exact.passed[0])
                   if c.metric == "settling_time"}
        assert settles["theta1"] == settles["deltaL"] == (target == "final")
    assert itae["reference"] > 5 * itae["final"]  # the lean is most of the error upright


def test_smooth_surrogates_read_a_plants_own_outputs() -> None:
    import casadi as ca

    from tuner import spec as spec_module
    from tuner.problem.build import build

    # the transfer-function plant measures y = C x, which is no state: the surrogates must
    # read it, as the exact metrics do (they read the state at y's index before)
    problem = build(spec_module.load(LINEAR))
    z = tuned_point(problem, LINEAR_TUNED)
    smooth = smooth_problem(problem, Smoothing())
    cost = float(ca.Function("f", [smooth.z], [smooth.cost])(z))
    exact = problem.assess(problem.simulate(problem.candidate_values(z[None])), tightened=True)
    assert cost == pytest.approx(exact.cost[0], rel=5e-3)   # reading the state: 114 for 5.28


def test_ipopt_tunes_through_the_cli(tmp_path: Path) -> None:
    # short scenarios and the cost alone: the exact loss is then the cost, which
    # IPOPT must lower from the start within a small budget
    data = yaml.safe_load(PID.read_text())
    for sc in data["scenarios"]:
        sc["duration"] = 3
        del sc["specs"]
    data["baseline"]["gains"] = str(TUNED)
    del data["baselines"]["report"]   # tests/test_baseline_report.py covers them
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


@pytest.mark.slow
@pytest.mark.parametrize(("optimiser", "budget"), [("ipopt", 256), ("hybrid", 512)])
def test_gradient_optimisers_tune_the_double_pendulum(optimiser: str, budget: int,
                                                      tmp_path: Path) -> None:
    out = tmp_path / "run"
    status = main(["tune", str(DPP_PID), "--optimiser", optimiser, "--budget", str(budget),
                   "--skip-check", "--quiet", "--out", str(out)])
    assert status in (0, 1)  # 1: a constraint or the linear stability verdict fails
    history = [yaml.safe_load(line) for line in (out / "history.jsonl").read_text().splitlines()]
    summary = yaml.safe_load((out / "summary.json").read_text())
    problem = build(spec_module.load(DPP_PID))
    assert summary["optimiser"] == optimiser
    assert summary["nfev"] <= budget
    # the answer written is the one the exact loss (with its stability screen) ranked best
    tuned = tuned_point(problem, out / "gains.yaml")
    assert problem.loss(tuned[None])[0] == pytest.approx(history[-1]["best_loss"], rel=1e-6)
    assert history[-1]["best_loss"] <= history[0]["best_loss"]
    if optimiser == "hybrid":  # its first polish meets every constraint
        assert history[-1]["best_feasible"]


ENVELOPE = ROOT / "configs" / "linear_third_order_envelope.yaml"


@pytest.mark.parametrize("optimiser", ["ipopt", "hybrid"])
@pytest.mark.parametrize("config", [ENVELOPE, ROOT / "configs" / "linear_third_order_margins.yaml"])
def test_gradient_optimisers_keep_the_budget_as_a_hard_cap(optimiser: str, config: Path) -> None:
    # IPOPT's line searches on the envelope try about four points an iteration, twice what
    # one is budgeted for; the margins' polish refines its frequency grid under the same cap
    problem = build(spec_module.load(config))
    rows = []

    def exact(Z: np.ndarray) -> np.ndarray:
        rows.append(len(Z))
        return problem.loss(Z)

    result = get_optimiser(optimiser)(exact, problem.space.dim, 300, np.random.default_rng(0),
                                      problem=problem)
    assert sum(rows) < result.nfev <= 300   # the exact rows and IPOPT's rollouts


def test_a_polish_counts_every_call_ipopt_makes_and_stops_within_its_budget() -> None:
    problem = build(spec_module.load(ENVELOPE))
    start = problem.space.start()
    few = Polisher(problem, Smoothing(), max_iter=5)
    _, spent, status = few.solve(start, 10_000)
    assert status == "Maximum_Iterations_Exceeded"
    stats = few._solver.stats()   # IPOPT's own count of its calls, which leaves out one
    # call of the objective and one of the constraints that CasADi makes besides
    assert spent == (1 + 2 + stats["n_call_nlp_f"] + stats["n_call_nlp_g"]
                     + few._gradient_cost * stats["n_call_nlp_grad_f"]
                     + few._jacobian_cost * stats["n_call_nlp_jac_g"])
    polisher = Polisher(problem, Smoothing())
    for budget in (60, 100, 150):
        _, spent, _ = polisher.solve(start, budget)
        assert budget - polisher.simulations_per_iteration < spent <= budget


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
    # without the position clamp, whose kink the smooth start cannot get past, the start
    # is feasible
    clamp = "      output_limits: [-3, 3]\n"
    problem = build(spec_module.load_text(FLC.read_text().replace(clamp, ""), FLC))
    # the time-domain loss only: the stability screen has its own tests
    problem = dataclasses.replace(problem, objective=dataclasses.replace(problem.objective,
                                                                     screens=()))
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
