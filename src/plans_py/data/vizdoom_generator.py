"""demo2program's ViZDoom generator loop (`vizdoom_env/generator.py`) on one engine.

Per attempt: draw 50 initial states (40 seen + 10 unseen) from the state stream; build the program
one top-level statement at a time on the 40 seen worlds, executing each finished statement on all of
them (a fresh call budget each time); run the finished program on the 10 unseen worlds from their
initial states; keep it if no run failed, the program has at most `max_program_length` tokens and
every demonstration has between `min_demo_length` and `max_demo_length` frames.

The original kept 50 engines, one per world. Here one engine serves all worlds: a world is put back
into its current state by replaying its actions from the initial state, which is exact because
episodes are deterministic (envs/vizdoom.py). Runs that exceed the longest allowed demonstration
are cut as soon as that is certain (they would be rejected anyway).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from plans_py.data.defaults import VizdoomDatasetConfig
from plans_py.data.vizdoom_programs import GRAMMARS, StatementSampler
from plans_py.dsl.ast import Program
from plans_py.dsl.semantics import Budget, compile_program
from plans_py.dsl.syntax import to_string, to_tokens
from plans_py.dsl.vocab import VIZDOOM
from plans_py.envs.vizdoom import DoomGame, DoomInit, DoomWorld, Rollout, sample_init


@dataclass(frozen=True)
class GeneratedProgram:
    code: str
    program: Program
    seen: tuple[Rollout, ...]
    unseen: tuple[Rollout, ...]
    attempts: int  # attempts spent on this program, itself included
    statements: tuple[str, ...]  # sampled top-level statements: 'action' (1-3 actions), 'if', 'while', ...

    @property
    def num_tokens(self) -> int:
        return len(self.code.split())


def _run(program: Program, world: DoomWorld, game: DoomGame, max_actions: int) -> bool:
    """Run `program` on `world` (fresh budget); False if it failed or went past `max_actions` in total."""
    world.start(game)
    remaining = max_actions - len(world.actions)
    if remaining < 0:
        return False
    compiled = compile_program(program, VIZDOOM, Budget.EVALUATION)
    return compiled.run(world, max_actions=remaining).ok


def attempt(
    game: DoomGame, config: VizdoomDatasetConfig, states: np.random.RandomState, sampler: StatementSampler
) -> tuple[Program, list[DoomWorld], list[DoomWorld], tuple[str, ...]] | None:
    """One generation attempt; the demonstrations of an accepted program, or None."""
    inits = [sample_init(states) for _ in range(config.num_worlds)]
    seen = [DoomWorld(init) for init in inits[: config.num_demo_per_program]]
    unseen = [DoomWorld(init) for init in inits[config.num_demo_per_program :]]
    max_actions = config.max_demo_length - 1
    for world in seen:
        world.start(game)
    body: list = []
    kinds: list[str] = []
    for _ in range(sampler.num_statements()):
        current = np.array([world.perceptions[-1] for world in seen], dtype=bool)
        statement = sampler.statement(current)
        statements = statement if isinstance(statement, tuple) else (statement,)
        kinds.append("action" if isinstance(statement, tuple) else type(statement).__name__.lower())
        body.extend(statements)
        step = Program(tuple(statements))
        for world in seen:
            if not _run(step, world, game, max_actions):
                return None
    program = Program(tuple(body))
    if len(to_tokens(program)) > config.max_program_length:
        return None
    for world in unseen:
        if not _run(program, world, game, max_actions):
            return None
    for world in seen + unseen:
        if not config.min_demo_length <= len(world.actions) + 1 <= config.max_demo_length:
            return None
    return program, seen, unseen, tuple(kinds)


def generate(
    game: DoomGame, config: VizdoomDatasetConfig, states: np.random.RandomState, programs: np.random.RandomState,
    count: int,
) -> Iterator[GeneratedProgram]:
    """`count` accepted programs from the two random streams (states, programs)."""
    sampler = StatementSampler(GRAMMARS[config.variant], programs)
    made, attempts = 0, 0
    while made < count:
        attempts += 1
        result = attempt(game, config, states, sampler)
        if result is None:
            continue
        program, seen, unseen, kinds = result
        yield GeneratedProgram(
            to_string(program), program,
            tuple(w.to_rollout() for w in seen), tuple(w.to_rollout() for w in unseen), attempts, kinds,
        )
        made, attempts = made + 1, 0


def init_key(inits: list[DoomInit]) -> tuple:
    return tuple(init.groups() for init in inits)
