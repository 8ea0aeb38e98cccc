"""The parts of a problem read from its spec: scenarios and their channels, cost terms, the
stability settings. Plain frozen data; ``tuner.spec`` builds them, the problem reads them."""

from __future__ import annotations

from dataclasses import dataclass

from tuner.model.signals import Signal
from tuner.objectives.envelope import Envelope

__all__ = ["ChannelSpec", "ScenarioSpec", "CostTerm", "SensorSpec", "StabilitySpec",
           "FrequencyBound"]


@dataclass(frozen=True)
class SensorSpec:
    """``sensors.<signal>`` of a spec: what stands between a measured signal and its loops.

    Attributes
    ----------
    noise
        Standard deviation of the Gaussian noise added at each sample, signal units
        (0: none).
    bandwidth
        Corner frequency of the first-order low-pass that shapes the noise, Hz (None:
        white at the controller's sample rate).
    quantum
        Step the measurement is rounded to after the noise, signal units (0: none).
    delay
        How long the measurement takes to reach the loops, in controller samples.
    """

    noise: float = 0.0
    bandwidth: float | None = None
    quantum: float = 0.0
    delay: int = 0


@dataclass(frozen=True)
class StabilitySpec:
    """``stability:`` of a spec: screen the search, where to linearise, which plants to check.

    Attributes
    ----------
    search
        Screen the candidates during the search.
    state
        Operating state by name (state units; the others 0), e.g. a payload's stroke.
    variations
        Plant parameter sets checked beside the nominal plant.
    """

    search: bool
    state: dict[str, float]
    variations: tuple[dict[str, float], ...]


@dataclass(frozen=True)
class ChannelSpec:
    """Constraints ``metric <= bound`` on one signal of one scenario.

    ``scale`` (signal units) is what relative metrics divide by; None means the size
    of the move ``|r_final - y0|``. ``band`` is the settling band as a fraction of
    the scale. ``target`` is what the signal settles to: ``reference`` or ``final``
    (its own last value, e.g. the lean that holds a steady push). ``envelope`` bounds
    a response in time; ``bounds`` then holds ``envelope: 0`` (its largest excess).
    """

    signal: str
    bounds: dict[str, float]
    scale: float | None
    band: float
    target: str = "reference"
    envelope: Envelope | None = None


@dataclass(frozen=True)
class ScenarioSpec:
    """One closed-loop experiment of ``duration`` seconds."""

    name: str
    duration: float
    x0: dict[str, float]
    references: dict[str, Signal]
    disturbances: dict[str, Signal]
    params: dict[str, float]
    channels: tuple[ChannelSpec, ...]


@dataclass(frozen=True)
class CostTerm:
    """``weight * metric(signal)``, summed over the named scenario (None: all)."""

    metric: str
    signal: str
    weight: float
    scenario: str | None


@dataclass(frozen=True)
class FrequencyBound:
    """``frequency.<loop>.<quantity>``: ``low <= value <= high`` on one loop's frequency
    response (``tuner.analysis.frequency.QUANTITIES``: the quantity and its unit).

    Attributes
    ----------
    loop
        The PID loop's name.
    quantity
        ``gain_margin`` (dB), ``phase_margin`` (degrees), ``disk_margin``,
        ``sensitivity_peak``, ``complementary_peak``, ``crossover`` (rad/s) or
        ``bandwidth`` (rad/s).
    low, high
        The bounds, in the quantity's unit (None: that side is free).
    """

    loop: str
    quantity: str
    low: float | None
    high: float | None
