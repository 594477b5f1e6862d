"""The protocols every environment implements (Gymnasium-like, but for recorded demonstrations).

Two layers, as in Gymnasium, where an `Env` runs an episode and its spaces describe what it emits:

* `Environment`: what datasets, the network and `plans show` need without running anything: the
  vocabulary, a picture and a text of a stored observation, a label for a perception vector, and
  `dynamics()`, a fresh `Dynamics` to run episodes with.
* `Dynamics`: an episode, Gymnasium's `Env` reduced to what demonstrations have. `reset(initial)`
  starts from a given initial state (Karel: a `KarelState`; ViZDoom: a `DoomInit`) instead of a seed,
  because demo2program datasets store initial states, not seeds; `step(action)` does one action (an
  index into `vocab.actions`) and returns the new state's `Step`; there is no reward and no
  termination (a demonstration ends when its program does). `perceive()` and `render()` read the
  current state; `rollout(initial, actions)` records a whole demonstration; `close()` frees what it
  holds (ViZDoom: the engine).

The DSL interpreter needs neither: it drives the much smaller `World` (act, sense) of
plans_py.dsl.world, which `KarelWorld` and `DoomWorld` implement.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from PIL import Image

from plans_py.dsl.vocab import Vocabulary


@dataclass(frozen=True)
class Step:
    """One state of an episode: what a dataset stores for it (`s_h`) and its perception vector."""

    observation: np.ndarray  # Karel: [H, W, 16] bool; ViZDoom: [80, 80, 3] uint8
    perceptions: tuple[bool, ...]  # in the order of `vocab.perceptions`


@dataclass(frozen=True)
class Trajectory:
    """A recorded demonstration: n actions, n + 1 observations and perception vectors."""

    actions: tuple[int, ...]
    observations: np.ndarray  # [n + 1, ...] as `Step.observation`
    perceptions: np.ndarray  # [n + 1, P] bool

    @property
    def num_states(self) -> int:
        return len(self.actions) + 1


@runtime_checkable
class Dynamics(Protocol):
    """An episode of an environment, from a given initial state."""

    vocab: Vocabulary

    def reset(self, initial: Any) -> Step:
        """Start an episode in `initial` (the environment's initial-state type); its first state."""
        ...

    def step(self, action: int) -> Step:
        """Do `action` (an index into `vocab.actions`); the state after it. Raises `Crash` where the
        environment refuses the action (Karel with make_error) and RuntimeError before `reset`."""
        ...

    def perceive(self) -> tuple[bool, ...]:
        """The perception vector of the current state."""
        ...

    def render(self) -> Image.Image:
        """A picture of the current state."""
        ...

    def rollout(self, initial: Any, actions: Sequence[int]) -> Trajectory:
        """`reset(initial)` then every action: the whole demonstration."""
        ...

    def close(self) -> None: ...


class Environment(Protocol):
    name: str
    vocab: Vocabulary

    def render_observation(self, observation: np.ndarray) -> Image.Image:
        """A picture of one stored observation (one entry of `s_h`)."""
        ...

    def describe_observation(self, observation: np.ndarray) -> str:
        """A short text form of one stored observation, for terminals."""
        ...

    def perception_label(self, vector: Sequence[bool]) -> str:
        """What a picture of the state does not show of its perceptions ("" when it shows them all)."""
        ...

    def dynamics(self) -> Dynamics:
        """A fresh episode runner (close it when done; ViZDoom's holds an engine)."""
        ...


class NotStarted(RuntimeError):
    """`step`, `perceive` or `render` was called before `reset`."""

    def __init__(self, env: str) -> None:
        super().__init__(f"{env}: call reset(initial) before step / perceive / render")


__all__ = ["Dynamics", "Environment", "NotStarted", "Step", "Trajectory"]
