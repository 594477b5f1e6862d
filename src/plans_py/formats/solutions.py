"""`solutions.jsonl`, the output of `plans solve`: one JSON object per program, and its `.meta.json`.

Keys (docs/evaluation.md), in the order `plans solve` writes them: RESULT_KEYS. "status" is one of
STATUSES, "program" a demo2program string or null. Only "id" and "status" are required by the reader
(and "program" when the status is "solved"); the timings default to 0 when absent or null, and must be
finite and >= 0. The bookkeeping fields that reports read are checked when present (not null): "num_demos",
"ladder_step" and "filter_step" integers >= 0, "kept_demos" distinct demonstration indices >= 0 and no
more of them than "num_demos", "filter_kept" a list of such lists. A line holding an object with a
"provenance" key and no "id" is the file's provenance header, kept for reports.

Schema version: SCHEMA. The file carries no version field today (every file written so far is version
1, and result files must stay byte-identical); a record or header that declares a field "schema" of
another value is refused, so a later version can be told apart by adding it.

A file that cannot be read as intended fails with `SolutionsError` naming the file and line: malformed
JSON, a value of the wrong type or out of range, an unknown status, a duplicated id, another schema. A program string
that does not parse is not a file error: it is the solver's output, counted by the evaluation as an
"unparsable" outcome (execution-failed, as in PLANS' `solver.py`, whose test step treats a translation
failure as a failed test; docs/evaluation.md).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plans_py.formats.json_files import read_json_object

SCHEMA = "plans-solutions/1"
RESULT_KEYS = (
    "id", "status", "program", "sketch", "ladder_step", "filter_step", "filter_value", "kept_demos",
    "filter_kept", "num_demos", "longest_call_s", "total_solver_s", "backend", "profile", "filter", "message",
)
STATUSES = ("solved", "unsat", "timeout", "error", "no_demos", "input_problem")
# Written after RESULT_KEYS by the profiles that choose among candidates (`plans-py`), and only there,
# so the paper profiles' lines stay what they were: how it chose, how many distinct programs it had,
# how many surface forms it scored, the chosen one's and the runner-up's log-probability (or null).
CHOICE_KEYS = ("choose", "candidates", "surface_forms", "log_prob", "runner_up_log_prob")
SETUP_KEYS = ("backend", "profile", "filter")
META_SUFFIX = ".meta.json"


class SolutionsError(ValueError):
    """A solutions file that is not valid JSONL of solution records."""


@dataclass(frozen=True)
class Solution:
    id: str
    status: str
    program: str | None
    longest_call_s: float
    total_solver_s: float
    setup: dict[str, Any]  # backend, profile, filter (None when absent)
    message: str | None
    line: int  # 1-based line number in the file


@dataclass(frozen=True)
class SolutionsFile:
    path: Path
    solutions: tuple[Solution, ...]
    provenance: dict[str, Any] | None


def _number(value: Any, where: str, key: str) -> float:
    if value is None:
        return 0.0
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise SolutionsError(f"{where}: field {key!r} must be a number of seconds (finite, >= 0) or null, "
                             f"got {value!r}")
    return float(value)


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _check_count(data: dict[str, Any], where: str, key: str) -> None:
    value = data.get(key)
    if value is not None and not _is_count(value):
        raise SolutionsError(f"{where}: field {key!r} is {value!r}; expected an integer >= 0 or null")


def _check_indices(value: Any, where: str, key: str) -> None:
    if not isinstance(value, list) or not all(map(_is_count, value)) or len(set(value)) != len(value):
        raise SolutionsError(f"{where}: field {key!r} is {value!r:.80}; expected a list of distinct demonstration "
                             "indices >= 0")


def _check_bookkeeping(data: dict[str, Any], where: str) -> None:
    """The fields reports count with (kept demonstrations, ladder and filter steps), where present."""
    for key in ("num_demos", "ladder_step", "filter_step"):
        _check_count(data, where, key)
    kept = data.get("kept_demos")
    if kept is not None:
        _check_indices(kept, where, "kept_demos")
        num_demos = data.get("num_demos")
        if num_demos is not None and len(kept) > num_demos:
            raise SolutionsError(f"{where}: field 'kept_demos' lists {len(kept)} demonstrations; expected at most "
                                 f"'num_demos' ({num_demos})")
    steps = data.get("filter_kept")
    if steps is not None:
        if not isinstance(steps, list):
            raise SolutionsError(f"{where}: field 'filter_kept' is {steps!r:.80}; expected a list of lists of "
                                 "demonstration indices")
        for i, step in enumerate(steps):
            _check_indices(step, where, f"filter_kept[{i}]")


def record_line(record: dict[str, Any]) -> str:
    """One line of solutions.jsonl: the record's RESULT_KEYS in their order (a missing key is an error
    of the caller, not a null), then CHOICE_KEYS where the record has "choose", newline-terminated."""
    keys = RESULT_KEYS + CHOICE_KEYS if "choose" in record else RESULT_KEYS
    return json.dumps({key: record[key] for key in keys}) + "\n"


def meta_path(solutions_path: str | Path) -> Path:
    """Where `plans solve` records what made `solutions_path`: `<solutions>.meta.json`."""
    return Path(f"{solutions_path}{META_SUFFIX}")


def _check_schema(data: Any, where: str) -> None:
    if isinstance(data, dict) and data.get("schema", SCHEMA) != SCHEMA:
        raise SolutionsError(f"{where}: field 'schema' is {data['schema']!r}; expected {SCHEMA!r} (or absent)")


def _solution(data: Any, where: str, line: int) -> Solution:
    if not isinstance(data, dict):
        raise SolutionsError(f"{where}: expected a JSON object, got {type(data).__name__}")
    for key in ("id", "status"):
        if key not in data:
            raise SolutionsError(f"{where}: field {key!r} is missing")
    if not isinstance(data["id"], str) or not data["id"]:
        raise SolutionsError(f"{where}: field 'id' must be a non-empty string, got {data['id']!r}")
    status = data["status"]
    if status not in STATUSES:
        raise SolutionsError(f"{where}: field 'status' is {status!r}; expected one of {', '.join(STATUSES)}")
    program = data.get("program")
    if program is not None and not isinstance(program, str):
        raise SolutionsError(f"{where}: field 'program' must be a program string or null, got {program!r}")
    if status == "solved" and "program" not in data:
        raise SolutionsError(f"{where}: status is 'solved' but field 'program' is missing")
    _check_bookkeeping(data, where)
    for key in SETUP_KEYS:  # grouped and printed by the evaluation: a name or null
        if data.get(key) is not None and not isinstance(data[key], str):
            raise SolutionsError(f"{where}: field {key!r} must be a string or null, got {data[key]!r:.60}")
    message = data.get("message")
    return Solution(
        id=data["id"],
        status=status,
        program=program,
        longest_call_s=_number(data.get("longest_call_s"), where, "longest_call_s"),
        total_solver_s=_number(data.get("total_solver_s"), where, "total_solver_s"),
        setup={key: data.get(key) for key in SETUP_KEYS},
        message=None if message is None else str(message),
        line=line,
    )


def read_solutions(path: str | Path) -> SolutionsFile:
    path = Path(path)
    if not path.is_file():
        raise SolutionsError(f"{path}: no such solutions file")
    solutions: list[Solution] = []
    provenance = None
    first_line: dict[str, int] = {}
    with path.open() as lines:
        for number, text in enumerate(lines, start=1):
            if not text.strip():
                continue
            where = f"{path}:{number}"
            try:
                data = json.loads(text)
            except json.JSONDecodeError as error:
                raise SolutionsError(f"{where}: not valid JSON ({error.msg} at column {error.colno})") from None
            _check_schema(data, where)
            if isinstance(data, dict) and "provenance" in data and "id" not in data:
                provenance = data["provenance"]
                continue
            solution = _solution(data, where, number)
            if solution.id in first_line:
                raise SolutionsError(f"{where}: id {solution.id!r} already appeared on line {first_line[solution.id]}")
            first_line[solution.id] = number
            solutions.append(solution)
    if not solutions:
        raise SolutionsError(f"{path}: holds no solution records")
    return SolutionsFile(path, tuple(solutions), provenance)


def recorded_dataset_identity(path: str | Path) -> str | None:
    """The identity of the dataset the solutions' specs came from, as `plans solve` recorded it in
    `<path>.meta.json` (field 'dataset_identity'); None when the meta file records none (specs written
    before identities were recorded). A missing meta file is a SolutionsError: without it nothing says
    which dataset the solutions belong to."""
    meta = meta_path(path)
    if not meta.is_file():
        raise SolutionsError(
            f"{meta}: missing; `plans solve` writes it beside {Path(path).name} to record which dataset the "
            "solutions were solved for (give --no-dataset-check to evaluate without that check)"
        )
    value = read_json_object(meta, SolutionsError, "the meta file of `plans solve`")
    identity = value.get("dataset_identity")
    if identity is not None and not isinstance(identity, str):
        raise SolutionsError(f"{meta}: field 'dataset_identity' must be a string, got {identity!r}")
    return identity


def check_dataset_identity(path: str | Path, dataset_dir: str | Path, identity: str) -> str | None:
    """Refuse solutions whose specs were inferred from another dataset than `dataset_dir` (identity), or
    that have no meta file. Returns a warning when the meta file records no identity, so that the check
    could not be made; None when it was."""
    recorded = recorded_dataset_identity(path)
    if recorded is None:
        return (f"{meta_path(path)}: records no 'dataset_identity' (specs from before it was recorded), so "
                f"nothing checks that these solutions belong to {dataset_dir}")
    if recorded != identity:
        raise SolutionsError(
            f"{path}.meta.json: field 'dataset_identity' ({recorded[:12]}) is not that of {dataset_dir} "
            f"({identity[:12]}): these solutions were solved from another dataset's specs"
        )
    return None
