"""worker.rkt (the fast reachability encoding) against check.rkt (a plain recursive interpreter over a
symbolic program): the same random small queries, the same sat/unsat, and every sat model of the
worker reproduces the demonstrations in the sketch semantics (`run_filled`)."""

from __future__ import annotations

import random

import pytest

from plans_py.synth.backend import Query, make_demos
from plans_py.synth.rosette_backend import CHECK, RosetteBackend, rosette_available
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

USABLE, REASON = rosette_available()
pytestmark = [pytest.mark.rosette, pytest.mark.skipif(not USABLE, reason=REASON)]
NUM_ACTIONS, NUM_PERCEPTS = 3, 2


@pytest.fixture(scope="module")
def worker():
    backend = RosetteBackend()
    yield backend
    backend.close()


@pytest.fixture(scope="module")
def check():
    backend = RosetteBackend(script=CHECK)
    yield backend
    backend.close()


def random_sketch(rng: random.Random) -> Sketch:
    slots = []
    for i in range(rng.randint(1, 3)):
        kind = rng.choice(("block", "if", "while")) if i % 2 else "block"
        slots.append({"block": lambda: Actions(rng.randint(0, 3)), "if": lambda: IfSlot(rng.randint(1, 2)),
                      "while": lambda: WhileSlot(rng.randint(1, 2))}[kind]())
    return Sketch("random", tuple(slots))


def random_fill(rng: random.Random, sketch: Sketch) -> FilledSketch:
    def acts(low: int, high: int) -> tuple[int, ...]:
        return tuple(rng.randrange(NUM_ACTIONS) for _ in range(rng.randint(low, high)))

    fills = []
    for slot in sketch.slots:
        if isinstance(slot, Actions):
            fills.append(BlockFill(acts(0, slot.max_len)))
        elif isinstance(slot, IfSlot):
            then = acts(1, slot.branch_max)
            fills.append(IfFill(rng.randrange(NUM_PERCEPTS), then, acts(0, slot.branch_max)))
        else:
            fills.append(WhileFill(rng.randrange(NUM_PERCEPTS), rng.random() < 0.5, acts(1, slot.body_max)))
    return FilledSketch(sketch, tuple(fills))


def random_demo(rng: random.Random, filled: FilledSketch | None, bound: int | None):
    """A demonstration of `filled` on a random trace (None when the run does not fit it), or, without
    `filled`, random actions on a random trace."""
    rows = [tuple(rng.random() < 0.5 for _ in range(NUM_PERCEPTS)) for _ in range(6)]
    if filled is None:
        n = rng.randint(0, 4)
        return tuple(rng.randrange(NUM_ACTIONS) for _ in range(n)), rows[: n + 1]
    actions = run_filled(filled, rows, bound, 5)
    return None if actions is None else (actions, rows[: len(actions) + 1])


def random_query(seed: int) -> Query:
    """Half the queries have demonstrations of a random filled sketch (sat or unsat for the sketch
    asked), the other half random demonstrations (mostly unsat)."""
    rng = random.Random(seed)
    bound = rng.choice((None, 2))
    source = random_fill(rng, random_sketch(rng)) if rng.random() < 0.5 else None
    demos = [d for d in (random_demo(rng, source, bound) for _ in range(rng.randint(1, 3))) if d is not None]
    if not demos:
        demos = [random_demo(rng, None, bound)]
    sketch = source.sketch if source is not None and rng.random() < 0.5 else random_sketch(rng)
    return Query(sketch, make_demos(demos), NUM_ACTIONS, NUM_PERCEPTS, bound)


# 16 seeded queries: both answers well represented, in about a quarter of the time of 40 (the plain
# interpreter is the slow side: z3 on an unencoded program).
SEEDS = 16


def test_worker_and_plain_interpreter_agree_on_random_queries(worker, check):
    statuses = []
    for seed in range(SEEDS):
        query = random_query(seed)
        fast, plain = worker.solve(query, 60), check.solve(query, 60)
        assert fast.status in ("sat", "unsat"), (seed, fast.message)
        assert fast.status == plain.status, (seed, query, fast.message, plain.message)
        statuses.append(fast.status)
        if fast.status == "sat":
            for model in (fast.filled, plain.filled):
                for demo in query.demos:
                    assert run_filled(model, demo.perceptions, query.max_iterations, 10) == demo.actions, (seed, model)
    # the generator must exercise both answers, or the agreement says little
    assert statuses.count("sat") >= 4 and statuses.count("unsat") >= 4, statuses
