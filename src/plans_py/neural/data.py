"""A dataset split as padded arrays, and the sizes the networks read off it.

Reading HDF5 for every training step is slow, so a split is read once (via `data.loader`, which
applies the end-token fix) into a few numpy arrays. Frames keep their stored dtype (Karel: bool
grids, ViZDoom: uint8 or int16 pixels) to stay small and are cast to float32 per batch. A split whose
frames would not fit in `frames_limit()` bytes (the paper's ViZDoom sets: 80,000 programs x 25 demos
of 80x80 pictures) keeps only its lengths and targets in memory and reads the frames of each batch
from the file (`LazyFrames`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from plans_py.data.dataset import Dataset, DatasetError
from plans_py.data.loader import IGNORE, make_example

# Frames of one split above this many bytes (as held: Karel bit-packed, ViZDoom in the stored dtype) are
# read per batch. None: half of the memory available when the split is loaded (MemAvailable of
# /proc/meminfo), or FALLBACK_FRAMES_LIMIT where that is unknown. Reading per batch costs ViZDoom about
# 70 ms per program (h5py decompressing small gzip chunks; benchmarks/frame_reading.py), close to half
# a `paired` training step for a batch of 8 programs, so frames are held whenever the machine has room.
IN_MEMORY_FRAMES_LIMIT: int | None = None
FALLBACK_FRAMES_LIMIT = 4 * 2**30


def frames_limit(meminfo: Path = Path("/proc/meminfo")) -> int:
    """Bytes of frames one split may hold in memory (see IN_MEMORY_FRAMES_LIMIT)."""
    if IN_MEMORY_FRAMES_LIMIT is not None:
        return IN_MEMORY_FRAMES_LIMIT
    try:
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024 // 2  # the field is in kB
    except (OSError, ValueError, IndexError):
        pass
    return FALLBACK_FRAMES_LIMIT


@dataclass(frozen=True)
class Shapes:
    """What a network must know about its dataset: the same code serves Karel and ViZDoom."""

    env: str
    frame: tuple[int, int, int]  # (height, width, channels) of one state as stored (channels last)
    num_actions: int  # real actions; the end token <e> is index num_actions
    num_perceptions: int
    max_len: int  # states per demonstration at most (= action steps + <e>)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Shapes:
        return cls(
            env=str(data["env"]), frame=tuple(int(x) for x in data["frame"]), num_actions=int(data["num_actions"]),
            num_perceptions=int(data["num_perceptions"]), max_len=int(data["max_len"]),
        )


@dataclass(frozen=True)
class SplitArrays:
    """The first k seen demonstrations of every program of one split."""

    ids: tuple[str, ...]
    # [N, k, T, H, W, C] in the stored dtype, zero after each demo's end; boolean grids (Karel) are kept
    # bit-packed along the channels ([..., ceil(C / 8)] uint8, 8x smaller: 25k Karel programs take 0.6 GB).
    # Or, for a split too large for memory, a LazyFrames that reads the rows asked for from the file.
    states: np.ndarray | LazyFrames
    lengths: np.ndarray  # [N, k] int64 number of states
    # Targets are int8 in memory (8x smaller than int64: 80,000 ViZDoom programs would need GBs) and
    # widened per batch (train.to_device).
    action_targets: np.ndarray  # [N, k, T] int8: actions, <e> at n, IGNORE after
    perception_targets: np.ndarray  # [N, k, T, P] int8 0/1, IGNORE after the last state
    shapes: Shapes

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def k(self) -> int:
        return int(self.lengths.shape[1])

    @property
    def packed(self) -> bool:
        return self.states.shape[-1] != self.shapes.frame[-1]

    def frames(self, rows: np.ndarray) -> np.ndarray:
        """float32 frames [len(rows), k, T, H, W, C] of the programs `rows`."""
        selected = self.states[rows]
        if self.packed:
            selected = np.unpackbits(selected, axis=-1, count=self.shapes.frame[-1])
        return selected.astype(np.float32)


class LazyFrames:
    """`frames[rows]` -> [len(rows), k, T, H, W, C] in the stored dtype, read from data.hdf5 when asked.

    The file is opened on first use and stays open; padded steps are zero, as in memory."""

    def __init__(self, directory: Path, ids: tuple[str, ...], lengths: np.ndarray, shapes: Shapes, dtype) -> None:
        self.directory, self.ids, self.lengths, self.frame, self.dtype = directory, ids, lengths, shapes.frame, dtype
        self.shape = (len(ids), lengths.shape[1], shapes.max_len, *shapes.frame)
        self._dataset: Dataset | None = None

    def __getitem__(self, rows) -> np.ndarray:
        if self._dataset is None:
            self._dataset = Dataset(self.directory)
        rows = np.atleast_1d(np.asarray(rows))
        out = np.zeros((len(rows), *self.shape[1:]), dtype=self.dtype)
        k, steps = self.shape[1], self.shape[2]
        for position, row in enumerate(rows):
            program_id = self.ids[row]
            frames = self._dataset.field(program_id, "s_h")
            if frames.shape[2:] != self.frame or frames.shape[0] < k:
                raise DatasetError(
                    f"{self._dataset.path}: group {program_id!r}: field 's_h' has shape {list(frames.shape)}, "
                    f"expected [>= {k}, T, {', '.join(map(str, self.frame))}]"
                )
            for demo in range(k):
                n = int(self.lengths[row, demo])
                out[position, demo, :n] = frames[demo, : min(n, steps)]
        return out


def dataset_shapes(dataset: Dataset) -> Shapes:
    """Sizes read off the dataset's metadata and its first program (as the original trainer did)."""
    ids = dataset.ids
    if not ids:
        raise DatasetError(f"{dataset.path}: the dataset holds no programs")
    states = dataset.field(ids[0], "s_h")
    if states.ndim != 5:
        raise DatasetError(
            f"{dataset.path}: group {ids[0]!r}: field 's_h' has shape {list(states.shape)}, "
            "expected [demos, time, height, width, channels]"
        )
    return Shapes(
        env=dataset.env, frame=tuple(int(x) for x in states.shape[2:]), num_actions=dataset.vocab.num_actions,
        num_perceptions=dataset.vocab.num_perceptions, max_len=dataset.max_demo_length,
    )


def load_split(
    dataset_dir: str | Path, split: str, k: int | None = None, limit: int | None = None,
    progress: Callable[[int, int], None] | None = None, lazy: bool | None = None, max_len: int | None = None,
) -> SplitArrays:
    """Read `split` (its first `limit` programs, all if None) with k seen demos each (all if None).

    `lazy` (default: only when the frames would take more than `frames_limit()` bytes) leaves the
    frames in the file, to be read per batch. `max_len` pads every demonstration to that many states
    instead of the dataset's longest: a network reads a dataset whose demonstrations are no longer than
    those it was trained on (a small locked test split has shorter ones), whatever their longest."""
    with Dataset(dataset_dir) as dataset:
        shapes = dataset_shapes(dataset)
        if max_len is not None:
            if shapes.max_len > max_len:
                raise DatasetError(f"{dataset.path}: data_info/max_demo_length is {shapes.max_len}: demonstrations "
                                   f"longer than the {max_len} states the network was trained on")
            shapes = replace(shapes, max_len=max_len)
        ids = dataset.split(split)[:limit] if limit is not None else dataset.split(split)
        if not ids:
            raise DatasetError(f"{dataset.path}: split {split!r} is empty")
        k = dataset.num_seen if k is None else k
        if not 1 <= k <= dataset.num_seen:
            raise DatasetError(f"{dataset.path}: k={k} asked for; the dataset has {dataset.num_seen} seen demos")
        n, t, p = len(ids), shapes.max_len, shapes.num_perceptions
        dtype = dataset.states_dtype(ids[0])
        if lazy is None:
            lazy = frames_bytes(n, k, shapes, dtype) > frames_limit()
        states: np.ndarray | None = None
        lengths = np.zeros((n, k), dtype=np.int64)
        actions = np.full((n, k, t), IGNORE, dtype=np.int8)
        percepts = np.full((n, k, t, p), IGNORE, dtype=np.int8)
        for i, program_id in enumerate(ids):
            record = dataset.record(program_id, with_states=not lazy)
            if not lazy and record.seen.states.shape[2:] != shapes.frame:
                raise DatasetError(
                    f"{dataset.path}: group {program_id!r}: field 's_h' has frames of shape "
                    f"{list(record.seen.states.shape[2:])}, expected {list(shapes.frame)}"
                )
            example = make_example(record, k, t, shapes.num_actions)
            if not lazy:
                frames = example.states.astype(record.seen.states.dtype)
                if frames.dtype == np.bool_:
                    frames = np.packbits(frames, axis=-1)
                if states is None:
                    states = np.zeros((n, *frames.shape), dtype=frames.dtype)
                states[i] = frames
            lengths[i] = example.lengths
            actions[i] = example.action_targets
            percepts[i] = example.perception_targets
            if progress is not None:
                progress(i + 1, n)
    if lazy:
        return SplitArrays(tuple(ids), LazyFrames(Path(dataset_dir), tuple(ids), lengths, shapes, dtype),
                           lengths, actions, percepts, shapes)
    assert states is not None
    return SplitArrays(tuple(ids), states, lengths, actions, percepts, shapes)


def frames_bytes(programs: int, k: int, shapes: Shapes, dtype) -> int:
    """Bytes that the frames of `programs` programs take in memory (boolean grids bit-packed)."""
    height, width, channels = shapes.frame
    dtype = np.dtype(dtype)
    per_cell = -(-channels // 8) if dtype == np.bool_ else channels * dtype.itemsize
    return programs * k * shapes.max_len * height * width * per_cell


def ground_truth(split: SplitArrays, program: int, demo: int) -> tuple[list[int], np.ndarray]:
    """The true actions (without <e>) and the [n + 1, P] bool perceptions of one demo."""
    n_states = int(split.lengths[program, demo])
    actions = split.action_targets[program, demo, : n_states - 1].tolist()
    percepts = split.perception_targets[program, demo, :n_states].astype(bool)
    return actions, percepts
