"""How much of each ViZDoom perception the network's 80x80 frame can show.

A perception is computed from the engine's labels buffer at 160x120 (`vizdoom.perceive`): ISTHERE m
is true when monster m has at least one drawn pixel; INTARGET m when the screen centre lies strictly
inside the bounding box of m's drawn pixels. The network sees the screen averaged to 80x80: each of
its pixels mixes 2 columns x 1.5 rows of the screen, i.e. 3 screen pixels. So some tokens are beyond
any reader of the frame:

* ISTHERE true from at most `FAINT_PIXELS` drawn pixels: less than one frame pixel's worth of monster,
  blended with the background around it;
* INTARGET (true or false) whose box margin (`box_margin`) is within `EDGE_PIXELS` of 0: the box
  edge lies on the centre's own column or row pair, which the frame holds only averaged with a
  neighbour, so inside and outside differ by half a frame pixel's blend.

Both are limits of resolution, not proofs of blindness: half a pixel's blend is still a change of colour
that a network may learn to see. `visibility(labels)` measures a state and `token_buckets` sorts its
six tokens; benchmarks/vizdoom_ceiling.py counts them over a split, gives the exact-demo fraction left
to a reader that misses the faint tokens (and, at the resolution limit, the edge ones too), and breaks
a network's errors down by bucket, which says how far the limit binds in practice.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from plans_py.envs.vizdoom import MONSTERS, SCREEN_CENTRE, Label

FAINT_PIXELS = 2  # one 80x80 pixel averages 3 screen pixels: fewer drawn pixels than that are a smudge
EDGE_PIXELS = 1  # margins -1, 0, 1: the deciding column or row shares a frame pixel with a neighbour
NO_BOX = None  # the monster has no drawn pixel: INTARGET is false and plain to see


@dataclass(frozen=True)
class Visibility:
    """One state, per monster in `MONSTERS` order."""

    pixels: tuple[int, ...]  # drawn pixels of the monster class at 160x120 (all its live labels)
    margins: tuple[int | None, ...]  # signed screen-pixel distance of the centre from the box edge, or None

    def __post_init__(self) -> None:
        if len(self.pixels) != len(MONSTERS) or len(self.margins) != len(MONSTERS):
            raise ValueError(f"expected {len(MONSTERS)} pixel counts and margins, got {self.pixels}, {self.margins}")


def box_margin(label: Label, centre: tuple[int, int] = SCREEN_CENTRE) -> int:
    """How far (screen pixels, Chebyshev) the centre is inside the box: > 0 inside, <= 0 outside.

    `perceive` counts the centre inside when x < cx < x + width and y < cy < y + height, so the margin
    is the smallest of cx - x, x + width - cx, cy - y, y + height - cy (each > 0 exactly when inside)."""
    cx, cy = centre
    return min(cx - label.x, label.x + label.width - cx, cy - label.y, label.y + label.height - cy)


def visibility(labels: Sequence[Label]) -> Visibility:
    """Pixel counts and box margins of the three monster classes in one state's labels.

    The margin of a class is that of its box nearest to deciding INTARGET the other way: the largest
    margin when some box holds the centre (the token is true), else the one closest to holding it."""
    pixels, margins = [], []
    for monster in MONSTERS:
        mine = [label for label in labels if label.name == monster]
        pixels.append(sum(label.pixels for label in mine))
        margins.append(max((box_margin(label) for label in mine), default=NO_BOX))
    return Visibility(tuple(pixels), tuple(margins))


# Buckets of one token, from hardest to plainest.
FAINT, EDGE, SMALL, PLAIN = "faint", "edge", "small", "plain"
BUCKETS = (FAINT, EDGE, SMALL, PLAIN)
SMALL_PIXELS = 12  # a monster of at most 4 frame pixels: readable, but a detail
SMALL_MARGIN = 4  # the edge within about 2 frame pixels of the centre


def token_buckets(state: Visibility) -> tuple[str, ...]:
    """The bucket of each of the six tokens [ISTHERE D, H, R, INTARGET D, H, R] of one state."""
    there = []
    for pixels in state.pixels:
        if pixels == 0:
            there.append(PLAIN)  # nothing drawn: false, and nothing to see
        elif pixels <= FAINT_PIXELS:
            there.append(FAINT)
        else:
            there.append(SMALL if pixels <= SMALL_PIXELS else PLAIN)
    target = []
    for margin in state.margins:
        if margin is NO_BOX:
            target.append(PLAIN)
        elif abs(margin) <= EDGE_PIXELS:
            target.append(EDGE)
        else:
            target.append(SMALL if abs(margin) <= SMALL_MARGIN else PLAIN)
    return tuple(there + target)
