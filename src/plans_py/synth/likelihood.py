"""How likely demo2program's Karel generator is to have drawn the seen worlds for a program.

The generator keeps a demonstration of a program only where the program, run on a random initial world,
neither crashes nor times out and takes 7 to 19 actions (`plans_py.data.karel_generator.collect_demos`,
from demo2program's `karel_env/generator.py`); it draws worlds until it has 10 such demonstrations.
So the seen worlds of a program are random worlds *restricted to those the program accepts*. Two
programs that both reproduce the k seen demonstrations give those worlds different probabilities:
with q the probability that a random world yields a valid demonstration, each seen world has
probability P(world) / q under the program's restriction, and the k together

    P(seen worlds | program) = prod P(world_i) / q^k        (times P(program accepted), see below)

A program that accepts fewer worlds makes the same evidence more likely (Bayesian concept learning's
size principle): `move move move turnLeft` needs three clear cells ahead, so ten demos of it are far
more likely from it than from `WHILE frontIsClear move; turnLeft`, which accepts nearly any world
and would have needed ten worlds with a wall exactly three cells ahead.

The program prior of `plans prior` (plans_py.synth.prior) is fitted to the *accepted* programs, so it
already holds P(program accepted | program) (the chance of 10 valid demos within 100 draws); what it
lacks is the q^-k. `--choose posterior` (plans_py.synth.choice) therefore ranks candidates by

    log P_prior(program) - k log q(program)

with q estimated on `WORLDS` initial worlds drawn once, from a fixed seed, by the generator's own
sampler (the same worlds for every candidate, so their q are compared on common draws), as
(accepted + 1/2) / (WORLDS + 1) so that no q is 0. Karel only: ViZDoom's worlds need the engine.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_states import draw_state
from plans_py.data.numpy_draws import WordStream
from plans_py.dsl.ast import Program
from plans_py.dsl.semantics import Budget, compile_program
from plans_py.dsl.vocab import KAREL, Vocabulary
from plans_py.envs.karel import KarelState, KarelWorld
from plans_py.tunables import value

WORLDS = value("choose.likelihood_worlds")  # initial worlds q is estimated on: a standard error of about 0.02 on q
WORLD_SEED = 2020  # any fixed seed: the draws only need to be the same for every candidate
ENVIRONMENTS = ("karel",)  # the vocabularies whose generator's acceptance rule is modelled here
# A kept demo has min_demo_length to max_demo_length states, the initial one included: one action fewer.
MIN_ACTIONS = KarelDatasetConfig().min_demo_length - 1
MAX_ACTIONS = KarelDatasetConfig().max_demo_length - 1
UNSEEN = KarelDatasetConfig().num_test_demo_per_program  # the unseen demos execution accuracy replays


@functools.cache
def sample_worlds(count: int = WORLDS, seed: int = WORLD_SEED) -> tuple[KarelState, ...]:
    """`count` initial states drawn as demo2program's Karel generator draws them (dataset defaults)."""
    config = KarelDatasetConfig()
    stream = WordStream(np.random.RandomState(seed))
    return tuple(
        draw_state(stream, config.height, config.width, config.wall_prob, config.marker_prob).to_state()
        for _ in range(count)
    )


Outcomes = tuple[tuple[int, ...] | None, ...]  # per world: the actions of a run that neither crashed nor timed out


def outcomes(program: Program, vocab: Vocabulary = KAREL, worlds: tuple[KarelState, ...] | None = None) -> Outcomes:
    """What `program` does on each of `worlds` (default `sample_worlds()`) under the generation-time budget,
    stopped after the most actions a kept demo has: its actions, or None where it crashes or times out."""
    if vocab.name not in ENVIRONMENTS:
        raise ValueError(f"the acceptance rate is modelled for {', '.join(ENVIRONMENTS)} only, not {vocab.name}")
    worlds = sample_worlds() if worlds is None else worlds
    compiled = compile_program(program, vocab, Budget.GENERATION)
    runs = (compiled.run(KarelWorld.from_state(state), max_actions=MAX_ACTIONS) for state in worlds)
    return tuple(run.actions if run.ok else None for run in runs)


def accepted(runs: Outcomes) -> list[bool]:
    """Per world: whether the generator keeps the run as a demo (no crash, no timeout, 7-19 actions)."""
    return [run is not None and MIN_ACTIONS <= len(run) <= MAX_ACTIONS for run in runs]


def rate(runs: Outcomes) -> float:
    """q from a program's outcomes: the smoothed fraction of worlds it gives a kept demo on."""
    return (sum(accepted(runs)) + 0.5) / (len(runs) + 1)


def acceptance_rate(program: Program, vocab: Vocabulary = KAREL, worlds: tuple[KarelState, ...] | None = None) -> float:
    """q: the smoothed fraction of `worlds` (default `sample_worlds()`) on which `program` gives a demo the
    generator keeps (no crash, no timeout under the generation-time budget, 7-19 actions)."""
    return rate(outcomes(program, vocab, worlds))


def log_likelihood(program: Program, seen: int, vocab: Vocabulary = KAREL) -> float:
    """-k log q: the log-probability of `seen` accepted worlds under `program`, up to the worlds' own
    probability (the same for every candidate)."""
    return -seen * math.log(acceptance_rate(program, vocab))


def agreement(guess: Outcomes, truth: Outcomes, kept: tuple[int, ...] | None = None) -> float:
    """How likely `guess` is to reproduce one unseen demo of `truth`: on the worlds `truth` gives a kept
    demo on (the worlds its unseen demos are drawn from; `kept`, their indices, if already known), the
    smoothed fraction where `guess` does the same actions; 1 where the two do the same everywhere."""
    if guess == truth:
        return 1.0
    kept = kept_worlds(truth) if kept is None else kept
    return (sum(guess[w] == truth[w] for w in kept) + 0.5) / (len(kept) + 1)


def kept_worlds(runs: Outcomes) -> tuple[int, ...]:
    """The indices of the worlds on which the generator keeps the run as a demo."""
    return tuple(w for w, keep in enumerate(accepted(runs)) if keep)
