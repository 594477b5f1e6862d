"""The small protocol every environment implements (Gymnasium-like, but for recorded demos).

The DSL interpreter only needs `World.act` / `World.sense` (plans_py.dsl.semantics); datasets, the
network and `plans show` need the rest: the vocabulary, the network's observation of a state, and a
picture of a stored observation.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from PIL import Image

from plans_py.dsl.vocab import Vocabulary


class Environment(Protocol):
    name: str
    vocab: Vocabulary

    def render_observation(self, observation: np.ndarray) -> Image.Image:
        """A picture of one stored observation (one entry of `s_h`)."""
        ...

    def describe_observation(self, observation: np.ndarray) -> str:
        """A short text form of one stored observation, for terminals."""
        ...
