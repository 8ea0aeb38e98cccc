"""Several loops, each measuring one signal, mixed into the plant's inputs.

The plant's input ``a`` receives ``v_a = f_a + sum_j M[a, j] u_j`` clipped to its
actuator limits, where ``u_j`` is loop j's output, ``M[a, j]`` the mixing weight, a
parameter named ``mix.<input>.<loop>`` (fixed or tuned like a gain), and ``f_a`` a
constant feedforward (0 unless the spec gives one). A loop's
integrator is held while its push would deepen the saturation of its own output
limit or of any input it feeds (clamping anti-windup across the mixing).

The controller also models its sensors and actuators, which are the same in every
scenario: a loop's measurement is rounded to its sensor's quantum, ``q floor(y / q +
1/2)``, and then delayed by a whole number of samples (the sensor reads its first
sample until the delay has passed); an input with a rate limit changes by at most
``rate * dt`` per sample after its position limits (from 0 before the first sample),
and a push against the rate limit counts as a saturation for the anti-windup. The
noise added to a measurement before it is quantised is the simulation's
(``tuner.simulation.simulate.Schedule.noise``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from tuner.controllers.fuzzy.inference import Inference
from tuner.controllers.fuzzy.loop import FuzzyLoop
from tuner.controllers.pid import PIDLoop
from tuner.maths.ops import NUMPY, Ops, backend_of

__all__ = ["Loop", "LoopController", "mixing_name"]


@runtime_checkable
class Loop(Protocol):
    """What `LoopController` needs of one loop (`tuner.controllers.pid.PIDLoop`,
    `tuner.controllers.fuzzy.loop.FuzzyLoop`).

    A loop's state is a list of ``state_size`` components; ``y`` and ``r`` are its
    measurement and reference (signal units), ``(K,)`` on NumPy or CasADi scalars;
    ``params`` maps parameter names to values plus what ``prepare`` derived. Every
    loop is sampled at the controller's ``dt``.
    """

    @property
    def name(self) -> str:
        """Loop name, the prefix of its parameter names."""

    @property
    def output_limits(self) -> tuple[float, float]:
        """Clamp on the loop's output, output units."""

    @property
    def state_size(self) -> int:
        """Number of state components."""

    @property
    def symbolic(self) -> bool:
        """True when the loop runs on the CasADi backend with every parameter a symbol."""

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Full names (``<loop>.<parameter>``) of the loop's parameters."""

    def prepare(self, params: dict[str, Any]) -> dict[str, Any]:
        """Values derived from the parameters once per simulation, by name."""

    def initial_state(self, y: Any, r: Any) -> list[Any]:
        """State components at the first sample."""

    def output(self, params: dict[str, Any], state: list[Any], y: Any, r: Any,
               ops: Ops) -> tuple[Any, Any, list[Any]]:
        """The clamped output, the unclamped one and the state before the integral update."""

    def advance(self, params: dict[str, Any], partial: list[Any], y: Any, r: Any,
                push_blocked: Callable[[Any], Any], ops: Ops) -> list[Any]:
        """The next state; ``push_blocked(push)`` is True where that push deepens a saturation."""


def mixing_name(actuator: str, loop: str) -> str:
    """Parameter name of the weight of ``loop`` in input ``actuator``."""
    return f"mix.{actuator}.{loop}"


def _stack_bank(loops: list[FuzzyLoop], params: dict[str, Any], rows: int) -> Inference:
    """One inference for several loops with one fuzzy system: their rows one after another."""
    def stack(values: list[Any], width: int) -> np.ndarray:
        return np.concatenate([np.broadcast_to(np.asarray(v, dtype=float), (rows, width))
                               for v in values])

    arguments = [loop.inference_arguments(params) for loop in loops]
    system = loops[0].system
    tables = np.concatenate([np.broadcast_to(table, (rows,) + loop.structure.rules.shape)
                             for loop, (table, *_) in zip(loops, arguments)])
    sizes = (system.first.size, system.second.size, system.output.size)
    centres = tuple(None if arguments[0][1][v] is None else
                    stack([a[1][v] for a in arguments], sizes[v]) for v in range(3))
    spreads = tuple(stack([a[2][v] for a in arguments], 1) for v in range(3))
    singletons = None if arguments[0][3] is None else stack([a[3] for a in arguments],
                                                             sizes[2])
    return system.prepare(tables, centres, spreads, singletons)


def _direction(value: Any, low: float, high: float, ops: Ops) -> Any:
    """+1 above ``high``, -1 below ``low``, else 0."""
    return ops.where(value > high, 1.0, 0.0) - ops.where(value < low, 1.0, 0.0)


@dataclass(frozen=True)
class LoopController:
    """A controller made of named loops sampled every ``dt`` seconds.

    Parameters
    ----------
    dt
        Sample time, s.
    loops
        The loops, in order; loop j measures ``measured[j]``.
    measured
        Name of the plant signal each loop measures.
    inputs
        The plant's input names, in the plant's order.
    mixing
        ``(input, loop)`` pairs with a mixing weight; absent pairs are zero.
    input_limits
        ``(low, high)`` per input, input units.
    feedforward
        Constant added to each input before its limits, input units (default 0).
    quanta
        Quantum of each loop's sensor, signal units (0: not quantised; default none).
    delays
        Delay of each loop's sensor, in samples (default none).
    rate_limits
        Largest change per second of each input, input units per second (``inf``: not
        limited; default none).
    """

    dt: float
    loops: tuple[Loop, ...]
    measured: tuple[str, ...]
    inputs: tuple[str, ...]
    mixing: tuple[tuple[str, str], ...]
    input_limits: tuple[tuple[float, float], ...]
    feedforward: tuple[float, ...] | None = None
    quanta: tuple[float, ...] | None = None
    delays: tuple[int, ...] | None = None
    rate_limits: tuple[float, ...] | None = None

    @property
    def parameter_names(self) -> tuple[str, ...]:
        gains = tuple(n for loop in self.loops for n in loop.parameter_names)
        return gains + tuple(mixing_name(a, j) for a, j in self.mixing)

    @property
    def state_labels(self) -> tuple[str, ...]:
        """Names of the packed state's components: ``<loop>[i]`` of each loop, then
        ``<loop>.delayed[i]`` (the measurement ``i + 1`` samples ago), then
        ``<input>.previous`` (the last command of a rate-limited input)."""
        return (tuple(f"{loop.name}[{i}]" for loop in self.loops for i in range(loop.state_size))
                + tuple(f"{loop.name}.delayed[{i}]" for loop, d in zip(self.loops, self._delays)
                        for i in range(d))
                + tuple(f"{self.inputs[a]}.previous" for a in self._rated))

    @property
    def _delays(self) -> tuple[int, ...]:
        return self.delays or (0,) * len(self.loops)

    @property
    def _rated(self) -> tuple[int, ...]:
        """Indices of the inputs with a rate limit."""
        rates = self.rate_limits or ()
        return tuple(a for a, rate in enumerate(rates) if np.isfinite(rate))

    def _quantised(self, ys: list[Any], ops: Ops) -> list[Any]:
        """Each loop's measurement rounded to its sensor's quantum (unchanged where 0)."""
        return [yj if not q else q * ops.floor(yj / q + 0.5)
                for yj, q in zip(ys, self.quanta or (0.0,) * len(ys))]

    def sensed(self, y: np.ndarray) -> np.ndarray:
        """What each loop reads at each sample, ``(R, N + 1, L)``, from the measurements as
        given to ``step`` (noise included) at every sample ``(R, N + 1, L)``: rounded to its
        sensor's quantum, then delayed by its sensor's samples (the first sample read until
        the delay has passed), the ``y`` the loops' own steps take (NumPy)."""
        read = np.stack(self._quantised([y[..., j] for j in range(y.shape[-1])], NUMPY),
                        axis=-1)
        for j, d in enumerate(self._delays):
            if d:
                read[:, :, j] = np.concatenate(
                    [np.repeat(read[:, :1, j], d, axis=1), read[:, :-d, j]], axis=1)[:, :y.shape[1]]
        return read

    @property
    def symbolic(self) -> bool:
        """True when every loop runs on the CasADi backend."""
        return all(loop.symbolic for loop in self.loops)

    @property
    def fuzzy_banks(self) -> tuple[tuple[int, ...], ...]:
        """Indices of fuzzy loops that share one fuzzy system (evaluated as one batch on
        NumPy; on CasADi each loop is evaluated on its own)."""
        banks: dict[Any, list[int]] = {}
        for j, loop in enumerate(self.loops):
            if isinstance(loop, FuzzyLoop):
                banks.setdefault(loop.system, []).append(j)
        return tuple(tuple(b) for b in banks.values() if len(b) > 1)

    def parallel_equivalents(self, values: dict[str, float]) -> dict[str, dict[str, float | str]]:
        """Per PID loop, the form tuned and its parallel equivalent (``PIDLoop.equivalent``),
        for gains files."""
        return {loop.name: loop.equivalent(values) for loop in self.loops
                if isinstance(loop, PIDLoop)}

    def prepare(self, params: dict[str, Any], ops: Ops | None = None) -> dict[str, Any]:
        """The parameters plus what the loops derive from them once per simulation.

        ``params`` maps every name in ``parameter_names`` to a number or a ``(K,)``
        array on NumPy, or to a number or a scalar expression (``casadi.SX``) on
        CasADi; each loop derives its values on the backend of its parameters
        (CasADi when some value is a CasADi object, which works for either backend's
        ``step`` when every value is a number). On the NumPy backend (``ops``, by
        default the parameters' one) the loops of one fuzzy bank also get one
        inference for their stacked rows, one block of rows per loop, under
        ``#bank<b>``.

        Raises
        ------
        ValueError
            On CasADi, when a fuzzy loop has no CasADi form (``FuzzyLoop.symbolic``).
        """
        ops = backend_of(params.values()) if ops is None else ops
        out = dict(params)
        for loop in self.loops:
            out.update(loop.prepare(params))
        for b, bank in enumerate(self.fuzzy_banks if ops.name == "numpy" else ()):
            rows = max(np.size(v) for v in params.values())
            out[f"#bank{b}"] = _stack_bank([self.loops[j] for j in bank], out, rows)
        return out

    def initial_state(self, y: Any, r: Any, ops: Ops) -> Any:
        """Packed controller state at the first sample; ``y``, ``r`` packed per loop
        (``y`` as measured, before the sensors' quantisation)."""
        ys, rs = self._quantised(ops.unpack(y), ops), ops.unpack(r)
        return ops.pack([c for loop, yj, rj in zip(self.loops, ys, rs)
                         for c in loop.initial_state(yj, rj)]
                        + [yj for yj, d in zip(ys, self._delays) for _ in range(d)]
                        + [0.0 for _ in self._rated])

    def step(self, params: dict[str, Any], state: Any, y: Any, r: Any,
             ops: Ops) -> tuple[Any, Any]:
        """One sample: plant inputs ``(K, m)`` and the next state ``(K, s)``.

        Parameters
        ----------
        params
            The result of ``prepare``: every name in ``parameter_names`` mapped to a
            value (scalar or ``(K,)``), plus the loops' derived values.
        state
            Packed state from ``initial_state`` or the previous step.
        y, r
            Measurements and references, one column per loop (signal units).
        """
        ys, rs, flat = self._quantised(ops.unpack(y), ops), ops.unpack(r), ops.unpack(state)
        starts = np.cumsum([0] + [loop.state_size for loop in self.loops] + list(self._delays))
        states = [flat[a:b] for a, b in zip(starts[:-1], starts[1:])]
        delayed = states[len(self.loops):]
        previous = dict(zip(self._rated, flat[starts[-1]:]))
        buffers = [[yj] + past[:-1] if past else [] for yj, past in zip(ys, delayed)]
        ys = [past[-1] if past else yj for yj, past in zip(ys, delayed)]
        fuzzy = {}
        for b, bank in enumerate(self.fuzzy_banks if ops.name == "numpy" else ()):
            inputs = [self.loops[j].scaled_inputs(params, states[j], ys[j], rs[j]) for j in bank]
            f = self.loops[bank[0]].system.evaluate(
                np.concatenate([x1 for x1, _ in inputs]),
                np.concatenate([x2 for _, x2 in inputs]), params[f"#bank{b}"], ops)
            fuzzy.update(zip(bank, np.split(f, len(bank))))
        outputs, raws, partials = [], [], []
        for j, (loop, yj, rj) in enumerate(zip(self.loops, ys, rs)):
            extra = {"f": fuzzy[j]} if j in fuzzy else {}
            u, raw, partial = loop.output(params, states[j], yj, rj, ops, **extra)
            outputs.append(u)
            raws.append(raw)
            partials.append(partial)
        index = {loop.name: j for j, loop in enumerate(self.loops)}
        commands, saturation = [], {}
        offsets = self.feedforward or (0.0,) * len(self.inputs)
        for a, (name, (low, high), offset) in enumerate(zip(self.inputs, self.input_limits,
                                                            offsets)):
            total = offset
            for actuator, loop_name in self.mixing:
                if actuator == name:
                    total = total + params[mixing_name(name, loop_name)] * outputs[index[loop_name]]
            command = ops.clip(total, low, high)
            if a in previous:
                step = self.rate_limits[a] * self.dt
                command = previous[a] + ops.clip(command - previous[a], -step, step)
                saturation[name] = _direction(total, command, command, ops)
            else:
                saturation[name] = _direction(total, low, high, ops)
            commands.append(command)
        state_out = []
        for j, loop in enumerate(self.loops):
            own = _direction(raws[j], *loop.output_limits, ops)
            feeds = [(saturation[a], params[mixing_name(a, l)])
                     for a, l in self.mixing if l == loop.name]

            def blocked(push: Any, own: Any = own, feeds: list = feeds) -> Any:
                out = own * push > 0
                for direction, weight in feeds:
                    out = ops.fmax(out, direction * weight * push > 0)
                return out

            state_out.extend(loop.advance(params, partials[j], ys[j], rs[j], blocked, ops))
        state_out.extend(c for buffer in buffers for c in buffer)
        state_out.extend(commands[a] for a in previous)
        return ops.pack(commands), ops.pack(state_out)
