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
from plans_py.files import AtomicHDF5, write_json_atomic
from plans_py.formats.json_files import check_version, read_json_object

FORMAT = "plans-specs/1"
SUMMARY_FORMAT = "plans-specs-summary/1"
SUMMARY_SUFFIX = ".summary.json"
FIELDS = ("demo_index", "num_actions", "actions", "action_conf", "perceptions", "perception_conf")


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
        attrs = self.file.attrs
        if attrs.get("format") != FORMAT:
            raise SpecsError(f"{self.path}: attribute 'format' is {attrs.get('format')!r}, expected {FORMAT!r}")
        self.env = str(attrs["env"])
        self.k = int(attrs["k"])
        self.source = str(attrs["source"])
        self.num_actions = int(attrs["num_actions"])
        self.num_perceptions = int(attrs["num_perceptions"])
        # The solver indexes the environment's action list with these ids, so a count that differs
        # from the vocabulary's would let out-of-range ids through as "valid".
        expected = VOCABULARIES[self.env].num_actions if self.env in VOCABULARIES else None
        if expected is not None and self.num_actions != expected:
            raise SpecsError(
                f"{self.path}: attribute 'num_actions' is {self.num_actions}; the {self.env} vocabulary has {expected}"
            )
        self.provenance = json.loads(attrs["provenance"])
        identity = attrs.get("dataset_identity")
        self.dataset_identity: str | None = None if identity is None else str(identity)
        self.ids: list[str] = list(self.file.keys())

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, program_id: str) -> ProgramSpec:
        if program_id not in self.file:
            raise SpecsError(f"{self.path}: no program {program_id!r}")
        group = self.file[program_id]
        for name in FIELDS:
            if name not in group:
                raise SpecsError(f"{self.path}: group {program_id!r}: field {name!r} is missing")
        data = {name: group[name][()] for name in FIELDS}
        _check_group_shapes(f"{self.path}: group {program_id!r}", data, self.num_perceptions)
        bad = (data["actions"] < 0) | (data["actions"] >= self.num_actions)
        if bad.any():
            raise SpecsError(
                f"{self.path}: group {program_id!r}: field 'actions' holds action id {int(data['actions'][bad][0])}; "
                f"expected 0..{self.num_actions - 1} (attribute 'num_actions')"
            )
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
        return ProgramSpec(program_id, tuple(demos), int(group.attrs.get("dropped", 0)))

    def __iter__(self) -> Iterator[ProgramSpec]:
        for program_id in self.ids:
            yield self[program_id]

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> Specs:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_group_shapes(where: str, data: dict[str, np.ndarray], num_perceptions: int) -> None:
    """The ragged arrays of one program agree with its num_actions (else DemoSpec would fail naming no file)."""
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
