"""The compiled loop's streamed metrics equal those computed on its traces, bit for bit."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from tuner import spec as spec_module
from tuner.objectives import metrics
from tuner.objectives.specs import Constraint, MetricTable, TraceMetrics
from tuner.problem.build import build
from tuner.problem.problem import Problem
from tuner.simulation import compiled
from tuner.simulation.compiled import STREAMED, compiler_available, obstacle, pairwise_leaves

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))

pytestmark = pytest.mark.skipif(not compiler_available(), reason="no C compiler")


def compiled_problem(config: Path) -> Problem:
    """The Problem of ``config`` on ``simulation.backend: compiled``."""
    document = yaml.safe_load(config.read_text())
    document.setdefault("simulation", {})["backend"] = "compiled"
    return build(spec_module.load_text(yaml.safe_dump(document, sort_keys=False), config))


def candidates(problem: Problem, config: Path) -> dict[str, np.ndarray]:
    """17 seeded candidates of the search space (most of the robots' fall) and the gains
    shipped for the config (tuned and baseline gains, which stay up)."""
    values = problem.candidate_values(np.random.default_rng(5).random((17, problem.space.dim)))
    for gains in sorted((ROOT / "configs" / "gains").glob(f"{config.stem}_*.yaml")):
        row = {**problem.values, **spec_module.read_gains_file(gains, tuple(problem.values))}
        values = {n: np.append(v, row[n]) for n, v in values.items()}
    return values


def trace_scores(problem: Problem, values: dict, plant_values: dict | None = None
                 ) -> TraceMetrics:
    """The trace path of `Problem.scores`: the metrics computed on the simulated trace."""
    return TraceMetrics(problem.simulate(values, plant_values))


@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_streamed_metrics_and_loss_equal_the_trace_paths_on_every_shipped_config(
        config: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    nominal = build(spec_module.load(config))
    if obstacle(nominal.plant, nominal.controller) is not None:
        pytest.skip("this config's loops do not compile")
    problem = compiled_problem(config)
    values = candidates(problem, config)
    streamed = problem.scores(values)
    kernel = all(c.metric in STREAMED for c in problem.constraints) \
        and all(t.metric in STREAMED for t in problem.cost)
    # a metric the kernel does not compute (an envelope) is scored on the trace instead
    assert isinstance(streamed, MetricTable if kernel else TraceMetrics)
    expected = problem.assess(problem.simulate(values), tightened=True)
    got = problem.assess(streamed, tightened=True)
    assert got.metrics.keys() == expected.metrics.keys()
    for key, value in expected.metrics.items():
        np.testing.assert_array_equal(got.metrics[key], value, err_msg=str(key))
    np.testing.assert_array_equal(got.survival, expected.survival)
    np.testing.assert_array_equal(got.loss, expected.loss)
    z = np.random.default_rng(6).random((9, problem.space.dim))
    losses = problem.loss(z)
    monkeypatch.setattr(Problem, "scores", trace_scores)
    np.testing.assert_array_equal(losses, problem.loss(z))


def test_rows_that_fall_in_the_window_and_rows_that_stand_are_both_checked() -> None:
    config = ROOT / "configs" / "balancing_robot_pid.yaml"
    problem = compiled_problem(config)
    values = candidates(problem, config)
    fell = problem.assess(problem.scores(values)).fell
    assert fell.any() and not fell.all()


def test_a_plant_with_outputs_that_fails_is_fed_its_frozen_outputs_for_every_metric(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    from test_compiled import servo_problem

    monkeypatch.setattr(compiled, "_warned", set())  # the fallback below warns, once a process

    problem = servo_problem(tmp_path)
    every = tuple(Constraint(scenario.name, signal, name, 1.0)
                  for scenario in problem.scenarios for name in STREAMED
                  for signal in ("pos" if metrics.METRICS[name].kind == "response" else "f",))
    problem = dataclasses.replace(problem, constraints=every)
    values = {**problem.values, "pos.kp": np.array([20.0, 80, 60, 10, 80]),
              "pos.kd": np.array([4, 0, 0.2, 2, 0.1])}
    streamed = problem.scores(values)
    kernel = all(c.metric in STREAMED for c in problem.constraints) \
        and all(t.metric in STREAMED for t in problem.cost)
    # a metric the kernel does not compute (an envelope) is scored on the trace instead
    assert isinstance(streamed, MetricTable if kernel else TraceMetrics)
    expected = problem.assess(problem.simulate(values))
    assert 0 < expected.fell.sum() < expected.fell.size  # some overshoot past 1.5 m
    got = problem.assess(streamed)
    assert len(got.metrics) == len(STREAMED) * 2
    for key, value in expected.metrics.items():
        np.testing.assert_array_equal(got.metrics[key], value, err_msg=str(key))
    np.testing.assert_array_equal(got.loss, expected.loss)
    # a constant of the code given another value: the trace path, simulated on NumPy
    stiffer = {"stiffness": np.array([4.0, 6.0, 4.0, 6.0, 4.0])}
    assert isinstance(problem.scores(values, stiffer), TraceMetrics)
    assert "plant field 'stiffness' differs" in capsys.readouterr().err


def test_streamed_metrics_do_not_depend_on_threads_or_on_a_rows_block() -> None:
    problem = compiled_problem(ROOT / "configs" / "linear_third_order_pid.yaml")
    values = problem.candidate_values(np.random.default_rng(1).random((11, problem.space.dim)))
    many = problem.scores(values)
    loop = problem.simulator.__self__
    object.__setattr__(problem, "simulator", dataclasses.replace(loop, threads=1).simulate)
    one = problem.scores(values)
    single = problem.scores({n: v[3:4] for n, v in values.items()})  # a batch of 1 row per call
    for key, value in many.values.items():
        np.testing.assert_array_equal(one.values[key], value)
        np.testing.assert_array_equal(single.values[key], value[3:4])


def test_a_metric_the_kernel_does_not_stream_is_computed_on_the_trace(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def final_value(t, y, r, *, scale=None, band=0.02):
        return np.asarray(y, dtype=float)[:, -1]

    monkeypatch.setitem(metrics.METRICS, "final_value", metrics.MetricInfo(
        final_value, "signal", "response", "the last value", "Final value"))
    assert "final_value" not in STREAMED
    problem = compiled_problem(ROOT / "configs" / "linear_third_order_pid.yaml")
    problem = dataclasses.replace(
        problem, constraints=problem.constraints + (Constraint("step", "y", "final_value", 1.0),))
    values = problem.candidate_values(np.random.default_rng(2).random((4, problem.space.dim)))
    scores = problem.scores(values)
    assert isinstance(scores, TraceMetrics)
    trace = problem.simulate(values)
    end = int(round(problem.scenarios[0].duration / problem.controller.dt))
    np.testing.assert_array_equal(problem.assess(scores).metrics[("step", "y", "final_value")],
                                  trace.outputs[:4, end, 0])


def test_the_numpy_backend_scores_on_its_traces() -> None:
    problem = build(spec_module.load(ROOT / "configs" / "linear_third_order_pid.yaml"))
    problem = dataclasses.replace(problem, backend_request="numpy")
    assert isinstance(problem.scores(problem.values), TraceMetrics)


@pytest.mark.parametrize("n", [1, 7, 8, 9, 128, 129, 136, 255, 1000, 1500, 2000, 4097])
def test_pairwise_leaves_give_numpys_sum(n: int) -> None:
    rng = np.random.default_rng(n)
    terms = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n)  # where order matters
    stack: list[float] = []
    start = 0
    for length, joins in pairwise_leaves(n):
        leaf = terms[start:start + length]
        start += length
        if length < 8:
            total = 0.0
            for x in leaf:
                total += x
        else:
            r = list(leaf[:8])
            main = length - length % 8
            for i in range(8, main):
                r[i % 8] += leaf[i]
            total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
            for x in leaf[main:]:
                total += x
        stack.append(total)
        for _ in range(joins):
            right = stack.pop()
            stack[-1] += right
    assert start == n and len(stack) == 1
    assert 0.0 + stack[0] == np.add.reduce(terms)
