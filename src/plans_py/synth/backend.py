"""What every solver backend answers to: one sketch, the kept demonstrations, a timeout.

A query is one step of the sketch ladder over all kept demonstrations, i.e. one satisfiability
question: is there a filling of the sketch's holes (shared by every demonstration) such that the
filled sketch, run on each demonstration's perception trace, emits exactly its actions and stops
exactly where it ends?
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from plans_py.synth.sketches import FilledSketch, Sketch

OUTCOMES = ("sat", "unsat", "timeout", "error")


@dataclass(frozen=True)
class Demo:
    actions: tuple[int, ...]  # n action indices
    perceptions: tuple[tuple[bool, ...], ...]  # n + 1 perception vectors

    def __post_init__(self) -> None:
        if len(self.perceptions) != len(self.actions) + 1:
            raise ValueError(f"a demo of {len(self.actions)} actions needs {len(self.actions) + 1} perception vectors")


@dataclass(frozen=True)
class Query:
    sketch: Sketch
    demos: tuple[Demo, ...]
    num_actions: int
    num_perceptions: int
    max_iterations: int | None  # None: real loop semantics; an int: the original's silent exit


@dataclass(frozen=True)
class Outcome:
    status: str  # one of OUTCOMES
    filled: FilledSketch | None
    seconds: float
    message: str | None = None

    def __post_init__(self) -> None:
        if self.status not in OUTCOMES:
            raise ValueError(f"unknown outcome {self.status!r}")
        if (self.status == "sat") != (self.filled is not None):
            raise ValueError("a sat outcome carries a filled sketch, and only a sat outcome does")


class Backend(Protocol):
    name: str

    def solve(self, query: Query, timeout_s: float) -> Outcome:
        """Answer one query within `timeout_s` seconds (every query has a timeout)."""
        ...

    def describe(self) -> dict:
        """What to record in the provenance: solver binary, versions."""
        ...

    def close(self) -> None: ...


def make_demos(pairs: Sequence[tuple[Sequence[int], Sequence[Sequence[bool]]]]) -> tuple[Demo, ...]:
    return tuple(
        Demo(tuple(int(a) for a in actions), tuple(tuple(bool(x) for x in row) for row in perceptions))
        for actions, perceptions in pairs
    )
