"""Semantic equivalence of Karel programs: the honest program-accuracy column (docs/evaluation.md).

Two programs are *equivalent within N actions* iff, from every initial state the demo2program Karel
generator can produce (demo2program `karel_env/generator.py`, `KarelStateGenerator.generate_single_state`;
docs/datasets.md), their runs under the evaluation interpreter (`Budget.EVALUATION`, `make_error=True`)
have the same *bounded outcome*:

* a run that ends (ok, crash or call budget) after at most N actions: its status and action sequence;
* a run that attempts an (N+1)-th action: "too long" and its first N actions.

N defaults to 19, the most actions a demonstration has (max_demo_length 20 states).

The support of the generator's initial states is: an H x W grid whose border cells are walls; every
interior cell a wall or free (any combination); the agent on a free interior cell, any facing; every
free cell holding 0 or 1 marker. The check explores this set exactly, lazily: it runs both programs
against a world whose cells are unknown until a program looks at them (a clear-test or a move reads a
wall bit, markersPresent / pickMarker / putMarker read the initial marker count of the agent's cell),
and branches on each unknown fact as it is first read. Coordinates are relative to the agent's start;
a set of free cells is realisable iff it fits in the (H-2) x (W-2) interior, which is the only
constraint, since any interior cell may be a wall and every free cell may hold 0 or 1 marker. On a
square grid the support is invariant under rotation, so the agent starts facing North without loss of
generality; otherwise the four facings are explored.

Both runs see the same initial world, so each branch is one set of initial states. A branch is cut as
soon as the two runs' emitted actions differ (or one has ended and the other has done more): that is a
counterexample, turned into a concrete `KarelState` witness. The answer is "equivalent" when every
branch ends with equal outcomes, "different" with a witness, or "unknown" when the exploration
exceeds `max_nodes` runs (programs whose behaviour branches on very many facts).
"""

from __future__ import annotations

import enum
from collections.abc import Iterator
from dataclasses import dataclass

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.dsl.ast import Program
from plans_py.dsl.semantics import Budget, CompiledProgram, Status, TooLong, compile_program, execute
from plans_py.dsl.vocab import KAREL
from plans_py.envs.karel import NORTH, KarelState, KarelWorld

_DEFAULTS = KarelDatasetConfig()
MAX_ACTIONS = _DEFAULTS.max_demo_length - 1  # 19: the longest demonstration
DEFAULT_MAX_NODES = 200_000

Cell = tuple[int, int]
Outcome = tuple[str, tuple[int, ...]]  # bounded outcome: (status or "too_long", actions)


class Verdict(enum.StrEnum):
    EQUIVALENT = "equivalent"
    DIFFERENT = "different"
    UNKNOWN = "unknown"


@dataclass(frozen=True)
class Equivalence:
    """The answer of `karel_equivalent`; `witness` is an initial state where the programs differ."""

    verdict: Verdict
    nodes: int
    witness: KarelState | None = None
    outcomes: tuple[Outcome, Outcome] | None = None  # (a, b) on the witness

    @property
    def equivalent(self) -> bool:
        return self.verdict is Verdict.EQUIVALENT


# -- the lazily known initial world ------------------------------------------------------------------


@dataclass(frozen=True)
class _Knowledge:
    """Facts fixed so far about the initial world: wall bits and initial marker counts, by relative cell."""

    walls: dict[Cell, bool]
    markers: dict[Cell, int]
    facing: int

    def with_wall(self, cell: Cell, wall: bool) -> _Knowledge:
        return _Knowledge({**self.walls, cell: wall}, self.markers, self.facing)

    def with_marker(self, cell: Cell, count: int) -> _Knowledge:
        return _Knowledge(self.walls, {**self.markers, cell: count}, self.facing)


class _Unknown(Exception):
    """A run read a fact the knowledge does not fix yet."""

    def __init__(self, kind: str, cell: Cell) -> None:
        self.kind = kind
        self.cell = cell


class _KnownCells:
    """One of `KarelWorld`'s cell sequences (walls or initial marker counts) read from the knowledge.

    The world is a square of side 2 * radius + 1 with the agent's start in its centre, so the relative
    cell of an index is (index // side - radius, index % side - radius); a cell the knowledge does not
    fix raises `_Unknown`, which ends the run until the search has branched on it.
    """

    __slots__ = ("facts", "kind", "radius", "side")

    def __init__(self, facts: dict[Cell, bool] | dict[Cell, int], kind: str, radius: int) -> None:
        self.facts, self.kind, self.radius, self.side = facts, kind, radius, 2 * radius + 1

    def __getitem__(self, index: int) -> bool | int:
        cell = (index // self.side - self.radius, index % self.side - self.radius)
        value = self.facts.get(cell)
        if value is None:
            raise _Unknown(self.kind, cell)
        return value


class _LazyWorld:
    """Karel's own semantics (`KarelWorld`, make_error=True) over partial knowledge of the initial world,
    cut off with `TooLong` at the (max_actions + 1)-th action.

    The agent makes at most `max_actions` moves and senses one cell beyond where it stands, so a world of
    radius max_actions + 1 around its start is never left: `KarelWorld`'s grid border is never reached and
    every wall it reads is a fact of the knowledge.
    """

    def __init__(self, knowledge: _Knowledge, max_actions: int) -> None:
        radius = max_actions + 1
        side = 2 * radius + 1
        walls = _KnownCells(knowledge.walls, "wall", radius)
        markers = _KnownCells(knowledge.markers, "marker", radius)
        self.world = KarelWorld(side, side, walls, markers, radius, radius, knowledge.facing)  # type: ignore[arg-type]
        self.actions: list[int] = []
        self.max_actions = max_actions

    def act(self, action: int) -> None:
        if len(self.actions) >= self.max_actions:
            raise TooLong
        self.world.act(action)
        self.actions.append(action)

    def sense(self, percept: int) -> bool:
        return self.world.sense(percept)


@dataclass(frozen=True)
class _Run:
    """A run under partial knowledge: finished (`status` set) or waiting for a fact (`unknown` set)."""

    actions: tuple[int, ...]
    status: Status | None
    unknown: _Unknown | None


def _run(program: CompiledProgram, knowledge: _Knowledge, max_actions: int) -> _Run:
    world = _LazyWorld(knowledge, max_actions)
    try:
        execution = program.run(world)
    except _Unknown as unknown:
        return _Run(tuple(world.actions), None, unknown)
    return _Run(tuple(world.actions), execution.status, None)


def _fits(free: list[Cell], size: tuple[int, int]) -> bool:
    rows = [r for r, _ in free]
    cols = [c for _, c in free]
    return max(rows) - min(rows) < size[0] and max(cols) - min(cols) < size[1]


def _answers(unknown: _Unknown, knowledge: _Knowledge, interior: tuple[int, int]) -> Iterator[_Knowledge]:
    if unknown.kind == "marker":
        yield knowledge.with_marker(unknown.cell, 0)
        yield knowledge.with_marker(unknown.cell, 1)
        return
    yield knowledge.with_wall(unknown.cell, True)
    free = [cell for cell, wall in knowledge.walls.items() if not wall]
    if _fits([*free, unknown.cell], interior):
        yield knowledge.with_wall(unknown.cell, False)


def _outcome(run: _Run) -> Outcome:
    assert run.status is not None
    status = "too_long" if run.status is Status.TOO_LONG else str(run.status)
    return status, run.actions


def _differ(a: _Run, b: _Run) -> bool:
    """Do the runs already differ on every extension of the knowledge they ran under?"""
    common = min(len(a.actions), len(b.actions))
    if a.actions[:common] != b.actions[:common]:
        return True
    for done, other in ((a, b), (b, a)):
        if done.status is not None and len(other.actions) > len(done.actions):
            return True
    if a.status is not None and b.status is not None:
        return _outcome(a) != _outcome(b)
    return False


def _witness(knowledge: _Knowledge, height: int, width: int) -> KarelState:
    """A concrete initial state with the known facts; unknown cells become walls, markers 0."""
    free = [cell for cell, wall in knowledge.walls.items() if not wall] + [(0, 0)]
    row_off = 1 - min(r for r, _ in free)
    col_off = 1 - min(c for _, c in free)
    walls = [True] * (height * width)
    markers = [0] * (height * width)
    for r, c in free:
        walls[(r + row_off) * width + c + col_off] = False
    for (r, c), count in knowledge.markers.items():
        markers[(r + row_off) * width + c + col_off] = count
    return KarelState(height, width, tuple(walls), tuple(markers), row_off, col_off, knowledge.facing)


def karel_equivalent(
    a: Program,
    b: Program,
    max_actions: int = MAX_ACTIONS,
    height: int = _DEFAULTS.height,
    width: int = _DEFAULTS.width,
    max_nodes: int = DEFAULT_MAX_NODES,
) -> Equivalence:
    """Decide whether `a` and `b` have the same bounded outcome on every generator initial state."""
    if a == b:
        return Equivalence(Verdict.EQUIVALENT, 0)
    interior = (height - 2, width - 2)
    compiled = [compile_program(p, KAREL, Budget.EVALUATION) for p in (a, b)]
    facings = (NORTH,) if height == width else (0, 1, 2, 3)
    stack = [_Knowledge({(0, 0): False}, {}, facing) for facing in reversed(facings)]
    nodes = 0
    while stack:
        if nodes >= max_nodes:
            return Equivalence(Verdict.UNKNOWN, nodes)
        knowledge = stack.pop()
        nodes += 1
        run_a, run_b = (_run(p, knowledge, max_actions) for p in compiled)
        if _differ(run_a, run_b):
            # Finish both runs on the witness (unknowns -> walls, no markers) to report full outcomes.
            state = _witness(knowledge, height, width)
            outcomes = (bounded_outcome(a, state, max_actions), bounded_outcome(b, state, max_actions))
            return Equivalence(Verdict.DIFFERENT, nodes, state, outcomes)
        if run_a.status is not None and run_b.status is not None:
            continue
        # Branch on the fact needed by the run that lags behind, so divergence shows up early.
        waiting = [r for r in (run_a, run_b) if r.unknown is not None]
        chosen = min(waiting, key=lambda r: len(r.actions))
        stack.extend(reversed(list(_answers(chosen.unknown, knowledge, interior))))
    return Equivalence(Verdict.EQUIVALENT, nodes)


def bounded_outcome(program: Program, state: KarelState, max_actions: int = MAX_ACTIONS) -> Outcome:
    """The bounded outcome of running `program` in the real Karel world from `state`."""
    execution = execute(program, KarelWorld.from_state(state), KAREL, Budget.EVALUATION, max_actions=max_actions)
    actions = execution.actions[:max_actions]
    attempted_more = execution.status is Status.TOO_LONG or (
        execution.status is Status.CRASH and len(execution.actions) == max_actions
    )
    return ("too_long" if attempted_more else str(execution.status)), actions
