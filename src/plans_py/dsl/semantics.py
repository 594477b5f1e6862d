"""What a program does: run it in an environment, or replay it against a recorded perception trace.

The interpreter talks to a `World` (act, sense) and knows nothing else about the environment. Two
call budgets exist because demo2program used two interpreters (demo2program
`karel_env/dsl/dsl_prob.py` and `karel_env/dsl/dsl_parse.py`):

* `Budget.GENERATION` - the PLY interpreter of `dsl_prob.py` that produced the datasets: every
  `stmt`, `stmt_stmt`, `while`, `repeat`, `if` and `ifelse` node checks "counter > 100" on entry and
  adds 1 on return. Sequences nest to the right (PLY resolves the `stmt stmt` conflict by shifting).
  The generator depends on this accounting for bit-exact acceptance of demonstrations.
* `Budget.EVALUATION` - `dsl_parse.py`, used for execution accuracy: `prog`, every `stmt` and
  `stmt_stmt` node adds 1 on entry, `if`/`ifelse` add 1 when their condition is evaluated, `repeat`
  adds 1 once, `while` adds nothing; a node entered with counter > 100 fails (Karel actions check too).
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from plans_py.dsl.ast import Action, Block, Cond, If, IfElse, Not, Program, Repeat, Stmt, While
from plans_py.dsl.vocab import Vocabulary

# The world protocol and its exceptions live in dsl/world.py (importable by the environments without the
# interpreter); they are re-exported here, where callers have always imported them from.
from plans_py.dsl.world import Crash, TooLong, World

MAX_FUNC_CALL = 100  # demo2program's call budget, both interpreters

__all__ = [
    "MAX_FUNC_CALL", "Budget", "CompiledProgram", "Crash", "Execution", "Status", "TooLong", "TraceWorld",
    "World", "compile_program", "consistent", "execute", "replay",
]


class Budget(enum.Enum):
    GENERATION = "generation"
    EVALUATION = "evaluation"


class Status(enum.StrEnum):
    OK = "ok"
    CRASH = "crash"
    BUDGET = "budget"
    TRACE_EXHAUSTED = "trace_exhausted"
    TOO_LONG = "too_long"


@dataclass(frozen=True)
class Execution:
    """The result of running a program: how it ended and the action indices it emitted."""

    status: Status
    actions: tuple[int, ...]

    @property
    def ok(self) -> bool:
        return self.status is Status.OK


class _Stop(Exception):
    def __init__(self, status: Status) -> None:
        self.status = status


class _Context:
    """The mutable part of one run: the world, the call counter and the emitted actions."""

    __slots__ = ("world", "counter", "actions", "max_actions")

    def __init__(self, world: World, max_actions: int | None) -> None:
        self.world = world
        self.counter = 0
        self.actions: list[int] = []
        self.max_actions = max_actions if max_actions is not None else 1 << 62


Step = Callable[[_Context], None]


def _check(ctx: _Context) -> None:
    if ctx.counter > MAX_FUNC_CALL:
        raise _Stop(Status.BUDGET)


class _Compiler:
    """Turns an AST into closures once, so that running it on many worlds is cheap.

    Both budgets share the structure; only where the counter is checked and incremented differs.
    """

    def __init__(self, vocab: Vocabulary, budget: Budget) -> None:
        self.action_index = vocab.action_index
        self.percept_index = vocab.perception_index
        self.check_actions = vocab.action_checks_budget
        self.generation = budget is Budget.GENERATION

    def cond(self, cond: Cond) -> Callable[[_Context], bool]:
        negated = False
        while isinstance(cond, Not):
            negated = not negated
            cond = cond.cond
        index = self.percept_index[cond.name]
        if negated:
            return lambda ctx: not ctx.world.sense(index)
        return lambda ctx: ctx.world.sense(index)

    def block(self, block: Block) -> Step:
        """A `stmt` node covering `block`, run as a loop over its statements.

        The original interpreters nest a sequence to the right (`stmt_stmt` nodes: s1 then the rest),
        which as closures costs one Python frame per statement and quadratic time to build. The loop
        does the same counting, node by node, unrolled:

        * GENERATION: each statement's `stmt` node checks on entry and adds 1 on return; the enclosing
          `stmt_stmt` node's check comes just before it, with the counter unchanged, so one check
          stands for both. A `stmt_stmt` node adds its 2 on return, after the rest of the sequence, so
          all of them (2 per statement but the last) are added after the last statement.
        * EVALUATION: a `stmt_stmt` node checks and adds 1 twice before its head, whose `stmt` node
          checks and adds 1 again: three check-and-add steps before every statement but the last, one
          before the last. The three are one check of counter + 2 and one add of 3: the run stops at
          the first failing check, and a stopped run's counter is never read again.

        The limit is read from MAX_FUNC_CALL at run time, not compile time (tests patch it).
        """
        steps = tuple(self.inner(stmt) for stmt in block)
        if self.generation:
            deferred = 2 * (len(steps) - 1)

            def sequence(ctx: _Context) -> None:
                for step in steps:
                    if ctx.counter > MAX_FUNC_CALL:
                        raise _Stop(Status.BUDGET)
                    step(ctx)
                    ctx.counter += 1
                ctx.counter += deferred

            return sequence
        heads, last = steps[:-1], steps[-1]

        def sequence(ctx: _Context) -> None:
            for step in heads:
                if ctx.counter + 2 > MAX_FUNC_CALL:
                    raise _Stop(Status.BUDGET)
                ctx.counter += 3
                step(ctx)
            if ctx.counter > MAX_FUNC_CALL:
                raise _Stop(Status.BUDGET)
            ctx.counter += 1
            last(ctx)

        return sequence

    def inner(self, stmt: Stmt) -> Step:
        if isinstance(stmt, Action):
            return self.action(stmt)
        generation = self.generation
        if isinstance(stmt, While):
            cond, body = self.cond(stmt.cond), self.block(stmt.body)

            def loop(ctx: _Context) -> None:
                _check(ctx)
                while cond(ctx):
                    body(ctx)
                if generation:
                    ctx.counter += 1

            return loop
        if isinstance(stmt, Repeat):
            count, body = stmt.count, self.block(stmt.body)

            def repeat(ctx: _Context) -> None:
                _check(ctx)
                if not generation:
                    ctx.counter += 1
                for _ in range(count):
                    body(ctx)
                if generation:
                    ctx.counter += 1

            return repeat
        if isinstance(stmt, If):
            cond, body = self.cond(stmt.cond), self.block(stmt.body)

            def if_(ctx: _Context) -> None:
                _check(ctx)
                if not generation:
                    ctx.counter += 1
                if cond(ctx):
                    body(ctx)
                if generation:
                    ctx.counter += 1

            return if_
        if isinstance(stmt, IfElse):
            cond, then, orelse = self.cond(stmt.cond), self.block(stmt.then), self.block(stmt.orelse)

            def ifelse(ctx: _Context) -> None:
                _check(ctx)
                if not generation:
                    ctx.counter += 1
                if cond(ctx):
                    then(ctx)
                else:
                    orelse(ctx)
                if generation:
                    ctx.counter += 1

            return ifelse
        raise TypeError(f"not a statement: {stmt!r}")

    def action(self, action: Action) -> Step:
        index = self.action_index[action.name]
        checks = self.check_actions and not self.generation

        def act(ctx: _Context) -> None:
            if checks and ctx.counter > MAX_FUNC_CALL:
                raise _Stop(Status.BUDGET)
            try:
                ctx.world.act(index)
            except Crash:
                raise _Stop(Status.CRASH) from None
            except TooLong:
                raise _Stop(Status.TOO_LONG) from None
            ctx.actions.append(index)
            if len(ctx.actions) > ctx.max_actions:
                raise _Stop(Status.TOO_LONG)

        return act


@dataclass(frozen=True)
class CompiledProgram:
    """A program ready to run many times under one budget."""

    program: Program
    budget: Budget
    _run: Step

    def run(self, world: World, max_actions: int | None = None) -> Execution:
        ctx = _Context(world, max_actions)
        try:
            self._run(ctx)
        except _Stop as stop:
            return Execution(stop.status, tuple(ctx.actions))
        return Execution(Status.OK, tuple(ctx.actions))


def compile_program(program: Program, vocab: Vocabulary, budget: Budget = Budget.EVALUATION) -> CompiledProgram:
    compiler = _Compiler(vocab, budget)
    body = compiler.block(program.body)
    if budget is Budget.EVALUATION:
        # The evaluation interpreter's `prog` node also counts once on entry.

        def run(ctx: _Context) -> None:
            _check(ctx)
            ctx.counter += 1
            body(ctx)

    else:
        run = body
    return CompiledProgram(program, budget, run)


def execute(
    program: Program | CompiledProgram,
    world: World,
    vocab: Vocabulary,
    budget: Budget = Budget.EVALUATION,
    max_actions: int | None = None,
) -> Execution:
    """Run `program` in `world`; stops at a crash, the call budget, or after `max_actions` actions."""
    if not isinstance(program, CompiledProgram):
        program = compile_program(program, vocab, budget)
    return program.run(world, max_actions)


class _TraceExhausted(Exception):
    pass


class TraceWorld:
    """A world that is only a recorded perception trace: state i is the state after i actions."""

    def __init__(self, perceptions: Sequence[Sequence[bool]]) -> None:
        self.perceptions = perceptions
        self.steps = 0

    def act(self, action: int) -> None:
        self.steps += 1

    def sense(self, percept: int) -> bool:
        if self.steps >= len(self.perceptions):
            raise _TraceExhausted
        return bool(self.perceptions[self.steps][percept])


def replay(
    program: Program | CompiledProgram,
    vocab: Vocabulary,
    perceptions: Sequence[Sequence[bool]],
    budget: Budget = Budget.EVALUATION,
) -> Execution:
    """Run `program` against a perception trace (n + 1 perception vectors for n actions).

    Reading a perception past the last recorded state ends the run with TRACE_EXHAUSTED; emitting
    more actions than the trace has is cut off (TOO_LONG) as soon as it is certain.
    """
    compiled = program if isinstance(program, CompiledProgram) else compile_program(program, vocab, budget)
    ctx = _Context(TraceWorld(perceptions), max_actions=len(perceptions) - 1)
    try:
        compiled._run(ctx)
    except _Stop as stop:
        return Execution(stop.status, tuple(ctx.actions))
    except _TraceExhausted:
        return Execution(Status.TRACE_EXHAUSTED, tuple(ctx.actions))
    return Execution(Status.OK, tuple(ctx.actions))


def consistent(
    program: Program | CompiledProgram,
    vocab: Vocabulary,
    actions: Sequence[int],
    perceptions: Sequence[Sequence[bool]],
    budget: Budget = Budget.EVALUATION,
) -> bool:
    """Does `program` emit exactly `actions` when it perceives `perceptions`? (PLANS' consistency.)"""
    run = replay(program, vocab, perceptions[: len(actions) + 1], budget)
    return run.ok and run.actions == tuple(int(a) for a in actions)
