"""Reading the JSON documents of formats/ (generation.json, results.json, the specs summary, the
solutions meta file): one object per file, refused with one line that names the file and what it
should have been, in the error type of the format that reads it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_json_object(path: Path, error: type[Exception], expected: str) -> dict[str, Any]:
    """The JSON object in `path`; `error` when the file is not JSON or not an object. `expected` says
    what the file should be, e.g. "the results of `plans evaluate`"."""
    try:
        value = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise error(f"{path}: not valid JSON; expected {expected}") from None
    if not isinstance(value, dict):
        raise error(f"{path}: expected a JSON object, got {type(value).__name__}")
    return value


def check_version(value: dict[str, Any], path: Path, field: str, expected: str, error: type[Exception]) -> None:
    """Refuse a document that declares another schema version in `field` (absent means `expected`:
    files written before the field existed)."""
    declared = value.get(field, expected)
    if declared != expected:
        raise error(f"{path}: field {field!r} is {declared!r}; expected {expected!r} (or absent)")
