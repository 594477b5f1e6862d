"""ViZDoom behind the `Dynamics` protocol (envs/protocol.py): episodes in one headless engine (`DoomGame`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image

from plans_py.dsl.vocab import VIZDOOM, Vocabulary
from plans_py.envs.protocol import NotStarted, Step, Trajectory
from plans_py.envs.vizdoom import DoomGame, DoomInit, Observation

RENDER_SCALE = 2  # rendered frames are enlarged so that the labels under them fit


def render_frame(frame: np.ndarray, scale: int = RENDER_SCALE) -> Image.Image:
    """A picture of an 80x80 RGB frame (uint8, or int16 in the published files), enlarged `scale` times."""
    frame = np.clip(np.asarray(frame), 0, 255).astype(np.uint8)
    if frame.ndim != 3 or frame.shape[-1] != 3:
        raise ValueError(f"a ViZDoom observation is an [H, W, 3] RGB frame, got shape {list(frame.shape)}")
    image = Image.fromarray(frame, "RGB")
    return image.resize((image.width * scale, image.height * scale), Image.NEAREST)


class VizdoomDynamics:
    """Episodes in a ViZDoom engine: `game` if given (left open by `close`), else one started at the first
    `reset` or `rollout` and closed by `close`. Raises `EngineUnavailable` where the engine cannot run."""

    vocab: Vocabulary = VIZDOOM

    def __init__(self, game: DoomGame | None = None) -> None:
        self._game = game
        self._owned = game is None
        self._last: Observation | None = None

    def _engine(self) -> DoomGame:
        if self._game is None:
            self._game = DoomGame()
        return self._game

    def _started(self) -> Observation:
        if self._last is None:
            raise NotStarted("vizdoom")
        return self._last

    def reset(self, initial: DoomInit) -> Step:
        if not isinstance(initial, DoomInit):
            raise TypeError(f"vizdoom: reset takes a DoomInit, got {type(initial).__name__}")
        self._last = self._engine().reset(initial)
        return Step(self._last.frame, self._last.perceptions)

    def step(self, action: int) -> Step:
        self._started()
        self._last = self._engine().step(int(action))
        return Step(self._last.frame, self._last.perceptions)

    def perceive(self) -> tuple[bool, ...]:
        return self._started().perceptions

    def render(self) -> Image.Image:
        return render_frame(self._started().frame)

    def rollout(self, initial: DoomInit, actions: Sequence[int]) -> Trajectory:
        steps = [self.reset(initial)] + [self.step(int(a)) for a in actions]
        return Trajectory(
            tuple(int(a) for a in actions), np.stack([s.observation for s in steps]),
            np.array([s.perceptions for s in steps], dtype=bool),
        )

    def close(self) -> None:
        if self._owned and self._game is not None:
            self._game.close()
            self._game = None
        self._last = None

    def __enter__(self) -> VizdoomDynamics:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["RENDER_SCALE", "VizdoomDynamics", "render_frame"]
