"""Hypothesis strategies shared by the Z3 and Rosette synthesizer tests (tests/test_synth.py,
tests/test_rosette.py, tests/test_nested_sketches.py): random filled sketches, flat and nested, and the
demos they produce on random perception traces."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from plans_py.synth.backend import Demo, Query, canonical_key, make_demos
from plans_py.synth.sketches import (
    Actions,
    BlockFill,
    FilledSketch,
    IfFill,
    IfSlot,
    NestedIfFill,
    NestedIfSlot,
    NestedWhileFill,
    NestedWhileSlot,
    RepeatFill,
    RepeatSlot,
    Sketch,
    WhileFill,
    WhileSlot,
    run_filled,
)

actions_st = st.integers(0, 4)


@st.composite
def filled_sketches(draw: st.DrawFn) -> FilledSketch:
    """A random sketch of up to two if/while slots and one filling of it (loop bodies of 1..2 actions)."""
    slots, fills = [], []
    for _ in range(draw(st.integers(0, 2))):
        block = tuple(draw(st.lists(actions_st, max_size=3)))
        slots.append(Actions(3))
        fills.append(BlockFill(block))
        if draw(st.booleans()):
            slots.append(WhileSlot(2))
            fills.append(WhileFill(draw(st.integers(0, 4)), draw(st.booleans()),
                                   tuple(draw(st.lists(actions_st, min_size=1, max_size=2)))))
        else:
            then = tuple(draw(st.lists(actions_st, max_size=2)))
            orelse = tuple(draw(st.lists(actions_st, min_size=0 if then else 1, max_size=2)))
            slots.append(IfSlot(2))
            fills.append(IfFill(draw(st.integers(0, 4)), then, orelse))
    slots.append(Actions(3))
    fills.append(BlockFill(tuple(draw(st.lists(actions_st, min_size=1, max_size=3)))))
    return FilledSketch(Sketch("random", tuple(slots)), tuple(fills))


def _flat_control(draw: st.DrawFn) -> tuple[object, object]:
    """A flat while or if slot (bodies of 1..2 actions) and a filling of it."""
    if draw(st.booleans()):
        body = tuple(draw(st.lists(actions_st, min_size=1, max_size=2)))
        return WhileSlot(2), WhileFill(draw(st.integers(0, 4)), draw(st.booleans()), body)
    then = tuple(draw(st.lists(actions_st, max_size=2)))
    orelse = tuple(draw(st.lists(actions_st, min_size=0 if then else 1, max_size=2)))
    return IfSlot(2), IfFill(draw(st.integers(0, 4)), then, orelse)


def _body(draw: st.DrawFn) -> tuple[tuple, tuple]:
    """A slot sequence for a nested body: block, flat control slot, block (blocks of 0..1 actions)."""
    control, fill = _flat_control(draw)
    before, after = (tuple(draw(st.lists(actions_st, max_size=1))) for _ in range(2))
    return (Actions(1), control, Actions(1)), (BlockFill(before), fill, BlockFill(after))


@st.composite
def nested_filled_sketches(draw: st.DrawFn) -> FilledSketch:
    """A random sketch with one nested slot (a while, an if or a REPEAT of 2..3 holding a flat control
    slot) between action blocks, and one filling of it; an if's other branch is an action block."""
    body_slots, body_fills = _body(draw)
    kind = draw(st.sampled_from(["while", "if", "repeat"]))
    percept = draw(st.integers(0, 4))
    if kind == "while":
        slot, fill = NestedWhileSlot(body_slots), NestedWhileFill(percept, draw(st.booleans()), body_fills)
    elif kind == "repeat":
        slot, fill = RepeatSlot((2, 3), body_slots), RepeatFill(draw(st.sampled_from([2, 3])), body_fills)
    else:
        other = (BlockFill(tuple(draw(st.lists(actions_st, max_size=2)))),)
        if draw(st.booleans()):
            slot, fill = NestedIfSlot(body_slots, (Actions(2),)), NestedIfFill(percept, body_fills, other)
        else:
            slot, fill = NestedIfSlot((Actions(2),), body_slots), NestedIfFill(percept, other, body_fills)
    before = BlockFill(tuple(draw(st.lists(actions_st, max_size=2))))
    after = BlockFill(tuple(draw(st.lists(actions_st, min_size=1, max_size=2))))
    return FilledSketch(Sketch(f"random_{kind}", (Actions(2), slot, Actions(2))), (before, fill, after))


def traces_for(filled: FilledSketch, seed: int, count: int, bound: int | None) -> tuple[Demo, ...]:
    """Up to `count` random perception traces and the actions the filled sketch emits on them; fewer (maybe
    none) when most traces make it crash or run past 20 actions."""
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(count * 5):
        rows = rng.random((25, 5)) < 0.6
        out = run_filled(filled, rows, bound, 20)
        if out is not None:
            demos.append((out, rows[: len(out) + 1].tolist()))
        if len(demos) == count:
            break
    return make_demos(demos)


def same_candidates(first, second, query: Query, limit: int = 6) -> tuple[FilledSketch, ...]:
    """Ask two backends for up to `limit` candidates of a satisfiable query and check that they agree:
    distinct fillings, each reproducing every demo in the sketch semantics, in canonical order, and the
    very same fillings from both (the answer is a function of the query). Returns the fillings of both."""
    a, b = first.candidates(query, limit, 60), second.candidates(query, limit, 60)
    assert a.status == b.status == "sat"
    for answer in (a, b):
        assert len(set(answer.fills)) == len(answer.fills)
        assert list(answer.fills) == sorted(answer.fills, key=canonical_key)
        for fill in answer.fills:
            assert all(run_filled(fill, d.perceptions, query.max_iterations, 40) == d.actions for d in query.demos)
    assert a.fills == b.fills and a.complete == b.complete
    return a.fills + b.fills
