"""Nested sketches (docs/synthesizer.md, "Nested sketches"): a while, an if or a REPEAT whose bodies are
slot sequences. Both backends are checked against a brute-force enumeration of every filling of tiny
sketches, against each other, against the sketch semantics (`run_filled`) and the dsl interpreter."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_generator import collect_demos
from plans_py.data.numpy_draws import WordStream
from plans_py.dsl import KAREL, VIZDOOM, parse, to_string
from plans_py.dsl.semantics import consistent
from plans_py.envs import karel
from plans_py.formats.specs import DemoSpec, ProgramSpec
from plans_py.synth.backend import Query, canonical_key, enumerate_candidates, make_demos, open_with_solve
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.prune import may_fit
from plans_py.synth.rosette_backend import RosetteBackend, decode_answer, encode_fill, encode_query, rosette_available
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import (
    PROFILES,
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
    fill_for,
    hoist_common_suffix,
    in_search_space,
    nested_ladder,
    run_filled,
    to_program,
)
from plans_py.synth.z3_backend import Z3Backend
from strategies import nested_filled_sketches, same_candidates, traces_for

USABLE, REASON = rosette_available()
NUM_ACTIONS, NUM_PERCEPTS = 2, 2


# -- a brute-force reference: every filling of a tiny sketch -------------------------------------------


def action_blocks(min_len: int, max_len: int):
    for length in range(min_len, max_len + 1):
        yield from itertools.product(range(NUM_ACTIONS), repeat=length)


def sequences(slots):
    """Every filling of a slot sequence (a tuple of fills), written out."""
    return itertools.product(*(list(fillings(slot)) for slot in slots))


def has_statement(fills) -> bool:
    return any(not isinstance(f, BlockFill) or f.actions for f in fills)


def fillings(slot):
    """Every filling of one slot, straight from the definitions in docs/synthesizer.md."""
    percepts = range(NUM_PERCEPTS)
    if isinstance(slot, Actions):
        yield from (BlockFill(b) for b in action_blocks(0, slot.max_len))
    elif isinstance(slot, IfSlot):
        yield from (IfFill(p, t, e) for p in percepts for t in action_blocks(0, slot.branch_max)
                    for e in action_blocks(0, slot.branch_max) if t or e)
    elif isinstance(slot, WhileSlot):
        yield from (WhileFill(p, n, b) for p in percepts for n in (False, True)
                    for b in action_blocks(1, slot.body_max))
    elif isinstance(slot, NestedWhileSlot):
        yield from (NestedWhileFill(p, n, b) for p in percepts for n in (False, True)
                    for b in sequences(slot.body) if has_statement(b))
    elif isinstance(slot, NestedIfSlot):
        yield from (NestedIfFill(p, t, e) for p in percepts for t in sequences(slot.then)
                    for e in sequences(slot.orelse) if has_statement(t) or has_statement(e))
    else:
        yield from (RepeatFill(c, b) for c in slot.counts for b in sequences(slot.body) if has_statement(b))


def fitting(sketch: Sketch, demos) -> set[FilledSketch]:
    limit = max(len(d.actions) for d in demos)
    return {FilledSketch(sketch, fills) for fills in sequences(sketch.slots)
            if all(run_filled(FilledSketch(sketch, fills), d.perceptions, None, limit) == d.actions for d in demos)}


def demos_of(filled: FilledSketch, seed: int, count: int = 3, length: int = 12):
    """Demos of a filled sketch on random traces over NUM_PERCEPTS perceptions (runs that fail are skipped)."""
    rng = np.random.default_rng(seed)
    demos = []
    while len(demos) < count:
        rows = rng.random((length, NUM_PERCEPTS)) < 0.5
        out = run_filled(filled, rows, None, length - 1)
        if out is not None and out:
            demos.append((out, rows[: len(out) + 1].tolist()))
    return make_demos(demos)


# Tiny nested sketches, each with a filling that makes its demos (the brute force enumerates them all).
TINY = (
    FilledSketch(Sketch("while{if}", (Actions(1), NestedWhileSlot((IfSlot(1),)), Actions(1))),
                 (BlockFill((1,)), NestedWhileFill(0, False, (IfFill(1, (0,), (1,)),)), BlockFill(()))),
    FilledSketch(Sketch("while{a_while}", (NestedWhileSlot((Actions(1), WhileSlot(1))), Actions(1))),
                 (NestedWhileFill(0, True, (BlockFill((1,)), WhileFill(1, False, (0,)))), BlockFill((1,)))),
    FilledSketch(Sketch("repeat{if}", (Actions(1), RepeatSlot((2, 3), (IfSlot(1),)), Actions(1))),
                 (BlockFill(()), RepeatFill(3, (IfFill(0, (0,), (1,)),)), BlockFill((1,)))),
    FilledSketch(Sketch("if{while}", (NestedIfSlot((Actions(1), WhileSlot(1)), (Actions(1),)), Actions(1))),
                 (NestedIfFill(1, (BlockFill(()), WhileFill(0, False, (0,))), (BlockFill((1,)),)), BlockFill((1,)))),
    FilledSketch(Sketch("if{}else{if}", (NestedIfSlot((Actions(1),), (IfSlot(1),)),)),
                 (NestedIfFill(0, (BlockFill((0,)),), (IfFill(1, (1,), (0,)),)),)),
)


@pytest.mark.parametrize("truth", TINY, ids=lambda f: f.sketch.name)
def test_z3_enumerates_exactly_the_fitting_fillings(truth):
    demos = demos_of(truth, seed=len(truth.sketch.name))
    expected = fitting(truth.sketch, demos)
    assert truth in expected
    query = Query(truth.sketch, demos, NUM_ACTIONS, NUM_PERCEPTS, None)
    for answer in (Z3Backend().candidates(query, 1000, 30), enumerate_candidates(Z3Backend(), query, 1000, 30)):
        assert len(answer.fills) == len(set(answer.fills))  # distinct on effective holes
        assert answer.fills == tuple(sorted(expected, key=canonical_key)) and answer.complete


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
@pytest.mark.parametrize("truth", TINY, ids=lambda f: f.sketch.name)
def test_rosette_enumerates_the_same_fillings(rosette, truth):
    demos = demos_of(truth, seed=len(truth.sketch.name))
    answer = rosette.candidates(Query(truth.sketch, demos, NUM_ACTIONS, NUM_PERCEPTS, None), 1000, 60)
    assert answer.fills == tuple(sorted(fitting(truth.sketch, demos), key=canonical_key)) and answer.complete


@pytest.fixture(scope="module")
def rosette():
    backend = RosetteBackend()
    yield backend
    backend.close()


# -- a body iteration that emits nothing while the condition holds loops forever -----------------------

LOOPING = Sketch("loop", (NestedWhileSlot((IfSlot(1),)), Actions(1)))
# `while p0: if p1: a1`, then a0. Demo A: p0 holds at 0 and p1 does not, so the first iteration emits
# nothing and the DSL loops forever; a loop that exited there would emit a0 and fit. Demo B: the same
# program emits a1 and exits. With the real semantics no filling fits both.
LOOPING_DEMOS = make_demos([((0,), ((True, False), (False, False))),
                            ((1, 0), ((True, True), (False, True), (True, False)))])
SILENT_EXIT_WOULD_FIT = FilledSketch(LOOPING, (NestedWhileFill(0, False, (IfFill(1, (1,), ()),)), BlockFill((0,))))


def test_a_zero_action_iteration_is_an_infinite_loop_never_a_silent_exit():
    assert run_filled(SILENT_EXIT_WOULD_FIT, LOOPING_DEMOS[0].perceptions, None, 5) is None
    assert run_filled(SILENT_EXIT_WOULD_FIT, LOOPING_DEMOS[1].perceptions, None, 5) == LOOPING_DEMOS[1].actions
    # the dsl agrees: the program never ends on demo A (it stops on the call budget)
    assert not consistent(to_program(SILENT_EXIT_WOULD_FIT, KAREL), KAREL, (0,), LOOPING_DEMOS[0].perceptions)
    assert fitting(LOOPING, LOOPING_DEMOS) == set()
    query = Query(LOOPING, LOOPING_DEMOS, NUM_ACTIONS, NUM_PERCEPTS, None)
    assert Z3Backend().solve(query, 30).status == "unsat"
    # demo B alone is satisfiable: the unsat above comes from demo A's endless loop
    assert Z3Backend().solve(Query(LOOPING, LOOPING_DEMOS[1:], NUM_ACTIONS, NUM_PERCEPTS, None), 30).status == "sat"


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
def test_rosette_also_refuses_the_endless_loop(rosette):
    assert rosette.solve(Query(LOOPING, LOOPING_DEMOS, NUM_ACTIONS, NUM_PERCEPTS, None), 60).status == "unsat"
    assert rosette.solve(Query(LOOPING, LOOPING_DEMOS[1:], NUM_ACTIONS, NUM_PERCEPTS, None), 60).status == "sat"


def test_nested_sketches_refuse_bounded_loops():
    query = Query(LOOPING, LOOPING_DEMOS, NUM_ACTIONS, NUM_PERCEPTS, 4)
    with pytest.raises(ValueError, match="nested sketches need real loop semantics"):
        Z3Backend().solve(query, 30)
    with pytest.raises(ValueError, match="nested sketches need real loop semantics"):
        encode_query(query)
    with pytest.raises(ValueError, match="nested sketches need real loop semantics"):
        run_filled(SILENT_EXIT_WOULD_FIT, LOOPING_DEMOS[1].perceptions, 4, 5)


# -- random nested programs: both backends find a filling the dsl agrees with ---------------------------


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(nested_filled_sketches(), st.integers(0, 2**31))
def test_z3_finds_a_nested_filling_that_reproduces_every_demo(filled, seed):
    demos = traces_for(filled, seed, 3, None)
    assume(demos)
    outcome = Z3Backend().solve(Query(filled.sketch, demos, 5, 5, None), 30)
    assert outcome.status == "sat"
    program = to_program(outcome.filled, KAREL)
    for demo in demos:
        assert run_filled(outcome.filled, demo.perceptions, None, 40) == demo.actions
        assert consistent(program, KAREL, demo.actions, demo.perceptions)


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
@settings(max_examples=10, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(nested_filled_sketches(), st.integers(0, 2**31))
def test_rosette_and_z3_return_the_same_nested_candidates(rosette, filled, seed):
    demos = traces_for(filled, seed, 3, None)
    assume(demos)
    for fill in same_candidates(rosette, Z3Backend(), Query(filled.sketch, demos, 5, 5, None)):
        program = to_program(fill, KAREL)
        assert all(consistent(program, KAREL, demo.actions, demo.perceptions) for demo in demos)


@settings(max_examples=40, deadline=None)
@given(nested_filled_sketches(), st.integers(0, 2**31))
def test_a_filled_nested_sketch_is_found_in_its_own_sketch_and_hoisting_changes_no_run(filled, seed):
    program = to_program(filled, KAREL)
    assert fill_for(program, filled.sketch, KAREL) == filled
    assert parse(to_string(program), KAREL) == program
    hoisted = hoist_common_suffix(filled)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        rows = rng.random((30, 5)) < 0.5
        assert run_filled(hoisted, rows, None, 25) == run_filled(filled, rows, None, 25)


# -- the sketch language: fills, programs, costs, the ladders ----------------------------------------------


def test_nested_fills_print_as_nested_dsl_programs():
    body = (Actions(1), IfSlot(1), Actions(1))
    sketch = Sketch("s", (Actions(1), NestedWhileSlot(body), RepeatSlot((2, 3), (WhileSlot(1),)),
                          NestedIfSlot((Actions(1),), body)))
    filled = FilledSketch(sketch, (
        BlockFill((1,)),
        NestedWhileFill(0, True, (BlockFill(()), IfFill(3, (), (3,)), BlockFill((0,)))),
        RepeatFill(2, (WhileFill(1, False, (2,)),)),
        NestedIfFill(4, (BlockFill(()),), (BlockFill((0,)), IfFill(0, (0,), (1,)), BlockFill(()))),
    ))
    assert to_string(to_program(filled, KAREL)) == (
        "DEF run m( turnLeft WHILE c( not c( frontIsClear c) c) w( IF c( not c( markersPresent c) c) i( pickMarker i)"
        " move w) REPEAT R=2 r( WHILE c( leftIsClear c) w( turnRight w) r) IF c( not c( noMarkersPresent c) c)"
        " i( move IFELSE c( frontIsClear c) i( move i) ELSE e( turnLeft e) i) m)")
    assert sketch.cost == 6  # two whiles, three ifs and the REPEAT slot
    assert Sketch("r", (RepeatSlot((2,), (Actions(2),)),)).cost == 1
    # a REPEAT of plain actions is an action block: the paper ladders keep their branching counts
    assert [s.cost for s in PROFILES["paper"].ladder("karel")] == [0] + [1] * 10 + [2]


@pytest.mark.parametrize("fill", [
    NestedWhileFill(0, False, (BlockFill(()),)),  # an empty loop body: no DSL block
    NestedIfFill(0, (BlockFill(()),), (BlockFill(()),)),  # both branches empty
    RepeatFill(4, (BlockFill((0,)),)),  # a count outside the slot's
    RepeatFill(2, (BlockFill((0, 0, 0)),)),  # a block too long
])
def test_fills_that_do_not_fit_are_refused(fill):
    slot = {NestedWhileFill: NestedWhileSlot((Actions(2),)), NestedIfFill: NestedIfSlot((Actions(1),), (Actions(1),)),
            RepeatFill: RepeatSlot((2, 3), (Actions(2),))}[type(fill)]
    with pytest.raises(ValueError, match="does not fit"):
        FilledSketch(Sketch("s", (slot,)), (fill,))


def test_ground_truth_programs_are_located_in_nested_sketches():
    ladder = nested_ladder("karel")
    paper = PROFILES["paper"].ladder("karel")

    def where(text):
        program = parse(text, KAREL)
        assert in_search_space(program, paper, KAREL) is None  # the paper ladder lacks all of these
        sketch = in_search_space(program, ladder, KAREL)
        return sketch and sketch.name

    assert where("DEF run m( WHILE c( frontIsClear c) w( IF c( markersPresent c) i( pickMarker i) move w) m)") \
        == "while{if}"
    assert where("DEF run m( REPEAT R=4 r( WHILE c( frontIsClear c) w( move w) turnLeft r) m)") == "repeat{while}"
    assert where("DEF run m( move IF c( leftIsClear c) i( turnLeft i) WHILE c( frontIsClear c) w( move w) m)") \
        == "if_while"
    # REPEAT 1 is its body, REPEAT 0 nothing
    assert where("DEF run m( REPEAT R=1 r( IF c( leftIsClear c) i( turnLeft i) WHILE c( frontIsClear c) w( move w) r)"
                 " REPEAT R=0 r( WHILE c( rightIsClear c) w( move w) r) m)") == "if_while"


def test_nested_ladders_are_in_cost_order_with_their_bounds():
    for env, vocab, top in (("karel", KAREL, 3), ("vizdoom", VIZDOOM, 2)):
        ladder = nested_ladder(env)
        costs = [s.cost for s in ladder]
        # after the paper ladders, which end at cost 2; ViZDoom programs hold at most two statements
        assert costs == sorted(costs) and costs[0] == 2 and costs[-1] == top
        assert {s.name for s in ladder if not s.nested} >= {"if_while", "while_if"}
        assert len({s.name for s in ladder}) == len(ladder)
        paper = {s.slots for s in PROFILES["paper"].ladder(env)}
        assert not paper & {s.slots for s in ladder}
        counts = {c for s in ladder for slot in s.slots if isinstance(slot, RepeatSlot) for c in slot.counts}
        assert counts <= set(vocab.repeat_counts) and min(counts, default=2) >= 2
    with pytest.raises(ValueError, match="no nested ladder"):
        nested_ladder("minecraft")


def bounds(slots):
    """Every action bound of a slot sequence, nested ones included."""
    for slot in slots:
        if isinstance(slot, Actions):
            yield slot.max_len
        elif isinstance(slot, (IfSlot, WhileSlot)):
            yield slot.branch_max if isinstance(slot, IfSlot) else slot.body_max
        elif isinstance(slot, NestedIfSlot):
            yield from bounds(slot.then + slot.orelse)
        else:
            yield from bounds(slot.body)


def test_vizdoom_nested_sketches_keep_the_vizdoom_bounds():
    assert max(b for sketch in nested_ladder("vizdoom") for b in bounds(sketch.slots)) <= 3


# -- the plans-py profile: the nested ladder after the paper's ----------------------------------------------


def test_only_plans_py_goes_on_with_the_nested_ladder():
    for env in ("karel", "vizdoom"):
        paper_ladder = PROFILES["paper"].ladder(env)
        mine = PROFILES["plans-py"]
        assert mine.ladder(env) == paper_ladder + nested_ladder(env)
        assert mine.part(env, 0) == range(len(paper_ladder)) == mine.part(env, len(paper_ladder) - 1)
        assert mine.part(env, len(paper_ladder)) == range(len(paper_ladder), len(mine.ladder(env)))
        assert mine.parts(env) == (mine.part(env, 0), mine.part(env, len(paper_ladder)))
        for name in ("paper", "plans2020"):
            assert not any(s.nested for s in PROFILES[name].ladder(env))
            assert PROFILES[name].part(env, 0) == range(len(PROFILES[name].ladder(env)))
            assert PROFILES[name].parts(env) == (PROFILES[name].part(env, 0),)


class Recording:
    """A backend that records the sketch of every query (solve and candidates) and its calls' seconds."""

    name = "z3"

    def __init__(self) -> None:
        self.backend, self.asked, self.seconds = Z3Backend(), [], []

    def solve(self, query, timeout_s):
        self.asked.append(query.sketch.name)
        outcome = self.backend.solve(query, timeout_s)
        self.seconds.append(outcome.seconds)
        return outcome

    def candidates(self, query, limit, timeout_s):
        self.asked.append(query.sketch.name)
        answer = self.backend.candidates(query, limit, timeout_s)
        self.seconds += answer.calls
        return answer

    def opening(self, query, limit, timeout_s):
        return open_with_solve(self, query, limit, timeout_s)


def karel_spec(code: str, count: int, seed: int) -> ProgramSpec:
    """`count` demonstrations of a Karel program on random worlds, drawn as the dataset generator does."""
    program = parse(code, KAREL)
    demos = collect_demos(program, WordStream(np.random.RandomState(seed)), KarelDatasetConfig(), count, None)
    specs = []
    for j, demo in enumerate(demos):
        perceptions = np.array([karel.perceive(s) for s in karel.rollout(demo.initial, demo.actions)], dtype=bool)
        specs.append(DemoSpec(j, demo.actions, np.ones(len(demo.actions)), perceptions, np.ones(perceptions.shape)))
    return ProgramSpec(code, tuple(specs))


# A while holding an if: the paper ladder cannot express it and its demos are unsat there.
WHILE_IF = "DEF run m( WHILE c( frontIsClear c) w( IF c( markersPresent c) i( pickMarker i) move w) turnLeft m)"


@pytest.fixture(scope="module")
def while_if_spec() -> ProgramSpec:
    spec = karel_spec(WHILE_IF, 6, seed=7)
    # the demos really need the if: some pick a marker, some pass a square without one
    actions = [a for d in spec.demos for a in d.actions]
    assert KAREL.action_index["pickMarker"] in actions and actions.count(KAREL.action_index["move"]) > 6
    return spec


def test_plans_py_finds_a_while_holding_an_if_that_the_paper_ladder_cannot_express(while_if_spec):
    paper = solve_program(while_if_spec, Z3Backend(), SearchConfig("karel", KAREL, PROFILES["paper"],
                                                                   FilterConfig("none"), 60))
    assert paper["status"] == "unsat"
    backend = Recording()
    config = SearchConfig("karel", KAREL, PROFILES["plans-py"], FilterConfig("none"), 60)
    record = solve_program(while_if_spec, backend, config)
    assert record["status"] == "solved", record
    paper_steps = len(PROFILES["paper"].ladder("karel"))
    assert record["ladder_step"] >= paper_steps and record["sketch"] in {s.name for s in nested_ladder("karel")}
    assert in_search_space(parse(record["program"], KAREL), PROFILES["paper"].ladder("karel"), KAREL) is None
    program = parse(record["program"], KAREL)
    for demo in while_if_spec.demos:
        assert consistent(program, KAREL, demo.actions, demo.perception_lists())
    # every paper step was asked (and unsat) before the first nested one, but those that
    # plans_py.synth.prune rules out without a call (the straight line, at least: the demos differ)
    demos = make_demos([(d.actions, d.perception_lists()) for d in while_if_spec.demos])
    askable = [s.name for s in PROFILES["paper"].ladder("karel") if may_fit(s, demos, None)]
    assert len(askable) < paper_steps and backend.asked[:len(askable)] == askable
    # candidates come from the later nested steps too, one query per shape: a while holding an if is a
    # shape of its own, not the while holding a while that is satisfiable first
    assert record["sketch"] == "while{while}" and "while{if}" in backend.asked[len(askable) + 1:]
    assert record["candidates"] > 1
    # the record's timings count the candidate calls too
    assert record["total_solver_s"] == pytest.approx(sum(backend.seconds))
    assert record["longest_call_s"] == max(backend.seconds)


def vizdoom_while_if_spec() -> ProgramSpec:
    """`while p0: a1` then `if p2 then a3 else a4`, then a5 (ViZDoom), on traces where p0 holds for 0..5
    steps: the paper's ViZDoom ladder has an if, a while and two ifs, but no while with an if after it."""
    sketch = next(s for s in nested_ladder("vizdoom") if s.name == "while_if")
    filled = FilledSketch(sketch, (BlockFill(()), WhileFill(0, False, (1,)), BlockFill(()), IfFill(2, (3,), (4,)),
                                   BlockFill((5,))))
    rng = np.random.default_rng(11)
    demos = []
    for j, steps in enumerate((2, 5, 3, 4, 0, 5)):
        rows = rng.random((steps + 3, VIZDOOM.num_perceptions)) < 0.5
        rows[:steps, 0], rows[steps, 0] = True, False
        rows[steps, 2] = j % 2 == 0  # both branches are shown
        actions = run_filled(filled, rows, None, 20)
        demos.append(DemoSpec(j, actions, np.ones(len(actions)), rows, np.ones(rows.shape)))
    assert {d.actions[-2] for d in demos} == {3, 4}
    return ProgramSpec("vizdoom_while_if", tuple(demos))


def test_plans_py_finds_a_vizdoom_while_then_if():
    spec = vizdoom_while_if_spec()
    paper = solve_program(spec, Z3Backend(), SearchConfig("vizdoom", VIZDOOM, PROFILES["paper"], FilterConfig("none"),
                                                          60))
    assert paper["status"] == "unsat"
    record = solve_program(spec, Z3Backend(), SearchConfig("vizdoom", VIZDOOM, PROFILES["plans-py"],
                                                           FilterConfig("none"), 60))
    assert record["status"] == "solved" and record["sketch"] == "while_if", record
    program = parse(record["program"], VIZDOOM)
    for demo in spec.demos:
        assert consistent(program, VIZDOOM, demo.actions, demo.perception_lists())


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
def test_rosette_finds_the_while_holding_an_if_too(rosette, while_if_spec):
    record = solve_program(while_if_spec, rosette, SearchConfig("karel", KAREL, PROFILES["plans-py"],
                                                                FilterConfig("none"), 60))
    # the same first satisfiable sketch as with Z3 (satisfiability does not depend on the backend)
    assert record["status"] == "solved" and record["sketch"] == "while{while}", record
    program = parse(record["program"], KAREL)
    assert all(consistent(program, KAREL, d.actions, d.perception_lists()) for d in while_if_spec.demos)


def test_a_program_the_paper_ladder_solves_never_asks_a_nested_sketch():
    """A one-loop program (cost 1): plans-py's extra candidates reach cost 2, but not into the nested part."""
    spec = karel_spec("DEF run m( putMarker move WHILE c( frontIsClear c) w( move w) turnLeft putMarker turnLeft m)",
                      4, seed=3)
    backend = Recording()
    record = solve_program(spec, backend, SearchConfig("karel", KAREL, PROFILES["plans-py"], FilterConfig("none"), 60))
    assert record["status"] == "solved" and record["ladder_step"] < len(PROFILES["paper"].ladder("karel"))
    nested_names = {s.name for s in nested_ladder("karel")}
    assert backend.asked and not nested_names & set(backend.asked)
    assert "0_if_2_while" in backend.asked  # a cost-2 step of the paper part was asked for candidates


# -- the wire format -------------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(nested_filled_sketches())
def test_nested_fills_round_trip_through_the_answer_line(filled):
    import sexpdata

    query = Query(filled.sketch, LOOPING_DEMOS, 5, 5, None)
    line = sexpdata.dumps([sexpdata.Symbol("sat"), *(encode_fill(f) for f in filled.fills)])
    assert decode_answer(line, query) == ("sat", filled, None)
    assert "(sketch (block 2) (" in encode_query(query)


NESTED = Sketch("n", (NestedWhileSlot((Actions(1), IfSlot(1))), RepeatSlot((2, 3), (WhileSlot(1),))))
NESTED_QUERY = Query(NESTED, LOOPING_DEMOS, 2, 2, None)


def test_a_nested_answer_decodes():
    status, filled, _ = decode_answer("(sat (while-seq 1 #t ((block (0)) (if 0 () (1)))) (repeat 3 ((while 1 0 (1)))))",
                                      NESTED_QUERY)
    assert status == "sat"
    assert filled.fills == (NestedWhileFill(1, True, (BlockFill((0,)), IfFill(0, (), (1,)))),
                            RepeatFill(3, (WhileFill(1, False, (1,)),)))


@pytest.mark.parametrize("line, says", [
    ("(sat (while-seq 1 0 ((block (0)))) (repeat 3 ((while 1 0 (1)))))", "does not fit"),  # a fill short
    ("(sat (while-seq 1 0 (block (0)) (if 0 () (1))) (repeat 3 ((while 1 0 (1)))))", "needs 3 field"),
    ("(sat (while-seq 1 0 5) (repeat 3 ((while 1 0 (1)))))", "expected a list of fills"),
    ("(sat (while-seq 1 0 ((block (0)) (if 0 () ()))) (repeat 3 ((while 1 0 (1)))))", "does not fit"),
    ("(sat (while-seq 1 0 ((block (0)) (if 0 () (1)))) (repeat 4 ((while 1 0 (1)))))", "does not fit"),
    ("(sat (while-seq 1 0 ((block (0)) (if 0 () (1)))) (repeat x ((while 1 0 (1)))))", "repeat count x"),
    ("(sat (while-seq 1 0 ((block (0)) (if 0 () (1)))) (repeat #t ((while 1 0 (1)))))", "repeat count"),
    ("(sat (repeat 3 ((while 1 0 (1)))) (repeat 3 ((while 1 0 (1)))))", "does not fit"),  # wrong kind
    ("(sat (while-seq 1 0 ((block (0)) (if 0 () (1)))) (if-seq 0 () ()))", "does not fit"),
    ("(sat (while-seq 1 0 ((block (0)) (while-seq 0 0 ((block (1)))))) (repeat 3 ((while 1 0 (1)))))",
     "does not fit"),  # deeper than the sketch
    ("(sat (while-seq 1 0 ((block (0)) (if 0 () (1)))) (repeat 3 ((while 1 0 (1)))) (block ()))", "does not fit"),
])
def test_a_malformed_nested_answer_is_an_error(line, says):
    status, filled, message = decode_answer(line, NESTED_QUERY)
    assert status == "error" and filled is None
    assert says in message, message


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
def test_the_worker_refuses_nested_sketches_with_bounded_loops(rosette):
    line = encode_query(NESTED_QUERY).replace("(loop real)", "(loop 4)")
    reply = rosette._worker().ask(line, 60)
    assert reply.startswith("(error") and "need (loop real)" in reply


def test_with_dynamic_filtering_the_flat_ladder_is_asked_on_every_filter_step_before_any_nested_sketch(
        while_if_spec):
    # Demo j's perceptions are trusted a little less than demo j - 1's, so each proportion of the dynamic
    # walk keeps another (smaller) set.
    demos = tuple(DemoSpec(d.demo_index, d.actions, d.action_conf, d.perceptions,
                           np.full(d.perceptions.shape, 1.0 - 0.01 * j)) for j, d in enumerate(while_if_spec.demos))
    spec = ProgramSpec(while_if_spec.id, demos)
    backend = Recording()
    config = SearchConfig("karel", KAREL, PROFILES["plans-py"], FilterConfig("dynamic"), 60)
    record = solve_program(spec, backend, config)
    assert record["status"] == "solved", record
    flat = {s.name for s in PROFILES["paper"].ladder("karel")}
    steps = len(record["filter_kept"])
    assert steps > 1  # the walk went past the first proportion
    first_nested = next(i for i, name in enumerate(backend.asked) if name not in flat) if any(
        name not in flat for name in backend.asked) else len(backend.asked)
    if record["sketch"] in flat:
        # a flat sketch fitted a smaller set: no nested sketch was asked at all
        assert first_nested == len(backend.asked)
        assert record["kept_demos"] == record["filter_kept"][-1] and len(record["kept_demos"]) < len(demos)
    else:
        # every flat sketch was unsat on every filter step before the first nested query
        assert backend.asked[:first_nested] == [s.name for s in PROFILES["paper"].ladder("karel")] * steps
    program = parse(record["program"], KAREL)
    kept = [d for d in demos if d.demo_index in record["kept_demos"]]
    assert all(consistent(program, KAREL, d.actions, d.perception_lists()) for d in kept)
