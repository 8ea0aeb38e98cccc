"""Linear analysis: the plant's linearisation, closed-loop poles, loop margins, stability.

- **Linearisation.** ``dx/dt = A dx + B du + E dd``, ``dy = C dx + D du`` about an
  equilibrium ``(x, u)``: CasADi Jacobians of the plant's own ``dynamics``. The
  equilibrium input solves ``f(x, u, 0) = 0`` (a payload's weight needs a non-zero
  force); ``y`` are the states the loops measure.
- **Closed-loop poles.** The Jacobian of one controller sample of
  ``tuner.simulation.rollout.closed_loop`` (plant RK4 between samples, the discrete controller
  as it runs) at the closed loop's fixed point: the exact linearisation of the
  sampled-data loop, stable iff every eigenvalue ``z`` lies inside the unit circle.
  The Jacobian is taken just off the fixed point (``sample_jacobian``), where no
  ``min`` or ``max`` of a fuzzy loop ties.
  An integral state that never feeds back (``ki = 0``) is left out of the fixed
  point: it may integrate a steady error and drift (``tuner.analysis.fixed_point``).
  Each mode is also given as ``s = log(z) / dt`` (1/s) and named by the state that
  dominates its eigenvector.
- **Loop margins.** The plant discretised with a zero-order hold at the
  controller's sample time (python-control ``StateSpace``) and each PID loop as the
  discrete ``TransferFunction`` it runs, derivative filter included. A loop's margins
  are those of ``L_j = C_j G_j``: the loop broken at its own output with every other
  loop closed. That is the loop-at-a-time definition of multi-loop practice: how much
  gain or phase *this* loop's actuation path may lose while the others keep working.
  It does not cover simultaneous changes in several loops.
- **Stability check.** The closed-loop poles at the nominal plant and at each
  parameter variation (the spec's scenario overrides, or any list of parameter
  dicts, e.g. an uncertainty set).

A mode on the unit circle (``| |z| - 1 | <= UNIT_CIRCLE``) holds its value instead of
decaying. It holds *by design* when the controller's structure says why: it is a PID
loop's integrator (an integral no loop feeds back, or two integrators acting through one
input), or a plant state no loop measures (an uncontrolled heading). The loop is
*stable* when no mode lies outside the circle, every mode on it is semisimple (no Jordan
block, which would grow linearly) and holds by design; *marginal* when some mode holds
for no reason the structure gives.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from tuner.controllers.pid import PIDLoop
from tuner.plants.contract import Plant, has_outputs, output_names, outputs
from tuner.errors import SpecError
from tuner.analysis.fixed_point import NEWTON_STEPS, RESIDUAL, SampledLoop, sampled_loop
from tuner.maths.ops import casadi_ops
from tuner.simulation.loop_model import LoopModel
import casadi as ca
from tuner.plants.contract import failed_state
from tuner.controllers.loops import mixing_name

__all__ = [
    "UNIT_CIRCLE", "Linearisation", "Poles", "LoopMargins", "StabilityCheck",
    "equilibrium", "linearise", "operating_state", "operating_point", "closed_loop_poles",
    "pid_transfer", "pid_loops", "mixing_matrix", "sampled_plant", "closed_loop_system",
    "loop_transfers", "loop_margins", "frequency_grid", "frequency_data", "check_stability",
    "variations_of", "sample_jacobian", "TIE_OFFSET",
]

#: Distance from the unit circle within which a mode counts as marginal.
UNIT_CIRCLE = 1e-6
#: Size of the offset from a point at which ``sample_jacobian`` differentiates, relative to
#: each state (and absolute below 1 state unit).
TIE_OFFSET = 1e-10


@dataclass(frozen=True)
class Linearisation:
    """``dx' = A dx + B du + E dd``, ``dy = C dx + D du`` about the equilibrium ``(x, u)``.

    Attributes
    ----------
    A, B, E
        ``(n, n)``, ``(n, m)``, ``(n, nd)``: Jacobians of the dynamics with respect to
        the state, the inputs and the disturbance inputs (state units per second
        per state, input or disturbance unit).
    C, D
        ``(L, n)``, ``(L, m)``: the loops' measurements.
    x, u
        Operating state (state units) and the input that holds it (input units).
    state_names, input_names, disturbance_names, output_names
        Names of the rows and columns.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x: np.ndarray
    u: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def eigenvalues(self) -> np.ndarray:
        """Open-loop eigenvalues of ``A``, 1/s, sorted by real part."""
        eig = np.linalg.eigvals(self.A)
        return eig[np.argsort(eig.real)]


def _plant_function(plant: Plant) -> Any:
    """CasADi ``(x, u, d) -> (f, df/dx, df/du, df/dd)`` of the plant's dynamics."""
    x = ca.SX.sym("x", len(plant.state_names))
    u = ca.SX.sym("u", len(plant.input_names))
    d = ca.SX.sym("d", len(plant.disturbance_names))
    f = plant.dynamics(x, u, d, casadi_ops())
    return ca.Function("f", [x, u, d], [f, ca.jacobian(f, x), ca.jacobian(f, u),
                                         ca.jacobian(f, d)])


def _output_function(plant: Plant) -> Any:
    """CasADi ``(x, u) -> (dy/dx, dy/du)`` of the plant's outputs (its states if it has none)."""
    x = ca.SX.sym("x", len(plant.state_names))
    u = ca.SX.sym("u", len(plant.input_names))
    y = outputs(plant, x, u, casadi_ops())
    return ca.Function("y", [x, u], [ca.jacobian(y, x), ca.jacobian(y, u)])


def _gauss_newton(residual: Any, v: np.ndarray) -> tuple[np.ndarray, float]:
    """Minimise ``|r(v)|`` from ``v`` by Gauss-Newton with minimum-norm steps.

    ``residual(v) -> (r, dr/dv)``; minimum-norm steps stay near the start along
    directions the residual does not see (a family of equilibria).
    """
    norm = np.inf
    for _ in range(NEWTON_STEPS):
        r, jac = residual(v)
        norm = float(np.linalg.norm(r))
        if norm <= RESIDUAL:
            break
        v = v + np.linalg.lstsq(jac, -r, rcond=None)[0]
    return v, norm


def equilibrium(plant: Plant, x: np.ndarray, free: Sequence[int] = (),
                where: str = "operating point") -> tuple[np.ndarray, np.ndarray]:
    """The input that holds ``x`` at rest: ``f(x, u, 0) = 0`` (and the states ``free``).

    Parameters
    ----------
    plant
        A plant following the plant contract.
    x
        ``(n,)`` state, state units; the states listed in ``free`` are a guess the
        solver may move (e.g. all but the measured ones).
    free
        Indices of the states that are unknowns beside the input.
    where
        What to name in the error when ``x`` cannot be held.

    Returns
    -------
    x, u
        The equilibrium state and input (input units).

    Raises
    ------
    SpecError
        When no input holds the state (``|f|`` stays above 1e-9).
    """
    f = _plant_function(plant)
    free = list(free)
    m, nd = len(plant.input_names), len(plant.disturbance_names)
    x = np.asarray(x, dtype=float)

    def split(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state = x.copy()
        state[free] = v[:len(free)]
        return state, v[len(free):]

    def residual(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state, u = split(v)
        value, fx, fu, _ = (np.array(a) for a in f(state, u, np.zeros(nd)))
        return value.ravel(), np.hstack([fx[:, free], fu])

    v, norm = _gauss_newton(residual, np.concatenate([x[free], np.zeros(m)]))
    if norm > RESIDUAL:
        raise SpecError(where, f"no input holds this state at rest (|dx/dt| = {norm:.3g} "
                               "at the best input); give an equilibrium state")
    return split(v)


def operating_state(problem: LoopModel, state: dict[str, float] | None = None) -> np.ndarray:
    """``(n,)`` operating state: ``state`` by name over the spec's ``stability.state``,
    the other states 0 (state units).

    Raises
    ------
    SpecError
        For an unknown state name, or a state the plant counts as failed (an end
        stop, a fall), where a linearisation would describe no motion it can make.
    """
    names = problem.plant.state_names
    state = state or {}
    for name in state:
        if name not in names:
            raise SpecError("--state", f"unknown state {name!r}; states: {', '.join(names)}")
    state = {**problem.stability.state, **state}
    if failed_state(problem.plant, state):
        raise SpecError("operating point", "the plant counts this state as failed (an end "
                                           "stop or a fall); set stability.state or --state")
    return np.array([float(state.get(name, 0.0)) for name in names])


def operating_point(problem: LoopModel, state: dict[str, float],
                    scenario: str | None = None) -> tuple[np.ndarray, Any]:
    """``(x, plant)``: a scenario's initial state and plant (default: 0 and the nominal
    plant), with the states in ``state`` (state units) set on top."""
    plant, start = problem.plant, {}
    if scenario is not None:
        names = [sc.name for sc in problem.scenarios]
        if scenario not in names:
            raise SpecError("--scenario", f"unknown scenario; scenarios: {', '.join(names)}")
        plant = problem.scenario_plant(names.index(scenario))
        start = dict(problem.scenarios[names.index(scenario)].x0)
    return operating_state(problem, {**start, **state}), plant


def linearise(problem: LoopModel, x: np.ndarray, plant: Plant | None = None) -> Linearisation:
    """The plant's linearisation at state ``x`` and the input that holds it there."""
    plant = problem.plant if plant is None else plant
    x, u = equilibrium(plant, x)
    _, a, b, e = (np.array(m) for m in _plant_function(plant)(
        x, u, np.zeros(len(plant.disturbance_names))))
    c, d = (np.array(m)[problem.measured] for m in _output_function(plant)(x, u))
    return Linearisation(a, b, e, c, d, x, u, tuple(plant.state_names),
                         tuple(plant.input_names), tuple(plant.disturbance_names),
                         tuple(output_names(plant)[i] for i in problem.measured))


# --- closed-loop poles ----------------------------------------------------------------

@dataclass(frozen=True)
class Poles:
    """Modes of the sampled closed loop.

    Attributes
    ----------
    z
        ``(n + s,)`` eigenvalues of one controller sample, sorted by modulus (largest first).
    dt
        Controller sample time, s.
    states
        The state that dominates each mode's eigenvector (plant states by name,
        controller states as ``<loop>[i]``).
    defective
        Whether each mode on the unit circle belongs to a Jordan block.
    drifting
        ``(state, rate)`` of the controller states that never feed back and
        integrate a non-zero steady error (``tuner.analysis.fixed_point``): rate in state
        units per second. Each holds a mode at ``z = 1`` and is no instability.
    reasons
        Per mode, why it holds if it is on the unit circle by design (``tilt integrator``,
        ``delta: no loop measures it``), else None; empty: no mode has a reason.
    """

    z: np.ndarray
    dt: float
    states: tuple[str, ...]
    defective: tuple[bool, ...]
    drifting: tuple[tuple[str, float], ...] = ()
    reasons: tuple[str | None, ...] = ()

    @property
    def s(self) -> np.ndarray:
        """Equivalent continuous poles ``log(z) / dt``, 1/s (``-inf`` for ``z = 0``)."""
        z = self.z.astype(complex)
        deadbeat = np.abs(z) < 1e-12
        with np.errstate(divide="ignore"):
            return np.where(deadbeat, -np.inf, np.log(np.where(deadbeat, 1.0, z)) / self.dt)

    @property
    def radius(self) -> float:
        """Largest ``|z|``: below 1 is asymptotically stable."""
        return float(np.max(np.abs(self.z)))

    @property
    def decay_radius(self) -> float:
        """Largest ``|z|`` of the modes off the unit circle that decay (0 if none): the
        stability margin the holding modes hide from ``radius``."""
        decaying = np.abs(self.z)[~self.marginal & ~self.unstable]
        return float(decaying.max()) if decaying.size else 0.0

    @property
    def marginal(self) -> np.ndarray:
        """Mask of the modes on the unit circle."""
        return np.abs(np.abs(self.z) - 1.0) <= UNIT_CIRCLE

    @property
    def unstable(self) -> np.ndarray:
        """Mask of the modes outside the unit circle, or on it in a Jordan block."""
        return (np.abs(self.z) > 1.0 + UNIT_CIRCLE) | (self.marginal & np.array(self.defective))

    @property
    def stable(self) -> bool:
        """No mode grows: none outside the circle, none defective on it."""
        return not self.unstable.any()

    @property
    def by_design(self) -> np.ndarray:
        """Mask of the modes that hold on the unit circle for a reason (``reasons``)."""
        reasons = self.reasons or (None,) * self.z.size
        return self.marginal & ~self.unstable & np.array([r is not None for r in reasons])

    @property
    def unexplained(self) -> np.ndarray:
        """Mask of the modes that hold on the unit circle for no reason the structure gives."""
        return self.marginal & ~self.unstable & ~self.by_design

    @property
    def verdict(self) -> str:
        """``unstable`` (a mode grows), ``marginal`` (a mode holds for no reason the
        structure gives) or ``stable`` (every mode decays or holds by design)."""
        if not self.stable:
            return "unstable"
        return "marginal" if self.unexplained.any() else "stable"

    def describe(self, mask: np.ndarray) -> str:
        """The masked modes as ``state (z = ..., s = ...)``, comma-separated."""
        return ", ".join(f"{self.states[i]} (z = {_complex(self.z[i])}, s = "
                         f"{_complex(self.s[i])}/s)" for i in np.flatnonzero(mask))


def _complex(value: complex) -> str:
    value = complex(value)
    if abs(value.imag) < 1e-9 * max(1.0, abs(value.real)):
        return f"{value.real:.6g}"
    return f"{value.real:.6g}{value.imag:+.6g}j"


def _controller_state_names(problem: LoopModel) -> tuple[str, ...]:
    return problem.controller.state_labels


def sample_jacobian(loop: SampledLoop, z: np.ndarray, p: np.ndarray,
                    q: np.ndarray) -> np.ndarray:
    """``(B, nz, nz)`` Jacobian ``dz_next/dz`` of one closed-loop sample at B points.

    CasADi's Jacobian at ``z + h``, with ``h`` a fixed generic direction (a seeded
    normal draw) of size ``TIE_OFFSET`` relative to each state.
    A fuzzy loop at rest (``e = de = 0``) sits where its ``min`` and ``max`` operators
    tie. The sampled map is differentiable there (each side's slope of a ``min`` is
    paired with the other side's slope of a ``max`` over the same memberships, and the
    pairs sum to the same output slope on either side), but at a fixed point whose
    last bits are round-off some memberships tie bitwise and others miss by an ulp, and
    CasADi's derivative (half to each side at a tie, one side elsewhere) then mixes
    sides: that Jacobian is not the map's, and its poles follow the round-off. Off the
    ties the point sees one side, within O(h) of the derivative, as for a smooth map.

    Parameters
    ----------
    loop
        The sampled loop.
    z
        ``(nz, B)`` points (closed-loop states, their units).
    p, q
        ``(len(loop.names), B)`` free controller parameters and ``(len(loop.plant_names),
        B)`` plant parameters of each point.
    """
    nz, b = z.shape
    h = TIE_OFFSET * np.random.default_rng(0).standard_normal((nz, 1)) * np.maximum(
        1.0, np.abs(z))
    jacobian = loop.step.map(b)(z + h, p, q)[1]
    return np.array(jacobian).reshape(nz, b, nz).transpose(1, 0, 2)


def closed_loop_poles(problem: LoopModel, values: dict[str, float], x: np.ndarray,
                      plant: Plant | None = None) -> Poles:
    """Poles of the sampled closed loop at its fixed point near the operating state ``x``.

    Parameters
    ----------
    problem
        Gives the controller and the sampling.
    values
        Every controller parameter, by name.
    x
        ``(n,)`` operating state; the loops' references are its measurements.
    plant
        The plant (default: the problem's), e.g. a parameter variant.
    """
    plant = problem.plant if plant is None else plant
    x, u = equilibrium(plant, x)
    sampled = sampled_loop(problem, values, plant, (), x, u)
    empty = np.zeros((0, 1))
    found = sampled.fixed_points(empty, empty)
    if not found.found[0]:
        raise SpecError("operating point", f"the closed loop has no equilibrium near it "
                                           f"(|z_next - z| = {found.residual[0]:.3g})")
    eig, vectors = np.linalg.eig(sample_jacobian(sampled, found.z.T, empty, empty)[0])
    order = np.argsort(-np.abs(eig), kind="stable")
    eig, vectors = eig[order], vectors[:, order]
    held = tuple(f"{a} (held)" for a in plant.input_names) if has_outputs(plant) else ()
    names = tuple(plant.state_names) + _controller_state_names(problem) + held
    states = tuple(names[int(np.argmax(np.abs(vectors[:, i])))] for i in range(eig.size))
    drift = found.drift[0]
    drifting = tuple((names[j], float(drift[j])) for j in np.flatnonzero(
        np.abs(drift) * sampled.dt > RESIDUAL))
    poles = Poles(eig, problem.controller.dt, states, _defective(eig, vectors), drifting)
    reasons = tuple(_reason(problem, plant, state) if on else None
                    for state, on in zip(states, poles.marginal & ~poles.unstable))
    return dataclasses.replace(poles, reasons=reasons)


def _reason(problem: LoopModel, plant: Plant, state: str) -> str | None:
    """Why a mode dominated by ``state`` holds on the unit circle, if the controller's
    structure says: a loop's integrator (a PID's integral, a PD+I fuzzy loop's integral, a
    PI-like fuzzy loop's accumulated output), or a plant state no loop measures (when the
    loops measure states; a plant with outputs may see a state through them)."""
    for loop in problem.controller.loops:   # state 0 of a PID, PD+I or PI-like loop integrates
        integrates = isinstance(loop, PIDLoop) or getattr(loop, "mode", "pd") != "pd"
        if integrates and state == f"{loop.name}[0]":
            return f"{loop.name} integrator"
    if (not has_outputs(plant) and state in plant.state_names
            and state not in problem.controller.measured):
        return f"{state}: no loop measures it"
    return None


def _defective(eig: np.ndarray, vectors: np.ndarray) -> tuple[bool, ...]:
    """For each eigenvalue on the unit circle: does its cluster lack independent eigenvectors?

    A cluster of eigenvalues within ``10 * UNIT_CIRCLE`` of each other is defective
    (a Jordan block: the mode grows like k^j) when its unit eigenvectors are nearly
    parallel, i.e. their matrix has a singular value below 1e-6.
    """
    out = []
    for value in eig:
        if abs(abs(value) - 1.0) > UNIT_CIRCLE:
            out.append(False)
            continue
        cluster = vectors[:, np.abs(eig - value) <= 10 * UNIT_CIRCLE]
        cluster = cluster / np.linalg.norm(cluster, axis=0)
        out.append(bool(np.linalg.svd(cluster, compute_uv=False).min() < 1e-6))
    return tuple(out)


# --- loop margins ---------------------------------------------------------------------

def pid_transfer(loop: PIDLoop, values: dict[str, float]) -> Any:
    """The discrete PID ``C(z)`` from ``-y`` to output, exactly as ``PIDLoop`` runs it.

    ``PIDLoop.transfer``: ``C(z) = kp + ki dt / (z - 1) + kd (z - 1) / ((tf + dt) z - tf)``
    with the loop's parallel gains (``PIDLoop.parallel``, any form), forward-Euler
    integral over earlier samples, backward-Euler filtered derivative (time constant
    ``tf``, s). It is the feedback path whatever the setpoint weights: ``b`` and ``c``
    shape only the reference's path, so the closed loop's poles and the margins broken
    at the loop's output do not depend on them. Output limits and anti-windup are
    nonlinear and left out. Realised in state space (python-control ``StateSpace``, two
    states).
    """
    import control

    return control.ss(control.tf(*loop.transfer(values), loop.dt))


def pid_loops(problem: LoopModel) -> tuple[PIDLoop, ...]:
    """The controller's loops, checked to be PID loops (SpecError naming the first that is not)."""
    for j, loop in enumerate(problem.controller.loops):
        if not isinstance(loop, PIDLoop):
            raise SpecError(f"controller.loops[{j}]", "this needs PID loops (a fuzzy loop is "
                                                      "nonlinear and has no transfer function)")
    return problem.controller.loops


def mixing_matrix(problem: LoopModel, values: dict[str, float]) -> np.ndarray:
    """``(m, L)`` weight of each loop's output in each plant input."""
    controller = problem.controller
    names = [loop.name for loop in controller.loops]
    out = np.zeros((len(controller.inputs), len(names)))
    for a, loop_name in controller.mixing:
        out[controller.inputs.index(a), names.index(loop_name)] = values[
            mixing_name(a, loop_name)]
    return out


def sampled_plant(problem: LoopModel, values: dict[str, float], lin: Linearisation) -> Any:
    """The ZOH-sampled plant from the loops' outputs (through the mixing) to their measurements."""
    import control

    plant = control.sample_system(control.ss(lin.A, lin.B, lin.C, lin.D),
                                  problem.controller.dt, method="zoh")
    return plant * mixing_matrix(problem, values)


def closed_loop_system(problem: LoopModel, values: dict[str, float], lin: Linearisation,
                       forward: Any | None = None) -> Any:
    """The linear sampled closed loop of every PID loop (python-control ``StateSpace``).

    Built from the transfer functions alone, it is an independent account of the
    poles ``closed_loop_poles`` finds from the rollout's Jacobian. ``forward`` is
    ``sampled_plant(problem, values, lin)`` when the caller already has it (it
    depends only on the mixing weights, not on the loops' gains).
    """
    import control

    forward = sampled_plant(problem, values, lin) if forward is None else forward
    controllers = [pid_transfer(loop, values) for loop in pid_loops(problem)]
    return control.feedback(forward, control.append(*controllers), sign=-1)


def loop_transfers(problem: LoopModel, values: dict[str, float],
                   lin: Linearisation) -> list[tuple[Any, Any]]:
    """Per loop j: its controller ``C_j(z)`` and the plant it sees, ``G_j(z)``.

    ``G_j`` maps loop j's output to its measurement with every other loop closed
    (python-control ``StateSpace``, sampled with a zero-order hold at the
    controller's dt); the loop transfer is ``L_j = C_j G_j`` in negative feedback.
    """
    import control

    loops = pid_loops(problem)
    dt = problem.controller.dt
    forward = sampled_plant(problem, values, lin)
    controllers = [pid_transfer(loop, values) for loop in loops]
    out = []
    for j in range(len(loops)):
        others = control.append(*[control.ss(c) if i != j else control.ss([], [], [], 0.0, dt)
                                  for i, c in enumerate(controllers)])
        closed = control.feedback(forward, others, sign=-1)
        out.append((controllers[j], closed[j, j]))
    return out


@dataclass(frozen=True)
class LoopMargins:
    """Stability margins of one loop broken at its output, the others closed.

    Attributes
    ----------
    loop
        Loop name.
    gain_margin
        Factor by which the loop gain may grow (or, below 1, shrink) before the
        closed loop is unstable, at the phase crossover; ``inf`` if none.
    phase_margin
        Degrees of extra lag at the gain crossover; ``inf`` if none.
    phase_crossover, gain_crossover
        Frequencies of those crossovers, rad/s.
    disk_margin
        Balanced disk margin alpha (skew 0): the loop tolerates simultaneous gain
        and phase changes within the disk of that size.
    disk_gain_margin
        The gain factor the disk margin allows (up; its inverse down).
    disk_phase_margin
        The phase the disk margin allows, degrees.
    open_loop_unstable
        Poles of ``L_j`` outside the unit circle (then the Nyquist curve must
        encircle -1 and a gain margin below 1 is a lower limit).
    """

    loop: str
    gain_margin: float
    phase_margin: float
    phase_crossover: float
    gain_crossover: float
    disk_margin: float
    disk_gain_margin: float
    disk_phase_margin: float
    open_loop_unstable: int


def frequency_grid(dt: float, points: int = 5000) -> np.ndarray:
    """Frequencies from 1e-4 rad/s up to just below the Nyquist frequency pi/dt, rad/s."""
    return np.logspace(-4, np.log10(0.999 * np.pi / dt), points)


def frequency_data(system: Any) -> Any:
    """The discrete SISO ``system``'s response on ``frequency_grid`` (python-control ``FRD``).

    Evaluated from the state-space form: python-control's own margins of a discrete
    system go through its transfer-function polynomials, whose coefficients lose
    their precision when the poles crowd near z = 1 at short sample times.
    """
    import control

    omega = frequency_grid(system.dt)
    response = np.asarray(control.ss(system)(np.exp(1j * omega * system.dt))).reshape(-1)
    return control.frd(response, omega, smooth=True)


def loop_margins(problem: LoopModel, values: dict[str, float],
                 lin: Linearisation) -> list[LoopMargins]:
    """Gain, phase and disk margins of every PID loop (python-control)."""
    import control

    out = []
    omega = frequency_grid(problem.controller.dt)
    for loop, (c, g) in zip(problem.controller.loops, loop_transfers(problem, values, lin)):
        transfer = control.ss(c) * g
        gm, pm, _, wpc, wgc, _ = control.stability_margins(frequency_data(transfer))
        disk, disk_gain_db, disk_phase = control.disk_margins(transfer, omega)
        unstable = int(np.sum(np.abs(transfer.poles()) > 1.0 + UNIT_CIRCLE))
        out.append(LoopMargins(loop.name, float(gm), float(pm), float(wpc), float(wgc),
                               float(disk), float(10 ** (disk_gain_db / 20)), float(disk_phase),
                               unstable))
    return out


# --- stability over variations --------------------------------------------------------

@dataclass(frozen=True)
class StabilityCheck:
    """The closed-loop poles at the nominal plant and at each parameter variation.

    Attributes
    ----------
    variants
        ``(parameters, poles)`` pairs; the first is the nominal plant (``{}``).
    undetermined
        ``(parameters, reason)`` of the variations whose closed loop has no fixed point
        near the operating point (their stability is not known).
    """

    variants: tuple[tuple[dict[str, float], Poles], ...]
    undetermined: tuple[tuple[dict[str, float], str], ...] = ()

    @property
    def stable(self) -> bool:
        """No mode grows on any variant, and every variant's poles are known (a variant
        without a fixed point is not shown stable)."""
        return not self.undetermined and all(poles.stable for _, poles in self.variants)

    def lines(self) -> list[str]:
        """One line per variant: verdict, largest |z|, and the modes that are not decaying."""
        out = []
        for params, poles in self.variants:
            name = _variant_name(params)
            line = (f"{name}: {poles.verdict}, max |z| = {poles.radius:.6f} (decaying modes "
                    f"{poles.decay_radius:.6f})")
            if poles.unstable.any():
                line += "; growing: " + poles.describe(poles.unstable)
            designed = np.flatnonzero(poles.by_design)
            if designed.size:
                line += (f"; {designed.size} mode{'s' * (designed.size != 1)} "
                         f"hold{'s' * (designed.size == 1)} by design: "
                         + ", ".join(poles.reasons[i] for i in designed))
            if poles.unexplained.any():
                line += "; holding (on the unit circle): " + poles.describe(poles.unexplained)
            if poles.drifting:
                line += "; not fed back, integrating a steady error: " + ", ".join(
                    f"{state} ({rate:.3g}/s)" for state, rate in poles.drifting)
            out.append(line)
        out += [f"{_variant_name(params)}: not determined: {reason}"
                for params, reason in self.undetermined]
        return out


def _variant_name(params: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in params.items()) or "nominal"


def variations_of(problem: LoopModel) -> list[dict[str, float]]:
    """The spec's distinct parameter variations: its scenarios' non-empty overrides,
    then its ``stability.variations`` (the plants screened and checked)."""
    out: list[dict[str, float]] = []
    for params in [sc.params for sc in problem.scenarios] + list(
            problem.stability.variations):
        if params and params not in out:
            out.append(dict(params))
    return out


def check_stability(problem: LoopModel, values: dict[str, float],
                    variations: Sequence[dict[str, float]] | None = None,
                    x: np.ndarray | None = None) -> StabilityCheck:
    """Is the design closed-loop stable on the linearisation, nominal and over variations?

    Parameters
    ----------
    problem
        The spec's problem.
    values
        Every controller parameter, by name.
    variations
        Plant parameter dicts to check beside the nominal plant (default: the
        scenarios' overrides and ``stability.variations``, ``variations_of``).
    x
        ``(n,)`` operating state (default: every state 0).
    """
    x = operating_state(problem) if x is None else x
    variations = variations_of(problem) if variations is None else variations
    variants, undetermined = [], []
    for params in [{}] + [dict(v) for v in variations]:
        plant = dataclasses.replace(problem.plant, **params)
        try:
            variants.append((params, closed_loop_poles(problem, values, x, plant)))
        except SpecError as exc:
            if not params:
                raise  # the nominal plant must have its operating point
            undetermined.append((params, exc.message))
    return StabilityCheck(tuple(variants), tuple(undetermined))
