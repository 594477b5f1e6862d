"""Specifications: what the solver is told about each seen demonstration (the `specs.h5` file).

For every program and every kept seen demonstration j: the n inferred actions (the end token
removed), the inferred perception vector of each of the n + 1 states, and the confidence (softmax
probability of the chosen class) of every one of those tokens. `plans infer` (network) and
`plans infer --oracle` (ground truth, confidence 1) write the same format; the layout is documented
in docs/specs.md.

HDF5 layout: root attributes `format` ("plans-specs/1"), `env`, `k`, `source`, `num_actions`,
`num_perceptions`, `provenance` (JSON), `dataset_identity` (identity.dataset_identity of the dataset
the specs were inferred from; absent in older files); one group per program id, holding ragged arrays

    demo_index       int16   [m]          which seen demonstration of the dataset each entry is
    num_actions      int16   [m]          n_j
    actions          int8    [sum n_j]    concatenated action indices (environment order)
    action_conf      float32 [sum n_j]
    perceptions      bool    [sum (n_j + 1), P]
    perception_conf  float32 [sum (n_j + 1), P]

and the attribute `dropped` (seen demonstrations left out, e.g. no end token was produced).

`Specs` refuses, naming the file, the group and the field or attribute, what the solver would otherwise
use wrongly (docs/specs.md, "Validation"): an `env` without a vocabulary, `k` below 1, `num_actions` or
`num_perceptions` other than the vocabulary's; in a group, a `demo_index` outside 0..k-1 or repeated,
`dropped` outside 0..k minus the demos kept, an action id outside the vocabulary, a confidence that is
not a finite number in [0, 1], ragged arrays that disagree with `num_actions`.

Schema version: the root attribute `format`; a file of another version is refused by `Specs`.

The sidecar `<specs>.summary.json` (`write_summary` / `read_summary`) holds what `plans infer` measured
while writing the specs (programs, dropped demos, exact-demo fraction, seconds per program, the token
calibration), so that reports can quote it. It carries no version field of its own (files written
before this module existed have none, and result files must stay identical): it is version
`SUMMARY_FORMAT`, and one that declares another `format` is refused.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from plans_py.dsl.vocab import VOCABULARIES
from plans_py.formats.hdf5_reading import reading
from plans_py.formats.json_files import check_version, read_json_object
from plans_py.runtime.files import AtomicHDF5, write_json_atomic

FORMAT = "plans-specs/1"
SUMMARY_FORMAT = "plans-specs-summary/1"
SUMMARY_SUFFIX = ".summary.json"
FIELDS = ("demo_index", "num_actions", "actions", "action_conf", "perceptions", "perception_conf")
ROOT_ATTRIBUTES = ("env", "k", "source", "num_actions", "num_perceptions", "provenance")


class SpecsError(ValueError):
    """A specs file that is missing, of another format, or inconsistent."""


@dataclass(frozen=True)
class DemoSpec:
    demo_index: int
    actions: tuple[int, ...]
    action_conf: np.ndarray  # [n] float
    perceptions: np.ndarray  # [n + 1, P] bool
    perception_conf: np.ndarray  # [n + 1, P] float

    def __post_init__(self) -> None:
        n = len(self.actions)
        if self.action_conf.shape != (n,):
            raise SpecsError(f"demo {self.demo_index}: {n} actions but action_conf has shape {self.action_conf.shape}")
        if self.perceptions.ndim != 2 or self.perceptions.shape[0] != n + 1:
            raise SpecsError(
                f"demo {self.demo_index}: {n} actions need {n + 1} perception vectors, "
                f"got shape {self.perceptions.shape}"
            )
        if self.perception_conf.shape != self.perceptions.shape:
            raise SpecsError(f"demo {self.demo_index}: perception_conf and perceptions differ in shape")

    @property
    def actionconf(self) -> float:
        """PLANS' action confidence: the least confident predicted action (end token excluded)."""
        return float(self.action_conf.min()) if len(self.actions) else 1.0

    @property
    def perconf(self) -> float:
        """PLANS' perception confidence: the least confident perception token, every state and primitive."""
        return float(self.perception_conf.min())

    def perception_lists(self) -> list[list[bool]]:
        return self.perceptions.astype(bool).tolist()


@dataclass(frozen=True)
class ProgramSpec:
    id: str
    demos: tuple[DemoSpec, ...]
    dropped: int = 0


class SpecsWriter:
    """Write a specs file atomically: it appears under its name only once `close()` succeeds."""

    def __init__(
        self, path: str | Path, env: str, k: int, source: str, num_actions: int, num_perceptions: int,
        provenance: dict | None = None, dataset_identity: str | None = None,
    ) -> None:
        self.path = Path(path)
        # A full disk ends the write with one line and no temporary file left (files.AtomicHDF5).
        self._out = AtomicHDF5(self.path)
        self.file = self._out.file
        attrs = {"format": FORMAT, "env": env, "k": k, "source": source, "num_actions": num_actions,
                 "num_perceptions": num_perceptions, "provenance": json.dumps(provenance or {}, default=str)}
        if dataset_identity is not None:
            attrs["dataset_identity"] = dataset_identity
        self.file.attrs.update(attrs)
        self.num_perceptions = num_perceptions

    def write(self, spec: ProgramSpec) -> None:
        group = self.file.create_group(spec.id)
        group.attrs["dropped"] = spec.dropped
        demos = spec.demos
        p = self.num_perceptions
        group["demo_index"] = np.array([d.demo_index for d in demos], dtype=np.int16)
        group["num_actions"] = np.array([len(d.actions) for d in demos], dtype=np.int16)
        group["actions"] = np.array([a for d in demos for a in d.actions], dtype=np.int8)
        group["action_conf"] = np.concatenate([d.action_conf for d in demos] or [np.zeros(0)]).astype(np.float32)
        group["perceptions"] = np.concatenate([d.perceptions for d in demos] or [np.zeros((0, p))]).astype(bool)
        group["perception_conf"] = np.concatenate(
            [d.perception_conf for d in demos] or [np.zeros((0, p))]
        ).astype(np.float32)
        self._out.check()

    def close(self) -> None:
        """Finish the file and move it into place."""
        self._out.commit()

    def abort(self) -> None:
        """Drop the unfinished file; an older complete file under `path` stays untouched."""
        self._out.discard()

    def __enter__(self) -> SpecsWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class Specs:
    """A specs file opened for reading."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise SpecsError(f"{self.path}: no such specs file")
        try:
            self.file = h5py.File(self.path, "r")
        except OSError as error:
            raise SpecsError(f"{self.path}: not a readable HDF5 file ({error})") from None
        try:
            self._read_attributes()
            self.ids: list[str] = self._read_ids()
        except BaseException:
            self.file.close()  # a refused file is not left open (and locked) behind the error
            raise

    @reading(SpecsError)
    def _read_ids(self) -> list[str]:
        return list(self.file.keys())

    @reading(SpecsError)
    def _read_attributes(self) -> None:
        """The root attributes, each checked against what the solver will do with it."""
        attrs = self.file.attrs
        if attrs.get("format") != FORMAT:
            raise SpecsError(f"{self.path}: attribute 'format' is {attrs.get('format')!r}, expected {FORMAT!r}")
        for name in ROOT_ATTRIBUTES:
            if name not in attrs:
                raise SpecsError(f"{self.path}: attribute {name!r} is missing; expected {', '.join(ROOT_ATTRIBUTES)}")
        self.env = str(attrs["env"])
        if self.env not in VOCABULARIES:
            raise SpecsError(f"{self.path}: attribute 'env' is {self.env!r}; expected one of: "
                             f"{', '.join(sorted(VOCABULARIES))}")
        vocab = VOCABULARIES[self.env]
        self.k = self._integer("k", 1, "an integer >= 1 (seen demonstrations per program)")
        self.source = str(attrs["source"])
        # The solver indexes the environment's action list with these ids, and the perception vectors
        # with those of the perceptions: a count that differs from the vocabulary's would let
        # out-of-range ids through as "valid".
        self.num_actions = self._integer("num_actions", vocab.num_actions, f"{vocab.num_actions} (the {self.env} "
                                         "vocabulary's actions)", exact=True)
        self.num_perceptions = self._integer("num_perceptions", vocab.num_perceptions, f"{vocab.num_perceptions} "
                                             f"(the {self.env} vocabulary's perceptions)", exact=True)
        try:
            self.provenance = json.loads(attrs["provenance"])
        except (TypeError, ValueError):
            raise SpecsError(f"{self.path}: attribute 'provenance' is not a JSON document") from None
        identity = attrs.get("dataset_identity")
        self.dataset_identity: str | None = None if identity is None else str(identity)

    def _integer(self, name: str, minimum: int, expected: str, exact: bool = False) -> int:
        """A root attribute that must be an integer >= minimum (== minimum when `exact`)."""
        value = _plain(self.file.attrs[name])
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum or (exact and value != minimum):
            raise SpecsError(f"{self.path}: attribute {name!r} is {value!r}; expected {expected}")
        return value

    def __len__(self) -> int:
        return len(self.ids)

    @reading(SpecsError)
    def __getitem__(self, program_id: str) -> ProgramSpec:
        if program_id not in self.file:
            raise SpecsError(f"{self.path}: no program {program_id!r}")
        group = self.file[program_id]
        for name in FIELDS:
            if name not in group:
                raise SpecsError(f"{self.path}: group {program_id!r}: field {name!r} is missing")
        data = {name: group[name][()] for name in FIELDS}
        _check_group_shapes(f"{self.path}: group {program_id!r}", data, self.num_perceptions)
        where = f"{self.path}: group {program_id!r}"
        bad = (data["actions"] < 0) | (data["actions"] >= self.num_actions)
        if bad.any():
            raise SpecsError(
                f"{where}: field 'actions' holds action id {int(data['actions'][bad][0])}; "
                f"expected 0..{self.num_actions - 1} (attribute 'num_actions')"
            )
        dropped = _check_demo_indices(where, data["demo_index"], group.attrs.get("dropped", 0), self.k)
        for name in ("action_conf", "perception_conf"):
            _check_confidences(where, name, data[name])
        demos = []
        a = s = 0
        for index, n in zip(data["demo_index"].tolist(), data["num_actions"].tolist(), strict=True):
            demos.append(DemoSpec(
                demo_index=index,
                actions=tuple(int(x) for x in data["actions"][a : a + n]),
                action_conf=data["action_conf"][a : a + n].astype(np.float64),
                perceptions=data["perceptions"][s : s + n + 1].astype(bool),
                perception_conf=data["perception_conf"][s : s + n + 1].astype(np.float64),
            ))
            a, s = a + n, s + n + 1
        if a != len(data["actions"]) or s != len(data["perceptions"]):
            raise SpecsError(f"{self.path}: group {program_id!r}: array lengths disagree with num_actions")
        return ProgramSpec(program_id, tuple(demos), dropped)

    def __iter__(self) -> Iterator[ProgramSpec]:
        for program_id in self.ids:
            yield self[program_id]

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> Specs:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_specs(path: str | Path) -> str:
    """Read every program of a specs file, so that a command refuses a bad file before it writes
    anything (SpecsError names the first problem); returns the file's environment."""
    with Specs(path) as specs:
        for _ in specs:
            pass
        return specs.env


def _check_group_shapes(where: str, data: dict[str, np.ndarray], num_perceptions: int) -> None:
    """The ragged arrays of one program agree with its num_actions (else DemoSpec would fail naming no file)."""
    for name, kinds, expected in (("num_actions", "iu", "integers"), ("actions", "iu", "integers"),
                                  ("demo_index", "iu", "integers"), ("perceptions", "biu", "booleans"),
                                  ("action_conf", "f", "floats"), ("perception_conf", "f", "floats")):
        if data[name].dtype.kind not in kinds:
            raise SpecsError(f"{where}: field {name!r} holds {data[name].dtype} values; expected {expected}")
    if data["num_actions"].ndim != 1 or (data["num_actions"] < 0).any():
        raise SpecsError(f"{where}: field 'num_actions' must be a 1-d array of counts >= 0")
    demos, total = len(data["num_actions"]), int(np.sum(data["num_actions"]))
    expected = {
        "demo_index": (demos,),
        "num_actions": (demos,),
        "actions": (total,),
        "action_conf": (total,),
        "perceptions": (total + demos, num_perceptions),
        "perception_conf": (total + demos, num_perceptions),
    }
    for name, shape in expected.items():
        if data[name].shape != shape:
            raise SpecsError(
                f"{where}: field {name!r} has shape {list(data[name].shape)}, expected {list(shape)} "
                f"({demos} demos with {total} actions in all)"
            )


def _check_demo_indices(where: str, demo_index: np.ndarray, dropped: object, k: int) -> int:
    """Each entry is a distinct seen demonstration 0..k-1, and with the dropped ones at most k; returns
    `dropped` as an int. The indices are recorded in the solutions (`kept_demos`) and index the dataset."""
    if demo_index.dtype.kind not in "iu":
        raise SpecsError(f"{where}: field 'demo_index' holds {demo_index.dtype} values; expected integers 0..{k - 1}")
    outside = np.flatnonzero((demo_index < 0) | (demo_index >= k))
    if len(outside):
        raise SpecsError(f"{where}: field 'demo_index' holds {int(demo_index[outside[0]])}; expected 0..{k - 1} "
                         "(attribute 'k': seen demonstrations per program)")
    values, counts = np.unique(demo_index, return_counts=True)
    if (counts > 1).any():
        raise SpecsError(f"{where}: field 'demo_index' holds {int(values[counts > 1][0])} twice; expected each "
                         "seen demonstration at most once")
    room, dropped = k - len(demo_index), _plain(dropped)
    if isinstance(dropped, bool) or not isinstance(dropped, int) or not 0 <= dropped <= room:
        raise SpecsError(f"{where}: attribute 'dropped' is {dropped!r}; expected 0..{room} (attribute 'k' = {k} "
                         f"minus the {len(demo_index)} demos stored)")
    return dropped


def _plain(value: object) -> object:
    """An HDF5 attribute as a Python value (numpy scalars unwrapped), for checks and messages alike."""
    return value.item() if isinstance(value, np.generic) else value


def _check_confidences(where: str, name: str, values: np.ndarray) -> None:
    """Confidences are probabilities: a NaN would pass no filter threshold and silently drop its demo."""
    if values.dtype.kind != "f":
        raise SpecsError(f"{where}: field {name!r} holds {values.dtype} values; expected finite numbers in [0, 1]")
    bad = np.flatnonzero(~(np.isfinite(values) & (values >= 0) & (values <= 1)))
    if len(bad):
        raise SpecsError(f"{where}: field {name!r} holds {float(values.flat[bad[0]])!r}; expected finite numbers "
                         "in [0, 1] (confidences)")


def exact_demo_spec(demo_index: int, actions: Sequence[int], perceptions: np.ndarray) -> DemoSpec:
    """A ground-truth specification: every token certain (confidence 1)."""
    perceptions = np.asarray(perceptions, dtype=bool)
    return DemoSpec(
        demo_index=demo_index,
        actions=tuple(int(a) for a in actions),
        action_conf=np.ones(len(actions)),
        perceptions=perceptions,
        perception_conf=np.ones(perceptions.shape),
    )


def summary_path(specs_path: str | Path) -> Path:
    """Where the summary of the specs file `specs_path` lives: beside it, `<specs>.summary.json`."""
    return Path(f"{specs_path}{SUMMARY_SUFFIX}")


def write_summary(specs_path: str | Path, summary: dict) -> Path:
    """Write the summary of `specs_path` atomically; the document is written as given (no version
    field is added, see the module docstring)."""
    path = summary_path(specs_path)
    write_json_atomic(path, summary)
    return path


def read_summary(specs_path: str | Path) -> dict:
    """The summary of `specs_path`, refused with one line naming the file when it is missing, not a
    JSON object, or of another format."""
    path = summary_path(specs_path)
    if not path.is_file():
        raise SpecsError(f"{path}: no such specs summary (written by `plans infer` beside {specs_path})")
    value = read_json_object(path, SpecsError, "the summary of `plans infer`")
    check_version(value, path, "format", SUMMARY_FORMAT, SpecsError)
    return value
