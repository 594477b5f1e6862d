"""Semantic equivalence of Karel programs: known pairs, and the lazy exploration against brute force
over every initial state of small grids."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plans_py.dsl.ast import Action, If, IfElse, Not, Percept, Program, Repeat, While
from plans_py.dsl.canonical import program_equal
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import KAREL
from plans_py.envs.karel import KarelState
from plans_py.evaluate.equivalence import Verdict, bounded_outcome, karel_equivalent


def karel(body: str) -> Program:
    return parse(f"DEF run m( {body} m)", KAREL)


EQUIVALENT = [
    # Swapped IFELSE branches under negation: canonical form says no (docs/evaluation.md's table).
    ("IFELSE c( frontIsClear c) i( move i) ELSE e( turnLeft e)",
     "IFELSE c( not c( frontIsClear c) c) i( turnLeft i) ELSE e( move e)"),
    ("IF c( noMarkersPresent c) i( putMarker i)", "IF c( not c( markersPresent c) c) i( putMarker i)"),
    ("WHILE c( frontIsClear c) w( move w)",
     "IF c( frontIsClear c) i( move i) WHILE c( frontIsClear c) w( move w)"),
    ("IFELSE c( leftIsClear c) i( turnLeft i) ELSE e( turnLeft e) move", "turnLeft move"),
    # A condition the previous action has settled (a put marker is present).
    ("putMarker IF c( markersPresent c) i( turnLeft i)", "putMarker turnLeft"),
    ("turnLeft IF c( rightIsClear c) i( move i)", "turnLeft IF c( rightIsClear c) i( move i)"),
    ("IF c( frontIsClear c) i( turnLeft IF c( rightIsClear c) i( turnRight i) i)",
     "IF c( frontIsClear c) i( turnLeft turnRight i)"),
]

DIFFERENT = [
    ("IF c( frontIsClear c) i( move turnLeft i)", "IF c( frontIsClear c) i( move i) turnLeft"),  # canon: yes
    ("turnLeft turnRight move", "move"),  # crash after 2 actions vs at once
    ("IF c( markersPresent c) i( pickMarker i) putMarker", "IF c( noMarkersPresent c) i( putMarker i)"),
    ("WHILE c( frontIsClear c) w( move w) turnLeft", "WHILE c( frontIsClear c) w( move w) turnRight"),
    ("REPEAT R=5 r( move r)", "REPEAT R=6 r( move r)"),
    ("IF c( frontIsClear c) i( IF c( leftIsClear c) i( move i) i)", "IF c( frontIsClear c) i( move i)"),
]


@pytest.mark.parametrize(("left", "right"), EQUIVALENT)
def test_equivalent_pairs(left, right):
    result = karel_equivalent(karel(left), karel(right))
    assert result.verdict is Verdict.EQUIVALENT


def test_negated_swap_is_what_canonical_form_misses():
    left, right = (karel(s) for s in EQUIVALENT[0])
    assert not program_equal(left, right, KAREL)
    assert karel_equivalent(left, right).equivalent


@pytest.mark.parametrize(("left", "right"), DIFFERENT)
def test_different_pairs_come_with_a_witness(left, right):
    a, b = karel(left), karel(right)
    result = karel_equivalent(a, b)
    assert result.verdict is Verdict.DIFFERENT
    # The witness is a state of the generator's support where the real world tells them apart.
    state = result.witness
    assert all(state.walls[c] for c in range(state.width))  # border walls
    assert not state.walls[state.row * state.width + state.col]
    assert set(state.markers) <= {0, 1}
    assert bounded_outcome(a, state) != bounded_outcome(b, state)
    assert result.outcomes == (bounded_outcome(a, state), bounded_outcome(b, state))


def test_walls_in_a_6x6_interior_are_respected():
    # Six moves in a row cannot all succeed in a 6-cell-wide interior, so both programs crash by the
    # sixth move, with the same actions; five moves can succeed, and then the turns differ.
    six = karel_equivalent(karel("REPEAT R=6 r( move r) turnLeft"), karel("REPEAT R=6 r( move r) turnRight"))
    assert six.equivalent
    five = karel_equivalent(karel("REPEAT R=5 r( move r) turnLeft"), karel("REPEAT R=5 r( move r) turnRight"))
    assert five.verdict is Verdict.DIFFERENT


def test_action_bound():
    # Same first 3 actions, then they differ: equal within 3 actions, different within 4.
    a, b = karel("turnLeft turnLeft turnLeft turnLeft"), karel("turnLeft turnLeft turnLeft turnRight")
    assert karel_equivalent(a, b, max_actions=3).equivalent
    assert not karel_equivalent(a, b, max_actions=4).equivalent


def test_node_limit_gives_unknown():
    body = "REPEAT R=19 r( IF c( frontIsClear c) i( move i) IF c( leftIsClear c) i( turnLeft i) r)"
    other = body.replace("R=19", "R=18") + " IF c( frontIsClear c) i( move i)"
    result = karel_equivalent(karel(body), karel(other), max_nodes=5)
    assert result.verdict is Verdict.UNKNOWN


# -- against brute force on every initial state of small grids -----------------------------------------


def all_states(height: int, width: int):
    """Every state of the generator's support on a height x width grid."""
    interior = [(r, c) for r in range(1, height - 1) for c in range(1, width - 1)]
    for wall_bits in itertools.product((False, True), repeat=len(interior)):
        free = [cell for cell, wall in zip(interior, wall_bits, strict=True) if not wall]
        walls = [True] * (height * width)
        for r, c in free:
            walls[r * width + c] = False
        for marker_bits in itertools.product((0, 1), repeat=len(free)):
            markers = [0] * (height * width)
            for (r, c), m in zip(free, marker_bits, strict=True):
                markers[r * width + c] = m
            for (row, col), facing in itertools.product(free, range(4)):
                yield KarelState(height, width, tuple(walls), tuple(markers), row, col, facing)


_SMALL = {shape: list(all_states(*shape)) for shape in ((4, 4), (4, 5))}

_conds = st.sampled_from([Percept(p[0]) for p in KAREL.perceptions]).flatmap(
    lambda p: st.sampled_from([p, Not(p)])
)
_actions = st.sampled_from([Action(a) for a in KAREL.actions])


def _blocks(stmt):
    return st.lists(stmt, min_size=1, max_size=3).map(tuple)


_stmts = st.recursive(
    _actions,
    lambda inner: st.one_of(
        st.builds(Repeat, st.integers(0, 3), _blocks(inner)),
        st.builds(If, _conds, _blocks(inner)),
        st.builds(IfElse, _conds, _blocks(inner), _blocks(inner)),
        st.builds(While, _conds, _blocks(inner)),
    ),
    max_leaves=4,
)
_programs = _blocks(_stmts).map(Program)


def _mutate(program: Program) -> st.SearchStrategy[Program]:
    # Pairs that are often equivalent: the program against itself with one statement appended,
    # wrapped in REPEAT R=1, or against a random program.
    return st.one_of(
        st.just(Program((Repeat(1, program.body),))),
        _stmts.map(lambda s: Program((*program.body, s))),
        _programs,
    )


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(sorted(_SMALL)), _programs.flatmap(lambda p: st.tuples(st.just(p), _mutate(p))),
       st.integers(2, 6))
def test_matches_brute_force_on_small_grids(shape, pair, max_actions):
    a, b = pair
    result = karel_equivalent(a, b, max_actions=max_actions, height=shape[0], width=shape[1])
    differs = any(bounded_outcome(a, s, max_actions) != bounded_outcome(b, s, max_actions) for s in _SMALL[shape])
    assert result.verdict is (Verdict.DIFFERENT if differs else Verdict.EQUIVALENT)
