"""`results.json`, the output of `plans evaluate`: one JSON object with three keys.

    provenance   what made the file (command, dataset and its identity, solutions and their SHA-256, ...)
    summary      counts per outcome, accuracies, timing (plans_py.evaluate.metrics.summarize)
    programs     one row per program (plans_py.evaluate.metrics.result_rows)

Schema version: SCHEMA. Like solutions.jsonl the file carries no version field (every file written so
far is version 1 and result files must stay byte-identical); one that declares a field "schema" of
another value is refused, so that a later version can be told apart by adding it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from plans_py.formats.json_files import check_version, read_json_object
from plans_py.runtime.files import write_json_atomic

SCHEMA = "plans-results/1"
KEYS = ("provenance", "summary", "programs")


class ResultsError(ValueError):
    """A results file that is missing, not JSON, or not a `plans evaluate` document."""


def write_results(path: str | Path, record: dict[str, Any]) -> None:
    """Write `record` (KEYS, checked) atomically to `path`, as given."""
    missing = [key for key in KEYS if key not in record]
    if missing:
        raise ResultsError(f"{path}: results record lacks field {missing[0]!r}; expected {', '.join(KEYS)}")
    write_json_atomic(path, record)


def read_results(path: str | Path) -> dict[str, Any]:
    """The results document at `path`, refused with one line naming the file and field."""
    path = Path(path)
    if not path.is_file():
        raise ResultsError(f"{path}: no such results file (written by `plans evaluate`)")
    value = read_json_object(path, ResultsError, "a results.json written by `plans evaluate`")
    check_version(value, path, "schema", SCHEMA, ResultsError)
    for key in KEYS:
        if key not in value:
            raise ResultsError(f"{path}: field {key!r} is missing; expected a results.json written by `plans evaluate` "
                               f"({', '.join(KEYS)})")
    if not isinstance(value["summary"], dict) or not isinstance(value["programs"], list):
        raise ResultsError(f"{path}: field 'summary' must be an object and 'programs' a list")
    return value
