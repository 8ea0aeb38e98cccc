"""Linear stability of a batch of candidates: the spectral radius of the sampled closed loop.

A time-domain scenario of 10 s cannot see a mode that grows by 3 % a second; the
linearisation can. At the operating point (every state 0, with the input that
holds it at rest, ``tuner.linear.equilibrium``) the Jacobian of one closed-loop
sample (``tuner.rollout``) has its eigenvalues inside the unit circle exactly when
the sampled-data loop is stable. ``Screen`` evaluates that Jacobian for K
candidates in one mapped CasADi call and returns each one's spectral radius, so
the search can treat an unstable candidate as infeasible. The full verdict after a
run, which also classifies modes on the unit circle (an uncontrolled heading holds
its value), is ``tuner.linear.check_stability``.

Spec::

    stability:
      search: true              # screen candidates during the search (default true)
      variations:               # plant parameter sets checked after the run, beside
        - {mp: 60}              # the nominal plant and the scenarios' overrides
        - {mp: 100}
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tuner.errors import SpecError
from tuner.reader import Node

__all__ = ["StabilitySpec", "Screen", "read_stability", "screen", "stability_record",
           "UNSTABLE_TOLERANCE"]

#: A radius above 1 + this is a growing mode (an uncontrolled integrator sits at 1).
UNSTABLE_TOLERANCE = 1e-7


@dataclass(frozen=True)
class StabilitySpec:
    """``stability:`` of a spec: screen the search, and which plants to check after it."""

    search: bool
    variations: tuple[dict[str, float], ...]


def read_stability(node: Node, plant: Any) -> StabilitySpec:
    """Read the ``stability:`` section (absent: screen the search, no extra variations)."""
    search = node.get("search", True).boolean()
    variations = []
    numeric = [f for f in plant.__dataclass_fields__ if type(getattr(plant, f)) is float]
    for item in node.get("variations", []).elements():
        params = {}
        for key, child in item.items():
            if key not in numeric:
                raise SpecError(child.path, "unknown numeric plant parameter; known: "
                                + ", ".join(numeric))
            params[key] = child.number()
        variations.append(params)
    node.done()
    return StabilitySpec(search, tuple(variations))


@dataclass(frozen=True)
class Screen:
    """Spectral radii of the sampled closed loop at one operating point, for a batch.

    Attributes
    ----------
    initial
        CasADi ``(p) -> z0``: the closed-loop state at the operating point.
    jacobian
        CasADi ``(z, p) -> dz_next/dz``.
    names
        Controller parameter names, in the order of ``p``.
    """

    initial: Any
    jacobian: Any
    names: tuple[str, ...]

    def radii(self, values: dict[str, Any]) -> np.ndarray:
        """``(K,)`` spectral radius of each candidate (``values``: name -> scalar or ``(K,)``)."""
        k = max(np.size(v) for v in values.values())
        p = np.stack([np.broadcast_to(np.asarray(values[n], dtype=float), (k,))
                      for n in self.names])
        z0 = np.array(self.initial.map(k)(p))
        nz = z0.shape[0]
        jac = np.array(self.jacobian.map(k)(z0, p)).reshape(nz, k, nz).transpose(1, 0, 2)
        with np.errstate(all="ignore"):
            finite = np.all(np.isfinite(jac), axis=(1, 2))
            radius = np.full(k, np.inf)
            if finite.any():
                radius[finite] = np.abs(np.linalg.eigvals(jac[finite])).max(axis=1)
        return radius


def screen(problem: Any) -> Screen | None:
    """The Screen of ``problem`` at its operating point, or None when the loop has no
    CasADi form (fuzzy loops) or the plant cannot be held at rest there."""
    import casadi as ca

    from tuner.linear import equilibrium, operating_state
    from tuner.rollout import closed_loop

    if not problem.controller.symbolic:
        return None
    try:
        x, _ = equilibrium(problem.plant, operating_state(problem))
    except SpecError:
        return None
    loop = closed_loop(problem)
    substeps = problem.schedule.disturbances.shape[1]
    d = np.zeros((len(problem.plant.disturbance_names), substeps))
    p = ca.SX.sym("p", len(loop.names))
    r = x[problem.measured]
    z0 = loop.initial(x, p, r)
    z = ca.SX.sym("z", z0.shape[0])
    z_next = loop.sample(z, p, r, d)[0]
    return Screen(ca.Function("z0", [p], [z0]),
                  ca.Function("jacobian", [z, p], [ca.jacobian(z_next, z)]), loop.names)


def stability_record(problem: Any, values: dict[str, float]) -> dict[str, Any]:
    """The run record's ``stability``: the linear verdict on the nominal plant, the
    scenarios' overrides and the spec's ``stability.variations``.

    ``stable`` is None (with the reason as the only line) when the closed loop
    cannot be linearised: fuzzy loops without a CasADi form, or no equilibrium.
    """
    from tuner.linear import check_stability, variations_of

    if not problem.controller.symbolic:
        return {"stable": None, "lines": ["not checked: the fuzzy loops have no CasADi form"]}
    variations = variations_of(problem)
    variations += [v for v in problem.spec.stability.variations if v not in variations]
    try:
        check = check_stability(problem, values, variations)
    except SpecError as exc:
        return {"stable": None, "lines": [f"not checked: {exc}"]}
    return {"stable": check.stable, "lines": check.lines()}
