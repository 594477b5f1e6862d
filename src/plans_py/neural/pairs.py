"""Training data as shuffled frame pairs (`[train] sampling = "pairs"`), for the frame-aligned networks.

`aligned` and `paired` read every token off one frame (a perception) or two consecutive frames (an
action): nothing they output depends on the rest of the demonstration. So instead of batches of whole
programs, whose demos share a program and whose frames share a demo, a step can draw `batch_size`
pairs (frame t, frame t + 1) uniformly from every demo of every training program. A pair is given to
the network as a demo of two states: the action between them is its action target, the perceptions
of frame t are always targets and those of frame t + 1 only when it is the demo's last state, so that
every frame counts once per pass.

The demos are the first k seen ones of each training program and, with `unseen = True`, its unseen
ones too (they belong to training programs, so training may read them). All frames are held in memory
packed (no padding), which `frames_limit()` bounds: a set that does not fit is refused with its size.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from plans_py.data.dataset import Dataset, DatasetError
from plans_py.data.loader import IGNORE
from plans_py.neural.data import Shapes, dataset_shapes, frames_limit


@dataclass(frozen=True)
class FramePairs:
    """Every frame of the chosen demos, packed, and the pairs that can be drawn from them."""

    frames: np.ndarray  # [M, H, W, C] in the stored dtype
    perceptions: np.ndarray  # [M, P] int8 0/1
    first: np.ndarray  # [Q] int64: frame t of each pair (frame t + 1 follows it)
    actions: np.ndarray  # [Q] int8: the action between them
    last: np.ndarray  # [Q] bool: frame t + 1 is its demo's last state
    shapes: Shapes
    demos: int

    def __len__(self) -> int:
        return len(self.first)

    def batch(self, rows: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Pairs `rows` as demos of two states: frames [N, 2, H, W, C] float32, lengths [N] (all 2),
        action targets [N, 2] (the action, then <e>), perception targets [N, 2, P]."""
        first = self.first[rows]
        frames = np.stack([self.frames[first], self.frames[first + 1]], axis=1).astype(np.float32)
        actions = np.stack([self.actions[rows].astype(np.int64),
                            np.full(len(rows), self.shapes.num_actions, dtype=np.int64)], axis=1)
        percepts = np.stack([self.perceptions[first], self.perceptions[first + 1]], axis=1).astype(np.int64)
        percepts[~self.last[rows], 1] = IGNORE
        lengths = np.full(len(rows), 2, dtype=np.int64)
        return (torch.from_numpy(frames), torch.from_numpy(lengths), torch.from_numpy(actions),
                torch.from_numpy(percepts))


def _demo_sets(record, k: int, unseen: bool):
    yield record.seen, range(k)
    if unseen:
        yield record.unseen, range(len(record.unseen))


def load_pairs(dataset_dir: str | Path, split: str, k: int, unseen: bool,
               progress: Callable[[int, int], None] | None = None) -> FramePairs:
    """The pairs of the first k seen (and, with `unseen`, all unseen) demos of every program of `split`."""
    with Dataset(dataset_dir) as dataset:
        shapes = dataset_shapes(dataset)
        ids = dataset.split(split)
        if not ids:
            raise DatasetError(f"{dataset.path}: split {split!r} is empty")
        if not 1 <= k <= dataset.num_seen:
            raise DatasetError(f"{dataset.path}: k={k} asked for; the dataset has {dataset.num_seen} seen demos")
        # A first pass over the lengths only, so the frames are read once into one preallocated array.
        total = demos = 0
        for program_id in ids:
            record = dataset.record(program_id, with_states=False)
            for demo_set, chosen in _demo_sets(record, k, unseen):
                total += int(demo_set.lengths[list(chosen)].sum())
                demos += len(chosen)
        dtype = dataset.states_dtype(ids[0])
        size = total * int(np.prod(shapes.frame)) * np.dtype(dtype).itemsize
        if size > frames_limit():
            raise DatasetError(
                f"{dataset.path}: sampling = \"pairs\" holds all {total} frames of split {split!r} in memory "
                f"({size / 2**30:.1f} GiB), more than the {frames_limit() / 2**30:.1f} GiB allowed (half the "
                "memory available); lower k, leave out the unseen demos, or sample programs"
            )
        frames = np.empty((total, *shapes.frame), dtype=dtype)
        perceptions = np.empty((total, shapes.num_perceptions), dtype=np.int8)
        first, actions, last = [], [], []
        at = 0
        for count, program_id in enumerate(ids, 1):
            record = dataset.record(program_id)
            for demo_set, chosen in _demo_sets(record, k, unseen):
                for demo in chosen:
                    n = int(demo_set.lengths[demo])
                    frames[at : at + n] = demo_set.states[demo, :n]
                    perceptions[at : at + n] = demo_set.perceptions[demo, :n]
                    first.append(np.arange(at, at + n - 1))
                    actions.append(demo_set.actions[demo, : n - 1])
                    last.append(np.arange(n - 1) == n - 2)
                    at += n
            if progress is not None:
                progress(count, len(ids))
    return FramePairs(frames, perceptions, np.concatenate(first).astype(np.int64),
                      np.concatenate(actions).astype(np.int8), np.concatenate(last), shapes, demos)
