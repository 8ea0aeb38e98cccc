"""What the benchmark scripts share: the best wall time of repeated calls."""

from __future__ import annotations

import time
from typing import Callable, TypeVar

T = TypeVar("T")


def best_of(function: Callable[[], T], repeats: int) -> tuple[float, T]:
    """The least wall time (s) of ``repeats`` calls of ``function``, and its last result."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = function()
        times.append(time.perf_counter() - start)
    return min(times), out
