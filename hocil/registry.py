"""A small named registry: planners, solvers, executors, sources, model kinds and scenarios.

Each role has one registry, filled where its entries are defined, so that
choosing one by name is a lookup rather than an ``if``-chain on strings, and
an unknown name gives one message listing the known ones::

    SOLVERS: Registry[SolverFactory] = Registry("solver")

    @SOLVERS.register("reference")
    def _reference(**options): ...

    SOLVERS.get("tnn")(steps_per_period=60)
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from hocil.errors import HocilError

T = TypeVar("T")


class UnknownNameError(HocilError, KeyError):
    """A registry was asked for a name it does not hold.

    Attributes
    ----------
    field : str
        The registry's role (``solver``, ``planner``, ...).
    value : str
        The unknown name.
    """

    def __init__(self, role: str, name: str, known: tuple[str, ...]) -> None:
        super().__init__(
            f"unknown {role} {name!r}; choose one of {', '.join(known)}",
            field=role,
            value=name,
        )

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class Registry(Generic[T]):
    """Entries of one role by name, in registration order.

    Parameters
    ----------
    role : str
        What the entries are, for messages (``"solver"``).
    """

    def __init__(self, role: str) -> None:
        self.role = role
        self._entries: dict[str, T] = {}

    def add(self, name: str, entry: T) -> T:
        """Register ``entry`` under ``name`` (a name can be registered once)."""
        if not name or not isinstance(name, str):
            raise ValueError(f"{self.role} names must be non-empty strings, got {name!r}")
        if name in self._entries:
            raise ValueError(f"{self.role} {name!r} is already registered")
        self._entries[name] = entry
        return entry

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator form of :meth:`add`."""

        def decorate(entry: T) -> T:
            return self.add(name, entry)

        return decorate

    def get(self, name: str) -> T:
        """The entry of ``name``.

        Raises
        ------
        UnknownNameError
            If ``name`` is not registered (the message lists the known names).
        """
        try:
            return self._entries[name]
        except KeyError:
            raise UnknownNameError(self.role, name, self.names()) from None

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def items(self) -> Iterator[tuple[str, T]]:
        """``(name, entry)`` pairs, in registration order."""
        return iter(tuple(self._entries.items()))

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.role!r}: {', '.join(self._entries)})"
