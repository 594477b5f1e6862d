"""The Karel grid world of demo2program (`karel_env/karel.py`), exactly.

One implementation of the semantics: `KarelWorld`, a small mutable world the interpreter drives.
`KarelState` is its frozen snapshot, `transition` and `perceive` are pure functions built on it, and
`to_tensor` / `from_tensor` convert to the [H, W, 16] boolean layout stored in the datasets:

    channel 0-3  agent facing North, East, South, West
    channel 4    wall
    channel 5+n  exactly n markers in this cell (n = 0 ... 10; the cap of 9 means 15 is never set)

Row 0 is the top (north) row. Actions are indexed in the stored (`karel.py`) order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from plans_py.dsl.vocab import KAREL
from plans_py.dsl.world import Crash

NUM_CHANNELS = 16
WALL_CHANNEL = 4
MARKER_CHANNEL_0 = 5
MAX_MARKERS = 9  # putting a 10th marker crashes (karel.py MAX_NUM_MARKER - 1)

MOVE, TURN_LEFT, TURN_RIGHT, PICK_MARKER, PUT_MARKER = range(5)
assert KAREL.actions == ("move", "turnLeft", "turnRight", "pickMarker", "putMarker")

NORTH, EAST, SOUTH, WEST = range(4)
# (d_row, d_col) of the cell in front, by facing (`karel.py` `get_neighbor`); left is facing-1, right facing+1.
FRONT = ((-1, 0), (0, 1), (1, 0), (0, -1))


@dataclass(frozen=True)
class KarelState:
    """A Karel world: walls and marker counts row-major, agent position and facing."""

    height: int
    width: int
    walls: tuple[bool, ...]
    markers: tuple[int, ...]
    row: int
    col: int
    facing: int

    def __post_init__(self) -> None:
        cells = self.height * self.width
        if len(self.walls) != cells or len(self.markers) != cells:
            raise ValueError(f"walls and markers must have {cells} cells")
        if not (0 <= self.row < self.height and 0 <= self.col < self.width):
            raise ValueError(f"agent at ({self.row}, {self.col}) is outside the grid")
        if self.walls[self.row * self.width + self.col]:
            raise ValueError(f"agent at ({self.row}, {self.col}) stands on a wall")
        if self.facing not in (NORTH, EAST, SOUTH, WEST):
            raise ValueError(f"facing must be 0..3, got {self.facing}")
        if any(not 0 <= m <= MAX_MARKERS for m in self.markers):
            raise ValueError(f"marker counts must be 0..{MAX_MARKERS}")

    def to_tensor(self) -> np.ndarray:
        """The [H, W, 16] boolean tensor of the datasets."""
        grid = np.zeros((self.height, self.width, NUM_CHANNELS), dtype=bool)
        grid[..., WALL_CHANNEL] = np.asarray(self.walls, dtype=bool).reshape(self.height, self.width)
        counts = np.asarray(self.markers, dtype=np.int64).reshape(self.height, self.width)
        rows, cols = np.indices(counts.shape)
        grid[rows, cols, MARKER_CHANNEL_0 + counts] = True
        grid[self.row, self.col, self.facing] = True
        return grid


def from_tensor(grid: np.ndarray) -> KarelState:
    """Read a state tensor back, checking the invariants of `karel.py`'s state tensor."""
    grid = np.asarray(grid).astype(bool)
    if grid.ndim != 3 or grid.shape[2] != NUM_CHANNELS:
        raise ValueError(f"a Karel state has shape [H, W, {NUM_CHANNELS}], got {list(grid.shape)}")
    height, width, _ = grid.shape
    agents = np.argwhere(grid[..., :4])
    if len(agents) != 1:
        raise ValueError(f"a Karel state has exactly one agent channel set, found {len(agents)}")
    row, col, facing = (int(v) for v in agents[0])
    marker_hot = grid[..., MARKER_CHANNEL_0:]
    if not (marker_hot.sum(axis=2) == 1).all():
        raise ValueError("every cell must have exactly one marker-count channel set")
    return KarelState(
        height=height,
        width=width,
        walls=tuple(bool(v) for v in grid[..., WALL_CHANNEL].ravel()),
        markers=tuple(int(v) for v in marker_hot.argmax(axis=2).ravel()),
        row=row,
        col=col,
        facing=facing,
    )


class KarelWorld:
    """Mutable Karel world for the interpreter. `make_error=False` is demo2program's 'no_error' mode:
    bumping into a wall turns the agent around, impossible pick/put do nothing (`karel.py`
    `state_transition`).

    `walls` and `markers` may be any sequences indexed by cell (the generator passes lazy ones that
    decode random numbers only for the cells a program looks at); marker changes go to `changed`.
    """

    __slots__ = ("height", "width", "walls", "markers", "changed", "row", "col", "facing", "make_error")

    def __init__(
        self,
        height: int,
        width: int,
        walls: Sequence[bool],
        markers: Sequence[int],
        row: int,
        col: int,
        facing: int,
        make_error: bool = True,
    ) -> None:
        self.height, self.width = height, width
        self.walls, self.markers = walls, markers
        self.changed: dict[int, int] = {}
        self.row, self.col, self.facing = row, col, facing
        self.make_error = make_error

    @classmethod
    def from_state(cls, state: KarelState, make_error: bool = True) -> KarelWorld:
        return cls(state.height, state.width, state.walls, state.markers, state.row, state.col,
                   state.facing, make_error)

    def count(self, cell: int) -> int:
        changed = self.changed.get(cell)
        return self.markers[cell] if changed is None else changed

    def state(self) -> KarelState:
        cells = self.height * self.width
        return KarelState(
            self.height, self.width, tuple(bool(self.walls[c]) for c in range(cells)),
            tuple(self.count(c) for c in range(cells)), self.row, self.col, self.facing,
        )

    def _clear(self, facing: int) -> bool:
        d_row, d_col = FRONT[facing % 4]
        row, col = self.row + d_row, self.col + d_col
        inside = 0 <= row < self.height and 0 <= col < self.width
        return inside and not self.walls[row * self.width + col]

    def act(self, action: int) -> None:
        if action == MOVE:
            if self._clear(self.facing):
                d_row, d_col = FRONT[self.facing]
                self.row += d_row
                self.col += d_col
            elif self.make_error:
                raise Crash("Failed to move.")
            else:
                self.facing = (self.facing + 2) % 4
        elif action == TURN_LEFT:
            self.facing = (self.facing - 1) % 4
        elif action == TURN_RIGHT:
            self.facing = (self.facing + 1) % 4
        elif action == PICK_MARKER:
            cell = self.row * self.width + self.col
            count = self.count(cell)
            if count > 0:
                self.changed[cell] = count - 1
            elif self.make_error:
                raise Crash("No marker to pick up.")
        elif action == PUT_MARKER:
            cell = self.row * self.width + self.col
            count = self.count(cell)
            if count < MAX_MARKERS:
                self.changed[cell] = count + 1
            elif self.make_error:
                raise Crash("Cannot put more marker.")
        else:
            raise Crash("Invalid action")

    def sense(self, percept: int) -> bool:
        """Perception `percept` in the order of `KAREL.perceptions`."""
        if percept == 0:
            return self._clear(self.facing)
        if percept == 1:
            return self._clear(self.facing - 1)
        if percept == 2:
            return self._clear(self.facing + 1)
        present = self.count(self.row * self.width + self.col) > 0
        if percept == 3:
            return present
        if percept == 4:
            return not present
        raise ValueError(f"Karel has 5 perceptions, got index {percept}")

    def perception_vector(self) -> tuple[bool, ...]:
        return tuple(self.sense(p) for p in range(KAREL.num_perceptions))


def transition(state: KarelState, action: int, make_error: bool = True) -> KarelState:
    """The state after `action`; raises `Crash` where Karel refuses it."""
    world = KarelWorld.from_state(state, make_error)
    world.act(action)
    return world.state()


def perceive(state: KarelState) -> tuple[bool, ...]:
    """[frontIsClear, leftIsClear, rightIsClear, markersPresent, noMarkersPresent]."""
    return KarelWorld.from_state(state).perception_vector()


def rollout(state: KarelState, actions, make_error: bool = True) -> list[KarelState]:
    """All states visited by an action sequence, the initial one included (n + 1 states)."""
    world = KarelWorld.from_state(state, make_error)
    states = [state]
    for action in actions:
        world.act(int(action))
        states.append(world.state())
    return states



def rollout_tensors(state: KarelState, actions, make_error: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The [n + 1, H, W, 16] tensors and [n + 1, 5] perception vectors of the states an action sequence
    visits: `rollout` + `to_tensor` + `perceive`, but the tensor is updated in place where an action
    changes it (the agent's cell, its marker count) instead of being rebuilt from a snapshot per step,
    which makes writing datasets several times faster (tests/test_karel.py checks they agree)."""
    world = KarelWorld.from_state(state, make_error)
    grid = state.to_tensor()
    grids = np.empty((len(actions) + 1, *grid.shape), dtype=bool)
    perceptions = np.empty((len(actions) + 1, KAREL.num_perceptions), dtype=bool)
    for t in range(len(actions) + 1):
        grids[t] = grid
        perceptions[t] = world.perception_vector()
        if t == len(actions):
            break
        row, col, facing, action = world.row, world.col, world.facing, int(actions[t])
        world.act(action)
        grid[row, col, facing] = False
        grid[world.row, world.col, world.facing] = True
        if action in (PICK_MARKER, PUT_MARKER):  # the count under the agent may have changed
            grid[row, col, MARKER_CHANNEL_0:] = False
            grid[row, col, MARKER_CHANNEL_0 + world.count(row * world.width + col)] = True
    return grids, perceptions

# -- text rendering (karel_util.state2symbol) ---------------------------------------------------------

AGENT_SYMBOLS = "^>v<"


def render_text(state: KarelState) -> str:
    """One line per row: `^ > v <` agent, `#` wall, `o` marker(s), `.` empty."""
    lines = []
    for row in range(state.height):
        chars = []
        for col in range(state.width):
            cell = row * state.width + col
            if (row, col) == (state.row, state.col):
                chars.append(AGENT_SYMBOLS[state.facing])
            elif state.walls[cell]:
                chars.append("#")
            elif state.markers[cell]:
                chars.append("o")
            else:
                chars.append(".")
        lines.append("".join(chars))
    return "\n".join(lines)
