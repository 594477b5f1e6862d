"""Symmetry augmentation of training batches: Karel's eight grid symmetries, ViZDoom's mirror image.

Karel's rules do not care which way the grid is turned: rotating a world, together with the agent's
facing, maps every legal step to a legal step and leaves every perception unchanged (front, left and
right are relative to the agent). Mirroring the grid left-right also keeps the rules, but swaps left
and right: turnLeft <-> turnRight and leftIsClear <-> rightIsClear. So each training demonstration
can be shown in any of the 8 orientations of the square (the dihedral group D4) with its labels
relabelled accordingly, an 8x larger training set of demonstrations that are just as real.

tests/test_augment.py checks this against the environment itself: for random worlds and actions,
perceive(T(s)) == T(perceive(s)) and transition(T(s), T(a)) == T(transition(s, a)).

Frames are channels last, [..., H, W, C] with Karel's channel layout (envs/karel.py): facing
North/East/South/West in channels 0-3. Row 0 is north.

ViZDoom (`augment = "mirror"`): a first-person view mirrored left-right is the view of the mirrored
room, in which every step mirrors too: MOVE_LEFT <-> MOVE_RIGHT, TURN_LEFT <-> TURN_RIGHT, the rest
unchanged. The six perceptions do not change: a monster in view stays in view, and INTARGET asks
whether the screen centre column lies strictly inside the monster's box, which mirroring about that
centre keeps. Only the 3-D view is mirrored, not the status bar below it (its digits and face would
read backwards, a picture the network never meets at test time).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch

from plans_py.data.loader import IGNORE
from plans_py.dsl.vocab import KAREL, VIZDOOM
from plans_py.envs.karel import EAST, NORTH, SOUTH, TURN_LEFT, TURN_RIGHT, WEST

AUGMENTATIONS = ("none", "dihedral", "mirror")
AUGMENTATION_ENVS = {"dihedral": "karel", "mirror": "vizdoom"}
NUM_SYMMETRIES = 8  # 4 rotations x {as is, mirrored}

LEFT_IS_CLEAR, RIGHT_IS_CLEAR = KAREL.perceptions.index(("leftIsClear",)), KAREL.perceptions.index(("rightIsClear",))


@dataclass(frozen=True)
class Symmetry:
    """Mirror the columns (if `mirror`), then rotate a quarter turn counter-clockwise `quarter_turns` times."""

    quarter_turns: int  # 0..3
    mirror: bool

    def facing(self, facing: int) -> int:
        """Where an agent facing `facing` faces after the transform."""
        if self.mirror and facing in (EAST, WEST):
            facing = EAST + WEST - facing
        # A counter-clockwise quarter turn takes North to West, East to North, and so on.
        return (facing - self.quarter_turns) % 4

    def action(self, action: int) -> int:
        if self.mirror and action in (TURN_LEFT, TURN_RIGHT):
            return TURN_LEFT + TURN_RIGHT - action
        return action

    def frames(self, frames: torch.Tensor) -> torch.Tensor:
        """[..., H, W, C] Karel frames, transformed (square grids only when turning)."""
        height, width = frames.shape[-3], frames.shape[-2]
        if self.quarter_turns % 2 and height != width:
            raise ValueError(f"a quarter turn needs a square grid, got {height}x{width}")
        if self.mirror:
            frames = frames.flip(-2)
        if self.quarter_turns:
            frames = torch.rot90(frames, self.quarter_turns, dims=(-3, -2))
        # New facing channel f holds the old channel that maps to f.
        source = [0, 0, 0, 0]
        for old in (NORTH, EAST, SOUTH, WEST):
            source[self.facing(old)] = old
        order = torch.tensor(source + list(range(4, frames.shape[-1])), device=frames.device)
        return frames.index_select(-1, order)

    def actions(self, actions: torch.Tensor) -> torch.Tensor:
        """Action targets (IGNORE and the end token pass through)."""
        if not self.mirror:
            return actions
        swapped = actions.clone()
        swapped[actions == TURN_LEFT] = TURN_RIGHT
        swapped[actions == TURN_RIGHT] = TURN_LEFT
        return swapped

    def perceptions(self, perceptions: torch.Tensor) -> torch.Tensor:
        """Perception targets [..., P] (IGNORE passes through)."""
        if not self.mirror:
            return perceptions
        swapped = perceptions.clone()
        swapped[..., LEFT_IS_CLEAR] = perceptions[..., RIGHT_IS_CLEAR]
        swapped[..., RIGHT_IS_CLEAR] = perceptions[..., LEFT_IS_CLEAR]
        return swapped


SYMMETRIES = tuple(Symmetry(turns, mirror) for mirror in (False, True) for turns in range(4))


def check_augmentation(name: str, env: str) -> None:
    if name not in AUGMENTATIONS:
        raise ValueError(f"augment is {name!r}; expected one of {', '.join(AUGMENTATIONS)}")
    if name in AUGMENTATION_ENVS and env != AUGMENTATION_ENVS[name]:
        raise ValueError(f"augment {name!r} is for {AUGMENTATION_ENVS[name]} frames; this dataset is {env}")


def augment(
    name: str, rng: np.random.Generator, frames: torch.Tensor, actions: torch.Tensor, perceptions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The batch under augmentation `name`, each demonstration's transform drawn from the step's `rng`."""
    if name == "none":
        return frames, actions, perceptions
    if name == "dihedral":
        return augment_batch(rng.integers(NUM_SYMMETRIES, size=len(frames)), frames, actions, perceptions)
    if name == "mirror":
        return mirror_batch(rng.integers(2, size=len(frames)).astype(bool), frames, actions, perceptions)
    raise ValueError(f"augment is {name!r}; expected one of {', '.join(AUGMENTATIONS)}")


# ViZDoom's 160x120 screen shows the full status bar in its bottom 32 of 200 virtual rows (19.2 screen
# rows); in the 80x80 frames it covers rows 67.2 and below, so rows 0-66 are the 3-D view.
VIZDOOM_VIEW_ROWS = 67
MIRRORED_ACTIONS = {"MOVE_LEFT": "MOVE_RIGHT", "MOVE_RIGHT": "MOVE_LEFT", "TURN_LEFT": "TURN_RIGHT",
                    "TURN_RIGHT": "TURN_LEFT"}


def mirror_action_table(num_actions: int) -> torch.Tensor:
    """The image of every action index below `num_actions` under the mirror (<e> and beyond stay)."""
    names = VIZDOOM.actions
    return torch.tensor([
        names.index(MIRRORED_ACTIONS.get(names[a], names[a])) if a < len(names) else a for a in range(num_actions)
    ])


def mirror_batch(
    mirrored: np.ndarray, frames: torch.Tensor, actions: torch.Tensor, perceptions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """ViZDoom demonstration i with its view mirrored left-right where `mirrored[i]`: frames [N, T, H, W, C]."""
    flags = torch.from_numpy(np.asarray(mirrored, dtype=bool)).to(frames.device)
    if not bool(flags.any()):
        return frames, actions, perceptions
    frames = frames.clone()
    view = frames[flags, :, :VIZDOOM_VIEW_ROWS]
    frames[flags, :, :VIZDOOM_VIEW_ROWS] = view.flip(-2)
    table = mirror_action_table(1 + int(actions.max())).to(actions.device)
    mapped = torch.where(actions != IGNORE, table[actions.clamp(min=0)], actions)
    actions = torch.where(flags[:, None], mapped, actions)
    return frames, actions, perceptions


def augment_batch(
    choices: np.ndarray, frames: torch.Tensor, actions: torch.Tensor, perceptions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Demonstration i shown under SYMMETRIES[choices[i]]: frames [N, T, H, W, C], targets [N, T(, P)].

    Each symmetry only moves values around, so it is applied as one gather per tensor: a permutation
    of the H*W*C frame entries, a table of actions, a permutation of the perceptions."""
    n, steps, height, width, channels = frames.shape
    device = frames.device
    entries, table, order = (
        t.to(device) for t in gather_tables(height, width, channels, 1 + max(TURN_RIGHT, int(actions.max())),
                                            perceptions.shape[-1])
    )
    chosen = torch.from_numpy(np.asarray(choices, dtype=np.int64)).to(device)
    index = entries[chosen][:, None, :].expand(n, steps, -1)
    frames = frames.flatten(2).gather(2, index).view(n, steps, height, width, channels)
    mapped = table[chosen[:, None].expand_as(actions), actions.clamp(min=0)]
    actions = torch.where(actions != IGNORE, mapped, actions)
    perceptions = perceptions.gather(2, order[chosen][:, None, :].expand_as(perceptions))
    return frames, actions, perceptions


@functools.lru_cache(maxsize=16)
def gather_tables(
    height: int, width: int, channels: int, num_actions: int, num_perceptions: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """For all 8 symmetries at once (built once per shape, not per step): the frame-entry permutations
    [8, H*W*C], the action tables [8, num_actions] and the perception orders [8, P]."""
    return (
        torch.stack([torch.from_numpy(frame_permutation(s, height, width, channels)) for s in SYMMETRIES]),
        torch.stack([action_table(s, num_actions) for s in SYMMETRIES]),
        torch.stack([perception_order(s, num_perceptions) for s in SYMMETRIES]),
    )


def frame_permutation(symmetry: Symmetry, height: int, width: int, channels: int) -> np.ndarray:
    """p such that transformed.flatten() == frame.flatten()[p]: the symmetry applied to entry numbers."""
    numbers = torch.arange(height * width * channels).view(height, width, channels)
    return symmetry.frames(numbers).flatten().numpy()


def action_table(symmetry: Symmetry, size: int) -> torch.Tensor:
    """The image of every action index below `size` (indices past Karel's actions, e.g. <e>, stay)."""
    return torch.tensor([symmetry.action(a) for a in range(size)])


def perception_order(symmetry: Symmetry, size: int) -> torch.Tensor:
    """q such that the transformed perception vector is vector[q]."""
    return symmetry.perceptions(torch.arange(size))
