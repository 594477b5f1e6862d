"""From dataset records to padded training arrays, with the end-token fix (docs/datasets.md,
"Training arrays").

demo2program's loaders put the end token `<e>` at the program's padded width instead of each demo's
own length, so shorter demos learn a spurious action 0 where they should stop. Here the action
target of demo i is its `a_h_len[i]` real actions followed by `<e>` at position `a_h_len[i]`; every
position after that is `IGNORE` (left out of the loss). Perception targets cover the demo's states.
Everything is padded to the dataset-wide `max_demo_length`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plans_py.data.dataset import DemoSet, ProgramRecord

IGNORE = -100  # the target value losses skip (PyTorch's default ignore_index)


@dataclass(frozen=True)
class Example:
    """One program's first k seen demonstrations, padded to `max_len` time steps."""

    states: np.ndarray  # [k, max_len, *frame] float32
    lengths: np.ndarray  # [k] int64, number of states = number of actions + 1
    action_targets: np.ndarray  # [k, max_len] int64: actions, then <e>, then IGNORE
    perception_targets: np.ndarray  # [k, max_len, P] int64: 0/1 per state, IGNORE after the end


def action_targets(actions: np.ndarray, action_lengths: np.ndarray, max_len: int, end_token: int) -> np.ndarray:
    """[n, max_len] targets with `<e>` at each demo's own length (not at the padded width)."""
    targets = np.full((len(action_lengths), max_len), IGNORE, dtype=np.int64)
    for i, n in enumerate(action_lengths.astype(np.int64)):
        if n + 1 > max_len:
            raise ValueError(f"demo {i} has {n} actions; it does not fit in {max_len} steps with its end token")
        targets[i, :n] = actions[i, :n]
        targets[i, n] = end_token
    return targets


def make_example(record: ProgramRecord, k: int, max_len: int, num_actions: int, unseen: bool = False) -> Example:
    demos: DemoSet = record.unseen if unseen else record.seen
    if k > len(demos):
        raise ValueError(f"{record.id}: asked for k={k} demonstrations, the dataset stores {len(demos)}")
    lengths = demos.lengths[:k].astype(np.int64)
    if lengths.max() > max_len:
        raise ValueError(f"{record.id}: a demo has {lengths.max()} states, more than max_demo_length={max_len}")
    frames = demos.states[:k]
    states = np.zeros((k, max_len, *frames.shape[2:]), dtype=np.float32)
    steps = min(frames.shape[1], max_len)
    states[:, :steps] = frames[:, :steps]
    percepts = np.full((k, max_len, demos.perceptions.shape[-1]), IGNORE, dtype=np.int64)
    for i, n in enumerate(lengths):
        percepts[i, :n] = demos.perceptions[i, :n]
        states[i, n:] = 0  # padded frames are zero, whatever the file held there
    return Example(
        states=states,
        lengths=lengths,
        action_targets=action_targets(demos.actions[:k], lengths - 1, max_len, end_token=num_actions),
        perception_targets=percepts,
    )
