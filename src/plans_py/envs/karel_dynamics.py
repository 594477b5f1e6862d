"""Karel behind the `Dynamics` protocol (envs/protocol.py): episodes of `KarelWorld`, the one implementation
of Karel's semantics (envs/karel.py)."""

from __future__ import annotations

from collections.abc import Sequence

from PIL import Image

from plans_py.dsl.vocab import KAREL, Vocabulary
from plans_py.envs.karel import KarelState, KarelWorld, rollout_tensors
from plans_py.envs.protocol import NotStarted, Step, Trajectory


class KarelDynamics:
    """Episodes in the Karel grid. `make_error=False` is demo2program's 'no_error' mode (`karel_env/karel.py`):
    bumping into a wall turns the agent around and impossible pick/put do nothing instead of `Crash`."""

    vocab: Vocabulary = KAREL

    def __init__(self, make_error: bool = True) -> None:
        self.make_error = make_error
        self._world: KarelWorld | None = None

    def _started(self) -> KarelWorld:
        if self._world is None:
            raise NotStarted("karel")
        return self._world

    def _current(self) -> Step:
        world = self._started()
        return Step(world.state().to_tensor(), world.perception_vector())

    def reset(self, initial: KarelState) -> Step:
        if not isinstance(initial, KarelState):
            raise TypeError(f"karel: reset takes a KarelState, got {type(initial).__name__}")
        self._world = KarelWorld.from_state(initial, self.make_error)
        return self._current()

    def step(self, action: int) -> Step:
        self._started().act(int(action))
        return self._current()

    def perceive(self) -> tuple[bool, ...]:
        return self._started().perception_vector()

    def state(self) -> KarelState:
        """The current state (Karel's states are small values; ViZDoom's live in the engine)."""
        return self._started().state()

    def render(self) -> Image.Image:
        from plans_py.envs.karel_render import render_state

        return render_state(self.state())

    def rollout(self, initial: KarelState, actions: Sequence[int]) -> Trajectory:
        # The tensors come from the in-place writer the datasets use (the same values as reset + step,
        # tests/test_env_protocol.py); the episode is then left at the last state, as after the steps.
        observations, perceptions = rollout_tensors(initial, actions, self.make_error)
        self.reset(initial)
        world = self._started()
        for action in actions:
            world.act(int(action))
        return Trajectory(tuple(int(a) for a in actions), observations, perceptions)

    def close(self) -> None:
        self._world = None


__all__ = ["KarelDynamics"]
