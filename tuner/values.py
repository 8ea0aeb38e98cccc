"""A parameter's value in a spec: a fixed number, or a range the optimiser searches."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tuner.reader import Node

__all__ = ["Tunable", "Value", "read_value"]


@dataclass(frozen=True)
class Tunable:
    """A parameter the optimiser searches, within ``[low, high]``.

    ``initial`` is where the search starts (None: the middle of the range); ``log``
    searches the magnitude on a log scale (both bounds of one sign, neither zero);
    ``integer`` rounds. ``value`` is the spec's own value, used when the parameter
    is not searched (a baseline, ``evaluate`` without it in the gains file), when
    it differs from where the search starts (None: ``initial``, else the middle).
    ``step`` scales the optimiser's first steps along it (see ``tuner.space``).
    """

    low: float
    high: float
    initial: float | None = None
    log: bool = False
    integer: bool = False
    value: float | None = None
    step: float = 1.0


Value = float | Tunable


def read_value(node: Node) -> Value:
    """A number (fixed) or ``{bounds: [lo, hi], initial: v, log: bool, step: s}`` (tunable)."""
    if not node.is_mapping():
        return node.number()
    low, high = node.get("bounds").interval()
    if not (math.isfinite(low) and math.isfinite(high)):
        raise node.get("bounds").fail("bounds must be finite")
    log = node.get("log", False).boolean()
    if log and not (low > 0 or high < 0):
        raise node.get("bounds").fail("a log scale needs bounds of one sign, not spanning 0")
    step = node.get("step", 1.0).number(positive=True)
    initial = None
    if node.has("initial"):
        initial = node.get("initial").number()
        if not low <= initial <= high:
            raise node.get("initial").fail(f"outside the bounds [{low:g}, {high:g}]")
    node.done()
    return Tunable(low, high, initial, log, step=step)
