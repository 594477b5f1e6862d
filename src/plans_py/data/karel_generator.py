"""The demo2program Karel dataset generator, reproduced bit-exactly from a seed (`karel_env/generator.py`).

Three independent `RandomState(seed)` streams, consumed in the original order:

* programs (`generator.py`'s DSL object): one random program per attempt;
* seen initial states (`generator.py`'s state generator): up to 100 trials per attempted program;
* unseen initial states (`append_demonstration.py`, a fresh RNG with the same seed: docs/datasets.md,
  "Quirks of the original"): drawn for accepted programs in id order until 5 valid demonstrations are
  found, no trial limit.

The original ran the unseen pass as a second script over the finished file; since that stream is
used only by accepted programs in id order, drawing it right after each acceptance gives the same
numbers and lets one pass (and one checkpoint) cover everything.

A demonstration is valid iff the program runs without crash or call-budget timeout (generation-time
budget) and has between `min_demo_length` and `max_demo_length` states.
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Iterator
from dataclasses import dataclass

import numpy as np

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_programs import sample_program_tokens
from plans_py.data.karel_states import draw_state, skip_states
from plans_py.data.numpy_draws import WordStream
from plans_py.dsl.analysis import action_count_bounds
from plans_py.dsl.ast import Program
from plans_py.dsl.semantics import Budget, compile_program
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import KAREL
from plans_py.envs.karel import KarelState


@dataclass(frozen=True)
class Demo:
    """A demonstration: the initial state and the actions taken from it (states follow by rollout)."""

    initial: KarelState
    actions: tuple[int, ...]

    @property
    def num_states(self) -> int:
        return len(self.actions) + 1


@dataclass(frozen=True)
class GeneratedProgram:
    index: int
    code: str
    seen: tuple[Demo, ...]
    unseen: tuple[Demo, ...]

    @property
    def num_tokens(self) -> int:
        return len(self.code.split())

    @property
    def id(self) -> str:
        """demo2program's group name `no_{i}_prog_len_{L}_max_s_h_len_{M}`."""
        longest = max(demo.num_states for demo in self.seen)
        return f"no_{self.index}_prog_len_{self.num_tokens}_max_s_h_len_{longest}"


@dataclass
class GeneratorStreams:
    """The three random streams; their state is what a checkpoint must keep."""

    programs: WordStream
    seen_states: WordStream
    unseen_states: WordStream

    @classmethod
    def from_seed(cls, seed: int) -> GeneratorStreams:
        return cls(*(WordStream(np.random.RandomState(seed)) for _ in range(3)))

    def get_state(self) -> dict:
        return {name: getattr(self, name).get_state() for name in ("programs", "seen_states", "unseen_states")}

    def set_state(self, state: dict) -> None:
        for name, value in state.items():
            getattr(self, name).set_state(value)


def collect_demos(
    program: Program,
    stream: WordStream,
    config: KarelDatasetConfig,
    wanted: int,
    max_trials: int | None,
) -> list[Demo]:
    """Draw initial states until `wanted` valid demos are found or `max_trials` states were drawn."""
    min_actions, max_actions = config.min_demo_length - 1, config.max_demo_length - 1
    low, high = action_count_bounds(program.body)
    # A program that can never emit an acceptable number of actions still consumes its trials.
    hopeless = low > max_actions or (high is not None and high < min_actions)
    if hopeless and max_trials is None:
        raise ValueError(f"program can never give a valid demonstration: {program}")
    if hopeless:
        skip_states(stream, max_trials, config.height, config.width, config.wall_prob)
        return []
    compiled = compile_program(program, KAREL, Budget.GENERATION)
    demos: list[Demo] = []
    trials = range(max_trials) if max_trials is not None else itertools.count()
    for _ in trials:
        draw = draw_state(stream, config.height, config.width, config.wall_prob, config.marker_prob)
        # Stopping after max_actions + 1 actions changes nothing: such a run is rejected anyway.
        run = compiled.run(draw.world(), max_actions=max_actions)
        if run.ok and len(run.actions) >= min_actions:
            demos.append(Demo(draw.to_state(), run.actions))
            if len(demos) == wanted:
                break
    return demos


def demos_for(code: str, streams: GeneratorStreams, config: KarelDatasetConfig) -> tuple[list[Demo], list[Demo]] | None:
    """The seen and unseen demos of a candidate program, or None where the original rejects it
    (too few valid seen demos within the trial limit, or all of them too short)."""
    program = parse(code.split(), KAREL)
    seen = collect_demos(
        program, streams.seen_states, config, config.num_demo_per_program, config.max_demo_generation_trial,
    )
    if len(seen) < config.num_demo_per_program:
        return None
    if max(d.num_states for d in seen) < config.min_max_demo_length_for_program:
        return None
    return seen, collect_demos(program, streams.unseen_states, config, config.num_test_demo_per_program, None)


def generate(
    config: KarelDatasetConfig,
    streams: GeneratorStreams | None = None,
    seen_codes: set[str] | None = None,
    start_index: int = 0,
) -> Iterator[GeneratedProgram]:
    """Accepted programs in id order, from `start_index` on (pass the saved streams to resume)."""
    streams = streams or GeneratorStreams.from_seed(config.seed)
    seen_codes = set() if seen_codes is None else seen_codes
    for index in range(start_index, config.num_total):
        while True:
            tokens = sample_program_tokens(
                streams.programs, config.max_program_stmt_depth, config.max_program_nesting_depth
            )
            code = " ".join(tokens)
            if code in seen_codes or len(tokens) > config.max_program_length:
                continue
            demos = demos_for(code, streams, config)
            if demos is None:
                continue
            seen_codes.add(code)
            yield GeneratedProgram(index, code, tuple(demos[0]), tuple(demos[1]))
            break


def candidate_programs(config: KarelDatasetConfig, stream: WordStream,
                       excluded: Collection[str] = ()) -> Iterator[str]:
    """Distinct program strings within the length limit and not in `excluded`, as the program stream gives
    them (parallel mode: each is tried once, by whichever shard it is handed to)."""
    drawn: set[str] = set(excluded)
    while True:
        tokens = sample_program_tokens(stream, config.max_program_stmt_depth, config.max_program_nesting_depth)
        code = " ".join(tokens)
        if code not in drawn and len(tokens) <= config.max_program_length:
            drawn.add(code)
            yield code
