"""Reading demo2program datasets (`data.hdf5` + `id.txt`, docs/datasets.md "Layout";
formats/dataset.py), ours or published.

Reading is tolerant where the original was sloppy (float64 or bool `per`, int16 frames, bytes
strings, h5py-2 style scalars) and strict where it matters: a missing group or field, a wrong shape,
a `*_len` count outside 0..the length of its array, or a vocabulary of the wrong size fails with
`DatasetError` naming the file, group and field.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from plans_py.data.defaults import SPLIT_SHUFFLE_SEED, SPLITS
from plans_py.dsl.vocab import KAREL, VIZDOOM, Vocabulary
from plans_py.formats.dataset import DATA_FILE, ID_FILE, DatasetError
from plans_py.formats.hdf5_reading import reading


@dataclass(frozen=True)
class Layout:
    """Field names of one environment's dataset groups."""

    env: str
    vocab: Vocabulary
    perception_field: str  # `per` (Karel) or `p_v_h` (ViZDoom)
    state_shape_keys: tuple[str, ...]  # data_info keys of the frame shape, empty if fixed


KAREL_LAYOUT = Layout("karel", KAREL, "per", ())
VIZDOOM_LAYOUT = Layout("vizdoom", VIZDOOM, "p_v_h", ("s_h_h", "s_h_w", "s_h_c"))
LAYOUTS = {layout.vocab.num_tokens: layout for layout in (KAREL_LAYOUT, VIZDOOM_LAYOUT)}


@dataclass(frozen=True)
class DemoSet:
    """The seen or the unseen demonstrations of one program, padded to their longest."""

    states: np.ndarray  # [n, T, ...frame]
    lengths: np.ndarray  # [n] number of states (actions + 1)
    actions: np.ndarray  # [n, T - 1] action indices, zero padded
    perceptions: np.ndarray  # [n, T, P] bool, zero rows after the end

    def __len__(self) -> int:
        return len(self.lengths)

    def demo_actions(self, i: int) -> list[int]:
        return [int(a) for a in self.actions[i, : int(self.lengths[i]) - 1]]

    def demo_perceptions(self, i: int) -> list[list[bool]]:
        return self.perceptions[i, : int(self.lengths[i])].astype(bool).tolist()


@dataclass(frozen=True)
class ProgramRecord:
    id: str
    program: np.ndarray  # token ids
    seen: DemoSet
    unseen: DemoSet
    extra: dict[str, np.ndarray]


def read_scalar(value) -> object:
    """A 0-d dataset or attribute as a Python value (bytes decoded)."""
    value = value[()] if isinstance(value, h5py.Dataset) else value
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "SO":
            return [v.decode() if isinstance(v, bytes) else v for v in value.tolist()]
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def split_ids(ids: list[str], num_train: int, num_test: int, num_val: int) -> dict[str, list[str]]:
    """dataset_karel.py `all_ids`: id.txt blocks, each shuffled by one RandomState(123) in order
    train, test, val (docs/datasets.md), as in a fresh process."""
    rng = np.random.RandomState(SPLIT_SHUFFLE_SEED)
    bounds = {"train": (0, num_train), "test": (num_train, num_train + num_test),
              "val": (num_train + num_test, num_train + num_test + num_val)}
    splits = {}
    for name in SPLITS:
        block = list(ids[bounds[name][0] : bounds[name][1]])
        rng.shuffle(block)
        splits[name] = block
    return splits


class Dataset:
    """A demo2program dataset directory. Use as a context manager or call `close()`."""

    @reading(DatasetError)
    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.path = self.directory / DATA_FILE
        id_path = self.directory / ID_FILE
        for required in (self.path, id_path):
            if not required.exists():
                raise DatasetError(f"{required}: missing; a dataset directory holds {DATA_FILE} and {ID_FILE}")
        try:
            self.file = h5py.File(self.path, "r")
        except OSError as error:
            raise DatasetError(f"{self.path}: not a readable HDF5 file ({error})") from None
        self.ids = [line.strip() for line in id_path.read_text().splitlines() if line.strip()]
        _check_unique_ids(id_path, self.ids)
        if "data_info" not in self.file:
            raise DatasetError(f"{self.path}: group 'data_info' is missing")
        self.info = {key: read_scalar(value) for key, value in self.file["data_info"].items()}
        num_tokens = self.info_int("num_program_tokens")
        if num_tokens not in LAYOUTS:
            known = ", ".join(f"{n} ({layout.env})" for n, layout in LAYOUTS.items())
            raise DatasetError(
                f"{self.path}: data_info/num_program_tokens is {num_tokens}; expected one of {known}"
            )
        self.layout = LAYOUTS[num_tokens]
        num_actions = self.info_int("num_action_tokens")
        if num_actions != self.vocab.num_actions:
            raise DatasetError(
                f"{self.path}: data_info/num_action_tokens is {num_actions}; "
                f"the {self.env} vocabulary has {self.vocab.num_actions} actions"
            )
        total = sum(self.info_int(f"num_{split}") for split in SPLITS)
        if total != len(self.ids):
            raise DatasetError(
                f"{id_path}: {len(self.ids)} ids, but data_info num_train + num_test + num_val = {total}"
            )

    # -- metadata -------------------------------------------------------------------------------------

    @property
    def env(self) -> str:
        return self.layout.env

    @property
    def vocab(self) -> Vocabulary:
        return self.layout.vocab

    @reading(DatasetError)
    def info_int(self, key: str) -> int:
        if key not in self.info:
            raise DatasetError(f"{self.path}: field 'data_info/{key}' is missing")
        value = self.info[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise DatasetError(f"{self.path}: field 'data_info/{key}' is {value!r:.40}, expected an integer")
        return value

    @property
    def max_demo_length(self) -> int:
        return self.info_int("max_demo_length")

    @property
    def num_seen(self) -> int:
        return self.info_int("num_demo_per_program")

    @property
    def num_unseen(self) -> int:
        return self.info_int("num_test_demo_per_program")

    @reading(DatasetError)
    def split(self, name: str) -> list[str]:
        if name not in SPLITS:
            raise DatasetError(f"unknown split {name!r}; expected one of {', '.join(SPLITS)}")
        counts = [self.info_int(f"num_{s}") for s in SPLITS]
        return split_ids(self.ids, *counts)[name]

    # -- programs -------------------------------------------------------------------------------------

    @reading(DatasetError)
    def field(self, program_id: str, name: str) -> np.ndarray:
        if program_id not in self.file:
            raise DatasetError(f"{self.path}: group {program_id!r} (listed in {ID_FILE}) is missing")
        group = self.file[program_id]
        if name not in group:
            raise DatasetError(f"{self.path}: group {program_id!r}: field {name!r} is missing")
        return group[name][()]

    @reading(DatasetError)
    def _demo_set(self, program_id: str, prefix: str, expected: int, with_states: bool) -> DemoSet:
        lengths = self.field(program_id, f"{prefix}s_h_len").astype(np.int64)
        actions = self.field(program_id, f"{prefix}a_h").astype(np.int64)
        perceptions = self.field(program_id, f"{prefix}{self.layout.perception_field}").astype(bool)
        where = f"{self.path}: group {program_id!r}"
        if lengths.shape != (expected,):
            raise DatasetError(
                f"{where}: field '{prefix}s_h_len' has shape {list(lengths.shape)}, expected [{expected}]"
            )
        _check_demo_lengths(where, f"{prefix}s_h_len", lengths)
        longest = int(lengths.max())
        if actions.ndim != 2 or actions.shape[0] != expected or actions.shape[1] < longest - 1:
            raise DatasetError(
                f"{where}: field '{prefix}a_h' has shape {list(actions.shape)}, expected [{expected}, >= {longest - 1}]"
            )
        per_field = f"{prefix}{self.layout.perception_field}"
        if (perceptions.ndim != 3 or perceptions.shape[0] != expected or perceptions.shape[1] < longest
                or perceptions.shape[2] != self.vocab.num_perceptions):
            raise DatasetError(
                f"{where}: field '{per_field}' has shape {list(perceptions.shape)}, "
                f"expected [{expected}, >= {longest}, {self.vocab.num_perceptions}]"
            )
        self._check_counts(program_id, prefix, lengths, actions)
        if (actions >= self.vocab.num_actions).any() or (actions < 0).any():
            raise DatasetError(f"{where}: field '{prefix}a_h' holds action ids outside 0..{self.vocab.num_actions - 1}")
        states = self.field(program_id, f"{prefix}s_h") if with_states else np.zeros((expected, 0))
        if with_states and (states.ndim < 3 or states.shape[0] != expected or states.shape[1] < longest):
            raise DatasetError(
                f"{where}: field '{prefix}s_h' has shape {list(states.shape)}, expected [{expected}, >= {longest}, ...]"
            )
        return DemoSet(states, lengths, actions, perceptions)

    @reading(DatasetError)
    def _check_counts(self, program_id: str, prefix: str, lengths: np.ndarray, actions: np.ndarray) -> None:
        """Every `*_len` field of a demo set counts within 0..the length of its array: `s_h_len` the frames
        of `s_h`, `a_h_len` the actions of `a_h`, `vizdoom_init_pos_len` the positions per kind of
        `vizdoom_init_pos`. This reader takes the lengths from `s_h_len`; demo2program's loaders read
        `a_h_len` too, so a file where it overruns its array is refused as well."""
        group = self.file[program_id]
        where = f"{self.path}: group {program_id!r}"
        states = group.get(f"{prefix}s_h")
        if isinstance(states, h5py.Dataset) and states.ndim >= 2:
            _check_within(where, f"{prefix}s_h_len", lengths, states.shape[1], f"{prefix}s_h")
        name = f"{prefix}a_h_len"
        if name in group:
            counts = _integer_array(where, name, group[name][()])
            if counts.shape != lengths.shape:
                raise DatasetError(
                    f"{where}: field {name!r} has shape {list(counts.shape)}, expected {list(lengths.shape)}"
                )
            _check_within(where, name, counts, actions.shape[1], f"{prefix}a_h")
        name, positions = f"{prefix}vizdoom_init_pos_len", group.get(f"{prefix}vizdoom_init_pos")
        if name in group and isinstance(positions, h5py.Dataset) and positions.ndim >= 3:
            counts = _integer_array(where, name, group[name][()])
            _check_within(where, name, counts, positions.shape[2], f"{prefix}vizdoom_init_pos")

    @reading(DatasetError)
    def program_tokens(self, program_id: str) -> list[int]:
        tokens = _integer_array(f"{self.path}: group {program_id!r}", "program", self.field(program_id, "program"))
        if tokens.ndim != 1 or (tokens < 0).any() or (tokens >= self.vocab.num_tokens).any():
            raise DatasetError(
                f"{self.path}: group {program_id!r}: field 'program' must be a 1-d array of token ids "
                f"in 0..{self.vocab.num_tokens - 1}"
            )
        return tokens.tolist()

    @reading(DatasetError)
    def record(self, program_id: str, with_states: bool = True) -> ProgramRecord:
        seen = self._demo_set(program_id, "", self.num_seen, with_states)
        unseen = self._demo_set(program_id, "test_", self.num_unseen, with_states)
        extra = {
            name: self.file[program_id][name][()]
            for name in self.file[program_id]
            if "init_pos" in name
        }
        return ProgramRecord(program_id, np.asarray(self.program_tokens(program_id)), seen, unseen, extra)

    @reading(DatasetError)
    def has_group(self, name: str) -> bool:
        return name in self.file

    @reading(DatasetError)
    def states_dtype(self, program_id: str) -> np.dtype:
        """The stored dtype of a program's seen states (frames)."""
        return self.file[program_id]["s_h"].dtype

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_unique_ids(id_path: Path, ids: list[str]) -> None:
    """A repeated id would make one program count twice in its split (and in every accuracy)."""
    seen: dict[str, int] = {}
    for line, program_id in enumerate(ids, 1):
        if program_id in seen:
            raise DatasetError(f"{id_path}: id {program_id!r} is listed twice (lines {seen[program_id]} and {line})")
        seen[program_id] = line


def _check_demo_lengths(where: str, name: str, lengths: np.ndarray) -> None:
    """Every demonstration has at least its initial state; 0 would index its actions from the end."""
    short = np.flatnonzero(lengths < 1)
    if len(short):
        first = int(short[0])
        raise DatasetError(f"{where}: field {name!r} is {int(lengths[first])} for demo {first}; expected >= 1")


def _check_within(where: str, name: str, counts: np.ndarray, capacity: int, array: str) -> None:
    """Counts of a `*_len` field (one row per demo) lie in 0..capacity, the length of field `array`."""
    outside = np.argwhere((counts < 0) | (counts > capacity))
    if len(outside):
        demo = int(outside[0][0]) if counts.ndim else 0
        raise DatasetError(f"{where}: field {name!r} is {int(counts[tuple(outside[0])])} for demo {demo}; "
                           f"expected 0..{capacity} (the length of field {array!r})")


def _integer_array(where: str, name: str, value: object) -> np.ndarray:
    """A field that must hold integers (token or action ids), as int64; a string or float field is refused."""
    array = np.asarray(value)
    if array.dtype.kind not in "iub":
        raise DatasetError(f"{where}: field {name!r} holds {array.dtype} values ({value!r:.40}); expected integer ids")
    return array.astype(np.int64)
