"""The one exception bad input raises: a dotted path into the spec and a message."""

from __future__ import annotations

__all__ = ["SpecError"]


class SpecError(ValueError):
    """Bad input, reported to the user as one line ``path: message`` (exit status 2).

    Parameters
    ----------
    path
        Dotted path into the YAML document, e.g. ``controller.loops[1].kp``;
        empty for the document itself.
    message
        What is wrong, e.g. ``expected a number``.
    """

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}" if path else message)
        self.path = path
        self.message = message
