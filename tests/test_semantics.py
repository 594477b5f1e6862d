import pytest

from plans_py.dsl.semantics import MAX_FUNC_CALL, Budget, Crash, Status, consistent, execute, replay
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import KAREL


class Counter:
    """A world that never crashes; perception 0 is true for the first `true_for` reads."""

    def __init__(self, true_for=0, crash_on=None):
        self.reads, self.true_for, self.crash_on, self.done = 0, true_for, crash_on, []

    def act(self, action):
        if action == self.crash_on:
            raise Crash("no")
        self.done.append(action)

    def sense(self, percept):
        self.reads += 1
        return self.reads <= self.true_for


def run(text, world, budget=Budget.EVALUATION):
    return execute(parse(text, KAREL), world, KAREL, budget)


def test_sequence_loops_and_conditions():
    result = run("DEF run m( move WHILE c( frontIsClear c) w( turnLeft w) REPEAT R=2 r( putMarker r) m)", Counter(3))
    assert result.ok and result.actions == (0, 1, 1, 1, 4, 4)


def test_ifelse_and_not():
    prog = "DEF run m( IFELSE c( not c( frontIsClear c) c) i( move i) ELSE e( turnRight e) m)"
    assert run(prog, Counter(1)).actions == (2,)
    assert run(prog, Counter(0)).actions == (0,)


def test_crash_stops_the_run():
    result = run("DEF run m( move pickMarker move m)", Counter(crash_on=3))
    assert result.status is Status.CRASH and result.actions == (0,)


@pytest.mark.parametrize("budget", list(Budget))
def test_infinite_loops_hit_the_call_budget(budget):
    result = run("DEF run m( WHILE c( not c( frontIsClear c) c) w( turnLeft w) m)", Counter(0), budget)
    assert result.status is Status.BUDGET
    assert 20 < len(result.actions) <= MAX_FUNC_CALL + 1


def test_generation_budget_counts_like_the_ply_interpreter():
    # REPEAT n r( turnLeft r): the repeat node checks once; each iteration is a `stmt` node (+1).
    # The run fails when some node is entered with counter > 100.
    def actions(n, budget):
        return run(f"DEF run m( REPEAT R={n} r( IF c( frontIsClear c) i( move i) r) m)", Counter(0), budget)

    # Each iteration costs stmt + if = 2 in the generation interpreter, and 2 (+ condition) in evaluation.
    assert actions(19, Budget.GENERATION).ok
    assert actions(19, Budget.EVALUATION).ok
    nested = "DEF run m( REPEAT R=19 r( REPEAT R=19 r( IF c( frontIsClear c) i( move i) r) r) m)"
    assert run(nested, Counter(0), Budget.GENERATION).status is Status.BUDGET
    assert run(nested, Counter(0), Budget.EVALUATION).status is Status.BUDGET


def test_budgets_differ_where_the_interpreters_count_differently():
    # 60 plain actions: the generation interpreter adds 1 when a node returns, and in a right-nested
    # sequence action k is entered once the k - 1 before it have returned, so it never sees more than
    # ~60. The evaluation interpreter adds on entry (stmt and stmt_stmt nodes): ~180 > 100.
    prog = "DEF run m( " + "move " * 60 + "m)"
    gen = run(prog, Counter(), Budget.GENERATION)
    ev = run(prog, Counter(), Budget.EVALUATION)
    assert gen.status is Status.OK
    assert ev.status is Status.BUDGET


def test_replay_against_a_trace():
    program = parse("DEF run m( WHILE c( frontIsClear c) w( move w) turnLeft m)", KAREL)
    trace = [[True] * 5, [True] * 5, [False] * 5, [False] * 5]
    result = replay(program, KAREL, trace)
    assert result.ok and result.actions == (0, 0, 1)
    assert consistent(program, KAREL, [0, 0, 1], trace)
    assert not consistent(program, KAREL, [0, 1], trace[:3])


def test_replay_reports_an_exhausted_trace_and_overlong_output():
    program = parse("DEF run m( WHILE c( frontIsClear c) w( move w) m)", KAREL)
    # A loop that would go on past the recorded demonstration is cut off as soon as that is certain.
    assert replay(program, KAREL, [[True] * 5, [True] * 5]).status is Status.TOO_LONG
    assert replay(program, KAREL, []).status is Status.TRACE_EXHAUSTED
    long = parse("DEF run m( move move move m)", KAREL)
    assert replay(long, KAREL, [[True] * 5] * 2).status is Status.TOO_LONG
