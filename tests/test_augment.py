"""Symmetry augmentation agrees with Karel's own rules (neural/augment.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from plans_py.data.loader import IGNORE
from plans_py.dsl.semantics import Crash
from plans_py.dsl.vocab import VIZDOOM
from plans_py.envs.karel import KarelState, from_tensor, perceive, transition
from plans_py.neural.augment import (
    SYMMETRIES,
    VIZDOOM_VIEW_ROWS,
    augment_batch,
    check_augmentation,
    mirror_action_table,
    mirror_batch,
)

SIZE = 8


def random_state(rng: np.random.Generator) -> KarelState:
    walls = rng.random((SIZE, SIZE)) < 0.25
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True  # demo2program's border
    free = np.argwhere(~walls)
    row, col = free[rng.integers(len(free))]
    markers = np.where(walls, 0, rng.integers(0, 3, (SIZE, SIZE)) * (rng.random((SIZE, SIZE)) < 0.3))
    return KarelState(SIZE, SIZE, tuple(walls.ravel().tolist()), tuple(int(m) for m in markers.ravel()),
                      int(row), int(col), int(rng.integers(4)))


def tensor(state: KarelState) -> torch.Tensor:
    return torch.from_numpy(state.to_tensor())


def transformed(symmetry, state: KarelState) -> KarelState:
    return from_tensor(symmetry.frames(tensor(state)).numpy())


def relabel_perceptions(symmetry, vector: tuple[bool, ...]) -> tuple[bool, ...]:
    return tuple(bool(v) for v in symmetry.perceptions(torch.tensor(vector)).tolist())


def test_the_eight_symmetries_are_distinct_and_include_the_identity() -> None:
    state = random_state(np.random.default_rng(0))
    images = {transformed(s, state) for s in SYMMETRIES}
    assert len(SYMMETRIES) == 8 and len(images) == 8
    assert transformed(SYMMETRIES[0], state) == state


@pytest.mark.parametrize("index", range(8))
def test_symmetry_commutes_with_perception_and_transition(index: int) -> None:
    symmetry, rng = SYMMETRIES[index], np.random.default_rng(index)
    checked_steps = 0
    for _ in range(200):
        state = random_state(rng)
        image = transformed(symmetry, state)
        assert perceive(image) == relabel_perceptions(symmetry, perceive(state))
        for action in range(5):
            try:
                after = transition(state, action)
            except Crash:
                with pytest.raises(Crash):
                    transition(image, symmetry.action(action))
                continue
            assert transition(image, symmetry.action(action)) == transformed(symmetry, after)
            checked_steps += 1
    assert checked_steps > 300


def test_augment_batch_relabels_each_demo_by_its_own_symmetry() -> None:
    rng = np.random.default_rng(1)
    states = [random_state(rng) for _ in range(8)]
    frames = torch.stack([tensor(s) for s in states]).unsqueeze(1).float()  # [8, 1, H, W, C]
    actions = torch.tensor([[1], [2], [1], [2], [1], [2], [IGNORE], [5]])
    percepts = torch.tensor([perceive(s) for s in states]).long().unsqueeze(1)  # [8, 1, 5]
    choices = np.arange(8)
    new_frames, new_actions, new_percepts = augment_batch(choices, frames, actions, percepts)
    for i, symmetry in enumerate(SYMMETRIES):
        assert from_tensor(new_frames[i, 0].bool().numpy()) == transformed(symmetry, states[i])
        assert new_percepts[i, 0].tolist() == list(perceive(transformed(symmetry, states[i])))
        expected = actions[i, 0].item()
        expected = symmetry.action(expected) if expected != IGNORE else IGNORE
        assert new_actions[i, 0].item() == expected
    assert torch.equal(frames[:, 0, ..., 5:].sum(), new_frames[:, 0, ..., 5:].sum())  # markers move, not vanish


def test_dihedral_is_refused_outside_karel() -> None:
    check_augmentation("dihedral", "karel")
    check_augmentation("mirror", "vizdoom")
    with pytest.raises(ValueError, match="vizdoom"):
        check_augmentation("dihedral", "vizdoom")
    with pytest.raises(ValueError, match="karel"):
        check_augmentation("mirror", "karel")
    with pytest.raises(ValueError, match="expected one of"):
        check_augmentation("rotate", "karel")


def test_mirror_flips_the_view_not_the_status_bar_and_swaps_left_and_right() -> None:
    names = VIZDOOM.actions
    frames = torch.rand(3, 2, 80, 80, 3)
    actions = torch.tensor([[names.index("TURN_LEFT"), 11], [names.index("MOVE_RIGHT"), IGNORE],
                            [names.index("ATTACK"), names.index("MOVE_LEFT")]])
    percepts = torch.randint(0, 2, (3, 2, 6))
    mirrored = np.array([True, True, False])
    new_frames, new_actions, new_percepts = mirror_batch(mirrored, frames, actions, percepts)
    view = VIZDOOM_VIEW_ROWS
    assert torch.equal(new_frames[:2, :, :view], frames[:2, :, :view].flip(-2))
    assert torch.equal(new_frames[:2, :, view:], frames[:2, :, view:])  # the status bar reads as before
    assert torch.equal(new_frames[2], frames[2])
    assert new_actions.tolist() == [[names.index("TURN_RIGHT"), 11], [names.index("MOVE_LEFT"), IGNORE],
                                    [names.index("ATTACK"), names.index("MOVE_LEFT")]]
    assert torch.equal(new_percepts, percepts)
    twice = mirror_batch(mirrored, new_frames, new_actions, new_percepts)
    assert torch.equal(twice[0], frames) and torch.equal(twice[1], actions)
    # Every action maps to an action, and the table is its own inverse.
    table = mirror_action_table(len(names) + 1)
    assert sorted(table.tolist()) == list(range(len(names) + 1))
    assert torch.equal(table[table], torch.arange(len(names) + 1))
