"""demo2program's canonical form (`karel_env/dsl/dsl_enum_program.py`; docs/evaluation.md): the
equivalence table, the compressed comparison against the plain flat-list comparison, and the 1,969-classes
fact."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plans_py.dsl.ast import Action, If, IfElse, Not, Percept, Program, Repeat, While
from plans_py.dsl.canonical import canonical, canonical_classes, canonical_form, program_equal
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import KAREL, VIZDOOM

A = "move turnLeft"
B = "putMarker"
C = "frontIsClear"
D = "leftIsClear"


def karel(body: str) -> Program:
    return parse(f"DEF run m( {body} m)", KAREL)


def ifc(cond: str, body: str) -> str:
    return f"IF c( {cond} c) i( {body} i)"


def ifelse(cond: str, then: str, orelse: str) -> str:
    return f"IFELSE c( {cond} c) i( {then} i) ELSE e( {orelse} e)"


def while_(cond: str, body: str) -> str:
    return f"WHILE c( {cond} c) w( {body} w)"


def rep(n: int, body: str) -> str:
    return f"REPEAT R={n} r( {body} r)"


TABLE = [
    (rep(3, "move"), "move move move", True),
    (rep(2, A), f"{rep(1, A)} {A}", True),
    (f"{rep(0, 'move')} turnLeft", "turnLeft", True),
    (rep(1, A), A, True),
    (ifelse(C, A, B), f"{ifc(C, A)} {ifc(f'not c( {C} c)', B)}", True),
    (ifelse(C, A, A), A, True),
    (ifc("noMarkersPresent", A), ifc("not c( markersPresent c)", A), True),
    (ifc("not c( noMarkersPresent c)", A), ifc("markersPresent", A), True),
    (while_(C, A), f"{rep(10, ifc(C, A))} {rep(18, rep(5, ifc(C, A)))}", True),
    (ifc(C, "move turnLeft"), f"{ifc(C, 'move')} turnLeft", True),  # the known false positive
    (ifelse(C, A, B), ifelse(f"not c( {C} c)", B, A), False),  # swapped branches: missed
    (while_(C, A), f"{ifc(C, A)} {while_(C, A)}", False),  # 101 vs 100 copies: missed
    (ifc(C, ifc(D, A)), ifc(C, A), False),
]


@pytest.mark.parametrize(("left", "right", "equal"), TABLE)
def test_equivalence_table(left, right, equal):
    a, b = karel(left), karel(right)
    assert program_equal(a, b, KAREL) is equal
    assert program_equal(b, a, KAREL) is equal
    assert (canonical_form(a, KAREL) == canonical_form(b, KAREL)) is equal


def test_flat_forms_follow_the_rules():
    assert canonical_form(karel(ifelse("noMarkersPresent", "move", "turnLeft")), KAREL) == (
        "if", "not", "markersPresent", "move", "if", "markersPresent", "turnLeft",
    )
    assert canonical_form(karel(ifc("not c( not c( leftIsClear c) c)", "move")), KAREL) == (
        "if", "leftIsClear", "move",
    )
    assert canonical_form(karel(while_(C, "move")), KAREL) == ("if", C, "move") * 100
    assert canonical_form(karel(f"{rep(0, 'move')} turnLeft"), KAREL) == ("turnLeft",)


def test_vizdoom_rules():
    program = parse(
        "DEF run m( WHILE c( not c( ISTHERE Demon c) c) w( TURN_LEFT w) "
        "IF c( INTARGET Revenant c) i( ATTACK i) m)", VIZDOOM,
    )
    flat = canonical_form(program, VIZDOOM)
    assert flat[: 4 * 1000] == ("if", "not", "is_there", "Demon", "TURN_LEFT") * 800
    assert len(flat) == 5 * 1000 + 4
    assert flat[-4:] == ("if", "in_target", "Revenant", "ATTACK")


def test_nested_whiles_stay_cheap():
    deep = karel(while_(C, while_(D, while_("rightIsClear", while_("markersPresent", "move turnLeft")))))
    form = canonical(deep, KAREL)
    assert form.length == 100 * (2 + 100 * (2 + 100 * (2 + 100 * 4)))
    wrapped = karel(while_(C, while_(D, rep(1, while_("rightIsClear", while_("markersPresent", "move turnLeft"))))))
    assert program_equal(deep, wrapped, KAREL)
    other = karel(while_(C, while_(D, while_("rightIsClear", while_("markersPresent", "move turnRight")))))
    assert not program_equal(deep, other, KAREL)


# -- the compressed comparison is exactly the flat-list comparison ------------------------------------

_conds = st.recursive(st.sampled_from([Percept(p[0]) for p in KAREL.perceptions]), lambda c: c.map(Not), max_leaves=3)
_actions = st.sampled_from([Action(a) for a in ("move", "turnLeft", "putMarker")])


def _blocks(stmt):
    return st.lists(stmt, min_size=1, max_size=3).map(tuple)


_stmts = st.recursive(
    _actions,
    lambda inner: st.one_of(
        st.builds(Repeat, st.integers(0, 4), _blocks(inner)),
        st.builds(If, _conds, _blocks(inner)),
        st.builds(IfElse, _conds, _blocks(inner), _blocks(inner)),
        st.builds(While, _conds, _blocks(inner)),
    ),
    max_leaves=5,
)
_programs = _blocks(_stmts).map(Program)


@settings(max_examples=150, deadline=None)
@given(_programs, _programs)
def test_program_equal_is_the_flat_list_comparison(a, b):
    assert program_equal(a, b, KAREL) == (canonical_form(a, KAREL) == canonical_form(b, KAREL))
    assert canonical(a, KAREL).length == len(canonical_form(a, KAREL))


@settings(max_examples=100, deadline=None)
@given(_programs, st.integers(2, 3))
def test_repeat_equals_its_unrolling(program, times):
    unrolled = Program(program.body * times)
    assert program_equal(Program((Repeat(times, program.body),)), unrolled, KAREL)


# -- the generated dataset --------------------------------------------------------------------------

# Pairs among the first 2,000 ground-truth programs of the default stream that share a class
# (found by benchmarks/canonical_classes.py; the first kind, a REPEAT against its unrolling, is in the
# table of docs/evaluation.md).
STREAM_PAIRS = [
    ("move move REPEAT R=2 r( turnRight r) move move move",
     "move move turnRight turnRight move move REPEAT R=1 r( move r)"),
    (f"move move {ifelse('not c( leftIsClear c)', 'turnRight', 'turnRight')} {while_(C, 'move')}",
     f"move move turnRight {while_(C, 'move')}"),
]


@pytest.mark.parametrize(("left", "right"), STREAM_PAIRS)
def test_pairs_from_the_stream(left, right):
    assert program_equal(karel(left), karel(right), KAREL)


@pytest.mark.slow
def test_first_2000_programs_form_1969_classes(first_programs):
    programs = [karel(g.code[len("DEF run m( "):-len(" m)")]) for g in first_programs]
    classes = canonical_classes(programs, KAREL)
    assert len(classes) == 1969
    assert sum(len(c) >= 2 for c in classes) == 25
    assert len({canonical_form(p, KAREL) for p in programs}) == 1969
