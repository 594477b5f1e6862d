"""Token vocabularies of the demo2program DSLs, the one place that knows their index orders.

A `Vocabulary` is data: the parser, the printer, the interpreters and the solvers read everything
environment-specific from it, so the same code serves Karel and ViZDoom.

Two index orders coexist and must not be confused (demo2program `karel_env/dsl/dsl_prob.py`
`tokens` and `karel_env/karel.py`):

* program token indices (`tokens`), used for stored programs (`program` field) and sequence accuracy;
* action indices (`actions`), the order in which actions are stored in `a_h` and emitted by the
  network. For Karel this is the `karel.py` order (move, turnLeft, turnRight, ...), which differs from
  the token order (move, turnRight, turnLeft, ...).

Perceptions are listed in the order of the stored perception vectors (`per` / `p_v_h`). A perception
may span several tokens (`ISTHERE Demon`), so each is kept as a tuple of tokens.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property


@dataclass(frozen=True)
class Vocabulary:
    """Everything the DSL layer needs to know about one environment's language."""

    name: str
    tokens: tuple[str, ...]
    actions: tuple[str, ...]
    perceptions: tuple[tuple[str, ...], ...]
    repeat_counts: tuple[int, ...]
    # demo2program's evaluation-time interpreter checks the call budget on entry to an action for
    # Karel; the ViZDoom one lacks the `return` after that check (demo2program
    # `vizdoom_env/dsl/dsl_parse.py`), so actions there never fail on budget.
    action_checks_budget: bool = True
    # demo2program's canonical form unrolls WHILE this many times (`karel_env/dsl/dsl_enum_program.py`).
    canonical_while_unroll: int = 100

    def __post_init__(self) -> None:
        for action in self.actions:
            if action not in self.tokens:
                raise ValueError(f"vocabulary {self.name}: action {action!r} is not a token")
        for percept in self.perceptions:
            for token in percept:
                if token not in self.tokens:
                    raise ValueError(f"vocabulary {self.name}: perception token {token!r} unknown")
        for count in self.repeat_counts:
            if f"R={count}" not in self.tokens:
                raise ValueError(f"vocabulary {self.name}: repeat count R={count} is not a token")

    @cached_property
    def token_index(self) -> dict[str, int]:
        return {token: index for index, token in enumerate(self.tokens)}

    @cached_property
    def action_index(self) -> dict[str, int]:
        return {action: index for index, action in enumerate(self.actions)}

    @cached_property
    def perception_names(self) -> tuple[str, ...]:
        """Perceptions as display strings, e.g. 'frontIsClear' or 'ISTHERE Demon'."""
        return tuple(" ".join(percept) for percept in self.perceptions)

    @cached_property
    def perception_index(self) -> dict[str, int]:
        return {name: index for index, name in enumerate(self.perception_names)}

    @property
    def num_tokens(self) -> int:
        return len(self.tokens)

    @property
    def num_actions(self) -> int:
        return len(self.actions)

    @property
    def num_perceptions(self) -> int:
        return len(self.perceptions)

    @property
    def end_action(self) -> int:
        """Index of the end-of-demonstration token `<e>` appended after the real actions."""
        return len(self.actions)


def _numbered(prefix: str, values: range) -> tuple[str, ...]:
    return tuple(f"{prefix}{value}" for value in values)


# demo2program `karel_env/dsl/dsl_prob.py` `tokens`:
# the 50 Karel tokens in lexer declaration order, INT expanded to R=0 ... R=19.
KAREL = Vocabulary(
    name="karel",
    tokens=(
        "DEF", "run", "m(", "m)",
        "move", "turnRight", "turnLeft", "pickMarker", "putMarker",
        "r(", "r)", *_numbered("R=", range(20)), "REPEAT",
        "c(", "c)", "i(", "i)", "e(", "e)", "IF", "IFELSE", "ELSE",
        "frontIsClear", "leftIsClear", "rightIsClear", "markersPresent", "noMarkersPresent",
        "not", "w(", "w)", "WHILE",
    ),
    # karel.py order, as stored in a_h (`karel_env/karel.py`).
    actions=("move", "turnLeft", "turnRight", "pickMarker", "putMarker"),
    # per-vector order (`karel_env/karel.py`).
    perceptions=(
        ("frontIsClear",), ("leftIsClear",), ("rightIsClear",),
        ("markersPresent",), ("noMarkersPresent",),
    ),
    repeat_counts=tuple(range(20)),
)

# demo2program `vizdoom_env/dsl/vocab.py`: the 42 ViZDoom tokens for perception_type 'simple'.
VIZDOOM = Vocabulary(
    name="vizdoom",
    tokens=(
        "DEF", "run", "m(", "m)", "WHILE", "c(", "c)", "w(", "w)", "REPEAT", "r(", "r)",
        *_numbered("R=", range(2, 7)),
        "IF", "i(", "i)", "IFELSE", "ELSE", "e(", "e)", "not", "INTARGET", "ISTHERE",
        "MOVE_FORWARD", "MOVE_BACKWARD", "MOVE_LEFT", "MOVE_RIGHT", "TURN_LEFT", "TURN_RIGHT",
        "ATTACK", "SELECT_WEAPON1", "SELECT_WEAPON3", "SELECT_WEAPON4", "SELECT_WEAPON5",
        "Demon", "HellKnight", "Revenant", "MyAmmo",
    ),
    actions=(
        "MOVE_FORWARD", "MOVE_BACKWARD", "MOVE_LEFT", "MOVE_RIGHT", "TURN_LEFT", "TURN_RIGHT",
        "ATTACK", "SELECT_WEAPON1", "SELECT_WEAPON3", "SELECT_WEAPON4", "SELECT_WEAPON5",
    ),
    perceptions=(
        ("ISTHERE", "Demon"), ("ISTHERE", "HellKnight"), ("ISTHERE", "Revenant"),
        ("INTARGET", "Demon"), ("INTARGET", "HellKnight"), ("INTARGET", "Revenant"),
    ),
    repeat_counts=tuple(range(2, 7)),
    action_checks_budget=False,
    canonical_while_unroll=1000,
)

VOCABULARIES: dict[str, Vocabulary] = {v.name: v for v in (KAREL, VIZDOOM)}


def vocabulary(name: str) -> Vocabulary:
    """Look a vocabulary up by environment name, with an error that lists the known ones."""
    try:
        return VOCABULARIES[name]
    except KeyError:
        known = ", ".join(sorted(VOCABULARIES))
        raise ValueError(f"unknown environment {name!r}; expected one of: {known}") from None
