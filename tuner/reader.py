"""Typed reading of a parsed YAML tree that names the dotted path of every error."""

from __future__ import annotations

import difflib
import math
from typing import Any, Iterator

from tuner.errors import SpecError

__all__ = ["Node", "MISSING"]

MISSING: Any = object()


class Node:
    """A value inside the YAML tree together with its dotted path.

    Reading a mapping key marks it as used; ``done()`` then rejects any key that was
    never read, with a suggestion for misspellings.
    """

    def __init__(self, value: Any, path: str = "") -> None:
        self.value = value
        self.path = path
        self._used: set[str] = set()

    def fail(self, message: str) -> SpecError:
        """An error at this node's path (to be raised by the caller)."""
        return SpecError(self.path, message)

    def child_path(self, key: str | int) -> str:
        """The path of a child; a key that is not a plain word is quoted: ``specs['a b']``."""
        if isinstance(key, int):
            return f"{self.path}[{key}]"
        if not key.isprintable() or not key or any(c in key for c in " .:[]'\""):
            return f"{self.path}[{key!r}]"
        return f"{self.path}.{key}" if self.path else key

    # --- containers -----------------------------------------------------------------
    def is_mapping(self) -> bool:
        return isinstance(self.value, dict)

    def mapping(self) -> "Node":
        """This node, checked to be a mapping with string keys."""
        if not isinstance(self.value, dict):
            raise self.fail(f"expected a mapping, got {_kind(self.value)}")
        for key in self.value:
            if not isinstance(key, str):
                raise SpecError(self.child_path(str(key)), "keys must be strings")
        return self

    def get(self, key: str, default: Any = MISSING) -> "Node":
        """The child at ``key``; a missing key is an error unless a default is given."""
        self.mapping()
        self._used.add(key)
        if key in self.value:
            return Node(self.value[key], self.child_path(key))
        if default is MISSING:
            raise SpecError(self.child_path(key), "required key is missing")
        return Node(default, self.child_path(key))

    def has(self, key: str) -> bool:
        return isinstance(self.value, dict) and key in self.value

    def items(self) -> Iterator[tuple[str, "Node"]]:
        """Every (key, child) of a mapping, all marked as used."""
        self.mapping()
        for key in self.value:
            self._used.add(key)
            yield key, Node(self.value[key], self.child_path(key))

    def elements(self) -> list["Node"]:
        """The children of a list."""
        if not isinstance(self.value, list):
            raise self.fail(f"expected a list, got {_kind(self.value)}")
        return [Node(v, self.child_path(i)) for i, v in enumerate(self.value)]

    def done(self, known: tuple[str, ...] | None = None) -> None:
        """Reject keys that were never read (or that are not in ``known``)."""
        self.mapping()
        allowed = set(known) if known is not None else self._used
        for key in self.value:
            if key not in allowed:
                close = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                known_list = ", ".join(sorted(allowed)) or "none"
                raise SpecError(self.child_path(key),
                                f"unknown key{hint}; known keys: {known_list}")

    # --- scalars --------------------------------------------------------------------
    def number(self, *, positive: bool = False, nonnegative: bool = False) -> float:
        """A finite number (YAML int or float, not bool)."""
        v = self.value
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(f"expected a number, got {_kind(v)}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail("expected a finite number")
        if positive and v <= 0:
            raise self.fail(f"expected a positive number, got {v:g}")
        if nonnegative and v < 0:
            raise self.fail(f"expected a number >= 0, got {v:g}")
        return v

    def integer(self, *, minimum: int | None = None, maximum: int | None = None) -> int:
        v = self.value
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(f"expected an integer, got {_kind(v)}")
        if minimum is not None and v < minimum:
            raise self.fail(f"expected an integer >= {minimum}, got {v}")
        if maximum is not None and v > maximum:
            raise self.fail(f"expected an integer <= {maximum}, got {v}")
        return v

    def string_list(self) -> list[str]:
        """A list of strings."""
        return [item.string() for item in self.elements()]

    def boolean(self) -> bool:
        if not isinstance(self.value, bool):
            raise self.fail(f"expected true or false, got {_kind(self.value)}")
        return self.value

    def string(self, choices: tuple[str, ...] | None = None) -> str:
        v = self.value
        if not isinstance(v, str):
            raise self.fail(f"expected a string, got {_kind(v)}")
        if choices is not None and v not in choices:
            close = difflib.get_close_matches(v, choices, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise self.fail(f"unknown value {v!r}{hint}; expected one of: {', '.join(choices)}")
        return v

    def interval(self) -> tuple[float, float]:
        """A pair ``[low, high]`` of numbers with low < high (either may be +-.inf)."""
        items = self.elements()
        if len(items) != 2:
            raise self.fail(f"expected [low, high], got {len(items)} values")
        low, high = (item.extended_number() for item in items)
        if not low < high:
            raise self.fail(f"lower bound {low:g} is not below upper bound {high:g}")
        return low, high

    def extended_number(self) -> float:
        """A number that may be infinite (``.inf`` in YAML) but not NaN."""
        v = self.value
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise self.fail(f"expected a number, got {_kind(v)}")
        return float(v)


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, (int, float)):
        return f"a number ({value:g})" if math.isfinite(value) else f"{value}"
    if isinstance(value, str):
        return f"a string ({value!r})"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__
