"""The Rosette 4 backend (needs Racket + Rosette; skipped, with the reason, where they are absent)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from plans_py.dsl import KAREL, parse
from plans_py.dsl.semantics import consistent
from plans_py.synth.backend import Query, make_demos, open_with_solve
from plans_py.synth.rosette_backend import RosetteBackend, decode_answer, encode_query, rosette_available
from plans_py.synth.sketches import PROFILES, Actions, Sketch, WhileSlot, run_filled
from plans_py.synth.z3_backend import Z3Backend
from strategies import filled_sketches, traces_for  # the same generators as the Z3 tests

USABLE, REASON = rosette_available()
pytestmark = [pytest.mark.rosette, pytest.mark.skipif(not USABLE, reason=REASON)]
PAPER = PROFILES["paper"]


@pytest.fixture(scope="module")
def rosette():
    backend = RosetteBackend()
    yield backend
    backend.close()


def random_demos(seed: int, count: int):
    """Demos of `move` while frontIsClear, then turnLeft, on random traces."""
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(count):
        steps = int(rng.integers(0, 6))
        rows = (rng.random((steps + 2, 5)) < 0.5).tolist()
        for row in rows[:steps]:
            row[0] = True
        rows[steps][0] = False
        demos.append(((0,) * steps + (1,), rows))
    return make_demos(demos)


def test_query_round_trip_and_answers(rosette):
    demos = random_demos(1, 3)
    query = Query(PAPER.ladder("karel")[1], demos, 5, 5, None)
    assert encode_query(query).startswith("(query (actions 5) (percepts 5) (loop real) (sketch (block 0)")
    outcome = rosette.solve(query, 30)
    assert outcome.status == "sat"
    for demo in demos:
        assert run_filled(outcome.filled, demo.perceptions, None, 30) == demo.actions
    assert decode_answer("(unsat)", query)[0] == "unsat"
    assert decode_answer('(error "boom")', query) == ("error", None, "racket: boom")


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.integers(0, 2**31), st.integers(1, 4), st.sampled_from([None, 4]))
def test_rosette_and_z3_agree(rosette, seed, count, bound):
    demos = random_demos(seed, count)
    for sketch in PROFILES["paper"].ladder("karel")[:3] + (PROFILES["paper"].ladder("karel")[10],):
        query = Query(sketch, demos, 5, 5, bound)
        a, b = rosette.solve(query, 30), Z3Backend().solve(query, 30)
        assert a.status == b.status, (sketch.name, a.message)
        if a.status == "sat":
            for demo in demos:
                assert run_filled(a.filled, demo.perceptions, bound, 30) == demo.actions


def test_timeout_kills_and_replaces_the_worker(rosette):
    demos = random_demos(5, 10)
    hard = Query(PAPER.ladder("karel")[-1], demos, 5, 5, None)
    outcome = rosette.solve(hard, 0.001)
    assert outcome.status == "timeout" and "replaced" in outcome.message
    restarted = rosette.solve(Query(Sketch("s", (Actions(0), WhileSlot(1), Actions(1))), demos, 5, 5, None), 60)
    assert restarted.status == "sat"


def test_racket_errors_come_back_with_their_message(rosette):
    worker = rosette._worker()
    answer = worker.ask("(query (actions 5))", 30)
    assert answer.startswith("(error") and "percepts" in answer


def test_missing_racket_says_how_to_install(monkeypatch):
    import plans_py.synth.rosette_backend as rb

    monkeypatch.setattr(rb.shutil, "which", lambda name: None)
    usable, reason = rb.rosette_available()
    assert not usable and "apt-get install racket" in reason and "raco pkg install rosette" in reason


def test_solve_program_with_rosette_checks_with_the_dsl(rosette):
    from plans_py.formats.specs import DemoSpec, ProgramSpec
    from plans_py.synth.filtering import FilterConfig
    from plans_py.synth.search import SearchConfig, solve_program

    demos = random_demos(9, 4)
    spec = ProgramSpec("p", tuple(
        DemoSpec(i, d.actions, np.ones(len(d.actions)), np.array(d.perceptions), np.ones((len(d.perceptions), 5)))
        for i, d in enumerate(demos)))
    result = solve_program(spec, rosette, SearchConfig("karel", KAREL, PAPER, FilterConfig("static"), 30))
    assert result["status"] == "solved" and result["backend"] == "rosette"
    program = parse(result["program"], KAREL)
    assert all(consistent(program, KAREL, d.actions, d.perceptions) for d in demos)


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.data(), st.integers(0, 2**31), st.sampled_from([None, 4]))
def test_rosette_and_z3_agree_on_random_sketches(rosette, data, seed, bound):
    filled = data.draw(filled_sketches())
    demos = traces_for(filled, seed, 3, bound)
    assume(demos)  # a sketch that crashes or runs too long on every trace has no demos to fit
    # the generating sketch is sat; a shorter prefix of the ladder may or may not be
    for sketch in (filled.sketch, PAPER.ladder("karel")[0], PAPER.ladder("karel")[1]):
        query = Query(sketch, demos, 5, 5, bound)
        a, b = rosette.solve(query, 60), Z3Backend().solve(query, 60)
        assert a.status == b.status, (sketch.name, a.message, b.message)
        if a.status == "sat":
            for demo in demos:
                assert run_filled(a.filled, demo.perceptions, bound, 40) == demo.actions


def two_loop_starts() -> Query:
    """move move turnLeft and move turnLeft, front clear until the turn: the loop on frontIsClear starts
    after 0 or 1 moves."""
    clear, blocked = [True, False, False, False, False], [False] * 5
    demos = make_demos([((0, 0, 1), [clear, clear, blocked, blocked]), ((0, 1), [clear, blocked, blocked])])
    return Query(Sketch("s", (Actions(1), WhileSlot(1), Actions(1))), demos, 5, 5, None)


def record_lines(rosette, monkeypatch) -> list[str]:
    """The query lines sent to the worker from now on."""
    sent: list[str] = []
    worker = rosette._worker()
    original = type(worker).send
    monkeypatch.setattr(type(worker), "send", lambda self, line: (sent.append(line), original(self, line))[1])
    return sent


def test_candidates_are_one_query_answered_line_by_line(rosette, monkeypatch):
    query = two_loop_starts()
    demos = query.demos
    sent = record_lines(rosette, monkeypatch)
    answer = rosette.candidates(query, 50, 30)
    assert len(sent) == 1 and sent[0].endswith("(limit 50))")
    assert answer.status == "sat" and answer.complete and len(answer.calls) == len(answer.fills) + 1
    assert len(set(answer.fills)) == len(answer.fills) >= 2
    assert set(answer.fills) == set(Z3Backend().candidates(query, 50, 30).fills)
    for filled in answer.fills:
        for demo in demos:
            assert run_filled(filled, demo.perceptions, None, 30) == demo.actions
    cut = rosette.candidates(query, 1, 30)  # the limit reached: the set may have more
    assert cut.fills == answer.fills[:1] and not cut.complete and cut.message is None
    # the worker is still in step: the next query gets its own answer
    assert rosette.solve(query, 30).status == "sat"


def test_an_opening_is_one_query_with_the_first_answer_of_solve(rosette, monkeypatch):
    query = two_loop_starts()
    sent = record_lines(rosette, monkeypatch)
    opening = rosette.opening(query, 8, 30)
    assert len(sent) == 1 and sent[0].endswith("(limit 8))")
    # the first line is solve's answer; with fewer than 8 fillings, the set is the two queries' set
    assert opening.first.filled == rosette.solve(query, 30).filled
    assert opening.more.complete and opening.first.filled not in opening.more.fills
    two_queries = open_with_solve(Z3Backend(), query, 8, 30)
    assert {opening.first.filled, *opening.more.fills} == {two_queries.first.filled, *two_queries.more.fills}
    # unsat (a sketch too small) and a limit of 1 have no further fillings
    unsat = rosette.opening(replace(query, sketch=Sketch("t", (Actions(3),))), 8, 30)
    assert unsat.first.status == "unsat" and unsat.more is None
    assert rosette.opening(query, 1, 30).more is None


def test_the_default_tactic_is_set_only_where_z3_knows_it(tmp_path, monkeypatch):
    import plans_py.synth.rosette_backend as rb

    monkeypatch.delenv(rb.TACTIC_VARIABLE, raising=False)

    assert rb.default_tactic(None) is None
    assert rb.default_tactic(str(tmp_path / "missing")) is None
    old = tmp_path / "z3-old"
    old.write_text("#!/bin/sh\necho 'timeout (unsigned int) ...'\n")
    old.chmod(0o755)
    assert rb.default_tactic(str(old)) is None
    new = tmp_path / "z3-new"
    new.write_text("#!/bin/sh\necho '    default_tactic (symbol) overwrite default tactic in strategic solver'\n")
    new.chmod(0o755)
    assert rb.default_tactic(str(new)) == "(then simplify propagate-values solve-eqs elim-uncnstr smt)"
    monkeypatch.setenv(rb.TACTIC_VARIABLE, "default")  # z3's own strategy, as before the tactic
    assert rb.default_tactic(str(new)) is None
    monkeypatch.setenv(rb.TACTIC_VARIABLE, "fast")
    with pytest.raises(ValueError, match="PLANS_ROSETTE_Z3_TACTIC.*preprocess, default"):
        rb.default_tactic(str(new))


def test_a_malformed_line_mid_enumeration_replaces_the_worker(tmp_path):
    # A stand-in worker: ready, then for every query a malformed sat line and a well-formed one.
    script = tmp_path / "fake.rkt"
    script.write_text("#lang racket/base\n(write '(ready \"fake\")) (newline) (flush-output)\n"
                      "(let loop () (define q (read)) (unless (eof-object? q)\n"
                      "  (write '(sat (block (99)))) (newline) (write '(sat (block ()))) (newline) (flush-output)"
                      " (loop)))\n")
    backend = RosetteBackend(script=script)
    try:
        query = Query(Sketch("s", (Actions(1),)), random_demos(1, 1), 5, 5, None)
        answer = backend.candidates(query, 5, 30)
        assert answer.status == "error" and "99" in answer.message and not answer.fills
        assert backend.worker is None  # its next line would have answered the next query
    finally:
        backend.close()
