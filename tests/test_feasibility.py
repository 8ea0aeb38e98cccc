"""Tests of tuner.analysis.feasibility: can any admissible input meet a scenario?

Robot scenarios use Nasir et al.'s Table I robot, both
motors within +-20 V, 10 s allowed, and the bands theta -> 0 +- 2 % of |theta0| and
x -> 0 +- 0.02 m (a 2 cm band on position; a looser x band does not change
feasibility within 10 s, only the minimum time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from tuner.plants.balancing_robot import BalancingRobot
from tuner.analysis import feasibility
from tuner.analysis.feasibility import RecoveryProblem, check, min_time, solve
from tuner.maths.ops import NUMPY, Ops

ROBOT = BalancingRobot()


def robot_problem(theta0: float, volts: float = 20.0, horizon: float = 10.0,
                  x_target: float = 0.0) -> RecoveryProblem:
    """Recover the robot from rest at tilt ``theta0`` (rad) to rest at ``x_target`` (m)."""
    x0 = np.zeros(6)
    x0[2] = theta0
    theta_tol = 0.02 * abs(theta0) if theta0 else 0.01
    return RecoveryProblem(ROBOT, x0, np.full(2, -volts), np.full(2, volts),
                           {"theta": (0.0, theta_tol), "x": (x_target, 0.02)}, horizon)


def hold_voltage(theta: float, robot: BalancingRobot = ROBOT) -> float:
    """Voltage on both motors holding the robot at rest-speed tilt ``theta`` (theta'' = 0), V.

    From the two Lagrange equations with x' = theta' = 0 and theta'' = 0:
    tau (alpha + Mp l cos(theta) / r) = alpha Mp g l sin(theta), tau = 2 (km / R) V.
    """
    alpha = 2 * robot.Mw + 2 * robot.Jw / robot.r**2 + robot.Mp
    torque = (alpha * robot.Mp * robot.g * robot.l * math.sin(theta)
              / (alpha + robot.Mp * robot.l * math.cos(theta) / robot.r))
    return torque * robot.R / (2 * robot.km)


@dataclass(frozen=True)
class DoubleIntegrator:
    """x'' = u: the toy plant whose minimum time to rest is known (bang-bang)."""

    state_names: ClassVar[tuple[str, ...]] = ("x", "v")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m/s")
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("m/s^2",)
    disturbance_names: ClassVar[tuple[str, ...]] = ()
    state_limits: ClassVar[dict[str, tuple[float, float]]] = {}

    def dynamics(self, x: Any, u: Any, d: Any, ops: Ops) -> Any:
        """``[x', v'] = [v, u]``."""
        _, velocity = ops.unpack(x)
        (acceleration,) = ops.unpack(u)
        return ops.pack([velocity, acceleration])

    def failed(self, x: np.ndarray) -> np.ndarray:
        """True for each row ``(K,)`` that is not finite."""
        return ~np.all(np.isfinite(x), axis=-1)


@dataclass(frozen=True)
class FragileIntegrator(DoubleIntegrator):
    """The double integrator with a failure its state limits do not know: ``x < 0.5`` m."""

    def failed(self, x: np.ndarray) -> np.ndarray:
        """True for each row ``(K,)`` that is not finite or below x = 0.5 m."""
        return super().failed(x) | (x[..., 0] < 0.5)


@pytest.fixture(scope="module")
def half_rad_report():
    """The paper's own scenario: recover from 0.5 rad with |V| <= 20 V in 10 s."""
    return check(robot_problem(0.5))


def test_hold_voltage_matches_reference() -> None:
    # plants.md: holding 0.5 rad needs at least 43 V; with 20 V at most 0.237 rad is held.
    assert hold_voltage(0.5) == pytest.approx(43.1, abs=0.1)
    assert brentq(lambda th: hold_voltage(th) - 20.0, 0.0, 1.0) == pytest.approx(0.237, abs=1e-3)


@pytest.mark.slow
def test_half_rad_is_infeasible(half_rad_report) -> None:
    assert not half_rad_report.feasible
    assert half_rad_report.outcome == feasibility.INFEASIBLE
    assert half_rad_report.min_time is None
    assert half_rad_report.state == "theta"
    assert half_rad_report.lines()[0].startswith(
        "infeasible: no input within +-20 V recovers theta = 0.5 rad within 10 s")


@pytest.mark.slow
def test_largest_recoverable_tilt(half_rad_report) -> None:
    # Recovery needs more than holding, so it cannot exceed the 20 V hold limit
    # (0.237 rad, plus the 0.01 rad bisection width); plants.md: 0.20 recovers, 0.25 not.
    recoverable = half_rad_report.largest_recoverable
    assert 0.20 <= recoverable <= 0.25
    assert recoverable <= brentq(lambda th: hold_voltage(th) - 20.0, 0.0, 1.0) + 0.01


@pytest.mark.slow
def test_voltage_needed_for_half_rad(half_rad_report) -> None:
    # Lower bound: below the hold voltage (43.1 V) theta'' > 0 at t = 0 and the tilt
    # only grows (the back-EMF, 0.12 V per m/s, cannot make up for it). Just above
    # it the body leaves the unstable hold equilibrium towards upright at about
    # 13 1/s, so 10 s need only a little more: we find 43.2 V, and an independent
    # solve_ivp run at a constant 43.5 V tilts the body back (0.5 -> 0.24 rad in
    # 0.4 s). plants.md's "about 60 V" is not reproduced; the brief's [45, 80] V
    # band would wrongly reject the physically right answer, so the band here is
    # [hold voltage, hold voltage + 10 %].
    low, high = half_rad_report.required_inputs
    needed = float(high.max())
    assert np.allclose(low, -high)
    assert hold_voltage(0.5) <= needed <= 1.1 * hold_voltage(0.5)


def test_constant_hold_voltage_tilts_back() -> None:
    # The physics behind the number above, by an independent integrator.
    def rate(volts: float):
        return lambda t, x: ROBOT.dynamics(x[None], np.full((1, 2), volts),
                                           np.zeros((1, 3)), NUMPY)[0]
    x0 = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
    above = solve_ivp(rate(43.5), (0.0, 0.4), x0, rtol=1e-10, atol=1e-12).y[2, -1]
    below = solve_ivp(rate(42.5), (0.0, 0.4), x0, rtol=1e-10, atol=1e-12).y[2, -1]
    assert above < 0.3 and below > 0.7


def test_small_tilt_recovery_resimulated_with_solve_ivp() -> None:
    # Open loop the found inputs cannot be replayed: the unstable pole (+13.1 1/s)
    # turns integration differences into a fall within about 1 s. The result's LQR
    # gains (applied at the nodes, sample and hold, clipped) make the replay well
    # posed; the applied input is still admissible.
    problem = robot_problem(0.2)
    result = solve(problem)
    assert result.feasible, result.status
    x = problem.x0.copy()
    for k in range(problem.intervals):
        u = np.clip(result.u[k] + result.gain[k] @ (x - result.x[k]),
                    problem.input_low, problem.input_high)
        x = solve_ivp(lambda t, s, u=u: ROBOT.dynamics(s[None], u[None], np.zeros((1, 3)),
                                                       NUMPY)[0],
                      (result.t[k], result.t[k + 1]), x, method="DOP853",
                      rtol=1e-10, atol=1e-12).y[:, -1]
        assert abs(x[2]) < math.pi / 2
    for name, (value, tol) in problem.targets.items():
        assert abs(x[ROBOT.state_names.index(name)] - value) <= tol, name


@pytest.mark.slow
def test_small_tilt_check_reports_min_time() -> None:
    report = check(robot_problem(0.2))
    assert report.feasible
    assert 0.3 < report.min_time < 2.0
    assert report.lines()[1].startswith("minimum time to rest inside the targets")


def test_position_step_is_feasible() -> None:
    result = solve(robot_problem(0.0, x_target=1.0))
    assert result.feasible, result.status
    assert result.x[-1, 0] == pytest.approx(1.0, abs=0.02)


@pytest.mark.slow
def test_min_time_grows_with_tighter_limit() -> None:
    fast = min_time(robot_problem(0.1, volts=20.0), tol=0.01)
    slow = min_time(robot_problem(0.1, volts=10.0), tol=0.01)
    assert fast is not None and slow is not None
    assert slow >= fast


def test_double_integrator_bang_bang_time() -> None:
    # From x = 1 at rest to x = 0 +- 0.01 at rest with |u| <= 1: accelerate then
    # brake, T = 2 sqrt(0.99) = 1.99 s (2 s exactly for a zero band).
    problem = RecoveryProblem(DoubleIntegrator(), np.array([1.0, 0.0]), np.array([-1.0]),
                              np.array([1.0]), {"x": (0.0, 0.01)}, horizon=5.0)
    assert min_time(problem, tol=0.02) == pytest.approx(2.0, abs=0.05)


def test_double_integrator_infeasible_when_too_short() -> None:
    problem = RecoveryProblem(DoubleIntegrator(), np.array([1.0, 0.0]), np.array([-1.0]),
                              np.array([1.0]), {"x": (0.0, 0.01)}, horizon=1.8)
    assert solve(problem).outcome == feasibility.INFEASIBLE
    assert min_time(problem) is None


def test_trajectory_the_plant_calls_failed_is_not_feasible() -> None:
    # The bang-bang recovery to x = 0 is feasible for the double integrator (above), but
    # every way there passes x < 0.5 m, which this plant's own failure test flags: the
    # NLP's bounds do not know it, the re-integration does.
    problem = RecoveryProblem(FragileIntegrator(), np.array([1.0, 0.0]), np.array([-1.0]),
                              np.array([1.0]), {"x": (0.0, 0.01)}, horizon=5.0)
    result = solve(problem)
    assert result.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert math.isinf(result.terminal_error)
    assert result.outcome == feasibility.UNDETERMINED
    assert result.reason == "IPOPT's trajectory made the plant fail when re-integrated"


def test_solver_stopped_early_is_not_determined(monkeypatch) -> None:
    # The 2 s bang-bang recovery is feasible; IPOPT cut off after 2 iterations must
    # say nothing about it, neither feasible nor infeasible (a grid of its own, so
    # the cached solvers keep their options).
    monkeypatch.setitem(feasibility._IPOPT_OPTIONS, "max_iter", 2)
    problem = RecoveryProblem(DoubleIntegrator(), np.array([1.0, 0.0]), np.array([-1.0]),
                              np.array([1.0]), {"x": (0.0, 0.01)}, horizon=5.0, intervals=23)
    result = solve(problem)
    assert result.status == "Maximum_Iterations_Exceeded"
    assert result.outcome == feasibility.UNDETERMINED
    report = check(problem)
    assert report.outcome == feasibility.UNDETERMINED
    assert report.largest_recoverable is None and report.limit_factor is None
    (line,) = report.lines()
    assert line.startswith("not determined: IPOPT stopped without an answer "
                           "(Maximum_Iterations_Exceeded, ")


@pytest.mark.slow
def test_double_pendulum_push_is_not_called_infeasible() -> None:
    # Regression: on the seed-000 held push (80 N at link 1 from 1 s) IPOPT stops at its
    # CPU limit, and that was reported as infeasible although the tuned PD-PID meets the
    # scenario (tests/test_witness.py). Whatever IPOPT does here, it proves no infeasibility.
    from pathlib import Path

    from tuner.problem.build import build
    from tuner.spec import load
    from tuner.commands.verdict import recovery_problem

    config = Path(__file__).resolve().parent.parent / "configs" / "double_pendulum_pdpid.yaml"
    problem = build(load(config))
    held = [sc.name for sc in problem.scenarios].index("held1")
    result = solve(recovery_problem(problem, held))
    assert result.outcome != feasibility.INFEASIBLE, result.status


def test_terminal_riccati_matches_value_iteration() -> None:
    # The cost-to-go at the final time is the stationary Riccati solution of the shipped
    # robot config's interval map at rest (scipy's solve_discrete_are); iterating the
    # Riccati recursion to convergence from Q gives the same LQR gain.
    from pathlib import Path

    from tuner.problem.build import build
    from tuner.spec import load
    from tuner.commands.verdict import recovery_problem

    config = Path(__file__).resolve().parent.parent / "configs" / "balancing_robot_pid.yaml"
    problem = recovery_problem(build(load(config)), 0)
    nlp = feasibility._transcription(problem.plant, problem.intervals, problem.substeps)
    h = problem.horizon / problem.intervals
    d_hold = np.zeros((len(problem.plant.disturbance_names), problem.substeps))
    a, b = feasibility._linearise(nlp, np.zeros((1, nlp.n)), np.zeros((1, nlp.m)), d_hold, h)
    a, b = a[0], b[0]
    assert np.max(np.abs(np.linalg.eigvals(a))) > 1.0  # the robot at rest is unstable
    sx, su = feasibility._state_scale(problem), feasibility._input_scale(problem)
    q, r = np.diag(1.0 / sx**2), np.diag(1.0 / su**2)
    cost = q
    for _ in range(5000):
        gain = -np.linalg.solve(r + b.T @ cost @ b, b.T @ cost @ a)
        closed = a + b @ gain
        cost = q + gain.T @ r @ gain + closed.T @ cost @ closed
        cost = 0.5 * (cost + cost.T)
    (found,) = feasibility._lqr_gains(a[None], b[None], a, b, sx, su)
    assert np.allclose(found, gain, rtol=1e-8, atol=1e-10 * np.max(np.abs(gain)))
