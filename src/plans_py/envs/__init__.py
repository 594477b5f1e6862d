"""Environments behind one protocol; `environment(name)` looks one up."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image

from plans_py.dsl.vocab import KAREL, Vocabulary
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


ENVIRONMENTS: dict[str, Environment] = {"karel": KarelEnvironment()}


def environment(name: str) -> Environment:
    try:
        return ENVIRONMENTS[name]
    except KeyError:
        raise ValueError(f"unknown environment {name!r}; expected one of: {', '.join(ENVIRONMENTS)}") from None


__all__ = ["ENVIRONMENTS", "Environment", "KarelEnvironment", "environment"]
