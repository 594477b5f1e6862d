"""The execution-guided ViZDoom program sampler (demo2program
`vizdoom_env/dsl/random_code_generator.py`), one top-level statement at a time.

The grammar is tiny: a program is 1-2 top-level statements (if-else variant: exactly one IFELSE);
a statement is 1-3 actions, IF / IFELSE / WHILE / REPEAT over a body of 1-2 actions (if-else
variant: one action). The only part that looks at the worlds is the choice of a perception: each of
the six is drawn with probability proportional to min(s, n - s)^2, where s is the number of seen
worlds in which it is true *now* (after the statements already executed), which favours conditions
that split the demonstrations evenly.

Draw order inside a production follows the original: the production choice, then the slot-count
draws of that production (a draw is consumed even when the count is fixed), then the sub-expansions
left to right.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from plans_py.dsl.ast import Action, Cond, If, IfElse, Not, Percept, Repeat, Stmt, While
from plans_py.dsl.vocab import VIZDOOM


@dataclass(frozen=True)
class Grammar:
    """Probabilities of one sampler variant."""

    statements: tuple[int, ...]  # choices for the number of top-level statements
    productions: tuple[tuple[str, float], ...]  # stmt0 productions
    top_actions: tuple[tuple[int, float], ...]  # action_stmt1: how many actions
    body_actions: tuple[tuple[int, float], ...]  # stmt2: how many actions
    actions: tuple[tuple[str, float], ...]
    negation: float = 0.2
    repeat_counts: tuple[tuple[int, float], ...] = ((2, 0.4), (3, 0.3), (4, 0.3))


MAIN = Grammar(
    statements=(1, 2),
    productions=(("action", 0.20), ("if", 0.25), ("ifelse", 0.24), ("while", 0.30), ("repeat", 0.01)),
    top_actions=((1, 0.85), (2, 0.10), (3, 0.05)),
    body_actions=((1, 0.8), (2, 0.2)),
    actions=(
        ("MOVE_FORWARD", 0.1), ("MOVE_BACKWARD", 0.1), ("MOVE_LEFT", 0.2), ("MOVE_RIGHT", 0.2),
        ("TURN_LEFT", 0.1), ("TURN_RIGHT", 0.1), ("ATTACK", 0.2),
    ),
)

IFELSE = Grammar(
    statements=(1,),
    productions=(("ifelse", 1.0),),
    top_actions=((1, 1.0),),
    body_actions=((1, 1.0),),
    actions=(
        ("MOVE_FORWARD", 0.1), ("MOVE_BACKWARD", 0.1), ("MOVE_LEFT", 0.2), ("MOVE_RIGHT", 0.2),
        ("TURN_LEFT", 0.1), ("TURN_RIGHT", 0.1), ("ATTACK", 0.1),
        ("SELECT_WEAPON1", 0.025), ("SELECT_WEAPON3", 0.025), ("SELECT_WEAPON4", 0.025), ("SELECT_WEAPON5", 0.025),
    ),
)

GRAMMARS = {"main": MAIN, "ifelse": IFELSE}


def _pick(rng: np.random.RandomState, options: Sequence[tuple[object, float]]):
    values = [value for value, _ in options]
    probabilities = np.array([p for _, p in options], dtype=np.float64)
    return values[int(rng.choice(len(values), p=probabilities / probabilities.sum()))]


def percept_weights(perceptions: np.ndarray) -> np.ndarray:
    """Probabilities of the six perceptions given the current [n_worlds, 6] truth table."""
    n = perceptions.shape[0]
    true = perceptions.sum(axis=0).astype(np.float64)
    weights = np.minimum(true, n - true) ** 2
    if weights.sum() == 0:
        return np.full(perceptions.shape[1], 1.0 / perceptions.shape[1])
    return weights / weights.sum()


class StatementSampler:
    """Draws statements of one grammar from its own random stream."""

    def __init__(self, grammar: Grammar, rng: np.random.RandomState) -> None:
        self.grammar = grammar
        self.rng = rng

    def num_statements(self) -> int:
        choices = self.grammar.statements
        return int(choices[int(self.rng.choice(len(choices)))])

    def statement(self, perceptions: np.ndarray) -> Stmt | tuple[Stmt, ...]:
        """One top-level statement; an 'action' production gives 1-3 consecutive actions (a tuple)."""
        rng, g = self.rng, self.grammar
        production = _pick(rng, g.productions)
        if production == "action":
            return tuple(self._actions(g.top_actions))
        slots = 2 if production == "ifelse" else 1
        for _ in range(slots):
            rng.choice(range(1, 2))  # each body's statement count: always 1, but drawn
        if production == "repeat":
            count = _pick(rng, g.repeat_counts)
            return Repeat(count, tuple(self._actions(g.body_actions)))
        cond = self._cond(perceptions)
        if production == "if":
            return If(cond, tuple(self._actions(g.body_actions)))
        if production == "while":
            return While(cond, tuple(self._actions(g.body_actions)))
        then = tuple(self._actions(g.body_actions))
        return IfElse(cond, then, tuple(self._actions(g.body_actions)))

    def _actions(self, how_many: Sequence[tuple[int, float]]) -> list[Action]:
        count = _pick(self.rng, how_many)
        return [Action(_pick(self.rng, self.grammar.actions)) for _ in range(count)]

    def _cond(self, perceptions: np.ndarray) -> Cond:
        negated = self.rng.random_sample() < self.grammar.negation
        weights = percept_weights(perceptions)
        index = int(self.rng.choice(len(weights), p=weights))
        percept = Percept(VIZDOOM.perception_names[index])
        return Not(percept) if negated else percept
