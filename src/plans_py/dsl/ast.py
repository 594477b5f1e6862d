"""Program AST shared by every environment: frozen dataclasses, names instead of indices.

Actions and perceptions are stored by name (`"move"`, `"ISTHERE Demon"`), so an AST means the same
thing whatever index order a file or a network uses; `Vocabulary` translates names to indices.

A statement sequence (`Block`) is a non-empty tuple: the DSL has no empty statement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union


@dataclass(frozen=True)
class Percept:
    """A perception primitive, e.g. `frontIsClear` or `ISTHERE Demon`."""

    name: str


@dataclass(frozen=True)
class Not:
    """`not c( cond c)`; demo2program's evaluation parser accepts nested negations."""

    cond: Cond


Cond = Union[Percept, Not]


@dataclass(frozen=True)
class Action:
    name: str


@dataclass(frozen=True)
class While:
    cond: Cond
    body: Block


@dataclass(frozen=True)
class Repeat:
    count: int
    body: Block


@dataclass(frozen=True)
class If:
    cond: Cond
    body: Block


@dataclass(frozen=True)
class IfElse:
    cond: Cond
    then: Block
    orelse: Block


Stmt = Union[Action, While, Repeat, If, IfElse]
Block = tuple[Stmt, ...]


@dataclass(frozen=True)
class Program:
    """`DEF run m( body m)`."""

    body: Block

    def __post_init__(self) -> None:
        _check_block(self.body)


def _check_block(block: Block) -> None:
    if not isinstance(block, tuple) or not block:
        raise ValueError("a statement block must be a non-empty tuple of statements")
    for stmt in block:
        if isinstance(stmt, (While, If, Repeat)):
            _check_block(stmt.body)
        elif isinstance(stmt, IfElse):
            _check_block(stmt.then)
            _check_block(stmt.orelse)
        elif not isinstance(stmt, Action):
            raise TypeError(f"not a statement: {stmt!r}")


def negate(cond: Cond) -> Cond:
    """The negation of a condition, removing a double negation."""
    return cond.cond if isinstance(cond, Not) else Not(cond)


def base_percept(cond: Cond) -> tuple[str, bool]:
    """(perception name, negated?) of a condition, folding any number of `not`s."""
    negated = False
    while isinstance(cond, Not):
        negated = not negated
        cond = cond.cond
    return cond.name, negated


def iter_statements(block: Block):
    """Every statement of a block, depth first, nested ones included."""
    for stmt in block:
        yield stmt
        if isinstance(stmt, (While, If, Repeat)):
            yield from iter_statements(stmt.body)
        elif isinstance(stmt, IfElse):
            yield from iter_statements(stmt.then)
            yield from iter_statements(stmt.orelse)
