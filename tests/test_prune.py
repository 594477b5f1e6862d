"""plans_py.synth.prune: a ladder step it rules out is unsat, and the step that wrote the demos is never
ruled out, so skipping the ruled-out steps changes no search answer."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from plans_py.synth.backend import Query, make_demos
from plans_py.synth.prune import may_fit
from plans_py.synth.sketches import (
    Actions,
    BlockFill,
    FilledSketch,
    IfFill,
    IfSlot,
    Sketch,
    WhileFill,
    WhileSlot,
    karel_ladder,
    vizdoom_ladder,
)
from plans_py.synth.z3_backend import Z3Backend
from strategies import actions_st, traces_for

SLOW = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def one_slot_sketches(draw: st.DrawFn) -> FilledSketch:
    """A straight, one-loop or one-if sketch with small bounds and one filling of it."""
    before = tuple(draw(st.lists(actions_st, max_size=3)))
    after = tuple(draw(st.lists(actions_st, max_size=3)))
    kind = draw(st.sampled_from(["straight", "while", "if"]))
    if kind == "straight":
        return FilledSketch(Sketch("straight", (Actions(6),)), (BlockFill(before + after),))
    if kind == "while":
        body = tuple(draw(st.lists(actions_st, min_size=1, max_size=3)))
        slot, fill = WhileSlot(3), WhileFill(draw(st.integers(0, 4)), draw(st.booleans()), body)
    else:
        then = tuple(draw(st.lists(actions_st, max_size=2)))
        orelse = tuple(draw(st.lists(actions_st, min_size=0 if then else 1, max_size=2)))
        slot, fill = IfSlot(2), IfFill(draw(st.integers(0, 4)), then, orelse)
    return FilledSketch(Sketch(kind, (Actions(3), slot, Actions(3))), (BlockFill(before), fill, BlockFill(after)))


TARGETS = (
    Sketch("straight", (Actions(6),)),
    Sketch("while_3_3", (Actions(3), WhileSlot(3), Actions(3))),
    Sketch("while_0_4", (Actions(0), WhileSlot(2), Actions(4))),
    Sketch("if_3_3", (Actions(3), IfSlot(2), Actions(3))),
    Sketch("if_1_1", (Actions(1), IfSlot(3), Actions(1))),
)


@SLOW
@given(one_slot_sketches(), st.integers(0, 2**31), st.sampled_from([None, 4]))
def test_the_sketch_that_wrote_the_demos_is_never_ruled_out(filled, seed, bound):
    demos = traces_for(filled, seed, 4, bound)
    assume(demos)
    assert may_fit(filled.sketch, demos, bound)


@SLOW
@given(one_slot_sketches(), st.sampled_from(TARGETS), st.integers(0, 2**31), st.sampled_from([None, 4]))
def test_a_ruled_out_step_is_unsat(filled, target, seed, bound):
    demos = traces_for(filled, seed, 3, bound)
    assume(demos)
    answer = Z3Backend().solve(Query(target, demos, 5, 5, bound), 30.0)
    if not may_fit(target, demos, bound):
        assert answer.status == "unsat"
    if answer.status == "sat":
        assert may_fit(target, demos, bound)


def _demos(*runs: tuple[tuple[int, ...], list[tuple[bool, ...]]]):
    return make_demos(list(runs))


def test_straight_needs_one_sequence_within_the_bound():
    one, other = ((0, 1), [(True,)] * 3), ((0, 2), [(True,)] * 3)
    assert may_fit(Sketch("s", (Actions(2),)), _demos(one, one), None)
    assert not may_fit(Sketch("s", (Actions(2),)), _demos(one, other), None)
    assert not may_fit(Sketch("s", (Actions(1),)), _demos(one), None)


def test_a_loop_needs_a_condition_true_at_every_head_and_false_at_the_exit():
    # 0 then body (1) twice, and 0 then body once: the loop head is after the prefix 0
    twice = ((0, 1, 1), [(False,), (True,), (True,), (False,)])
    once = ((0, 1), [(False,), (True,), (False,)])
    sketch = Sketch("w", (Actions(1), WhileSlot(1), Actions(0)))
    assert may_fit(sketch, _demos(twice, once), None)
    confused = ((0, 1), [(False,), (True,), (True,)])  # the condition still holds where the loop exits
    assert not may_fit(sketch, _demos(twice, confused), None)
    assert may_fit(sketch, _demos(twice, confused), 4)  # the bounded loop only checks the count
    assert not may_fit(Sketch("w", (Actions(0), WhileSlot(1), Actions(0))), _demos(twice, once), None)


def test_an_if_needs_a_perception_that_tells_its_two_branches_apart():
    left = ((0, 1, 3), [(True, False)] * 4)
    right = ((0, 2, 3), [(False, False)] * 4)
    sketch = Sketch("i", (Actions(1), IfSlot(1), Actions(1)))
    assert may_fit(sketch, _demos(left, right), None)
    assert not may_fit(sketch, _demos(left, ((0, 2, 3), [(True, False)] * 4)), None)
    assert not may_fit(sketch, _demos(left, right, ((0, 4, 3), [(True, True)] * 4)), None)  # three branches


@pytest.mark.parametrize("ladder", [karel_ladder(10), vizdoom_ladder(3)])
def test_sketches_with_two_control_slots_are_always_asked(ladder):
    demos = _demos(((0,), [(True,)] * 2), ((1,), [(True,)] * 2))
    two = [s for s in ladder if s.cost == 2]
    assert two and all(may_fit(s, demos, None) for s in two)
