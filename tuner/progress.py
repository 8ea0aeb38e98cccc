"""A one-line progress bar on stderr: simulations done, best loss, feasibility.

It draws only on a terminal: when stderr is redirected (a log, a pipe, a test) or
with ``--quiet`` it writes nothing; ``history.jsonl`` keeps the same numbers.
"""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["Progress"]

_WIDTH = 24  # characters of the bar


class Progress:
    """Redraws one line (``\\r``) as a search goes on.

    Parameters
    ----------
    total
        The budget, in simulations.
    quiet
        Draw nothing.
    stream
        Where to draw (default ``sys.stderr``); nothing is drawn unless it is a terminal.
    """

    def __init__(self, total: int, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.total = max(total, 1)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = not quiet and self.stream.isatty()
        self._drawn = 0  # length of the line on screen

    def update(self, simulations: int, best_loss: float, feasible: bool) -> None:
        """Redraw the line after ``simulations`` simulations."""
        if not self.enabled:
            return
        filled = round(_WIDTH * min(simulations / self.total, 1.0))
        line = (f"  [{'#' * filled}{'.' * (_WIDTH - filled)}] {simulations}/{self.total} "
                f"simulations  best loss {best_loss:.4g}  "
                f"{'feasible' if feasible else 'infeasible'}")
        self.stream.write("\r" + line.ljust(self._drawn))
        self.stream.flush()
        self._drawn = len(line)

    def close(self) -> None:
        """End the line, so what is printed next starts on its own."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = 0
