"""The spec's ``baselines:`` section: settings of the relay, convex and LQR baselines.

```yaml
baselines:
  relay: {amplitude: 2, hysteresis: 0.001, duration: 40}   # loop output units, signal units, s
  convex: {ms: 1.4, mt: 1.4, points: 400, iterations: 30}
  lqr:                                                     # cost integral of dx'Q dx + du'R du
    Q: {x: 1, theta: 1}                                    # per state, 1/state unit^2 (default 0)
    R: {VL: 0.001, VR: 0.001}                              # per input, 1/input unit^2, > 0
  report: [zn, relay, convex]   # `tuner tune` designs these and sets them in its report
```
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tuner.reader import Node

__all__ = ["RelayOptions", "ConvexOptions", "LQROptions", "BaselineOptions", "REPORTABLE",
           "read_baselines"]


@dataclass(frozen=True)
class RelayOptions:
    """The relay experiment: output ``+-amplitude`` (loop output units), switching when the
    error leaves ``+-hysteresis`` (signal units), run for ``duration`` seconds."""

    amplitude: float = 1.0
    hysteresis: float = 0.0
    duration: float = 40.0


@dataclass(frozen=True)
class ConvexOptions:
    """Convex-concave PID design: peak sensitivity ``ms`` and complementary sensitivity
    ``mt`` bounds (both > 1), on ``points`` frequencies, at most ``iterations`` rounds."""

    ms: float = 1.4
    mt: float = 1.4
    points: int = 400
    iterations: int = 30


@dataclass(frozen=True)
class LQROptions:
    """Diagonal weights of the quadratic cost: ``Q`` per state, ``R`` per input."""

    Q: dict[str, float]
    R: dict[str, float]


@dataclass(frozen=True)
class BaselineOptions:
    """Settings of every baseline method; ``lqr`` is None when the spec gives no weights.

    ``report`` names the gain-designing methods (``REPORTABLE``) that ``tuner tune``
    runs after its search, to set beside the paper's and the tuned controller.
    """

    relay: RelayOptions
    convex: ConvexOptions
    lqr: LQROptions | None
    report: tuple[str, ...]


#: The methods that design PID gains, so a report can score them (``lqr`` designs none:
#: its bound is reported per scenario when ``baselines.lqr`` is given).
REPORTABLE = ("zn", "relay", "convex")


def read_baselines(node: Node, plant: Any) -> BaselineOptions:
    """Read the ``baselines:`` mapping (every key optional)."""
    relay = node.get("relay", {})
    relay_options = RelayOptions(
        relay.get("amplitude", RelayOptions.amplitude).number(positive=True),
        relay.get("hysteresis", RelayOptions.hysteresis).number(nonnegative=True),
        relay.get("duration", RelayOptions.duration).number(positive=True))
    relay.done()
    convex = node.get("convex", {})
    convex_options = ConvexOptions(
        _above_one(convex.get("ms", ConvexOptions.ms)),
        _above_one(convex.get("mt", ConvexOptions.mt)),
        convex.get("points", ConvexOptions.points).integer(minimum=10),
        convex.get("iterations", ConvexOptions.iterations).integer(minimum=1))
    convex.done()
    lqr_options = None
    if node.has("lqr"):
        lqr = node.get("lqr")
        q = _weights(lqr.get("Q", {}), plant.state_names, positive=False)
        r = _weights(lqr.get("R"), plant.input_names, positive=True)
        missing = [name for name in plant.input_names if name not in r]
        if missing:
            raise lqr.get("R").fail(f"every input needs a positive weight; missing: "
                                    f"{', '.join(missing)}")
        lqr.done()
        lqr_options = LQROptions(q, r)
    report = _report(node.get("report", []))
    node.done()
    return BaselineOptions(relay_options, convex_options, lqr_options, report)


def _report(node: Node) -> tuple[str, ...]:
    """``baselines.report``: distinct names of ``REPORTABLE`` methods."""
    names = []
    for item in node.elements():
        if item.value == "lqr":
            raise item.fail("lqr designs no PID gains to score; with baselines.lqr the "
                            "report gives its bound per scenario")
        name = item.string(REPORTABLE)
        if name in names:
            raise item.fail(f"{name} is listed twice")
        names.append(name)
    return tuple(names)


def _above_one(node: Node) -> float:
    value = node.number(positive=True)
    if value <= 1:
        raise node.fail("expected a bound above 1")
    return value


def _weights(node: Node, names: tuple[str, ...], positive: bool) -> dict[str, float]:
    out = {}
    for key, child in node.items():
        if key not in names:
            raise child.fail(f"unknown name; expected one of: {', '.join(names)}")
        out[key] = child.number(positive=positive, nonnegative=not positive)
    return out
