"""One registry per extension point: the names a config accepts, and what each name builds.

Each family (controllers, identifiers, plants, references) keeps one :class:`Registry` beside its
abstract base; its entries register themselves by name. The configuration schema takes its
allowed values from the registry, so a new entry needs no edit anywhere else.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from smc_pin.errors import listing, suggest

T = TypeVar("T")


class Registry(Generic[T]):
    """Names mapped to entries of one family, in registration order.

    Args:
        family: what the entries are, for error messages (e.g. ``"controller"``).
    """

    def __init__(self, family: str) -> None:
        self.family = family
        self._entries: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: register the decorated entry under ``name``."""

        def add(entry: T) -> T:
            self.add(name, entry)
            return entry

        return add

    def add(self, name: str, entry: T) -> None:
        """Register ``entry`` under ``name`` (a name registered twice is a programming error)."""
        if name in self._entries:
            raise ValueError(f"{self.family} {name!r} is registered twice")
        self._entries[name] = entry

    def names(self) -> tuple[str, ...]:
        """Every registered name, in registration order."""
        return tuple(self._entries)

    def check(self, name: str) -> str:
        """``name`` if registered, else a ValueError that lists the names and the close ones."""
        if name not in self._entries:
            raise ValueError(
                f"unknown {self.family} {name!r} (allowed: {listing(self._entries)})."
                f"{suggest(name, self._entries)}"
            )
        return name

    def __getitem__(self, name: str) -> T:
        return self._entries[self.check(name)]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def items(self) -> list[tuple[str, T]]:
        return list(self._entries.items())
