"""Gradient-based tuning: IPOPT on the CasADi closed loop with exact reverse-mode gradients.

The NLP, over the tunable parameters in the unit cube ``z`` (bounds 0 and 1)::

    minimise   sum_terms weight * smooth metric / cost at the start
    subject to g_c(z) <= 0   for every constraint of every scenario

Every scenario is one ``Function.mapaccum`` rollout (``tuner.simulation.rollout``) of the
same plant and controller code as the NumPy simulation; all scenarios are in one
NLP. The cost terms and the constraints (bounds tightened by the spec's margin,
as the loss does) are the smooth surrogates of ``tuner.objectives.smooth``. Log-scaled
parameters are decoded with ``Parameter.decode_smooth``. IPOPT (bundled with
casadi) uses a limited-memory Hessian, so only first derivatives are needed:
CasADi's algorithmic differentiation gives them exactly.

The answer is scored by the exact loss (``fun``, the NumPy path): IPOPT's end
point is evaluated like any candidate and the tracker keeps the better of it and
the start.

Counting simulations (the budget's unit: one candidate on every scenario)
-------------------------------------------------------------------------
A call of IPOPT's objective or constraint function is one simulation. A
derivative sweep through the rollout is charged what it costs in wall time,
measured on the robot: a reverse sweep ``REVERSE_SWEEP`` (5) simulations, a
forward sweep ``FORWARD_SWEEP`` (2). An objective gradient (one forward pass and
one reverse sweep) counts 6; a constraint Jacobian counts
``1 + min(2 P, 5 C)`` for P free parameters and C constraints (P forward or C
reverse sweeps, whichever is cheaper). The scoring of the end point by the exact
loss is one more. Every call IPOPT makes is counted as it is made (`_Counted`, on a
`_Ledger`), and the budget is a hard cap: the iteration callback stops IPOPT once the
simulations spent and one iteration's with two trial points (the mean we measured
on the robot) would pass it, and a call within an iteration that would pass it (a
line search backtracking further) is refused, which ends the polish. A polish whose
budget does not cover one iteration is not started.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from tuner.objectives.metrics import METRICS, with_smooth_value
from tuner.objectives.specs import Channel
from tuner.objectives.smooth import (Smoothing, input_constraint, input_value, response_constraint,
                                     response_value)
from tuner.simulation.compiled import CompileError, build, warn_fallback
from tuner.analysis.frequency import LoopResponses, loop_quantities, peak_frequencies
from tuner.analysis.linear import frequency_grid
from tuner.controllers.fuzzy.loop import FuzzyLoop
from tuner.controllers.loops import mixing_name
from tuner.errors import SpecError
from tuner.maths.ops import casadi_ops
from tuner.optimisers.base import (BestTracker, Callback, Objective, OptimizeResult, start_point)
from tuner.problem.problem import FrequencyConstraints, Problem
from tuner.simulation.rollout import closed_loop
from tuner.spec.safe_yaml import child_path

__all__ = ["SmoothProblem", "smoothing", "check_smooth", "smooth_problem", "Polisher", "minimize", "FORWARD_SWEEP",
           "REVERSE_SWEEP"]

#: Frequencies of the grid on which the smooth frequency constraints hold.
FREQUENCY_POINTS = 200
#: Most times a polish adds the frequencies where its end point's exact frequency
#: quantities violate a bound to the grid and polishes again (`Polisher.polish`).
REFINEMENTS = 2
#: The frequency quantities the NLP takes a bound on, and on which side: the disk around
#: -1 that implies each (`frequency_constraints`).
SMOOTH_FREQUENCY = {("gain_margin", "min"), ("phase_margin", "min"), ("disk_margin", "min"),
                    ("sensitivity_peak", "max"), ("complementary_peak", "max")}

#: Simulations a forward / a reverse derivative sweep through the rollout is charged
#: (its wall time over one objective evaluation's: 1.7 and 5 on the robot's PID loops).
FORWARD_SWEEP, REVERSE_SWEEP = 2, 5


@dataclass(frozen=True)
class SmoothProblem:
    """The smooth tuning problem of a Problem as CasADi expressions.

    Attributes
    ----------
    z
        ``MX`` symbol of the free (continuous) unit-cube coordinates.
    free
        Indices into the space of the coordinates in ``z``.
    cost
        Smooth cost (unscaled, the spec's cost units).
    constraints
        ``(C,)`` expression, feasible where every entry is ``<= 0``.
    labels
        ``scenario.signal.metric`` of each entry of ``constraints`` (an envelope has one
        per bounded sample and side).
    """

    z: Any
    free: np.ndarray
    cost: Any
    constraints: Any
    labels: tuple[str, ...]

    def function(self) -> Any:
        """``casadi.Function`` ``(z) -> (cost, constraints)``."""
        return ca.Function("smooth", [self.z], [self.cost, self.constraints], ["z"],
                           ["cost", "g"])


def smoothing(temperature: float, abs_smoothing: float, width: float) -> Smoothing:
    """The surrogates' sharpness from the optimiser's options.

    Raises
    ------
    SpecError
        If one is not positive.
    """
    try:
        return Smoothing(temperature, abs_smoothing, width)
    except ValueError as exc:
        raise SpecError("optimiser.options", str(exc)) from None


def check_smooth(problem: Problem) -> None:
    """Refuse a problem the gradient optimisers cannot differentiate.

    Raises
    ------
    SpecError
        If a fuzzy loop is not smooth, a cost term's metric has no smooth value or a
        bounded metric no smooth form at all.
    """
    for index, loop in enumerate(problem.controller.loops):
        rough = loop.system.not_smooth() if isinstance(loop, FuzzyLoop) else ()
        if rough:
            raise SpecError(f"controller.loops[{index}]", f"fuzzy loop {loop.name!r} is not "
                            f"smooth ({', '.join(rough)}); the gradient optimisers need "
                            "and: product, implication: product and centroid defuzzification")
    for index, term in enumerate(problem.cost):
        if METRICS[term.metric].smooth is None:
            raise SpecError(f"objective.cost[{index}].metric",
                            f"{term.metric} has no smooth form for a gradient optimiser; "
                            f"use one of {', '.join(with_smooth_value())}")
    for term in problem.objective.screens:
        if isinstance(term, FrequencyConstraints):
            for bound, side, _ in term.sides():
                if (bound.quantity, side) not in SMOOTH_FREQUENCY:
                    raise SpecError(f"frequency.{bound.loop}.{bound.quantity}.{side}",
                                    "has no smooth form for a gradient optimiser (it takes "
                                    "the margins' min and the peaks' max)")
    scenarios = {sc.name: index for index, sc in enumerate(problem.scenarios)}
    for c in problem.constraints:
        if METRICS[c.metric].smooth is None and METRICS[c.metric].smooth_constraint is None:
            specs = child_path(f"scenarios[{scenarios[c.scenario]}].specs", c.signal)
            raise SpecError(child_path(specs, c.metric), f"{c.metric} has no smooth form for "
                            "a gradient optimiser, as a bound or as a cost term")


def smooth_problem(problem: Problem, smoothing: Smoothing,
                   held: dict[str, float] | None = None,
                   refined: tuple[float, ...] = ()) -> SmoothProblem:
    """Build the smooth cost and constraints of ``problem`` over its unit cube.

    Integer parameters (rule consequents) are not variables: ``held`` gives
    their values, which enter the closed loop as numbers. ``refined``: frequencies
    (rad/s) the frequency bounds hold at besides their grid (`frequency_constraints`).

    Raises
    ------
    SpecError
        As `check_smooth`.
    """
    check_smooth(problem)
    ops = casadi_ops()
    space = problem.space
    free = np.array([i for i, p in enumerate(space.parameters) if not p.integer], dtype=int)
    z = ca.MX.sym("z", free.size)
    values: dict[str, Any] = {**problem.values, **{p.name: (held or {})[p.name]
                                                   for p in space.parameters if p.integer}}
    values.update({space.parameters[i].name: space.parameters[i].decode_smooth(z[k], ops)
                   for k, i in enumerate(free)})
    channels = problem.channels()
    cost, constraints, labels = 0.0, [], []
    for index, sc in enumerate(problem.scenarios):
        loop = closed_loop(problem, problem.scenario_plant(index))
        trace = loop.scenario(problem, index)(ca.vertcat(*[values[n] for n in loop.names]))
        for term in problem.cost:
            if term.scenario in (None, sc.name):
                ch = channels[(sc.name, term.signal)]
                tau, args = _signal(problem, ch, index, trace)
                value = input_value if ch.kind == "input" else response_value
                cost = cost + term.weight * value(METRICS[term.metric], tau, **args,
                                                  smoothing=smoothing)
        for c in problem.constraints:
            if c.scenario != sc.name:
                continue
            ch = channels[(sc.name, c.signal)]
            tau, args = _signal(problem, ch, index, trace)
            bound = c.bound - problem.margin * abs(c.bound)  # as the search's loss
            if ch.kind == "input":
                g = input_constraint(METRICS[c.metric], bound, tau, **args, smoothing=smoothing)
            else:
                g = response_constraint(METRICS[c.metric], bound, tau, **args, band=ch.band,
                                        smoothing=smoothing)
            constraints.append(g)  # an envelope's g has an entry per bounded sample
            labels.extend([f"{c.scenario}.{c.signal}.{c.metric}"] * g.numel())
    for g, label in frequency_constraints(problem, values, refined):
        constraints.append(g)
        labels.append(label)
    return SmoothProblem(z, free, ca.MX(cost), ca.vertcat(*constraints), tuple(labels))


#: A complex number as its real and imaginary parts (numbers or CasADi expressions).
Complex = tuple[Any, Any]


def _mul(a: Complex, b: Complex) -> Complex:
    return a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]


def _div(a: Complex, b: Complex) -> Complex:
    size = b[0] ** 2 + b[1] ** 2
    return (a[0] * b[0] + a[1] * b[1]) / size, (a[1] * b[0] - a[0] * b[1]) / size


def _controller(loop: Any, values: dict[str, Any], z: complex) -> Complex:
    """Loop's ``C(z)`` (``PIDLoop.parallel``, ``PIDLoop.gain_factors``) at a point of the
    unit circle, with its gains as expressions."""
    kp, ki, kd, tf = loop.parallel(values)
    dt = loop.dt
    integral = dt / (z - 1)                                       # numeric
    derivative = _div(((z - 1).real, (z - 1).imag),                # tf may be a symbol
                      ((tf + dt) * z.real - tf, (tf + dt) * z.imag))
    return (kp + ki * integral.real + kd * derivative[0],
            ki * integral.imag + kd * derivative[1])


def frequency_constraints(problem: Problem, values: dict[str, Any],
                          refined: tuple[float, ...] = ()) -> list[tuple[Any, str]]:
    """The spec's frequency bounds as smooth constraints ``g <= 0`` on a grid of
    ``FREQUENCY_POINTS`` frequencies (``frequency_grid``) and the ``refined`` ones (rad/s,
    where `Polisher.polish` found an exact bound violated), on the nominal plant.

    Each loop's margins and peaks bound how close ``L_j`` (broken at its output, the
    others closed, `tuner.analysis.frequency`) comes to -1, so they are one disk per loop:
    ``alpha^2 |1 - L|^2 <= 4 |1 + L|^2`` (a balanced disk margin ``alpha``, which implies
    a gain margin of ``(2 + alpha) / (2 - alpha)`` either way and a phase margin of ``2
    atan(alpha / 2)``: ``alpha = 2 (G - 1) / (G + 1)`` for a gain margin G and ``2 tan(phi
    / 2)`` for a phase margin phi), ``|1 + L|^2 >= 1 / Ms^2`` and ``|L|^2 <= Mt^2 |1 + L|^2``,
    each with the search's margin applied to its bound and divided by ``1 + |L|^2``. The plant's response on the grid
    is numeric; the controllers' is an expression of the gains. Between the grid's points,
    and for the closed loop's stability, the exact loss decides.
    """
    terms = [t for t in problem.objective.screens if isinstance(t, FrequencyConstraints)]
    if not terms:
        return []
    grid = np.union1d(frequency_grid(problem.controller.dt, FREQUENCY_POINTS), refined)
    plant = problem.frequency_plant.response(grid[None, :], np.zeros(1, dtype=int))[0]
    controller = problem.controller
    loops = controller.loops
    names = [loop.name for loop in loops]
    size = len(loops)
    mixing = ca.MX.zeros(len(controller.inputs), size)
    for a, loop_name in controller.mixing:
        mixing[controller.inputs.index(a), names.index(loop_name)] = values[
            mixing_name(a, loop_name)]
    disks: dict[str, list[tuple[str, Any]]] = {}
    margin = problem.margin
    for bound, side, limit in terms[0].sides():
        tight = limit + margin * abs(limit) if side == "min" else limit - margin * abs(limit)
        disks.setdefault(bound.loop, []).append((f"{bound.quantity}.{side}", {
            "gain_margin": lambda g: 2 * (10 ** (g / 20) - 1) / (10 ** (g / 20) + 1),
            "phase_margin": lambda p: 2 * np.tan(np.radians(min(p, 179.0)) / 2),
            "disk_margin": lambda a: a, "sensitivity_peak": lambda m: m,
            "complementary_peak": lambda m: m}[bound.quantity](tight)))
    out = []
    for w, response in zip(grid, plant):
        z = complex(np.exp(1j * w * problem.controller.dt))
        p_re, p_im = ca.DM(response.real) @ mixing, ca.DM(response.imag) @ mixing
        c = [_controller(loop, values, z) for loop in loops]
        for j, name in enumerate(names):
            if name not in disks:
                continue
            if size == 1:
                g = (p_re[0, 0], p_im[0, 0])
            else:   # G_j = [(I + P Ct_j)^-1 P]_jj, in the real form of the complex solve
                c_re = ca.diag(ca.vertcat(*[0 if i == j else c[i][0] for i in range(size)]))
                c_im = ca.diag(ca.vertcat(*[0 if i == j else c[i][1] for i in range(size)]))
                x_re = ca.MX.eye(size) + p_re @ c_re - p_im @ c_im
                x_im = p_re @ c_im + p_im @ c_re
                solved = ca.solve(ca.vertcat(ca.horzcat(x_re, -x_im), ca.horzcat(x_im, x_re)),
                                  ca.vertcat(p_re[:, j], p_im[:, j]))
                g = (solved[j], solved[size + j])
            loop_transfer = _mul(c[j], g)
            near = (1 + loop_transfer[0]) ** 2 + loop_transfer[1] ** 2     # |1 + L|^2
            far = (1 - loop_transfer[0]) ** 2 + loop_transfer[1] ** 2      # |1 - L|^2
            size_l = loop_transfer[0] ** 2 + loop_transfer[1] ** 2         # |L|^2
            for label, value in disks[name]:
                quantity = label.split(".")[0]
                if quantity == "sensitivity_peak":
                    expr = 1 / value ** 2 - near
                elif quantity == "complementary_peak":
                    expr = size_l - value ** 2 * near
                else:
                    expr = value ** 2 * far / 4 - near
                # over 1 + |L|^2: the same sign, and of order 1 where an integrator's
                # |L| grows without bound
                out.append((expr / (1 + size_l), f"frequency.{name}.{label}@{w:.4g}"))
    return out


def _signal(problem: Problem, ch: Channel, index: int,
            trace: tuple[Any, Any, Any, Any]) -> tuple[np.ndarray, dict[str, Any]]:
    """A channel's window of scenario ``index``'s rollout ``(Z, U, V, Y)``: times from
    the window's start (s) and the keyword arguments of ``tuner.objectives.smooth``."""
    Z, U, V, Y = trace
    window = ch.window
    t = problem.schedule.t
    tau = t[window] - t[window.start]
    if ch.kind == "input":
        return tau, {"u": U[ch.column, window], "v": V[ch.column, window],
                     "limits": ch.limits, "dt_hold": problem.controller.dt}
    r = np.zeros(tau.size) if ch.reference is None else \
        problem.schedule.references[window, index, ch.reference]
    return tau, {"y": Y[ch.column, window], "r": ca.DM(r).T, "scale": ch.scale,
                 "target": ch.target, "envelope": ch.envelope}


class Polisher:
    """IPOPT on a Problem's smooth form, started from any unit-cube point.

    Parameters
    ----------
    problem
        The problem (its space: the parameters to tune).
    smoothing
        The surrogates' sharpness.
    held
        Values of the integer parameters, held while the others are polished.
    jit
        Compile the NLP's functions with the C compiler before solving (``_ipopt``).
    tol
        IPOPT's convergence tolerance (on the scaled NLP).
    max_iter
        Cap on IPOPT iterations per start (the budget may lower it).
    """

    def __init__(self, problem: Problem, smoothing: Smoothing,
                 held: dict[str, float] | None = None, jit: bool = False,
                 tol: float = 1e-6, max_iter: int = 200,
                 refined: tuple[float, ...] = ()) -> None:
        self._args = (problem, smoothing, held, jit, tol, max_iter)
        self.refined = refined
        self.smooth = smooth_problem(problem, smoothing, held, refined)
        self.n_free = int(self.smooth.free.size)
        self.n_constraints = int(self.smooth.constraints.numel())
        self._function = self.smooth.function()
        scale = ca.MX.sym("cost_scale")
        z, cost, g = self.smooth.z, self.smooth.cost / scale, self.smooth.constraints
        functions = {
            "nlp_f": ca.Function("nlp_f", [z, scale], [cost], ["x", "p"], ["f"]),
            "nlp_g": ca.Function("nlp_g", [z, scale], [g], ["x", "p"], ["g"]),
            "nlp_grad_f": ca.Function("nlp_grad_f", [z, scale], [cost, ca.gradient(cost, z)],
                                      ["x", "p"], ["f", "grad_f_x"]),
            "nlp_jac_g": ca.Function("nlp_jac_g", [z, scale], [g, ca.jacobian(g, z)],
                                     ["x", "p"], ["g", "jac_g_x"])}
        charges = {"nlp_f": 1, "nlp_g": 1, "nlp_grad_f": self._gradient_cost,
                   "nlp_jac_g": self._jacobian_cost}
        evaluated = _compiled(functions) if jit else functions
        self._ledger = _Ledger()
        self._counted = {name: _Counted(function, evaluated[name], charges[name], self._ledger)
                         for name, function in functions.items()}
        x, p = ca.MX.sym("x", self.n_free), ca.MX.sym("p")
        nlp = {"x": x, "p": p, "f": self._counted["nlp_f"](x, p),
               "g": self._counted["nlp_g"](x, p)}
        options: dict[str, Any] = {
            "print_time": False,
            "grad_f": self._counted["nlp_grad_f"], "jac_g": self._counted["nlp_jac_g"],
            # a refused call's NaNs end a polish at its budget: not a warning's matter
            "show_eval_warnings": False,
            # the quasi-Newton matrix starts (and stays) at least 10 I, so the first
            # steps, along the gradient of a cost scaled to 1, stay within about a
            # tenth of the cube: a polish nudges its start instead of leaping off
            "ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,
                      "hessian_approximation": "limited-memory",
                      "limited_memory_init_val": 10.0, "limited_memory_init_val_min": 10.0}}
        self._limit = _IterationLimit(self.n_free, self.n_constraints, 1, self._ledger,
                                      self.simulations_per_iteration)
        options["iteration_callback"] = self._limit
        self._solver = ca.nlpsol("polish", "ipopt", nlp, options)

    @property
    def simulations_per_iteration(self) -> int:
        """Simulations of one IPOPT iteration with two trial points (module docstring)."""
        return 3 * (1 + 1) + self._gradient_cost + self._jacobian_cost

    @property
    def _gradient_cost(self) -> int:
        return 1 + REVERSE_SWEEP

    @property
    def _jacobian_cost(self) -> int:
        return 1 + min(FORWARD_SWEEP * self.n_free, REVERSE_SWEEP * self.n_constraints)

    def polish(self, tracker: BestTracker, z0: np.ndarray, budget: int) -> str:
        """Polish from ``z0``, charge ``tracker`` and score the end point by its exact loss.

        The tracker (whose objective is the exact loss) evaluates the end point
        as one more simulation and counts one iteration, so the callback sees
        (and the records keep) whichever of the points so far is best.

        Returns
        -------
        str
            IPOPT's return status.
        """
        budget = min(budget, tracker.remaining) - 1
        if budget < 1 + self.simulations_per_iteration:
            return "not started (budget below one iteration)"
        bounded = any(isinstance(t, FrequencyConstraints)
                      for t in self._args[0].objective.screens)
        # with frequency bounds, half the budget is kept for polishing on a refined grid
        z, simulations, status = self.solve(z0, budget // 2 if bounded else budget)
        polisher = self
        for _ in range(REFINEMENTS):
            missed = polisher.missed(z)
            left = budget - simulations - 1   # one for this end point's exact loss
            if not missed or left < 1 + polisher.simulations_per_iteration:
                break
            tracker(z[None, :])   # the end point before the refinement is kept if better
            budget -= 1
            polisher = Polisher(*self._args, refined=tuple(sorted({*polisher.refined,
                                                                   *missed})))
            z, spent, status = polisher.solve(z, left)
            simulations += spent
            status += f" (frequency grid refined at {len(polisher.refined)} points)"
        tracker(z[None, :])
        tracker.charge(simulations)
        tracker.end_iteration()
        return status

    def missed(self, z: np.ndarray) -> tuple[float, ...]:
        """Where the frequency grid misses a bound: when the exact frequency quantities
        (`FrequencyConstraints`) of the point ``z`` violate a bound, the frequencies of
        its loops' peaks (`peak_frequencies`) and crossovers not yet on the grid; else
        none."""
        problem = self._args[0]
        terms = [t for t in problem.objective.screens if isinstance(t, FrequencyConstraints)]
        if not terms:
            return ()
        values = problem.candidate_values(np.asarray(z)[None, :])
        nominal = FrequencyConstraints(terms[0].bounds)
        if not nominal.violation(nominal.values(problem, values), problem.margin)[0] > 0:
            return ()
        responses = LoopResponses.of(problem, values, problem.frequency_plant,
                                     np.zeros(1, dtype=int))
        quantities = loop_quantities(responses)
        found = np.concatenate([peak_frequencies(responses).ravel(),
                                quantities["crossover"].ravel(),
                                quantities["phase_crossover"].ravel()])
        return tuple(sorted({float(w) for w in found if np.isfinite(w)} - set(self.refined)))

    def evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """Smooth cost and ``(C,)`` constraints at a full unit-cube point ``z``."""
        cost, g = self._function(np.asarray(z)[self.smooth.free])
        return float(cost), np.array(g).ravel()

    def solve(self, z0: np.ndarray, budget: int) -> tuple[np.ndarray, int, str]:
        """Polish from ``z0`` within ``budget`` simulations.

        Returns
        -------
        z, simulations, status
            The end point (full unit-cube vector, inside the cube): the lowest-cost
            iterate that met every smooth constraint, else the last; the simulations
            spent (counted as in the module docstring) and IPOPT's return status.
        """
        cost0, _ = self.evaluate(z0)
        scale = abs(cost0) if np.isfinite(cost0) and cost0 != 0 else 1.0
        self._ledger.start(budget)
        self._limit.start()
        out = self._solver(x0=np.asarray(z0)[self.smooth.free], p=scale, lbx=0.0, ubx=1.0,
                           lbg=-np.inf, ubg=0.0)
        status = ("budget reached within an iteration" if self._ledger.refused
                  else str(self._solver.stats()["return_status"]))
        z = np.array(z0, dtype=float)
        end = np.array(out["x"]).ravel() if self._limit.best is None else self._limit.best[1]
        z[self.smooth.free] = np.clip(end, 0.0, 1.0)
        return z, self._ledger.spent, status


def _compiled(functions: dict[str, ca.Function]) -> dict[str, ca.Function]:
    """The functions IPOPT calls, compiled with the C compiler.

    The compiled form is CasADi's C code of the functions, built by
    ``tuner.simulation.compiled.build`` like the compiled simulation (same cache, key
    and flags, at ``-O1``: the code is large and compiling it at ``-O3`` takes far
    longer, and serial). If the compiler refuses it, a warning says so and IPOPT
    evaluates the functions in CasADi's virtual machine (``functions`` themselves).
    """
    code = ca.CodeGenerator("nlp")
    for function in functions.values():
        code.add(function)
    try:
        library = build(code.dump(), "nlp", "-O1", parallel=False)
    except CompileError as exc:
        warn_fallback(exc.reason, "ipopt evaluates the NLP uncompiled")
        return functions
    return {name: ca.external(name, str(library.path)) for name in functions}


class _Ledger:
    """The simulations a polish has spent (module docstring) against its budget.

    ``spent`` counts the start's smooth evaluation and every call of an NLP function
    IPOPT made; ``refused`` is set once a call was refused because its charge would have
    passed ``budget``.
    """

    def __init__(self) -> None:
        self.start(1)

    def start(self, budget: int) -> None:
        """Begin a polish of at most ``budget`` simulations, the start's evaluation spent."""
        self.budget = budget
        self.spent = 1
        self.refused = False

    def charge(self, simulations: int) -> bool:
        """Spend ``simulations`` if the budget allows them (True), else refuse (False)."""
        if self.spent + simulations > self.budget:
            self.refused = True
            return False
        self.spent += simulations
        return True


class _Counted(ca.Callback):
    """One of IPOPT's NLP functions, charged to a `_Ledger` on every call.

    A call is evaluated by ``evaluated`` (``function`` or its compiled form). A call the
    ledger refuses is not evaluated: its outputs are NaN, which IPOPT takes for an
    evaluation error (it backtracks, then stops), so a polish never runs more
    simulations than its budget. Derivatives, which IPOPT's set-up asks for but a
    limited-memory solve never calls, are ``function``'s.
    """

    def __init__(self, function: ca.Function, evaluated: ca.Function, charge: int,
                 ledger: _Ledger) -> None:
        ca.Callback.__init__(self)
        self._function = function
        self._evaluated = evaluated
        self._charge = charge
        self._ledger = ledger
        self.construct(function.name(), {})

    def get_n_in(self) -> int:
        return self._function.n_in()

    def get_n_out(self) -> int:
        return self._function.n_out()

    def get_name_in(self, i: int) -> str:
        return self._function.name_in(i)

    def get_name_out(self, i: int) -> str:
        return self._function.name_out(i)

    def get_sparsity_in(self, i: int) -> Any:
        return self._function.sparsity_in(i)

    def get_sparsity_out(self, i: int) -> Any:
        return self._function.sparsity_out(i)

    def has_forward(self, nfwd: int) -> bool:
        return True

    def get_forward(self, nfwd: int, name: str, inames: list[str], onames: list[str],
                    opts: dict[str, Any]) -> ca.Function:
        return _renamed(self._function.forward(nfwd), name, inames, onames, opts)

    def has_reverse(self, nadj: int) -> bool:
        return True

    def get_reverse(self, nadj: int, name: str, inames: list[str], onames: list[str],
                    opts: dict[str, Any]) -> ca.Function:
        return _renamed(self._function.reverse(nadj), name, inames, onames, opts)

    def eval(self, arg: Any) -> list[Any]:
        if not self._ledger.charge(self._charge):
            return [ca.DM.nan(self._function.sparsity_out(i))
                    for i in range(self._function.n_out())]
        return self._evaluated.call(arg)


def _renamed(function: ca.Function, name: str, inames: list[str], onames: list[str],
             opts: dict[str, Any]) -> ca.Function:
    """``function`` under the name and argument names CasADi asks a derivative to have."""
    args = [ca.MX.sym(n, function.sparsity_in(i)) for i, n in enumerate(inames)]
    return ca.Function(name, args, function.call(args), inames, onames, opts)


class _IterationLimit(ca.Callback):
    """IPOPT's iteration callback: stops it before an iteration its budget may not cover,
    and keeps its best iterate.

    It stops IPOPT once the simulations spent (the `_Ledger`) and ``per_iteration`` more
    (an iteration with two trial points) would pass the budget. ``best`` is ``(scaled
    cost, x)`` of the lowest-cost iterate that met every smooth constraint (None if none
    did): an interior-point method's last iterate need not be feasible when it is stopped.
    """

    def __init__(self, nx: int, ng: int, np_: int, ledger: _Ledger, per_iteration: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "f": 1,
                       "p": np_, "lam_p": np_}
        self._ledger = ledger
        self._per_iteration = per_iteration
        self.start()
        self.construct("iteration_limit", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> Any:
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)], 1)

    def start(self) -> None:
        """Forget the previous run."""
        self.best: tuple[float, np.ndarray] | None = None

    def eval(self, arg: Any) -> list[int]:
        values = dict(zip((ca.nlpsol_out(i) for i in range(ca.nlpsol_n_out())), arg))
        g = np.array(values["g"]).ravel()
        f = float(values["f"])
        if (np.isfinite(f) and (g.size == 0 or g.max() <= 0)
                and (self.best is None or f < self.best[0])):
            self.best = (f, np.array(values["x"]).ravel())
        ledger = self._ledger
        return [int(ledger.spent + self._per_iteration > ledger.budget)]


def minimize(fun: Objective, dim: int, budget: int, rng: np.random.Generator,
             x0: np.ndarray | None = None, callback: Callback | None = None, *,
             problem: Problem, steps: np.ndarray | None = None, jit: bool = False,
             temperature: float = Smoothing.temperature,
             abs_smoothing: float = Smoothing.abs_smoothing, width: float = Smoothing.width,
             tol: float = 1e-6, max_iter: int = 200) -> OptimizeResult:
    """Minimise ``problem``'s loss with IPOPT on its smooth form, from ``x0``.

    The start is evaluated first (exact loss), then IPOPT runs once; its end
    point is scored by the exact loss and the better of the two is returned.

    Parameters
    ----------
    fun
        The exact batched loss (``problem.loss`` on the problem's space).
    dim, budget, rng, x0, callback
        As for every optimiser; ``rng`` is unused (the method is deterministic).
    problem
        The Problem whose smooth form IPOPT solves.
    steps
        Accepted for a uniform call and unused.
    jit
        Compile the NLP with the C compiler first.
    temperature, abs_smoothing, width
        The surrogates' sharpness (`objectives.smooth.Smoothing`).
    tol, max_iter
        IPOPT's tolerance and iteration cap.

    Raises
    ------
    SpecError
        If a tuned parameter is an integer (a rule consequent).
    """
    integers = [p.name for p in problem.space.parameters if p.integer]
    if integers:
        raise SpecError("optimiser.name", "ipopt cannot tune integer parameters (rule "
                        f"consequents: {', '.join(integers[:3])}{', ...' if len(integers) > 3 else ''}); "
                        "use cmaes, or hybrid, which holds them at its global search's best")
    tracker = BestTracker(fun, dim, budget, callback)
    start = start_point(x0, dim)
    polisher = Polisher(problem, smoothing(temperature, abs_smoothing, width), jit=jit,
                        tol=tol, max_iter=max_iter)

    def solve() -> tuple[bool, str]:
        tracker(start[None, :])
        tracker.end_iteration()
        status = polisher.polish(tracker, start, tracker.remaining)
        return status == "Solve_Succeeded", f"ipopt: {status}"

    return tracker.run(solve)
