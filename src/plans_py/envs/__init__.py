"""Environments behind one protocol; `environment(name)` looks one up."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from PIL import Image

from plans_py.dsl.vocab import KAREL, VIZDOOM, Vocabulary
from plans_py.envs.protocol import Dynamics, Environment, Step, Trajectory

# Each environment's modules are imported when first used, so that using one loads nothing of the other.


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

    def perception_label(self, vector: Sequence[bool]) -> str:
        """Nothing: a Karel picture shows the walls and markers its perceptions are read from."""
        return ""

    def dynamics(self, make_error: bool = True) -> Dynamics:
        from plans_py.envs.karel_dynamics import KarelDynamics

        return KarelDynamics(make_error)


@dataclass(frozen=True)
class VizdoomEnvironment:
    """ViZDoom: observations are 80x80 RGB frames (uint8, or int16 in the published files)."""

    name: str = "vizdoom"
    vocab: Vocabulary = VIZDOOM
    scale: int = 2  # rendered frames are enlarged so that the labels under them fit

    def render_observation(self, observation: np.ndarray) -> Image.Image:
        from plans_py.envs.vizdoom_dynamics import render_frame

        return render_frame(observation, self.scale)

    def describe_observation(self, observation: np.ndarray) -> str:
        frame = np.asarray(observation)
        mean = ", ".join(f"{v:.0f}" for v in frame.reshape(-1, frame.shape[-1]).mean(axis=0))
        return f"{frame.shape[0]}x{frame.shape[1]} RGB frame (mean colour {mean}); use --out to see it"

    def perception_label(self, vector: Sequence[bool]) -> str:
        """Which monsters are visible / in the crosshair, e.g. 'see D H R' and 'aim H' (a frame does not
        show the labels buffer they are read from)."""
        short = ("D", "H", "R")
        there = " ".join(s for s, v in zip(short, vector[:3], strict=True) if v) or "-"
        target = " ".join(s for s, v in zip(short, vector[3:], strict=True) if v) or "-"
        return f"see {there}\naim {target}"

    def dynamics(self) -> Dynamics:
        from plans_py.envs.vizdoom_dynamics import VizdoomDynamics

        return VizdoomDynamics()


ENVIRONMENTS: dict[str, Environment] = {"karel": KarelEnvironment(), "vizdoom": VizdoomEnvironment()}


# The environment (world, frames, dynamics) each benchmark runs in: the if-else benchmark is ViZDoom's
# world with another program generator (demo2program's `vizdoom_env/generate_dataset.sh`).
BENCHMARK_ENVIRONMENTS: dict[str, str] = {"karel": "karel", "vizdoom": "vizdoom", "vizdoom-ifelse": "vizdoom"}


def benchmark_environment(benchmark: str) -> str:
    """The name in ENVIRONMENTS of the world `benchmark` runs in."""
    try:
        return BENCHMARK_ENVIRONMENTS[benchmark]
    except KeyError:
        known = ", ".join(BENCHMARK_ENVIRONMENTS)
        raise ValueError(f"unknown benchmark {benchmark!r}; expected one of: {known}") from None


def environment(name: str) -> Environment:
    try:
        return ENVIRONMENTS[name]
    except KeyError:
        raise ValueError(f"unknown environment {name!r}; expected one of: {', '.join(ENVIRONMENTS)}") from None


__all__ = [
    "BENCHMARK_ENVIRONMENTS", "ENVIRONMENTS", "Dynamics", "Environment", "KarelEnvironment", "Step", "Trajectory",
    "VizdoomEnvironment", "benchmark_environment", "environment",
]
