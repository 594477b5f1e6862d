import numpy as np
import pytest

from plans_py.dsl.semantics import Crash
from plans_py.envs.karel import (
    EAST,
    MAX_MARKERS,
    MOVE,
    NORTH,
    PICK_MARKER,
    PUT_MARKER,
    SOUTH,
    TURN_LEFT,
    TURN_RIGHT,
    WEST,
    KarelState,
    from_tensor,
    perceive,
    render_text,
    rollout,
    rollout_tensors,
    transition,
)


def room(row=2, col=2, facing=NORTH, markers=None, extra_walls=()):
    """A 5x5 grid with border walls and an open 3x3 interior."""
    h = w = 5
    walls = [r in (0, h - 1) or c in (0, w - 1) or (r, c) in extra_walls for r in range(h) for c in range(w)]
    counts = [0] * (h * w)
    for (r, c), n in (markers or {}).items():
        counts[r * w + c] = n
    return KarelState(h, w, tuple(walls), tuple(counts), row, col, facing)


@pytest.mark.parametrize(("facing", "target"), [(NORTH, (1, 2)), (EAST, (2, 3)), (SOUTH, (3, 2)), (WEST, (2, 1))])
def test_move_goes_to_the_front_cell(facing, target):
    after = transition(room(facing=facing), MOVE)
    assert (after.row, after.col, after.facing) == (*target, facing)


def test_move_into_a_wall_crashes_and_no_error_mode_turns_around():
    state = room(row=1, col=2, facing=NORTH)
    with pytest.raises(Crash, match="move"):
        transition(state, MOVE)
    turned = transition(state, MOVE, make_error=False)
    assert (turned.row, turned.col, turned.facing) == (1, 2, SOUTH)


def test_turns_follow_karel_py_order():
    assert transition(room(facing=NORTH), TURN_LEFT).facing == WEST
    assert transition(room(facing=WEST), TURN_LEFT).facing == SOUTH
    assert transition(room(facing=NORTH), TURN_RIGHT).facing == EAST
    assert transition(room(facing=WEST), TURN_RIGHT).facing == NORTH


def test_pick_and_put_markers_with_crashes_and_cap():
    state = room(markers={(2, 2): 1})
    picked = transition(state, PICK_MARKER)
    assert picked.markers[2 * 5 + 2] == 0
    with pytest.raises(Crash, match="No marker"):
        transition(picked, PICK_MARKER)
    assert transition(picked, PICK_MARKER, make_error=False) == picked
    full = room(markers={(2, 2): MAX_MARKERS})
    with pytest.raises(Crash, match="Cannot put"):
        transition(full, PUT_MARKER)
    assert transition(full, PUT_MARKER, make_error=False) == full
    assert transition(state, PUT_MARKER).markers[12] == 2


def test_invalid_action_raises():
    with pytest.raises(Crash, match="Invalid"):
        transition(room(), 5)


def test_perception_order_and_values():
    # Agent at (1, 1) facing East: front (1, 2) clear, left (0, 1) wall, right (2, 1) clear.
    state = room(row=1, col=1, facing=EAST, markers={(1, 1): 2})
    assert perceive(state) == (True, False, True, True, False)
    facing_wall = room(row=1, col=3, facing=EAST, extra_walls={(2, 3)})
    assert perceive(facing_wall) == (False, False, False, False, True)


def test_marker_counts_never_exceed_nine():
    states = rollout(room(), [PUT_MARKER] * MAX_MARKERS)
    assert states[-1].markers[12] == 9
    assert not states[-1].to_tensor()[..., 15].any()


def test_tensor_layout_and_round_trip():
    state = room(row=3, col=1, facing=SOUTH, markers={(3, 1): 1, (1, 3): 4})
    grid = state.to_tensor()
    assert grid.shape == (5, 5, 16) and grid.dtype == bool
    assert grid[3, 1, SOUTH] and grid[..., :4].sum() == 1
    assert grid[0, 0, 4] and grid[0, 0, 5]  # walls carry "0 markers"
    assert grid[1, 3, 5 + 4] and grid[3, 1, 6]
    assert (grid[..., 5:].sum(axis=2) == 1).all()
    assert from_tensor(grid) == state


def test_from_tensor_rejects_broken_states():
    grid = room().to_tensor()
    grid[1, 1, 0] = True
    with pytest.raises(ValueError, match="exactly one agent"):
        from_tensor(grid)
    with pytest.raises(ValueError, match="shape"):
        from_tensor(np.zeros((5, 5, 3), dtype=bool))


def test_state_invariants_are_checked():
    with pytest.raises(ValueError, match="wall"):
        room(row=0, col=0)


def test_text_rendering():
    text = render_text(room(row=2, col=2, facing=WEST, markers={(1, 1): 1}))
    assert text.splitlines() == ["#####", "#o..#", "#.<.#", "#...#", "#####"]


def test_rollout_tensors_agree_with_snapshots_on_generated_demos():
    """The in-place tensor rollout used to write datasets equals to_tensor/perceive of every state."""
    from plans_py.data.defaults import KarelDatasetConfig
    from plans_py.data.karel_generator import GeneratorStreams, generate

    programs = list(generate(KarelDatasetConfig(num_train=60, num_test=0, num_val=0), GeneratorStreams.from_seed(5)))
    demos = [demo for program in programs for demo in program.seen + program.unseen]
    marker_actions = 0
    for demo in demos:
        grids, perceptions = rollout_tensors(demo.initial, demo.actions)
        states = rollout(demo.initial, demo.actions)
        assert grids.shape[0] == perceptions.shape[0] == len(states)
        for t, state in enumerate(states):
            assert np.array_equal(grids[t], state.to_tensor())
            assert tuple(perceptions[t]) == perceive(state)
        marker_actions += sum(a in (PICK_MARKER, PUT_MARKER) for a in demo.actions)
    assert len(demos) == 900 and marker_actions > 100


def test_rollout_tensors_in_no_error_mode():
    state = room(row=1, col=1, facing=NORTH)
    grids, _ = rollout_tensors(state, [MOVE, PICK_MARKER, PUT_MARKER], make_error=False)
    for grid, expected in zip(grids, rollout(state, [MOVE, PICK_MARKER, PUT_MARKER], make_error=False), strict=True):
        assert np.array_equal(grid, expected.to_tensor())
