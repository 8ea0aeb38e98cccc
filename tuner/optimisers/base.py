"""What the optimisers share: the result type, the evaluation tracker, the start point.

Every optimiser works in the unit cube ``[0, 1]^n`` on a batched objective
``fun(Z) -> losses`` with ``Z`` of shape ``(K, n)`` and ``losses`` of shape
``(K,)``; one row of ``Z`` is one simulation, and budgets count rows.

`BestTracker` sits between the optimiser and the objective. It clips rows into
the cube, counts them, keeps the best one, enforces the budget as a hard cap and
calls the user's callback after each generation or iteration. When the budget is
used up or the callback asks to stop, it raises `StopRun`, which
`BestTracker.run` turns into the final `OptimizeResult`, so pycma- and
scipy-driven optimisers stop the same way. A gradient method, which runs its own
rollouts, adds them to the count with `BestTracker.charge`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

__all__ = [
    "OptimizeResult",
    "Objective",
    "Callback",
    "Optimiser",
    "BestTracker",
    "StopRun",
    "start_point",
    "child_rng",
]


@dataclass(frozen=True)
class OptimizeResult:
    """Outcome of a run (or the best-so-far handed to a callback).

    Attributes
    ----------
    x
        Best point found, shape ``(n,)``, inside the unit cube.
    fun
        Loss at ``x``.
    nfev
        Number of rows evaluated.
    nit
        Number of completed generations (population methods) or iterations
        (Nelder--Mead).
    success
        True only if the method's own convergence test ended the run; False if
        the budget ran out or the callback stopped it (as in scipy), and False
        in the best-so-far given to a callback.
    message
        Why the run ended (``"in progress"`` for a callback's best-so-far).
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    success: bool
    message: str


Objective = Callable[[np.ndarray], np.ndarray]
Callback = Callable[[OptimizeResult], bool | None]


class Optimiser(Protocol):
    """An optimiser of the registry (``tuner.optimisers.OPTIMISERS``): its ``minimize``.

    It minimises ``fun`` over ``[0, 1]^dim`` with at most ``budget`` rows
    evaluated, drawing randomness from ``rng`` only, starting from ``x0`` (default
    the centre) and calling ``callback`` with the best-so-far after each generation
    or iteration (True stops the run). ``options`` are the method's own keyword
    options (the spec's ``optimiser.options``, and ``problem=`` for the methods in
    ``NEEDS_PROBLEM``).
    """

    def __call__(self, fun: Objective, dim: int, budget: int, rng: np.random.Generator,
                 x0: np.ndarray | None = None, callback: Callback | None = None,
                 **options: Any) -> OptimizeResult: ...


#: The relative fall of the best loss that counts as progress (`BestTracker.gained_at`).
GAIN = 1e-3


class StopRun(Exception):
    """Raised by `BestTracker` to end a run; the argument is the final message.

    A method that drives another (hybrid) catches it from the inner run to stop
    its own.
    """


class BestTracker:
    """Wrap a batched objective: clip, count, cap at the budget, keep the best row.

    Parameters
    ----------
    fun
        Batched objective on the unit cube.
    dim
        Number of parameters n.
    budget
        Maximum number of rows ever passed to ``fun``.
    callback
        Called by `end_iteration` with the best-so-far; returning True stops
        the run.

    Attributes
    ----------
    x, fun
        Best row evaluated so far and its loss (NaNs and ``inf`` before the
        first evaluation).
    nfev, nit
        Rows evaluated and iterations completed so far.
    gained_at
        ``nfev`` when the best loss last fell by more than ``GAIN`` of the best at
        the gain before (0 before the first evaluation): the search has stalled since.
    """

    def __init__(self, fun: Objective, dim: int, budget: int,
                 callback: Callback | None = None) -> None:
        if dim < 1:
            raise ValueError(f"dim must be at least 1, got {dim}")
        if budget < 1:
            raise ValueError(f"budget must be at least 1, got {budget}")
        self._objective = fun
        self.dim = dim
        self.budget = budget
        self._callback = callback
        self.x = np.full(dim, np.nan)
        self.fun = np.inf
        self.nfev = 0
        self.nit = 0
        self.gained_at = 0
        self._gained = np.inf   # the best loss at gained_at

    @property
    def remaining(self) -> int:
        """Rows that may still be evaluated."""
        return max(self.budget - self.nfev, 0)

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """Evaluate the rows of ``Z`` (shape ``(K, n)``) and return their losses.

        If fewer than K rows remain in the budget, only the leading rows that
        fit are evaluated (and still count towards the best), then the run is
        stopped.

        Raises
        ------
        ValueError
            If ``Z`` has the wrong shape or ``fun`` returns the wrong shape or
            non-finite losses.
        """
        Z = np.clip(np.asarray(Z, dtype=np.float64), 0.0, 1.0)
        if Z.ndim != 2 or Z.shape[1] != self.dim:
            raise ValueError(f"expected rows of length {self.dim}, got shape {Z.shape}")
        truncated = Z.shape[0] > self.remaining
        Z = Z[: self.remaining]
        losses = np.asarray(self._objective(Z) if len(Z) else np.empty(0), dtype=np.float64)
        if losses.shape != (len(Z),) or not np.all(np.isfinite(losses)):
            raise ValueError(f"objective must return {len(Z)} finite losses, got {losses!r}")
        self.nfev += len(Z)
        if len(Z) and losses.min() < self.fun:
            best = int(np.argmin(losses))
            if not losses[best] >= self._gained - GAIN * abs(self._gained):
                self.gained_at, self._gained = self.nfev, float(losses[best])
            self.x, self.fun = Z[best].copy(), float(losses[best])
        if truncated:
            raise StopRun(f"budget of {self.budget} evaluations exhausted")
        return losses

    def charge(self, count: int) -> None:
        """Count ``count`` simulations run outside ``fun`` (a gradient method's rollouts).

        The method keeps them within the budget, which stays a hard cap.

        Raises
        ------
        ValueError
            If ``count`` is more than `remaining`.
        """
        if count > self.remaining:
            raise ValueError(f"{count} simulations charged, {self.remaining} remain")
        self.nfev += count

    def end_iteration(self, intermediate_result: Any = None) -> None:
        """Count one completed iteration and consult the callback.

        Parameters
        ----------
        intermediate_result
            Ignored. The parameter lets the bound method be handed to scipy as
            a callback: scipy recognises its new-style callback by this name.
        """
        self.nit += 1
        if self._callback is not None and self._callback(self.result(False, "in progress")):
            raise StopRun(f"stopped by callback after {self.nit} iterations")

    def result(self, success: bool, message: str) -> OptimizeResult:
        """The best-so-far as an `OptimizeResult`."""
        return OptimizeResult(x=self.x, fun=self.fun, nfev=self.nfev, nit=self.nit,
                              success=success, message=message)

    def run(self, solve: Callable[[], tuple[bool, str]]) -> OptimizeResult:
        """Run ``solve`` until it returns ``(success, message)`` or the tracker stops it.

        Parameters
        ----------
        solve
            Runs the optimiser with this tracker as its objective and
            `end_iteration` as its per-iteration hook.

        Returns
        -------
        OptimizeResult
            The best row ever evaluated, whichever way the run ended.
        """
        try:
            success, message = solve()
        except StopRun as stop:
            success, message = False, str(stop)
        return self.result(success, message)


def start_point(x0: np.ndarray | None, dim: int) -> np.ndarray:
    """Validate a starting point in the unit cube; default the centre ``0.5``s.

    Raises
    ------
    ValueError
        If ``x0`` is not a finite ``(dim,)`` array inside ``[0, 1]^dim``.
    """
    if x0 is None:
        return np.full(dim, 0.5)
    x = np.array(x0, dtype=np.float64)
    if x.shape != (dim,) or not np.all((x >= 0.0) & (x <= 1.0)):
        raise ValueError(f"x0 must be a point of [0, 1]^{dim}, got {x0!r}")
    return x


def child_rng(rng: np.random.Generator) -> np.random.Generator:
    """A fresh Generator seeded by one draw from ``rng`` (for pycma / scipy)."""
    return np.random.default_rng(int(rng.integers(2**31 - 1)))
