"""decode_answer never raises: every malformed answer line is an `error` outcome with a message
(no Racket needed: the lines are written by hand)."""

from __future__ import annotations

import pytest
import sexpdata

from plans_py.synth.backend import Query, make_demos
from plans_py.synth.rosette_backend import decode_answer, encode_query
from plans_py.synth.sketches import Actions, BlockFill, FilledSketch, IfFill, IfSlot, Sketch, WhileFill, WhileSlot

SKETCH = Sketch("s", (Actions(2), WhileSlot(2), Actions(1)))
QUERY = Query(SKETCH, make_demos([((0,), ((True, False), (False, False)))]), 3, 2, None)


def test_a_well_formed_answer_decodes():
    status, filled, message = decode_answer("(sat (block (0 1)) (while 1 1 (2)) (block ()))", QUERY)
    assert (status, message) == ("sat", None)
    assert filled.fills == (BlockFill((0, 1)), WhileFill(1, True, (2,)), BlockFill(()))


@pytest.mark.parametrize("neg, expected", [("#t", True), ("#f", False), ("0", False), ("1", True)])
def test_while_negation_reads_racket_booleans_and_0_1(neg, expected):
    status, filled, _ = decode_answer(f"(sat (block ()) (while 0 {neg} (1)) (block ()))", QUERY)
    assert status == "sat" and filled.fills[1].negated is expected


def test_an_if_fill_decodes():
    query = Query(Sketch("i", (IfSlot(2),)), QUERY.demos, 3, 2, None)
    status, filled, _ = decode_answer("(sat (if 1 (0) ()))", query)
    assert status == "sat" and filled.fills == (IfFill(1, (0,), ()),)


@pytest.mark.parametrize("line, says", [
    ("(sat 3)", "expected a fill"),  # TypeError before
    ("(sat (block))", "needs 1 field"),  # IndexError before
    ("(sat (block (0)) (while 1 1) (block ()))", "needs 3 field"),
    ("(sat (block 0) (while 1 1 (2)) (block ()))", "expected a list of actions"),
    ("(sat (block (0 x)) (while 1 1 (2)) (block ()))", "action x"),
    ("(sat (block (7)) (while 1 1 (2)) (block ()))", "action 7 is not an integer in 0..2"),
    ("(sat (block (#t)) (while 1 1 (2)) (block ()))", "action"),
    ("(sat (block ()) (while 5 1 (2)) (block ()))", "perception 5"),
    ("(sat (block ()) (while 1.5 1 (2)) (block ()))", "perception 1.5"),
    ("(sat (block ()) (while 1 2 (2)) (block ()))", "negation 2"),
    ("(sat (block ()) (while 1 yes (2)) (block ()))", "negation yes"),
    ("(sat (loop ()) (while 1 1 (2)) (block ()))", "expected a fill"),
    ("(sat (\"block\" ()) (while 1 1 (2)) (block ()))", "expected a fill"),
    ("(sat (block ()))", "does not fit the sketch"),  # too few fills
    ("(sat (block (0 0 0)) (while 1 1 (2)) (block ()))", "does not fit the sketch"),  # block too long
    ("(sat (block ()) (while 1 1 ()) (block ()))", "does not fit the sketch"),  # empty loop body
    ("(sat", "unreadable answer"),
    ("", "unreadable answer"),
    ("3", "unexpected answer"),
    ("()", "unexpected answer"),
    ("(unsat 1)", "unexpected answer"),
    ("((sat))", "unexpected answer"),
    ("(ready 8.7)", "unexpected answer"),
])
def test_a_malformed_answer_is_an_error_with_a_message(line, says):
    status, filled, message = decode_answer(line, QUERY)
    assert status == "error" and filled is None
    assert says in message, message


def test_unsat_and_racket_errors():
    assert decode_answer("(unsat)", QUERY) == ("unsat", None, None)
    assert decode_answer('(error "boom #t")', QUERY) == ("error", None, "racket: boom #t")


def test_a_query_line_is_the_s_expression_of_all_its_fields():
    """encode_query writes the demos' text once per filter step; the line is still that of the whole list."""
    s = sexpdata.Symbol
    demos = make_demos([((0, 1), ((True, False), (False, True), (False, False))), ((2,), ((False, False),) * 2)])
    exclude = FilledSketch(SKETCH, (BlockFill((0,)), WhileFill(1, True, (1,)), BlockFill(())))
    for query, limit in ((Query(SKETCH, demos, 3, 2, None), None), (Query(SKETCH, demos, 3, 2, 4, (exclude,)), 8)):
        expected = [s("query"), [s("actions"), 3], [s("percepts"), 2],
                    [s("loop"), s("real") if query.max_iterations is None else query.max_iterations],
                    [s("sketch"), [s("block"), 2], [s("while"), 2], [s("block"), 1]],
                    [s("demos"), [[0, 1], [1, 0, 0, 1, 0, 0]], [[2], [0, 0, 0, 0]]]]
        if query.exclude:
            expected.append([s("exclude"), [[s("block"), [0]], [s("while"), 1, 1, [1]], [s("block"), []]]])
        if limit is not None:
            expected.append([s("limit"), limit])
        assert encode_query(query, limit) == sexpdata.dumps(expected)
        assert encode_query(query, limit) == encode_query(query, limit)  # the second from the kept demos
