"""Karel and ViZDoom behind one `Dynamics` protocol (reset, step, perceive, render, rollout, close)."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from PIL import Image

from plans_py.dsl.semantics import Crash
from plans_py.envs import BENCHMARK_ENVIRONMENTS, ENVIRONMENTS, benchmark_environment, environment
from plans_py.envs.karel import MOVE, NORTH, PUT_MARKER, TURN_LEFT, KarelState, perceive, rollout, transition
from plans_py.envs.karel_dynamics import KarelDynamics
from plans_py.envs.protocol import Dynamics, NotStarted
from plans_py.envs.vizdoom_dynamics import VizdoomDynamics

PROTOCOL_METHODS = ("reset", "step", "perceive", "render", "rollout", "close")


def room() -> KarelState:
    """5x5, border walls, agent in the centre facing North."""
    walls = tuple(r in (0, 4) or c in (0, 4) for r in range(5) for c in range(5))
    return KarelState(5, 5, walls, (0,) * 25, 2, 2, NORTH)


@pytest.mark.parametrize("cls", [KarelDynamics, VizdoomDynamics])
def test_both_environments_have_the_protocol_with_the_same_signatures(cls):
    assert isinstance(cls(), Dynamics)
    for name in PROTOCOL_METHODS:
        ours = inspect.signature(getattr(cls, name))
        theirs = inspect.signature(getattr(KarelDynamics, name))
        assert list(ours.parameters) == list(theirs.parameters), name


def test_every_environment_gives_dynamics_and_perception_labels():
    for name, env in ENVIRONMENTS.items():
        dynamics = env.dynamics()
        assert isinstance(dynamics, Dynamics) and dynamics.vocab is env.vocab, name
        assert isinstance(env.perception_label((False,) * env.vocab.num_perceptions), str)
    assert environment("karel").perception_label((True,) * 5) == ""
    assert environment("vizdoom").perception_label((True, False, False, False, False, True)) == "see D\naim R"


def test_every_benchmark_runs_in_a_known_environment():
    from plans_py.reproduce.config import ENVS

    assert set(BENCHMARK_ENVIRONMENTS) == set(ENVS)
    assert {benchmark_environment(name) for name in ENVS} == set(ENVIRONMENTS)
    assert benchmark_environment("vizdoom-ifelse") == "vizdoom"
    with pytest.raises(ValueError, match="unknown benchmark 'doom'; expected one of: karel, vizdoom, vizdoom-ifelse"):
        benchmark_environment("doom")


def test_karel_episode_follows_transition_and_perceive():
    dynamics, state = KarelDynamics(), room()
    first = dynamics.reset(state)
    assert np.array_equal(first.observation, state.to_tensor()) and first.perceptions == perceive(state)
    for action in (PUT_MARKER, MOVE, TURN_LEFT):
        state = transition(state, action)
        step = dynamics.step(action)
        assert np.array_equal(step.observation, state.to_tensor())
        assert step.perceptions == perceive(state) == dynamics.perceive()
    assert dynamics.state() == state
    image = dynamics.render()
    assert isinstance(image, Image.Image) and image.size == environment("karel").render_observation(
        state.to_tensor()).size


def test_karel_rollout_is_reset_then_steps_and_leaves_the_episode_at_the_end():
    actions = (PUT_MARKER, MOVE, TURN_LEFT, MOVE)
    dynamics = KarelDynamics()
    trajectory = dynamics.rollout(room(), actions)
    states = rollout(room(), actions)
    assert trajectory.actions == actions and trajectory.num_states == 5
    assert np.array_equal(trajectory.observations, np.stack([s.to_tensor() for s in states]))
    assert np.array_equal(trajectory.perceptions, np.array([perceive(s) for s in states]))
    assert dynamics.state() == states[-1]


def test_karel_step_crashes_where_karel_refuses_and_no_error_mode_turns_around():
    dynamics = KarelDynamics()
    dynamics.reset(room())
    dynamics.step(MOVE)
    with pytest.raises(Crash):
        dynamics.step(MOVE)  # into the north wall
    lenient = KarelDynamics(make_error=False)
    lenient.reset(room())
    lenient.step(MOVE)
    lenient.step(MOVE)
    assert lenient.state().facing == (NORTH + 2) % 4


@pytest.mark.parametrize("cls", [KarelDynamics, VizdoomDynamics])
def test_step_before_reset_and_a_wrong_initial_state_are_clear_errors(cls):
    dynamics = cls()
    for call in (lambda: dynamics.step(0), dynamics.perceive, dynamics.render):
        with pytest.raises(NotStarted, match="call reset"):
            call()
    with pytest.raises(TypeError, match="reset takes a"):
        dynamics.reset("not a state")


def test_vizdoom_episode_matches_the_recorded_rollout():
    from plans_py.envs.vizdoom import DoomGame, engine_problem, sample_init
    from plans_py.envs.vizdoom import rollout as doom_rollout

    problem = engine_problem()
    if problem is not None:
        pytest.skip(f"ViZDoom engine unavailable: {problem}")
    init = sample_init(np.random.RandomState(0))
    actions = (0, 3)  # two actions keep the test to a few seconds
    with DoomGame() as game:
        expected = doom_rollout(game, init, actions)
        with VizdoomDynamics(game) as dynamics:
            first = dynamics.reset(init)
            assert np.array_equal(first.observation, expected.frames[0])
            assert first.perceptions == tuple(expected.perceptions[0])
            step = dynamics.step(actions[0])
            assert np.array_equal(step.observation, expected.frames[1])
            assert dynamics.render().size == (160, 160)
            trajectory = dynamics.rollout(init, actions)
            assert np.array_equal(trajectory.observations, expected.frames)
            assert np.array_equal(trajectory.perceptions, expected.perceptions)
            assert dynamics.perceive() == tuple(expected.perceptions[-1])
        game.reset(init, capture=False)  # a game passed in is left open for its owner
