"""Hypothesis strategies shared by the Z3 and Rosette synthesizer tests (tests/test_synth.py,
tests/test_rosette.py): random filled sketches and the demos they produce on random perception traces."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from plans_py.synth.backend import Demo, make_demos
from plans_py.synth.sketches import (
    Actions,
    BlockFill,
    FilledSketch,
    IfFill,
    IfSlot,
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
