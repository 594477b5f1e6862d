"""What the interpreter needs from an environment: the `World` protocol and the exceptions a world raises.

This module imports nothing of plans_py, so the environments (plans_py.envs) can implement `World` and
raise `Crash` without importing the interpreter, and the interpreter (plans_py.dsl.semantics) knows no
environment: the package graph stays acyclic (docs/architecture.md, "Package graph").
"""

from __future__ import annotations

from typing import Protocol


class Crash(RuntimeError):
    """An action the environment refuses (Karel: move into a wall, pick from an empty cell, ...)."""


class TooLong(Exception):
    """Raised by a world that refuses to go on (used to cut hopeless generation runs short)."""


class World(Protocol):
    """The interpreter's view of an environment: do an action, read a perception (by index)."""

    def act(self, action: int) -> None: ...

    def sense(self, percept: int) -> bool: ...


__all__ = ["Crash", "TooLong", "World"]
