"""CMA-ES (pycma) on the unit cube, driven by the shared ask/tell loop."""

from __future__ import annotations

import cma
import numpy as np

from tuner.optimisers.base import (BestTracker, Callback, Objective, OptimizeResult, child_rng,
                                   run_ask_tell, start_point)

__all__ = ["minimize"]


def minimize(fun: Objective, dim: int, budget: int, rng: np.random.Generator,
             x0: np.ndarray | None = None, callback: Callback | None = None, *,
             steps: np.ndarray | None = None, popsize: int | None = None,
             sigma0: float = 0.3) -> OptimizeResult:
    """Minimise ``fun`` over ``[0, 1]^dim`` with CMA-ES.

    Each generation is evaluated in one call ``fun(Z)``. The run ends when
    pycma's own termination criteria fire (``success=True``), the budget is
    used up (the last generation is truncated to the rows that fit) or the
    callback returns True. There is no restart.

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
        Generation size; default pycma's ``4 + floor(3 ln dim)``.
    sigma0
        Initial step size in unit-cube coordinates.

    Returns
    -------
    OptimizeResult
        Best row evaluated.
    """
    tracker = BestTracker(fun, dim, budget, callback)
    normal = child_rng(rng)
    options = {
        "bounds": [0, 1],
        # pycma seeds and samples the global numpy.random unless given its own
        # sampler; with seed=nan it leaves the global state alone.
        "seed": np.nan,
        "randn": lambda *shape: normal.standard_normal(shape),
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
    }
    if popsize is not None:
        options["popsize"] = popsize
    if steps is not None:
        options["CMA_stds"] = np.asarray(steps, dtype=float)
    mean = start_point(x0, dim)
    es = cma.CMAEvolutionStrategy(mean, sigma0, options)
    #: pycma's copy of the injected start, while the start stands in for it
    injected: list[np.ndarray] = []
    if x0 is not None:
        es.inject([mean], force=True)  # the start itself is one of the first candidates

    def ask() -> list[np.ndarray]:
        solutions = list(es.ask())
        if x0 is not None and es.countiter == 0 and not injected:
            # pycma returns the injected point through its bound transform, which moves a
            # coordinate near a bound (0.018 came back as 0.023): evaluate the start itself
            injected.append(solutions[0])
            solutions[0] = mean.copy()
        return solutions

    def tell(solutions: list[np.ndarray], losses: np.ndarray) -> None:
        if injected:   # pycma is told about the solutions it asked
            solutions = [injected.pop(), *solutions[1:]]
        es.tell(solutions, losses)

    def stop() -> str:
        return ", ".join(f"pycma {key}={value}" for key, value in es.stop().items())

    return run_ask_tell(ask, tell, stop, tracker)
