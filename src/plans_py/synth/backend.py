"""What every solver backend answers to: one sketch, the kept demonstrations, a timeout.

A query is one step of the sketch ladder over all kept demonstrations, i.e. one satisfiability
question: is there a filling of the sketch's holes (shared by every demonstration) such that the
filled sketch, run on each demonstration's perception trace, emits exactly its actions and stops
exactly where it ends?

The answer is a function of the query alone: the *least* fitting filling in the canonical order
(`canonical_key`), never whichever model the solver happened to find first. So the z3 and Rosette
backends, any worker count, any z3 version or random seed, and any order in which the solver learns
the demonstrations give the same program. The order compares fillings hole by hole, slot by slot: a
block's length, then its actions; a perception index; a while's negation (false first); a REPEAT
count; then the blocks or bodies inside. Both backends find the least by descent: from a model, ask
for a smaller value of the first key term until there is none, fix it, and go on to the next.

A query may also exclude fillings (`Query.exclude`): programs already found, so that asking again
gives another one. Two fillings are the same when their *effective* holes agree (block lengths, the
actions within those lengths, perception indices, while negations); holes past a block's length are
unused and never make two fillings different. `candidates` answers the `limit` least fillings in
canonical order (fewer where the sketch has fewer), so every backend returns the same fillings in the
same order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

from plans_py.synth.sketches import (
    BlockFill,
    Fill,
    FilledSketch,
    IfFill,
    NestedIfFill,
    NestedWhileFill,
    RepeatFill,
    Sketch,
    WhileFill,
)

OUTCOMES = ("sat", "unsat", "timeout", "error")

# The z3 tactics both backends solve with: z3's preprocessing (constant propagation, solving the
# equalities that fix holes, dropping unconstrained terms) before its SMT core. Several times faster on
# these formulas than z3's default strategy (docs/synthesizer.md, "Backends"), which the z3 backend gets
# from `z3.Then(...)` and the Rosette worker from z3's `tactic.default_tactic`.
PREPROCESSING = ("simplify", "propagate-values", "solve-eqs", "elim-uncnstr", "smt")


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
    exclude: tuple[FilledSketch, ...] = ()  # fillings of this sketch the answer must differ from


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


def canonical_key(filled: FilledSketch) -> tuple[int, ...]:
    """A filling's place in the canonical order: the answer to a query is its fitting filling of least
    key (Python's tuple order), its candidates the least ones. A block's length comes before its
    actions, so keys of one sketch are compared as far as their structure agrees."""
    return _key(filled.fills)


def _key(fills: tuple[Fill, ...]) -> tuple[int, ...]:
    key: list[int] = []
    for fill in fills:
        if isinstance(fill, BlockFill):
            key += [len(fill.actions), *fill.actions]
        elif isinstance(fill, IfFill):
            key += [fill.percept, len(fill.then), *fill.then, len(fill.orelse), *fill.orelse]
        elif isinstance(fill, WhileFill):
            key += [fill.percept, int(fill.negated), len(fill.body), *fill.body]
        elif isinstance(fill, NestedWhileFill):
            key += [fill.percept, int(fill.negated), *_key(fill.body)]
        elif isinstance(fill, NestedIfFill):
            key += [fill.percept, *_key(fill.then), *_key(fill.orelse)]
        else:
            assert isinstance(fill, RepeatFill)
            key += [fill.count, *_key(fill.body)]
    return tuple(key)


class Backend(Protocol):
    name: str

    def solve(self, query: Query, timeout_s: float) -> Outcome:
        """Answer one query within `timeout_s` seconds (every query has a timeout): sat with its least
        filling in the canonical order, unsat, timeout (also where the least was not proven in time)
        or error."""
        ...

    def candidates(self, query: Query, limit: int, timeout_s: float) -> Candidates:
        """The `limit` least fillings in canonical order (`enumerate_candidates` does it with `solve`)."""
        ...

    def opening(self, query: Query, limit: int, timeout_s: float) -> Opening:
        """A ladder step asked by a search that wants up to `limit` programs from its first satisfiable
        step: the first answer, and with a sat one its further fillings (`open_with_solve` does it with
        `solve` and `candidates`)."""
        ...

    def describe(self) -> dict:
        """What to record in the provenance: solver binary, versions."""
        ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Candidates:
    """Up to `limit` distinct fillings of one query, the least in the canonical order, in that order.

    `status` is "sat" when at least one was found, else the first call's status. `complete` says the
    last call answered unsat: no filling beyond `fills` exists. `calls` holds every call's seconds.
    """

    status: str
    fills: tuple[FilledSketch, ...]
    complete: bool
    calls: tuple[float, ...]
    message: str | None = None


@dataclass(frozen=True)
class Opening:
    """A ladder step's answer with its further fillings: `first` is what `solve` answers; with a sat
    `first` and a limit above 1, `more` holds up to limit - 1 other fillings (its `calls` their checks'
    seconds, `complete` whether no other exists), else `more` is None."""

    first: Outcome
    more: Candidates | None


def open_with_solve(backend: Backend, query: Query, limit: int, timeout_s: float) -> Opening:
    """An opening as two queries: `solve`, then `candidates` excluding its filling (the z3 backend's way:
    building the formula twice costs little in process; the fillings are the same as one query's)."""
    first = backend.solve(query, timeout_s)
    if first.status != "sat" or limit <= 1:
        return Opening(first, None)
    return Opening(first, backend.candidates(replace(query, exclude=query.exclude + (first.filled,)), limit - 1,
                                             timeout_s))


def enumerate_candidates(backend: Backend, query: Query, limit: int, timeout_s: float) -> Candidates:
    """Ask `backend` for up to `limit` distinct fillings, each call excluding the ones found before:
    each answer is the least of the rest, so these are the `limit` least in canonical order.

    A later call that times out or fails ends the enumeration with what was found (`complete` false);
    only a failure of the first call is the query's outcome.
    """
    found: list[FilledSketch] = []
    calls: list[float] = []
    while len(found) < limit:
        outcome = backend.solve(replace(query, exclude=query.exclude + tuple(found)), timeout_s)
        calls.append(outcome.seconds)
        if outcome.status != "sat":
            if not found:
                return Candidates(outcome.status, (), outcome.status == "unsat", tuple(calls), outcome.message)
            return Candidates("sat", tuple(found), outcome.status == "unsat", tuple(calls), outcome.message)
        found.append(outcome.filled)
    return Candidates("sat", tuple(found), False, tuple(calls))


def make_demos(pairs: Sequence[tuple[Sequence[int], Sequence[Sequence[bool]]]]) -> tuple[Demo, ...]:
    return tuple(
        Demo(tuple(int(a) for a in actions), tuple(tuple(bool(x) for x in row) for row in perceptions))
        for actions, perceptions in pairs
    )
