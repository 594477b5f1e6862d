"""demo2program's random Karel initial state (`karel_env/generator.py`
`generate_single_state`), bit-exact.

Draw order, all from one `RandomState`:

1. `rand(h, w)`: a cell is a wall iff its uniform > 1 - wall_prob; then the border is forced to wall;
2. agent: repeat `y = randint(0, h)`, `x = randint(0, w)` until (y, x) is not a wall, then the facing
   `randint(0, 4)` (drawn on the accepted try only);
3. `rand(h, w)`: one marker iff the uniform > 1 - marker_prob and the cell is not a wall.

The generator draws about a thousand states per accepted program and a program usually looks at a
handful of cells, so `draw_state` consumes the words in that order but decodes a cell's uniform only
when someone reads it (`LazyWalls`, `LazyMarkers`); `StateDraw.to_state` materialises the state.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

from plans_py.data.numpy_draws import WordStream
from plans_py.envs.karel import KarelState, KarelWorld

_TWO_26 = 67108864.0
_TWO_53 = 9007199254740992.0


class LazyWalls:
    """Wall flags of one drawn state, decoded on demand from the words the draw consumed."""

    __slots__ = ("words", "base", "threshold", "border")

    def __init__(self, words: memoryview, base: int, threshold: float, border: tuple[bool, ...]) -> None:
        # Holding the memoryview keeps these words valid after the stream refills its buffer.
        self.words, self.base, self.threshold, self.border = words, base, threshold, border

    def __len__(self) -> int:
        return len(self.border)

    def __getitem__(self, cell: int) -> bool:
        if self.border[cell]:
            return True
        a, b = self.words[self.base + 2 * cell], self.words[self.base + 2 * cell + 1]
        return ((a >> 5) * _TWO_26 + (b >> 6)) / _TWO_53 > self.threshold


class LazyMarkers:
    """Initial marker counts (0 or 1) of one drawn state, decoded on demand."""

    __slots__ = ("words", "base", "threshold", "walls")

    def __init__(self, words: memoryview, base: int, threshold: float, walls: LazyWalls) -> None:
        self.words, self.base, self.threshold, self.walls = words, base, threshold, walls

    def __len__(self) -> int:
        return len(self.walls)

    def __getitem__(self, cell: int) -> int:
        if self.walls[cell]:
            return 0
        a, b = self.words[self.base + 2 * cell], self.words[self.base + 2 * cell + 1]
        return int(((a >> 5) * _TWO_26 + (b >> 6)) / _TWO_53 > self.threshold)


class StateDraw(NamedTuple):
    """One drawn initial state, still lazy (a NamedTuple: the generator makes ~30 million)."""

    height: int
    width: int
    walls: LazyWalls
    markers: LazyMarkers
    row: int
    col: int
    facing: int

    def world(self) -> KarelWorld:
        return KarelWorld(self.height, self.width, self.walls, self.markers, self.row, self.col, self.facing)

    def to_state(self) -> KarelState:
        cells = self.height * self.width
        return KarelState(
            self.height, self.width, tuple(self.walls[c] for c in range(cells)),
            tuple(self.markers[c] for c in range(cells)), self.row, self.col, self.facing,
        )


@functools.cache
def _border(height: int, width: int) -> tuple[bool, ...]:
    return tuple(
        row in (0, height - 1) or col in (0, width - 1) for row in range(height) for col in range(width)
    )


def draw_state(
    stream: WordStream, height: int = 8, width: int = 8, wall_prob: float = 0.1, marker_prob: float = 0.1
) -> StateDraw:
    """Consume one `generate_single_state` worth of words and return the (lazy) state."""
    cells = height * width
    stream.reserve(2 * cells + 64)
    walls = LazyWalls(stream.view, stream.pos, 1 - wall_prob, _border(height, width))
    stream.pos += 2 * cells
    if height == width == 8:
        # Fast path of randint(0, 8): a power-of-two range takes the low 3 bits of one word.
        view = stream.view
        while True:
            if stream.pos + 2 > len(stream.words):
                stream.reserve(64)
                view = stream.view
            row, col = view[stream.pos] & 7, view[stream.pos + 1] & 7
            stream.pos += 2
            if not walls[row * 8 + col]:
                break
    else:
        while True:
            row = stream.randint(height)
            col = stream.randint(width)
            if not walls[row * width + col]:
                break
    facing = stream.randint(4)
    stream.reserve(2 * cells)
    markers = LazyMarkers(stream.view, stream.pos, 1 - marker_prob, walls)
    stream.pos += 2 * cells
    return StateDraw(height, width, walls, markers, row, col, facing)


def sample_state(
    stream: WordStream, height: int = 8, width: int = 8, wall_prob: float = 0.1, marker_prob: float = 0.1
) -> KarelState:
    """A random initial state, as `generate_single_state` draws it."""
    return draw_state(stream, height, width, wall_prob, marker_prob).to_state()


def skip_states(stream: WordStream, count: int, height: int = 8, width: int = 8, wall_prob: float = 0.1) -> None:
    """Consume `count` states' words without building anything (for programs that cannot succeed)."""
    cells = height * width
    border = _border(height, width)
    threshold = 1 - wall_prob
    for _ in range(count):
        stream.reserve(4 * cells + 64)
        words, base = stream.view, stream.pos
        stream.pos += 2 * cells
        while True:
            row = stream.randint(height)
            col = stream.randint(width)
            cell = row * width + col
            if border[cell]:
                continue
            a, b = words[base + 2 * cell], words[base + 2 * cell + 1]
            if ((a >> 5) * _TWO_26 + (b >> 6)) / _TWO_53 <= threshold:
                break
        stream.randint(4)
        stream.reserve(2 * cells)
        stream.pos += 2 * cells
