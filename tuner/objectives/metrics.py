"""Performance metrics of simulated closed-loop traces, vectorised over rows.

A trace batch is a time vector ``t`` of shape ``(N,)`` in seconds (uniform
samples, ``N >= 2``; ``t[0]`` may be > 0) and, for response metrics, an output
``y`` and a reference ``r``, each of shape ``(R, N)`` (``r`` may be anything
broadcastable to that shape); for input metrics, an actuator signal ``u`` of
shape ``(R, N)``. The R rows are independent traces (candidates x scenarios). Every metric returns a float64 array of shape
``(R,)``. The caller slices the evaluation window beforehand; all times are
measured from the first sample passed, ``tau = t - t[0]``.

Common quantities, per row (index 0 is the first sample, -1 the last):

- ``y0 = y[:, 0]`` (initial value), ``rf = r[:, -1]`` (final reference),
  ``delta = rf - y0``, ``s = sign(delta)`` with ``s = +1`` where
  ``delta == 0``.
- ``scale``: optional argument, a float or an ``(R,)`` array in units of y;
  default ``|delta|``. Where ``scale`` is 0 or not finite, the relative metrics
  (``settling_time``, ``overshoot``, ``steady_state_error``) are NaN. A
  negative ``scale`` raises ``ValueError``.
- ``e = r - y`` (error trace).

Response metrics, ``f(t, y, r, *, scale=None, band=0.02)``:

``rise_time`` [s]
    ``tau`` of the first sample with ``s*(y - y0) >= 0.9*|delta|`` minus
    ``tau`` of the first sample with ``s*(y - y0) >= 0.1*|delta|``; inf if
    either level is never reached; NaN where ``delta == 0`` or ``delta`` is
    not finite. It uses ``|delta|``, never ``scale``.
``settling_time`` [s]
    A sample is *outside* unless ``|y - rf| < band*scale`` (so, for finite
    values, outside means ``|y - rf| >= band*scale``; a NaN sample is
    outside). 0 if no sample is outside; inf if the last sample is outside;
    otherwise ``tau`` of the sample right after the last outside sample
    (python-control ``step_info`` convention).
``overshoot`` [%]
    ``100 * max(0, max over samples of s*(y - rf)) / scale``. For a
    regulation from an offset (e.g. ``y0 = 0.2``, ``rf = 0``, so ``s = -1``)
    this is the undershoot below ``rf`` relative to ``scale``.
``peak_error`` [units of y]
    ``max over samples of |e|``.
``steady_state_error`` [%]
    ``100 * |rf - y[:, -1]| / scale``.
``iae`` [units of y * s], ``ise`` [(units of y)^2 * s], ``itae`` [units of y * s^2]
    Trapezoidal integrals over ``t`` (``numpy.trapezoid``) of ``|e|``,
    ``e**2`` and ``tau*|e|``.
``envelope`` [units of y]
    ``max over samples of max(y - upper(tau), lower(tau) - y)`` for the signal's
    envelope (``tuner.objectives.envelope``), given as the further keyword
    ``envelope``; at most 0 inside it.

Input metrics, ``f(t, u, *, low=-inf, high=inf, dt_hold=None)``:

``effort`` [(units of u)^2 * s]
    Trapezoidal integral over ``t`` (``numpy.trapezoid``) of ``u**2``.
``peak_abs`` [units of u]
    ``max over samples of |u|``.
``saturation_time`` [s]
    ``dt_hold`` times the number of samples with ``u <= low +
    1e-9*max(1, |low|)`` or ``u >= high - 1e-9*max(1, |high|)`` (each sample
    is zero-order-held for ``dt_hold`` seconds; default ``dt_hold = t[1] -
    t[0]``). An infinite bound is its own threshold (``u <= -inf`` holds only
    for ``u = -inf``); a NaN sample is not saturated.

Every metric of a kind accepts the same keywords so callers can dispatch by
name through ``METRICS``; a metric ignores the keywords it does not use.

``METRICS`` is the one table of what a metric is (`MetricInfo`): its unit, kind,
report label, whether it is relative or reported, its exact function and its smooth
forms. It lives here, beside the exact functions, and imports
``tuner.objectives.smooth`` for the smooth ones; that module never imports this one,
so there is no import cycle.

Non-finite traces (diverged rows) never raise and emit no warnings; their
results may be NaN or inf (or, e.g. for a NaN after the rise, a finite rise
time). Callers must treat a non-finite result as failure and must not rely on
a finite result for a row containing non-finite samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import wraps
from typing import Callable, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tuner.objectives import smooth
from tuner.objectives.envelope import Envelope
from tuner.objectives.smooth import InputValue, ResponseConstraint, ResponseValue

__all__ = [
    "METRICS",
    "MetricInfo",
    "effort",
    "envelope",
    "iae",
    "ise",
    "itae",
    "overshoot",
    "peak_abs",
    "peak_error",
    "reported",
    "rise_time",
    "saturation_thresholds",
    "saturation_time",
    "settling_time",
    "steady_state_error",
    "with_smooth_value",
]

Array = NDArray[np.float64]
_F = TypeVar("_F", bound=Callable[..., Array])

_RISE_LOW = 0.1
_RISE_HIGH = 0.9
_SATURATION_RTOL = 1e-9


# ---------------------------------------------------------------- helpers


def _quiet(metric: _F) -> _F:
    """Run ``metric`` with NumPy floating-point warnings silenced (non-finite rows are expected)."""

    @wraps(metric)
    def quiet(*args: object, **kwargs: object) -> Array:
        with np.errstate(all="ignore"):
            return metric(*args, **kwargs)

    return quiet  # type: ignore[return-value]


def _time(t: ArrayLike, n: int) -> Array:
    """Return ``t`` as a float64 ``(N,)`` array, checking it matches ``n`` samples."""
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] != n or n < 2:
        raise ValueError(f"t must have shape ({n},) with at least 2 samples, got {t.shape}")
    return t


def _traces(t: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
    """Return ``(t, y)`` as float64 arrays of shapes ``(N,)`` and ``(R, N)``."""
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 2:
        raise ValueError(f"traces must have shape (R, N), got {y.shape}")
    return _time(t, y.shape[1]), y


def _response(t: ArrayLike, y: ArrayLike, r: ArrayLike) -> tuple[Array, Array, Array]:
    """Return ``(t, y, r)`` as float64 arrays; ``r`` is broadcast to ``y``'s shape."""
    t, y = _traces(t, y)
    r = np.broadcast_to(np.asarray(r, dtype=np.float64), y.shape)
    return t, y, r


def _delta(y: Array, r: Array) -> Array:
    """Planned move ``delta = rf - y0`` per row, units of y."""
    return r[:, -1] - y[:, 0]


def _direction(delta: Array) -> Array:
    """``s = sign(delta)`` with +1 where ``delta == 0``."""
    return np.where(delta < 0, -1.0, 1.0)


def _valid(scale: Array) -> Array:
    """Per-row scale with NaN where it is 0 or not finite."""
    return np.where(np.isfinite(scale) & (scale != 0), scale, np.nan)


def _scale(scale: ArrayLike | None, y: Array, r: Array) -> Array:
    """Per-row scale ``(R,)``, default ``|delta|``, NaN where 0 or not finite."""
    if scale is None:
        return _valid(np.abs(_delta(y, r)))
    scale = np.broadcast_to(np.asarray(scale, dtype=np.float64), y.shape[:1])
    if np.any(scale < 0):
        raise ValueError("scale must be non-negative")
    return _valid(scale)


def _first(condition: NDArray[np.bool_], tau: Array) -> Array:
    """``tau`` of the first sample per row where ``condition`` holds, inf if none."""
    index = np.argmax(condition, axis=1)
    return np.where(condition.any(axis=1), tau[index], np.inf)


# ------------------------------------------------------- response metrics


@_quiet
def rise_time(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """10 %-90 % rise time of each row.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale, band
        Ignored (the levels are fractions of ``|delta|``).

    Returns
    -------
    (R,) array, s
        ``tau`` of the first sample with ``s*(y - y0) >= 0.9*|delta|`` minus
        ``tau`` of the first with ``s*(y - y0) >= 0.1*|delta|``; inf if a level
        is never reached; NaN where ``delta`` is 0 or not finite.
    """
    t, y, r = _response(t, y, r)
    tau = t - t[0]
    delta = _delta(y, r)
    size = np.abs(delta)
    progress = _direction(delta)[:, None] * (y - y[:, :1])
    low = _first(progress >= _RISE_LOW * size[:, None], tau)
    high = _first(progress >= _RISE_HIGH * size[:, None], tau)
    rise = high - low
    return np.where(np.isnan(_valid(size)), np.nan, rise)


@_quiet
def settling_time(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """Settling time of each row into ``|y - rf| < band*scale``.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale : float or (R,) array, units of y, optional
        Band scale, default ``|delta|``.
    band : float
        Band half-width as a fraction of ``scale`` (dimensionless).

    Returns
    -------
    (R,) array, s
        0 if no sample is outside the band, inf if the last sample is, else
        ``tau`` of the sample right after the last outside sample; NaN where
        ``scale`` is 0 or not finite.
    """
    t, y, r = _response(t, y, r)
    tau = t - t[0]
    size = _scale(scale, y, r)
    outside = ~(np.abs(y - r[:, -1:]) < band * size[:, None])
    n = tau.shape[0]
    after_last = np.where(outside.any(axis=1), n - np.argmax(outside[:, ::-1], axis=1), 0)
    settle = np.where(after_last < n, tau[np.minimum(after_last, n - 1)], np.inf)
    return np.where(np.isnan(size), np.nan, settle)


@_quiet
def overshoot(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """Overshoot past the final reference, in the direction of the move.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale : float or (R,) array, units of y, optional
        Normalisation, default ``|delta|``.
    band
        Ignored.

    Returns
    -------
    (R,) array, %
        ``100 * max(0, max over samples of s*(y - rf)) / scale``; NaN where
        ``scale`` is 0 or not finite.
    """
    t, y, r = _response(t, y, r)
    size = _scale(scale, y, r)
    beyond = np.max(_direction(_delta(y, r))[:, None] * (y - r[:, -1:]), axis=1)
    return 100.0 * np.maximum(0.0, beyond) / size


@_quiet
def peak_error(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """Largest absolute tracking error of each row.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale, band
        Ignored.

    Returns
    -------
    (R,) array, units of y
        ``max over samples of |r - y|``.
    """
    t, y, r = _response(t, y, r)
    return np.max(np.abs(r - y), axis=1)


@_quiet
def steady_state_error(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """Final error relative to ``scale``.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale : float or (R,) array, units of y, optional
        Normalisation, default ``|delta|``.
    band
        Ignored.

    Returns
    -------
    (R,) array, %
        ``100 * |rf - y[:, -1]| / scale``; NaN where ``scale`` is 0 or not
        finite.
    """
    t, y, r = _response(t, y, r)
    size = _scale(scale, y, r)
    return 100.0 * np.abs(r[:, -1] - y[:, -1]) / size


def _integral(t: Array, integrand: Array) -> Array:
    """Trapezoidal integral over ``t`` of each row of ``integrand``."""
    return np.trapezoid(integrand, t, axis=1)


@_quiet
def iae(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """Integral of the absolute error.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale, band
        Ignored.

    Returns
    -------
    (R,) array, units of y * s
        Trapezoidal integral over ``t`` of ``|r - y|``.
    """
    t, y, r = _response(t, y, r)
    return _integral(t, np.abs(r - y))


@_quiet
def ise(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """Integral of the squared error.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale, band
        Ignored.

    Returns
    -------
    (R,) array, (units of y)^2 * s
        Trapezoidal integral over ``t`` of ``(r - y)**2``.
    """
    t, y, r = _response(t, y, r)
    return _integral(t, (r - y) ** 2)


@_quiet
def itae(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None, band: float = 0.02
) -> Array:
    """Integral of time-weighted absolute error.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    y : (R, N) array, units of y
        Outputs.
    r : (R, N) array, units of y
        References.
    scale, band
        Ignored.

    Returns
    -------
    (R,) array, units of y * s^2
        Trapezoidal integral over ``t`` of ``tau*|r - y|``, ``tau = t - t[0]``.
    """
    t, y, r = _response(t, y, r)
    return _integral(t, (t - t[0]) * np.abs(r - y))


@_quiet
def envelope(
    t: ArrayLike, y: ArrayLike, r: ArrayLike, *, scale: ArrayLike | None = None,
    band: float = 0.02, envelope: Envelope | None = None
) -> Array:
    """Largest excess of each row over its envelope (``tuner.objectives.envelope``).

    Parameters
    ----------
    t : (N,) array, s
        Sample times; the envelope's times are ``tau = t - t[0]``.
    y : (R, N) array, units of y
        Outputs.
    r, scale, band
        Ignored.
    envelope
        The bounds (required).

    Returns
    -------
    (R,) array, units of y
        ``max over samples of max(y - upper(tau), lower(tau) - y)``: at most 0 where
        the row stays inside; ``-inf`` if no sample lies in either side's time range;
        NaN where a sample is NaN.
    """
    if envelope is None:
        raise ValueError("the envelope metric needs the signal's envelope")
    t, y = _traces(t, y)
    excess = envelope.excess(t - t[0], y)
    return np.where(np.isnan(y).any(axis=1), np.nan, np.max(excess, axis=1))


# ---------------------------------------------------------- input metrics


@_quiet
def effort(
    t: ArrayLike,
    u: ArrayLike,
    *,
    low: float = -np.inf,
    high: float = np.inf,
    dt_hold: float | None = None,
) -> Array:
    """Control effort, the integral of the squared input.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    u : (R, N) array, units of u
        Actuator signal.
    low, high, dt_hold
        Ignored.

    Returns
    -------
    (R,) array, (units of u)^2 * s
        Trapezoidal integral over ``t`` of ``u**2``.
    """
    t, u = _traces(t, u)
    return _integral(t, u**2)


@_quiet
def peak_abs(
    t: ArrayLike,
    u: ArrayLike,
    *,
    low: float = -np.inf,
    high: float = np.inf,
    dt_hold: float | None = None,
) -> Array:
    """Largest absolute input.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    u : (R, N) array, units of u
        Actuator signal.
    low, high, dt_hold
        Ignored.

    Returns
    -------
    (R,) array, units of u
        ``max over samples of |u|``.
    """
    t, u = _traces(t, u)
    return np.max(np.abs(u), axis=1)


def _threshold(bound: float, side: float) -> float:
    """Saturation threshold ``bound - side*1e-9*max(1, |bound|)``; an infinite bound is its own."""
    if not np.isfinite(bound):
        return bound
    return bound - side * _SATURATION_RTOL * max(1.0, abs(bound))


def saturation_thresholds(low: float, high: float) -> tuple[float, float]:
    """The thresholds of `saturation_time` for limits ``low`` and ``high`` (units of u): a
    sample is saturated at or below the first, or at or above the second."""
    return _threshold(low, -1.0), _threshold(high, 1.0)


@_quiet
def saturation_time(
    t: ArrayLike,
    u: ArrayLike,
    *,
    low: float = -np.inf,
    high: float = np.inf,
    dt_hold: float | None = None,
) -> Array:
    """Time spent at (or beyond) an actuator limit.

    Parameters
    ----------
    t : (N,) array, s
        Sample times.
    u : (R, N) array, units of u
        Actuator signal.
    low, high : float, units of u
        Actuator limits (may be -inf / inf).
    dt_hold : float, s, optional
        Hold time of each sample, default ``t[1] - t[0]``.

    Returns
    -------
    (R,) array, s
        ``dt_hold`` times the number of samples with ``u <= low +
        1e-9*max(1, |low|)`` or ``u >= high - 1e-9*max(1, |high|)``.
    """
    t, u = _traces(t, u)
    hold = t[1] - t[0] if dt_hold is None else float(dt_hold)
    below, above = saturation_thresholds(low, high)
    saturated = (u <= below) | (u >= above)
    return hold * np.count_nonzero(saturated, axis=1).astype(np.float64)


# --------------------------------------------------------------- registry


@dataclass(frozen=True)
class MetricInfo:
    """Everything the tuner knows of one metric; `METRICS` holds one per metric.

    Every other module reads a metric's facts here: the spec's schema (a bound per
    metric, the cost terms' metric names), the spec's check that a relative metric has
    a move or a ``scale``, the report's rows and their labels, ``tuner linearise``'s
    metrics, the gradient optimisers' smooth forms and ``tuner list``.

    Attributes
    ----------
    function
        The exact metric (see the module), its ``__name__`` the metric's name.
    unit
        Unit of the result: ``"s"``, ``"%"``, ``"signal"`` (units of y),
        ``"input"`` (units of u), or products such as ``"signal*s"``.
    kind
        ``"response"``: called as ``function(t, y, r, *, scale=None,
        band=0.02)``; ``"input"``: called as ``function(t, u, *, low=-inf,
        high=inf, dt_hold=None)``.
    description
        One-line description.
    label
        Its row's title in a report's tables.
    reported
        Whether every report shows it for each signal of its kind (in the table's order,
        `reported`).
    relative
        Whether it is measured relative to the size of the move, ``|delta|`` or
        ``scale``: a signal bounded by one needs a move or a ``scale``. These are the
        step response's shape (rise, settling, overshoot, final error), which
        ``tuner linearise`` prints beside the poles and margins.
    smooth
        Its smooth value for the gradient optimisers (``tuner.objectives.smooth``, a
        `~tuner.objectives.smooth.ResponseValue` or `~tuner.objectives.smooth.InputValue`
        by ``kind``), None if it has none; only a metric with one may be a cost term
        of a gradient optimiser.
    smooth_constraint
        The smooth form ``g <= 0`` of ``metric <= bound`` where it is not the
        normalised excess of ``smooth`` (the two times and the envelope, which have no
        smooth value), else None.
    envelope
        Whether the spec bounds it by the signal's envelope (``envelope: {upper,
        lower}``) rather than a number: it is then called with the keyword
        ``envelope`` (a `~tuner.objectives.envelope.Envelope`) and constrained
        ``<= 0``, and is no cost term.
    """

    function: Callable[..., Array]
    unit: str
    kind: Literal["response", "input"]
    description: str
    label: str
    reported: bool = False
    relative: bool = False
    smooth: ResponseValue | InputValue | None = None
    smooth_constraint: ResponseConstraint | None = None
    envelope: bool = False

    @property
    def name(self) -> str:
        """Key in `METRICS`: the name of ``function``."""
        return self.function.__name__


def _table(*entries: MetricInfo) -> dict[str, MetricInfo]:
    """`METRICS` from its entries, by name, in their order."""
    return {info.name: info for info in entries}


#: The metrics, by name. Their order is the order of the spec schema's keys, of the
#: report's rows and of ``tuner list``.
METRICS: dict[str, MetricInfo] = _table(
    MetricInfo(rise_time, "s", "response", "10 %-90 % rise time of the move from y0 to rf",
               "Rise time (s)", reported=True, relative=True,
               smooth_constraint=smooth.rise_time_constraint),
    MetricInfo(settling_time, "s", "response",
               "time after which |y - rf| stays below band*scale",
               "Settling time (s)", reported=True, relative=True,
               smooth_constraint=smooth.settling_time_constraint),
    MetricInfo(overshoot, "%", "response",
               "largest excursion past rf in the direction of the move, over scale",
               "Overshoot (%)", reported=True, relative=True, smooth=smooth.overshoot),
    MetricInfo(peak_error, "signal", "response", "largest absolute tracking error |r - y|",
               "Peak error", reported=True, smooth=smooth.peak_error),
    MetricInfo(steady_state_error, "%", "response",
               "final absolute error |rf - y_end| over scale",
               "Steady-state error (%)", reported=True, relative=True,
               smooth=smooth.steady_state_error),
    MetricInfo(iae, "signal*s", "response", "trapezoidal integral of |r - y|",
               "IAE", reported=True, smooth=smooth.iae),
    MetricInfo(ise, "signal^2*s", "response", "trapezoidal integral of (r - y)^2",
               "ISE", smooth=smooth.ise),
    MetricInfo(itae, "signal*s^2", "response", "trapezoidal integral of (t - t0)*|r - y|",
               "ITAE", reported=True, smooth=smooth.itae),
    MetricInfo(envelope, "signal", "response",
               "largest excess over the envelope, max(y - upper, lower - y)",
               "Envelope excess", smooth_constraint=smooth.envelope_constraint, envelope=True),
    MetricInfo(effort, "input^2*s", "input", "trapezoidal integral of u^2",
               "Effort ∫u² dt", reported=True, smooth=smooth.effort),
    MetricInfo(peak_abs, "input", "input", "largest absolute input |u|",
               "Peak |u|", reported=True, smooth=smooth.peak_abs),
    MetricInfo(saturation_time, "s", "input",
               "dt_hold times the number of samples at or beyond a limit",
               "Time in saturation (s)", reported=True, smooth=smooth.saturation_time),
)


def reported() -> tuple[str, ...]:
    """The metrics every report shows (``MetricInfo.reported``), in `METRICS`' order."""
    return tuple(name for name, info in METRICS.items() if info.reported)


def with_smooth_value() -> tuple[str, ...]:
    """The metrics with a smooth value (``MetricInfo.smooth``), in `METRICS`' order."""
    return tuple(name for name, info in METRICS.items() if info.smooth is not None)
