"""Environments behind one protocol; `environment(name)` looks one up."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image

from plans_py.dsl.vocab import KAREL, VIZDOOM, Vocabulary
from plans_py.envs.protocol import Environment


@dataclass(frozen=True)
class KarelEnvironment:
    name: str = "karel"
    vocab: Vocabulary = KAREL

    def render_observation(self, observation: np.ndarray) -> Image.Image:
        from plans_py.envs.karel import from_tensor
        from plans_py.envs.karel_render import render_state

        return render_state(from_tensor(observation))

    def describe_observation(self, observation: np.ndarray) -> str:
        from plans_py.envs.karel import from_tensor, render_text

        return render_text(from_tensor(observation))


@dataclass(frozen=True)
class VizdoomEnvironment:
    """ViZDoom: observations are 80x80 RGB frames (uint8, or int16 in the published files)."""

    name: str = "vizdoom"
    vocab: Vocabulary = VIZDOOM
    scale: int = 2  # rendered frames are enlarged so that the labels under them fit

    def render_observation(self, observation: np.ndarray) -> Image.Image:
        frame = np.clip(np.asarray(observation), 0, 255).astype(np.uint8)
        if frame.ndim != 3 or frame.shape[-1] != 3:
            raise ValueError(f"a ViZDoom observation is an [H, W, 3] RGB frame, got shape {list(frame.shape)}")
        image = Image.fromarray(frame, "RGB")
        return image.resize((image.width * self.scale, image.height * self.scale), Image.NEAREST)

    def describe_observation(self, observation: np.ndarray) -> str:
        frame = np.asarray(observation)
        mean = ", ".join(f"{v:.0f}" for v in frame.reshape(-1, frame.shape[-1]).mean(axis=0))
        return f"{frame.shape[0]}x{frame.shape[1]} RGB frame (mean colour {mean}); use --out to see it"

    def perception_label(self, vector) -> str:
        """Which monsters are visible / in the crosshair, e.g. 'see D H R' and 'aim H'."""
        short = ("D", "H", "R")
        there = " ".join(s for s, v in zip(short, vector[:3], strict=True) if v) or "-"
        target = " ".join(s for s, v in zip(short, vector[3:], strict=True) if v) or "-"
        return f"see {there}\naim {target}"


ENVIRONMENTS: dict[str, Environment] = {"karel": KarelEnvironment(), "vizdoom": VizdoomEnvironment()}


def environment(name: str) -> Environment:
    try:
        return ENVIRONMENTS[name]
    except KeyError:
        raise ValueError(f"unknown environment {name!r}; expected one of: {', '.join(ENVIRONMENTS)}") from None


__all__ = ["ENVIRONMENTS", "Environment", "KarelEnvironment", "VizdoomEnvironment", "environment"]
