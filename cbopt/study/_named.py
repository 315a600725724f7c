"""A table of named entries: the built-in ones, plus those registered from Python.

Nothing registers anything on import: the built-in entries come from a function
called on first use, and an entry is added only by an explicit call (a user's
`cbopt.study.register_task` or `register_report_generator`, or a task's entry
point being loaded). Each table is one object, created on demand by a cached
function of the module that owns it.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Mapping
from typing import Generic, TypeVar

T = TypeVar("T")

__all__ = ["NamedTable"]


class NamedTable(Generic[T]):
    """Built-in entries (`builtins()`, built once) and entries added by `add`.

    Added entries come after the built-in ones in `names` and `items`; an added
    entry takes the place of a built-in one of its name (an owner that refuses
    that checks first).

    Examples
    --------
    >>> table = NamedTable(lambda: {"a": 1})
    >>> table.add("b", 2)
    >>> table.get("b"), table.get("c"), table.names()
    (2, None, ('a', 'b'))
    """

    def __init__(self, builtins: Callable[[], Mapping[str, T]]) -> None:
        self._builtins = functools.cache(builtins)
        self._added: dict[str, T] = {}
        self._lock = threading.RLock()

    def items(self) -> dict[str, T]:
        """Every entry by name (a copy)."""
        with self._lock:
            return {**self._builtins(), **self._added}

    def get(self, name: str) -> T | None:
        """The entry `name`, or None."""
        return self.items().get(name)

    def names(self) -> tuple[str, ...]:
        """The entries' names, built-in ones first."""
        return tuple(self.items())

    def add(self, name: str, value: T) -> None:
        """Add (or replace) the registered entry `name`."""
        with self._lock:
            self._added[name] = value
