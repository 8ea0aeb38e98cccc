"""Behaviour shared by every registered optimiser on the unit cube."""

from __future__ import annotations

import numpy as np
import pytest

from support import OPTIMUM, Recorder, sphere
from tuner.optimisers import NEEDS_PROBLEM, OPTIMISERS, OptimizeResult, describe, get_optimiser

ALL = sorted(set(OPTIMISERS) - NEEDS_PROBLEM)  # tests/test_gradient.py covers the others
POPULATION = ["cmaes", "de"]
def rosenbrock(Z: np.ndarray) -> np.ndarray:
    """2-D Rosenbrock on [-2, 2]^2 mapped onto the unit cube: optimum at (0.75, 0.75)."""
    X = 4.0 * Z - 2.0
    return 100.0 * (X[:, 1] - X[:, 0] ** 2) ** 2 + (1.0 - X[:, 0]) ** 2


def run(name: str, fun, dim: int = 4, budget: int = 3000, seed: int = 0, **kwargs) -> OptimizeResult:
    return get_optimiser(name)(fun, dim, budget, np.random.default_rng(seed), **kwargs)


@pytest.mark.parametrize("name", ["cmaes"])
def test_a_start_near_the_bounds_is_evaluated_as_given(name):
    """pycma's bound transform moves an injected point near a bound (0.018 -> 0.023);
    the start itself must be evaluated, so the run never ends worse than its start."""
    fun = Recorder(sphere)
    x0 = np.array([0.018, 0.985, 0.001, 0.6])
    res = run(name, fun, budget=40, x0=x0)
    assert np.array_equal(fun.batches[0][0], x0)
    assert res.fun <= float(sphere(x0[None, :])[0])


@pytest.mark.parametrize("name", ALL)
def test_finds_shifted_sphere_optimum(name):
    res = run(name, sphere)
    assert np.max(np.abs(res.x - OPTIMUM)) < 1e-2
    assert res.fun < 1e-6
    assert res.x.shape == (4,) and res.nfev <= 3000 and res.nit > 0


@pytest.mark.parametrize("name", POPULATION)
def test_finds_rosenbrock_optimum(name):
    res = run(name, rosenbrock, dim=2)
    assert np.max(np.abs(res.x - 0.75)) < 1e-2
    assert res.fun < 1e-4


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("budget", [1, 7, 37, 101])
def test_budget_is_a_hard_cap(name, budget):
    fun = Recorder(sphere)
    res = run(name, fun, budget=budget)
    assert fun.rows <= budget
    assert res.nfev == fun.rows
    assert res.fun == min(sphere(Z).min() for Z in fun.batches)


@pytest.mark.parametrize("name", POPULATION)
def test_population_methods_use_the_whole_budget(name):
    fun = Recorder(sphere)
    res = run(name, fun, budget=37)
    assert res.nfev == fun.rows == 37
    assert not res.success and "budget" in res.message


@pytest.mark.parametrize("name", ALL)
def test_same_seed_is_bit_identical(name):
    first, second = Recorder(rosenbrock), Recorder(rosenbrock)
    a = run(name, first, dim=2, budget=500, seed=42)
    b = run(name, second, dim=2, budget=500, seed=42)
    assert np.array_equal(a.x, b.x) and a.fun == b.fun and a.nfev == b.nfev
    assert all(np.array_equal(p, q) for p, q in zip(first.batches, second.batches, strict=True))


@pytest.mark.parametrize("name", POPULATION)
def test_different_seeds_differ(name):
    first, second = Recorder(sphere), Recorder(sphere)
    run(name, first, budget=200, seed=1)
    run(name, second, budget=200, seed=2)
    assert not np.array_equal(first.batches[0], second.batches[0])


@pytest.mark.parametrize("name", ALL)
def test_callback_sees_best_so_far_and_can_stop(name):
    seen: list[OptimizeResult] = []

    def callback(result: OptimizeResult) -> bool:
        seen.append(result)
        return len(seen) == 3

    fun = Recorder(sphere)
    res = run(name, fun, callback=callback)
    assert len(seen) == 3 and res.nit == 3
    assert [r.nit for r in seen] == [1, 2, 3]
    assert all(later.fun <= earlier.fun for earlier, later in zip(seen, seen[1:]))
    assert not res.success and "callback" in res.message
    assert res.nfev == fun.rows < 3000


@pytest.mark.parametrize("name", POPULATION)
def test_population_methods_evaluate_in_batches(name):
    fun = Recorder(sphere)
    run(name, fun, budget=200)
    assert max(len(Z) for Z in fun.batches) > 1


@pytest.mark.parametrize("name", ALL)
def test_points_stay_in_the_unit_cube(name):
    """An optimum in a corner pushes every method against the bounds."""
    fun = Recorder(lambda Z: np.sum((Z - np.array([1.0, 0.0, 1.0, 0.0])) ** 2, axis=1))
    res = run(name, fun, budget=500)
    Z = np.vstack(fun.batches)
    assert Z.shape[1] == 4 and np.all((Z >= 0.0) & (Z <= 1.0))
    assert np.all((res.x >= 0.0) & (res.x <= 1.0))


@pytest.mark.parametrize("name", ["de", "nelder-mead"])
def test_x0_is_evaluated(name):
    """x0 is a DE population member and the first simplex vertex (CMA-ES: the mean)."""
    fun = Recorder(sphere)
    x0 = np.array([0.1, 0.9, 0.4, 0.6])
    run(name, fun, budget=50, x0=x0)
    assert np.any(np.all(np.isclose(fun.batches[0], x0, rtol=0, atol=1e-15), axis=1))


@pytest.mark.parametrize("name", ALL)
def test_x0_outside_the_cube_is_rejected(name):
    with pytest.raises(ValueError, match="x0"):
        run(name, sphere, budget=50, x0=np.array([0.5, 0.5, 0.5, 1.5]))


def test_options_are_honoured():
    fun = Recorder(sphere)
    run("cmaes", fun, budget=100, popsize=20)
    assert len(fun.batches[0]) == 20
    fun = Recorder(sphere)
    run("de", fun, budget=100, popsize=9)
    assert [len(Z) for Z in fun.batches[:2]] == [9, 9]


def test_cmaes_writes_no_files_and_leaves_global_random_alone(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    np.random.seed(7)
    state = np.random.get_state()[1].copy()
    run("cmaes", sphere, budget=200)
    assert list(tmp_path.iterdir()) == []
    assert np.array_equal(np.random.get_state()[1], state)


def test_registry():
    assert set(describe()) == set(OPTIMISERS)
    assert all(describe().values())
    with pytest.raises(KeyError, match="cmaes.*de.*nelder-mead"):
        get_optimiser("simulated-annealing")


@pytest.mark.parametrize("name", ["cmaes", "nelder-mead"])
def test_steps_scale_the_first_moves_per_coordinate(name: str) -> None:
    seen = []

    def fun(z: np.ndarray) -> np.ndarray:
        seen.append(z.copy())
        return ((z - 0.3) ** 2).sum(axis=1)

    start = np.full(3, 0.5)
    get_optimiser(name)(fun, 3, 40, np.random.default_rng(0), x0=start,
                        steps=np.array([1.0, 1.0, 0.01]))
    first = np.vstack(seen)[:8]
    spread = np.abs(first - start).max(axis=0)
    assert spread[2] < 0.05 * max(spread[0], spread[1])


def test_cmaes_restarts_with_twice_the_population_and_ends_when_stalled():
    """On a loss that varies by less than 0.1 % nothing counts as a gain: a run restarts
    after restart_after of the budget (at least ten generations) with twice the
    population, and the search ends once stall of the budget has passed without a gain,
    short of the budget."""
    fun = Recorder(lambda Z: 1.0 + 1e-6 * np.sum((Z - 0.3) ** 2, axis=1))
    res = run("cmaes", fun, budget=2000, popsize=8, restart_after=0.1, stall=0.25)
    sizes = [len(b) for b in fun.batches]
    first_restart = sizes.index(16)
    assert set(sizes[:first_restart]) == {8} and sizes == sorted(sizes)
    assert set(sizes) == {8, 16, 32}                      # runs of 200 evaluations
    assert 8 + 200 <= 8 * first_restart < 8 + 200 + 8     # idle for 10 % of 2000
    assert 8 + 500 <= res.nfev < 8 + 500 + 16              # idle for 25 % of 2000
    assert res.success and res.message.startswith("stalled")


def test_cmaes_without_restarts_is_one_run():
    fun = Recorder(lambda Z: 1.0 + 1e-6 * np.sum((Z - 0.3) ** 2, axis=1))
    res = run("cmaes", fun, budget=2000, popsize=8, restarts=0, restart_after=0.1)
    assert {len(b) for b in fun.batches} == {8}
    assert res.nfev < 2000 and "no gain" in res.message


def test_cmaes_restarts_find_more_on_a_multimodal_loss():
    """Rastrigin in 4-D: IPOP restarts end lower than one run on the same budget."""
    def rastrigin(Z):
        X = 10.24 * Z - 5.12 + 0.7
        return 10 * X.shape[1] + np.sum(X ** 2 - 10 * np.cos(2 * np.pi * X), axis=1)

    one = [run("cmaes", rastrigin, budget=6000, seed=s, restarts=0, stall=1.0).fun
           for s in range(4)]
    many = [run("cmaes", rastrigin, budget=6000, seed=s, stall=1.0).fun for s in range(4)]
    assert np.mean(many) < np.mean(one)
