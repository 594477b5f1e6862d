"""Candidate enumeration (issue: program choice): every backend returns the same distinct fillings,
distinct on their effective holes only: exactly the fillings that fit, the least in the canonical order
first (checked by brute force)."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from plans_py.synth.backend import Query, canonical_key, enumerate_candidates, make_demos
from plans_py.synth.rosette_backend import RosetteBackend, rosette_available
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
from plans_py.synth.z3_backend import Z3Backend
from strategies import filled_sketches, same_candidates, traces_for

USABLE, REASON = rosette_available()
NUM_ACTIONS, NUM_PERCEPTS = 3, 2


def blocks(max_len: int, min_len: int = 0):
    for length in range(min_len, max_len + 1):
        yield from itertools.product(range(NUM_ACTIONS), repeat=length)


def all_fillings(sketch: Sketch):
    """Every filling of a small sketch, written out (the reference the solvers are compared with)."""
    choices = []
    for slot in sketch.slots:
        if isinstance(slot, Actions):
            choices.append([BlockFill(b) for b in blocks(slot.max_len)])
        elif isinstance(slot, IfSlot):
            choices.append([IfFill(p, t, e) for p in range(NUM_PERCEPTS) for t in blocks(slot.branch_max)
                            for e in blocks(slot.branch_max) if t or e])
        else:
            choices.append([WhileFill(p, n, b) for p in range(NUM_PERCEPTS) for n in (False, True)
                            for b in blocks(slot.body_max, 1)])
    return [FilledSketch(sketch, fills) for fills in itertools.product(*choices)]


def fitting(sketch: Sketch, demos, bound: int | None) -> set[FilledSketch]:
    limit = max(len(d.actions) for d in demos)
    return {f for f in all_fillings(sketch)
            if all(run_filled(f, d.perceptions, bound, limit) == d.actions for d in demos)}


# move move turn / move turn, percept 0 true while the front is clear; percept 1 varies independently
DEMOS = make_demos([((0, 0, 1), ((1, 0), (1, 1), (0, 0), (0, 1))), ((0, 1), ((1, 1), (0, 0), (0, 0)))])
SMALL = (
    Sketch("loop", (Actions(1), WhileSlot(1), Actions(1))),
    Sketch("if", (Actions(1), IfSlot(1), Actions(1))),
    Sketch("block", (Actions(3),)),
)


@pytest.mark.parametrize("sketch", SMALL, ids=lambda s: s.name)
def test_z3_enumerates_exactly_the_fitting_fillings(sketch):
    expected = fitting(sketch, DEMOS, None)
    query = Query(sketch, DEMOS, NUM_ACTIONS, NUM_PERCEPTS, None)
    one_solver = Z3Backend().candidates(query, 1000, 30)
    by_exclusion = enumerate_candidates(Z3Backend(), query, 1000, 30)
    for answer in (one_solver, by_exclusion):
        assert len(answer.fills) == len(set(answer.fills))  # never the same effective filling twice
        assert answer.fills == tuple(sorted(expected, key=canonical_key))  # all of them, least first
        assert answer.complete
        assert answer.status == ("sat" if expected else "unsat")
    solved = Z3Backend().solve(query, 30)
    assert solved.filled == (min(expected, key=canonical_key) if expected else None)


def test_the_limit_cuts_to_the_least_and_says_the_set_may_be_incomplete():
    sketch = SMALL[0]
    assert len(fitting(sketch, DEMOS, None)) > 2
    answer = Z3Backend().candidates(Query(sketch, DEMOS, NUM_ACTIONS, NUM_PERCEPTS, None), 2, 30)
    assert answer.fills == tuple(sorted(fitting(sketch, DEMOS, None), key=canonical_key)[:2])
    assert not answer.complete


def test_the_answer_does_not_depend_on_the_solvers_search():
    """The least filling whatever z3's random seed or the order of the demonstrations: the model z3
    finds first changes with both, the answer must not."""
    import z3

    sketch = SMALL[0]
    least = min(fitting(sketch, DEMOS, None), key=canonical_key)
    answers = set()
    try:
        for seed in (0, 1, 7, 123):
            z3.set_param("smt.random_seed", seed)
            z3.set_param("sat.random_seed", seed)
            for demos in (DEMOS, DEMOS[::-1]):
                query = Query(sketch, demos, NUM_ACTIONS, NUM_PERCEPTS, None)
                answers.add(Z3Backend().solve(query, 30).filled)
                answers.add(Z3Backend().candidates(query, 3, 30).fills[0])
    finally:
        z3.set_param("smt.random_seed", 0)
        z3.set_param("sat.random_seed", 0)
    assert answers == {least}


def test_excluded_fillings_are_not_answered():
    sketch = SMALL[0]
    everything = fitting(sketch, DEMOS, None)
    excluded = tuple(sorted(everything, key=repr)[:2])
    query = Query(sketch, DEMOS, NUM_ACTIONS, NUM_PERCEPTS, None, exclude=excluded)
    assert Z3Backend().candidates(query, 1000, 30).fills == tuple(sorted(everything - set(excluded), key=canonical_key))


def test_unused_holes_do_not_make_fillings_distinct():
    """A block of length 1 out of 3 leaves two action holes unused: the enumeration still finds the one
    straight-line program exactly once."""
    sketch = Sketch("block", (Actions(3), Actions(3)))
    demos = make_demos([((0, 1), ((1, 0), (1, 1), (0, 0)))])
    answer = Z3Backend().candidates(Query(sketch, demos, NUM_ACTIONS, NUM_PERCEPTS, None), 1000, 30)
    # (), (0 1) / (0), (1) / (0 1), (): three splits, each once
    assert set(answer.fills) == fitting(sketch, demos, None)
    assert len(answer.fills) == 3


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
@pytest.mark.parametrize("sketch", SMALL, ids=lambda s: s.name)
def test_rosette_enumerates_the_same_set(sketch):
    backend = RosetteBackend()
    try:
        answer = backend.candidates(Query(sketch, DEMOS, NUM_ACTIONS, NUM_PERCEPTS, None), 1000, 60)
    finally:
        backend.close()
    assert answer.fills == tuple(sorted(fitting(sketch, DEMOS, None), key=canonical_key))
    assert answer.complete


@pytest.fixture(scope="module")
def rosette():
    backend = RosetteBackend()
    yield backend
    backend.close()


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
@settings(max_examples=10, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.data(), st.integers(0, 2**31), st.sampled_from([None, 4]))
def test_rosette_and_z3_return_the_same_candidate_sets(rosette, data, seed, bound):
    filled = data.draw(filled_sketches())
    demos = traces_for(filled, seed, 3, bound)
    assume(demos)
    same_candidates(rosette, Z3Backend(), Query(filled.sketch, demos, 5, 5, bound))
