"""CMA-ES (pycma) on the unit cube, restarted with growing populations (IPOP-CMA-ES)."""

from __future__ import annotations

import cma
import numpy as np

from tuner.optimisers.base import (BestTracker, Callback, Objective, OptimizeResult, child_rng,
                                   start_point)

__all__ = ["minimize"]


def minimize(fun: Objective, dim: int, budget: int, rng: np.random.Generator,
             x0: np.ndarray | None = None, callback: Callback | None = None, *,
             steps: np.ndarray | None = None, popsize: int | None = None,
             sigma0: float = 0.3, restarts: int = 8, restart_after: float = 1.0,
             stall: float = 1.0) -> OptimizeResult:
    """Minimise ``fun`` over ``[0, 1]^dim`` with CMA-ES, restarted with growing populations.

    Each generation is evaluated in one call ``fun(Z)``. A run of CMA-ES ends when
    pycma's own termination criteria fire or when the best loss has not improved by
    more than 0.1 % (`BestTracker.gained_at`) for ``restart_after`` of the budget (and
    at least ten generations) of that run; the next run starts from the best point so far with
    ``sigma0`` and twice the population (IPOP-CMA-ES), up to ``restarts`` restarts.
    The search ends (``success=True``) when it has not improved by more than 0.1 % for
    ``stall`` of the budget, when the last run ends, when the budget is used up (the
    last generation is truncated to the rows that fit) or when the callback returns
    True.

    Parameters
    ----------
    fun
        Batched objective ``fun(Z) -> losses``, ``Z`` of shape ``(K, dim)``.
    dim
        Number of parameters.
    budget
        Hard cap on the number of rows evaluated.
    rng
        Source of all randomness: pycma draws its normal samples from a
        Generator seeded from ``rng``, never from the global ``numpy.random``.
    x0
        Initial mean in the unit cube; default the centre. When given, it is also
        evaluated, exactly as given, as the first member of the first generation.
    callback
        Called after every generation with the best-so-far; True stops.
    steps
        ``(dim,)`` relative initial step per coordinate (pycma's ``CMA_stds``):
        the first samples spread ``sigma0 * steps[i]`` along coordinate i.
    popsize
        Generation size of the first run; default pycma's ``4 + floor(3 ln dim)``.
    sigma0
        Initial step size of every run in unit-cube coordinates.
    restarts
        Most restarts (0: one run, as plain CMA-ES).
    restart_after, stall
        Fractions of ``budget`` without an improvement of more than 0.1 % after which
        a run restarts, and the search ends (1: never; then a run restarts only when
        pycma's own tests end it).

    Returns
    -------
    OptimizeResult
        Best row evaluated.
    """
    if not (0 < restart_after <= 1 and 0 < stall <= 1) or restarts < 0:
        raise TypeError("restarts must be >= 0, restart_after and stall in (0, 1]")
    tracker = BestTracker(fun, dim, budget, callback)
    normal = child_rng(rng)
    first = popsize or 4 + int(3 * np.log(dim))

    def run(mean: np.ndarray, size: int) -> str:
        """One CMA-ES run from ``mean`` (evaluated as given) until it ends; why it ended."""
        options = {
            "bounds": [0, 1],
            # pycma seeds and samples the global numpy.random unless given its own
            # sampler; with seed=nan it leaves the global state alone.
            "seed": np.nan,
            "randn": lambda *shape: normal.standard_normal(shape),
            "popsize": size,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        if steps is not None:
            options["CMA_stds"] = np.asarray(steps, dtype=float)
        es = cma.CMAEvolutionStrategy(mean, sigma0, options)
        es.inject([mean], force=True)  # the start itself is one of the first candidates
        patience = max(10 * size, int(restart_after * budget))
        began = tracker.nfev
        while not (reason := stopped(es, began, patience)):
            solutions = list(es.ask())
            asked = solutions[0]
            if es.countiter == 0:
                # pycma returns the injected point through its bound transform, which
                # moves a coordinate near a bound (0.018 came back as 0.023): evaluate
                # the start itself, and tell pycma about the point it asked
                solutions[0] = mean.copy()
            losses = tracker(np.asarray(solutions))
            es.tell([asked, *solutions[1:]], losses)
            tracker.end_iteration()
        return reason

    def stopped(es: cma.CMAEvolutionStrategy, began: int, patience: int) -> str:
        idle = tracker.nfev - tracker.gained_at
        if idle >= stall * budget:
            return f"stalled: no gain of more than 0.1 % in the last {idle} evaluations"
        if tracker.nfev - max(began, tracker.gained_at) >= patience:
            return f"no gain of more than 0.1 % in {patience} evaluations of a run"
        return ", ".join(f"pycma {key}={value}" for key, value in es.stop().items())

    def solve() -> tuple[bool, str]:
        reason = run(start_point(x0, dim), first)
        for restart in range(1, restarts + 1):
            if reason.startswith("stalled"):
                break
            reason = run(tracker.x, first * 2 ** restart)
        return True, reason

    return tracker.run(solve)
