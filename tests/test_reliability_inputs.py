"""Reliability of what the commands read: a program too long or too deep for the DSL, specs, solutions,
datasets, results and priors that are not what they claim are refused with one line naming the file and
the field, before any output is written; the interpreter runs a long sequence as a loop."""

from __future__ import annotations

import random
from unittest import mock

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plans_py.dsl import semantics
from plans_py.dsl.semantics import MAX_FUNC_CALL, Budget, Status, _Compiler, _Context, _Stop, compile_program
from plans_py.dsl.vocab import KAREL, VIZDOOM
from test_syntax import programs

# -- the interpreter: a sequence is a loop, with the recursive interpreter's counting -----------------


class _RecursiveCompiler(_Compiler):
    """The right-nested sequence compilation the loop replaced, kept here only as the reference."""

    def block(self, block):
        if len(block) == 1:
            inner = self.inner(block[0])
            if self.generation:

                def single(ctx):
                    if ctx.counter > semantics.MAX_FUNC_CALL:
                        raise _Stop(Status.BUDGET)
                    inner(ctx)
                    ctx.counter += 1

            else:

                def single(ctx):
                    if ctx.counter > semantics.MAX_FUNC_CALL:
                        raise _Stop(Status.BUDGET)
                    ctx.counter += 1
                    inner(ctx)

            return single
        head, tail = self.block(block[:1]), self.block(block[1:])
        if self.generation:

            def sequence(ctx):
                if ctx.counter > semantics.MAX_FUNC_CALL:
                    raise _Stop(Status.BUDGET)
                head(ctx)
                tail(ctx)
                ctx.counter += 2

        else:

            def sequence(ctx):
                for _ in range(2):
                    if ctx.counter > semantics.MAX_FUNC_CALL:
                        raise _Stop(Status.BUDGET)
                    ctx.counter += 1
                head(ctx)
                tail(ctx)

        return sequence


def _reference_run(program, vocab, budget):
    body = _RecursiveCompiler(vocab, budget).block(program.body)
    if budget is Budget.GENERATION:
        return body

    def run(ctx):
        if ctx.counter > semantics.MAX_FUNC_CALL:
            raise _Stop(Status.BUDGET)
        ctx.counter += 1
        body(ctx)

    return run


class _RandomWorld:
    """Every perception read is a fresh seeded coin flip; actions never crash."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)

    def act(self, action: int) -> None:
        pass

    def sense(self, percept: int) -> bool:
        return self.rng.random() < 0.5


def _outcome(run, world, max_actions=60):
    """(status, actions, counter) of one run: the counter too, so that budgets are compared exactly."""
    ctx = _Context(world, max_actions)
    try:
        run(ctx)
    except _Stop as stop:
        return stop.status, tuple(ctx.actions), None  # a stopped run's counter is never read
    return Status.OK, tuple(ctx.actions), ctx.counter


@pytest.mark.parametrize("vocab", [KAREL, VIZDOOM], ids=["karel", "vizdoom"])
@settings(max_examples=150, deadline=None)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1), limit=st.sampled_from([3, 10, 30, MAX_FUNC_CALL]))
def test_loop_sequences_count_exactly_as_the_right_nested_ones(vocab, data, seed, limit):
    program = data.draw(programs(vocab))
    with mock.patch.object(semantics, "MAX_FUNC_CALL", limit):
        for budget in Budget:
            new = compile_program(program, vocab, budget)._run
            old = _reference_run(program, vocab, budget)
            assert _outcome(new, _RandomWorld(seed)) == \
                _outcome(old, _RandomWorld(seed)), budget


def test_a_long_sequence_compiles_and_runs_without_recursion():
    from plans_py.dsl.ast import Action, Program

    program = Program((Action("move"),) * 50_000)
    for budget in Budget:
        run = compile_program(program, KAREL, budget)
        assert _outcome(run._run, _RandomWorld(0), max_actions=None)[0] in (Status.OK, Status.BUDGET)
