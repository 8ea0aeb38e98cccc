"""Registry of optimisers on the unit cube, imported lazily by name.

Every optimiser has the signature of `tuner.optimisers.base.Minimizer`::

    minimize(fun, dim, budget, rng, x0=None, callback=None, **options) -> OptimizeResult

The gradient-based ones (`NEEDS_PROBLEM`) also take ``problem=``, the Problem
whose CasADi closed loop they differentiate; ``fun`` stays their exact loss.
"""

from __future__ import annotations

import importlib

from tuner.optimisers.base import Minimizer, OptimizeResult

__all__ = ["OPTIMISERS", "NEEDS_PROBLEM", "OptimizeResult", "describe", "get_optimiser"]

OPTIMISERS: dict[str, str] = {
    "cmaes": "tuner.optimisers.cmaes:minimize",
    "de": "tuner.optimisers.de:minimize",
    "nelder-mead": "tuner.optimisers.nelder_mead:minimize",
    "ipopt": "tuner.optimisers.gradient:minimize",
    "hybrid": "tuner.optimisers.hybrid:minimize",
}

#: Optimisers that differentiate the closed loop and so need the Problem itself.
NEEDS_PROBLEM = frozenset({"ipopt", "hybrid"})

_DESCRIPTIONS: dict[str, str] = {
    "cmaes": "CMA-ES (pycma): adapts a Gaussian search distribution; batched generations",
    "de": "Differential evolution (scipy): global population search; batched generations",
    "nelder-mead": "Nelder-Mead simplex (scipy): local, derivative-free; one simulation at a time",
    "ipopt": "IPOPT on the smooth CasADi closed loop: exact gradients, local; PID and smooth FLC",
    "hybrid": "CMA-ES, then IPOPT polish from its best few points, ranked by the exact loss",
}


def get_optimiser(name: str) -> Minimizer:
    """Import and return the ``minimize`` function registered under ``name``.

    Raises
    ------
    KeyError
        If ``name`` is not registered; the message lists the known names.
    """
    try:
        target = OPTIMISERS[name]
    except KeyError:
        raise KeyError(f"unknown optimiser {name!r}; known: {', '.join(OPTIMISERS)}") from None
    module, function = target.split(":")
    return getattr(importlib.import_module(module), function)


def describe() -> dict[str, str]:
    """One-line description of each registered optimiser, by name."""
    return dict(_DESCRIPTIONS)
