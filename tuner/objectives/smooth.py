"""Smooth surrogates of the metrics and constraints, for gradient-based tuning.

The exact metrics (``tuner.objectives.metrics``) take maxima, absolute values, first
crossings and counts, which have no useful gradient. Here each one has a smooth
CasADi counterpart on one trace: ``y`` and ``r`` are ``(1, N)`` row expressions of
a signal and its reference over the metric's window, ``u`` and ``v`` the applied
input and the command before the actuator limits, ``tau`` ``(N,)`` the times from
the window's start, s. The quantities are as in ``tuner.objectives.metrics``: ``y0``,
``rf``, ``delta = rf - y0``, ``s = sign(delta)``, ``scale`` (the spec's, else
``|delta|``), ``e = r - y``. A response whose ``target`` is ``"final"`` (a lean
held against a steady push) is measured against its own last value instead of
``r``, as ``tuner.objectives.specs.Channel.metric`` measures it.

Three smoothings, each a dimensionless fraction of the quantity's scale:

- ``|e|`` becomes ``sqrt(e^2 + (a scale)^2)`` (``a`` = ``abs_smoothing``), an upper
  bound within ``a scale``;
- ``max_k q_k`` becomes the log-sum-exp ``T log sum_k exp(q_k / T)`` (``T`` =
  ``temperature``), an upper bound within ``T log N``;
- a count of samples beyond a level ``c`` becomes a sum of sigmoids
  ``sigmoid((q - c) / w)`` (``w`` = ``width``).

Each constraint ``metric <= bound`` becomes ``g <= 0``. The smooth absolute value
and maximum err on the safe side of the exact test; the sigmoid counts are centred
on it (the saturation count is shifted to the safe side). The exact loss has the
last word on every answer:

``overshoot``, ``peak_error``, ``steady_state_error``, ``iae``, ``ise``, ``itae``,
``effort``, ``peak_abs``
    ``g = (smooth value - bound) / max(|bound|, 1e-6)``, the loss's normalisation.
``settling_time``
    Every sample later than ``bound - dt`` (and the last one) is inside the band:
    ``g`` is the smooth maximum over those samples of ``((y - rf) / (band scale))^2``,
    minus 1. This is ``T log`` of the integral of ``exp(violation / T)`` after the
    required time, divided by ``dt``: an integral of band violation that stays
    negative with room to spare inside the band, where a plain integral of the
    excess would be zero on the whole feasible set and give IPOPT a degenerate
    constraint.
``rise_time``
    The time the response spends between 10 % and 90 % of the move: ``dt`` times
    the sum over samples of ``sigmoid((0.9 - q) / w) - sigmoid((0.1 - q) / w)``,
    ``q = s (y - y0) / |delta|``. For a response that crosses each level once this
    is the exact rise time as ``w -> 0``; a later dip back below 90 % adds to it,
    on the safe side.
``envelope``
    Exact, one constraint per bounded sample: ``(y_k - upper(tau_k)) / size`` and
    ``(lower(tau_k) - y_k) / size`` (``size`` the envelope's, as the loss divides by),
    already smooth; so a ``g`` of an envelope is a column of several entries.
``saturation_time``
    ``dt_hold`` times the sum over samples of ``sigmoid((v - high) / w + 3) +
    sigmoid((low - v) / w + 3)``, with ``w`` the width times ``(high - low) / 2``: a
    smooth count of the samples whose command reaches a limit (0.95 at the limit
    itself, as good as 0 a few widths inside).

Metrics with a smooth value (all but the two times and the envelope) may also be cost
terms.

Each smooth form is a function of one prepared window (`Response`, `Input`) and the
`Smoothing`; ``tuner.objectives.metrics.METRICS`` maps each metric's name to its smooth
value (``MetricInfo.smooth``) and, for the two times and the envelope, to its smooth
constraint
(``MetricInfo.smooth_constraint``). This module does not import that table (the table
imports this module), and it imports casadi only inside the functions that build
expressions, so the table loads without casadi.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from tuner.objectives.envelope import Envelope

__all__ = ["Smoothing", "Response", "Input", "SmoothForms", "ResponseValue", "InputValue",
           "ResponseConstraint", "response_value", "input_value", "response_constraint",
           "input_constraint", "iae", "ise", "itae", "overshoot", "peak_error",
           "steady_state_error", "effort", "peak_abs", "saturation_time",
           "settling_time_constraint", "rise_time_constraint", "envelope_constraint"]


@dataclass(frozen=True)
class Smoothing:
    """How sharp the surrogates are (dimensionless fractions of each quantity's scale).

    Attributes
    ----------
    temperature
        Of the smooth maxima.
    abs_smoothing
        Of the smooth absolute value.
    width
        Of the sigmoids of the smooth counts (rise and saturation times).
    """

    temperature: float = 0.001
    abs_smoothing: float = 1e-3
    width: float = 0.02

    def __post_init__(self) -> None:
        if not (self.temperature > 0 and self.abs_smoothing > 0 and self.width > 0):
            raise ValueError("temperature, abs_smoothing and width must be positive")


@dataclass(frozen=True)
class Response:
    """One response's window, as its smooth forms read it (CasADi expressions).

    Attributes
    ----------
    tau : (N,) array, s
        Times from the window's start (uniform).
    y : (1, N) expression, units of y
        The response.
    r : (1, N) expression, units of y
        What it settles to: its reference, or for ``target="final"`` its last value.
    rf, delta, s
        Final reference, ``delta = rf - y0`` (units of y) and ``s = sign(delta)``
        (+1 where ``delta == 0``).
    scale : expression or float, units of y
        The spec's ``scale``, else ``|delta|``.
    envelope
        The signal's envelope, None without one.
    """

    tau: np.ndarray
    y: Any
    r: Any
    rf: Any
    delta: Any
    s: Any
    scale: Any
    envelope: Envelope | None = None


@dataclass(frozen=True)
class Input:
    """One input's window, as its smooth forms read it (CasADi expressions).

    Attributes
    ----------
    tau : (N,) array, s
        Times from the window's start (uniform).
    u, v : (1, N) expression, units of u
        The applied input, and the command before the actuator limits.
    limits : (float, float), units of u
        The actuator's ``(low, high)`` (may be infinite).
    dt_hold : float, s
        Hold time of each sample.
    """

    tau: np.ndarray
    u: Any
    v: Any
    limits: tuple[float, float]
    dt_hold: float


#: A response metric's smooth value, in the metric's unit.
ResponseValue = Callable[[Response, Smoothing], Any]
#: An input metric's smooth value, in the metric's unit.
InputValue = Callable[[Input, Smoothing], Any]
#: ``g`` with ``g <= 0`` the smooth form of ``metric <= bound``: ``(window, bound, band,
#: smoothing)``, the bound in the metric's unit and the band a fraction of the scale.
ResponseConstraint = Callable[[Response, float, float, Smoothing], Any]


class SmoothForms(Protocol):
    """A metric's smooth forms, as ``tuner.objectives.metrics.MetricInfo`` gives them."""

    @property
    def name(self) -> str: ...

    @property
    def smooth(self) -> ResponseValue | InputValue | None: ...

    @property
    def smooth_constraint(self) -> ResponseConstraint | None: ...


def _max_above(q: Any, temperature: float) -> Any:
    """Log-sum-exp of the entries of ``q``: at least their maximum, at most ``+ T log n``."""
    import casadi as ca

    return temperature * ca.logsumexp(ca.vec(q) / temperature)


def _abs(e: Any, width: Any) -> Any:
    import casadi as ca

    return ca.sqrt(e ** 2 + width ** 2)


def _sigmoid(x: Any) -> Any:
    import casadi as ca

    return 0.5 * (1.0 + ca.tanh(0.5 * x))


def _trapezoid(tau: np.ndarray, f: Any) -> Any:
    """Trapezoidal integral of the row ``f`` over the uniform times ``tau``."""
    import casadi as ca

    dt = float(tau[1] - tau[0])
    return dt * (ca.sum2(f) - 0.5 * (f[0] + f[f.numel() - 1]))


def _excess(value: Any, bound: float) -> Any:
    """``value <= bound`` as ``g <= 0``, normalised as the loss normalises it."""
    return (value - bound) / max(abs(bound), 1e-6)


def _response(tau: np.ndarray, y: Any, r: Any, scale: float | None, target: str,
              envelope: Envelope | None = None) -> Response:
    """The window of a response ``y`` against ``r`` (``target="final"``: its last value)."""
    import casadi as ca

    if target == "final":
        r = ca.repmat(y[y.numel() - 1], 1, y.numel())
    rf = r[r.numel() - 1]
    delta = rf - y[0]
    s = ca.if_else(delta >= 0, 1.0, -1.0)
    return Response(tau, y, r, rf, delta, s, s * delta if scale is None else scale, envelope)


# ---------------------------------------------------------- response values


def iae(w: Response, smoothing: Smoothing) -> Any:
    """Trapezoidal integral of the smooth ``|e|``, units of y * s."""
    return _trapezoid(w.tau, _abs(w.r - w.y, smoothing.abs_smoothing * w.scale))


def ise(w: Response, smoothing: Smoothing) -> Any:
    """Trapezoidal integral of ``e^2`` (already smooth), (units of y)^2 * s."""
    return _trapezoid(w.tau, (w.r - w.y) ** 2)


def itae(w: Response, smoothing: Smoothing) -> Any:
    """Trapezoidal integral of ``tau`` times the smooth ``|e|``, units of y * s^2."""
    import casadi as ca

    return _trapezoid(w.tau, ca.DM(w.tau).T * _abs(w.r - w.y, smoothing.abs_smoothing * w.scale))


def overshoot(w: Response, smoothing: Smoothing) -> Any:
    """Smooth maximum of 0 and ``s (y - rf) / scale``, %."""
    import casadi as ca

    return 100.0 * _max_above(ca.horzcat(0.0, w.s * (w.y - w.rf) / w.scale),
                              smoothing.temperature)


def peak_error(w: Response, smoothing: Smoothing) -> Any:
    """Smooth maximum of the smooth ``|e|``, units of y."""
    return w.scale * _max_above(_abs(w.r - w.y, smoothing.abs_smoothing * w.scale) / w.scale,
                                smoothing.temperature)


def steady_state_error(w: Response, smoothing: Smoothing) -> Any:
    """Smooth ``|rf - y_end|`` over ``scale``, %."""
    return 100.0 * _abs(w.rf - w.y[w.y.numel() - 1], smoothing.abs_smoothing * w.scale) / w.scale


# ------------------------------------------------------------- input values


def effort(w: Input, smoothing: Smoothing) -> Any:
    """Trapezoidal integral of ``u^2`` (already smooth), (units of u)^2 * s."""
    return _trapezoid(w.tau, w.u ** 2)


def _input_unit(limits: tuple[float, float]) -> float:
    """The larger limit's magnitude if both are finite, else 1, units of u."""
    low, high = limits
    return max(abs(low), abs(high)) if np.isfinite(low) and np.isfinite(high) else 1.0


def peak_abs(w: Input, smoothing: Smoothing) -> Any:
    """Smooth maximum of the smooth ``|u|``, units of u."""
    unit = _input_unit(w.limits)
    return unit * _max_above(_abs(w.u, smoothing.abs_smoothing * unit) / unit,
                             smoothing.temperature)


def saturation_time(w: Input, smoothing: Smoothing) -> Any:
    """Smooth count of the samples whose command reaches a limit, times ``dt_hold``, s."""
    import casadi as ca

    low, high = w.limits
    if not (np.isfinite(low) and np.isfinite(high)):
        return ca.MX(0.0)
    width = smoothing.width * (high - low) / 2
    return w.dt_hold * ca.sum2(_sigmoid((w.v - high) / width + 3)
                               + _sigmoid((low - w.v) / width + 3))


# ------------------------------------------------------ response constraints


def settling_time_constraint(w: Response, bound: float, band: float,
                             smoothing: Smoothing) -> Any:
    """Every sample later than ``bound - dt``, and the last, inside the band (see the module)."""
    # settling_time is tau just after the last outside sample, so every sample
    # later than bound - dt must be inside, and the last one in any case
    tau = w.tau
    dt = float(tau[1] - tau[0])
    k = min(int(np.searchsorted(tau, bound - dt + 1e-9, side="right")), tau.size - 1)
    return _max_above(((w.y[k:] - w.rf) / (band * w.scale)) ** 2, smoothing.temperature) - 1.0


def rise_time_constraint(w: Response, bound: float, band: float, smoothing: Smoothing) -> Any:
    """The smooth time between 10 % and 90 % of the move, against ``bound`` (see the module)."""
    import casadi as ca

    dt = float(w.tau[1] - w.tau[0])
    q = w.s * (w.y - w.y[0]) / (w.s * w.delta)
    rise = dt * ca.sum2(_sigmoid((0.9 - q) / smoothing.width)
                        - _sigmoid((0.1 - q) / smoothing.width))
    return _excess(rise, bound)


def envelope_constraint(w: Response, bound: float, band: float, smoothing: Smoothing) -> Any:
    """Every bounded sample inside the envelope, one entry per sample and side, over the
    envelope's ``size`` (see the module); ``bound`` (0) and ``band`` are not read."""
    import casadi as ca

    if w.envelope is None:
        raise ValueError("the envelope constraint needs the signal's envelope")
    upper, lower = w.envelope.limits(w.tau)
    g = [(w.y[k] - upper[k]) / w.envelope.size for k in np.flatnonzero(np.isfinite(upper))]
    g += [(lower[k] - w.y[k]) / w.envelope.size for k in np.flatnonzero(np.isfinite(lower))]
    return ca.vertcat(*g)


# ------------------------------------------------------------------ by metric


def _value(forms: SmoothForms) -> Callable[..., Any]:
    """``forms.smooth``, or KeyError if the metric has no smooth value."""
    if forms.smooth is None:
        raise KeyError(f"{forms.name} has no smooth value")
    return forms.smooth


def response_value(forms: SmoothForms, tau: np.ndarray, y: Any, r: Any, scale: float | None,
                   smoothing: Smoothing, target: str = "reference",
                   envelope: Envelope | None = None) -> Any:
    """The smooth value of a response metric, in the metric's unit (see the module).

    ``target`` is ``"reference"`` (settle to ``r``) or ``"final"`` (to ``y``'s last value);
    ``envelope`` the signal's envelope, if it has one.
    """
    return _value(forms)(_response(tau, y, r, scale, target, envelope), smoothing)


def input_value(forms: SmoothForms, tau: np.ndarray, u: Any, v: Any,
                limits: tuple[float, float], dt_hold: float, smoothing: Smoothing) -> Any:
    """The smooth value of an input metric (``u`` applied, ``v`` commanded), in its unit."""
    return _value(forms)(Input(tau, u, v, limits, dt_hold), smoothing)


def response_constraint(forms: SmoothForms, bound: float, tau: np.ndarray, y: Any, r: Any,
                        scale: float | None, band: float, smoothing: Smoothing,
                        target: str = "reference", envelope: Envelope | None = None) -> Any:
    """``g`` with ``g <= 0`` the smooth form of ``metric(y) <= bound`` (see the module);
    ``target`` and ``envelope`` as for `response_value`."""
    window = _response(tau, y, r, scale, target, envelope)
    if forms.smooth_constraint is not None:
        return forms.smooth_constraint(window, bound, band, smoothing)
    return _excess(_value(forms)(window, smoothing), bound)


def input_constraint(forms: SmoothForms, bound: float, tau: np.ndarray, u: Any, v: Any,
                     limits: tuple[float, float], dt_hold: float, smoothing: Smoothing) -> Any:
    """``g`` with ``g <= 0`` the smooth form of ``metric(u) <= bound``."""
    return _excess(input_value(forms, tau, u, v, limits, dt_hold, smoothing), bound)
