"""Discrete PID loop in parallel form with a filtered derivative and clamping anti-windup.

With ``e = r - y`` sampled every ``dt`` seconds, the loop's output at sample k is::

    u_k = kp e_k + ki I_k + kd D_k,      clipped to the loop's output limits

where ``I_k`` is the forward-Euler integral of e over earlier samples and ``D_k``
the derivative of ``m`` (``m = e``, or ``m = -y`` for derivative on measurement)
through a first-order filter of time constant ``tf`` (backward Euler)::

    D_k = (tf D_{k-1} + m_k - m_{k-1}) / (tf + dt),    D_0 = 0, m_{-1} = m_0

Clamping anti-windup: ``I_{k+1} = I_k + e_k dt``, except that the integral is held
when the integrator's push ``ki e_k`` would drive a saturated output further into
saturation (the caller says which way each output is saturated).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tuner.ops import Ops

__all__ = ["PIDLoop"]


@dataclass(frozen=True)
class PIDLoop:
    """One PID loop; its gains are parameters named ``<name>.kp|ki|kd``.

    Parameters
    ----------
    name
        Loop name, the prefix of its parameter names.
    dt
        Sample time, s.
    derivative_filter
        Time constant of the derivative filter, s (0: a plain backward difference).
    derivative_on
        ``"error"`` or ``"measurement"`` (no derivative kick on reference steps).
    output_limits
        Clamp on the loop's output, output units.
    """

    name: str
    dt: float
    derivative_filter: float
    derivative_on: str
    output_limits: tuple[float, float]

    state_size = 3  # integral, previous derivative input, filtered derivative
    symbolic = True  # runs on the CasADi backend

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}.{g}" for g in ("kp", "ki", "kd"))

    def prepare(self, params: dict[str, Any]) -> dict[str, Any]:
        """Nothing to derive: a PID uses its gains as they are."""
        return {}

    def _derivative_input(self, y: Any, r: Any) -> Any:
        return r - y if self.derivative_on == "error" else -y

    def initial_state(self, y: Any, r: Any) -> list[Any]:
        """State components at the first sample (measurement ``y``, reference ``r``)."""
        return [0.0 * y, self._derivative_input(y, r), 0.0 * y]

    def output(self, params: dict[str, Any], state: list[Any], y: Any, r: Any,
               ops: Ops) -> tuple[Any, Any, list[Any]]:
        """The loop's output and its unclamped value, and the state before the integral update.

        Returns
        -------
        u, u_unclamped, partial
            ``partial`` holds the new derivative parts; ``advance`` adds the integral.
        """
        kp, ki, kd = (params[n] for n in self.parameter_names)
        integral, previous, derivative = state
        m = self._derivative_input(y, r)
        derivative = (self.derivative_filter * derivative + m - previous) / (
            self.derivative_filter + self.dt)
        e = r - y
        raw = kp * e + ki * integral + kd * derivative
        low, high = self.output_limits
        return ops.clip(raw, low, high), raw, [integral, m, derivative]

    def advance(self, params: dict[str, Any], partial: list[Any], y: Any, r: Any,
                push_blocked: Any, ops: Ops) -> list[Any]:
        """Next state; ``push_blocked(direction)`` says where more push is not allowed.

        Parameters
        ----------
        push_blocked
            Callable of the integrator's push (output units, signed) returning a
            boolean-like array: True where that push would deepen a saturation.
        """
        integral, m, derivative = partial
        e = r - y
        push = params[f"{self.name}.ki"] * e
        integral = ops.where(push_blocked(push), integral, integral + e * self.dt)
        return [integral, m, derivative]
