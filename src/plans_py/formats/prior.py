"""`prior.json`, the output of `plans prior`: a learned program prior as counts (docs/synthesizer.md,
"The program prior").

    format      FORMAT, the schema version (a file without it is not a prior)
    model       kind, env, discount and the count tables the prior's probabilities are computed from
    training    what the counts were learned from: the split, how many programs, the SHA-256 of their texts
    dataset     the dataset directory and its identity (plans_py.identity)
    provenance  what made the file (command, code version; no timestamp, so a re-run is byte-identical)

A table holds the counts of one kind of choice (which statement comes next, which action, ...): its
`alphabet` (every symbol the choice can take), the `fields` of its most specific context, its `backoff`
(the contexts tried from most to least specific, each a subset of the fields, the last one empty) and
`counts` {context key: {symbol: count}}, the key being the context's values joined by CONTEXT_SEPARATOR.
Only counts are stored: the probabilities follow from them (plans_py.synth.prior), and integers keep the
file byte-identical from run to run.

This module checks the document's structure; plans_py.synth.prior checks that the tables are the ones its
model expects. Both raise PriorError naming the file and the field.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plans_py.formats.json_files import read_json_object
from plans_py.runtime.files import write_json_atomic

FORMAT = "plans-prior/1"
CONTEXT_SEPARATOR = "|"
KEYS = ("format", "model", "training", "dataset", "provenance")
MODEL_KEYS = ("kind", "env", "discount", "tables")
TABLE_KEYS = ("name", "alphabet", "fields", "backoff", "counts")


# No training split comes near this many events of one context (the full Karel split has a few million
# tokens in all); a larger count would let one symbol's smoothed probability round to 1 in floats, and
# the prior divides by 1 minus it.
MAX_COUNT = 10**9


class PriorError(ValueError):
    """A prior file that is missing, not JSON, or not a well-formed `plans prior` document."""


@dataclass(frozen=True)
class EventCounts:
    """How often each symbol of `alphabet` was chosen in each context of one kind of choice."""

    name: str
    alphabet: tuple[str, ...]
    fields: tuple[str, ...]
    backoff: tuple[tuple[str, ...], ...]
    # (context values in `fields` order, symbol, count), sorted: one canonical order for equal tables.
    counts: tuple[tuple[tuple[str, ...], str, int], ...]


@dataclass(frozen=True)
class PriorModel:
    """The parts of a model as stored (plans_py.synth.prior.ProgramPrior adds what it computes from them)."""

    kind: str
    env: str
    discount: float
    tables: tuple[EventCounts, ...]


@dataclass(frozen=True)
class PriorFile:
    """A prior document: the model and the records that say where it came from."""

    model: PriorModel
    training: dict[str, Any]
    dataset: dict[str, Any]
    provenance: dict[str, Any]


def context_key(values: Iterable[str]) -> str:
    return CONTEXT_SEPARATOR.join(values)


def _table_json(table: EventCounts) -> dict[str, Any]:
    counts: dict[str, dict[str, int]] = {}
    for context, symbol, count in table.counts:
        counts.setdefault(context_key(context), {})[symbol] = count
    return {
        "name": table.name,
        "alphabet": list(table.alphabet),
        "fields": list(table.fields),
        "backoff": [list(view) for view in table.backoff],
        "counts": counts,
    }


def prior_document(prior: PriorFile) -> dict[str, Any]:
    """The JSON object of a prior file (what write_prior writes)."""
    return {
        "format": FORMAT,
        "model": {
            "kind": prior.model.kind,
            "env": prior.model.env,
            "discount": prior.model.discount,
            "tables": [_table_json(table) for table in prior.model.tables],
        },
        "training": prior.training,
        "dataset": prior.dataset,
        "provenance": prior.provenance,
    }


def write_prior(path: str | os.PathLike[str], prior: PriorFile) -> None:
    """Write `prior` atomically (keys sorted: equal priors give equal bytes)."""
    write_json_atomic(path, prior_document(prior))


# -- reading -----------------------------------------------------------------------------------------


def _require(value: Mapping[str, Any], keys: tuple[str, ...], path: Path, where: str) -> None:
    for key in keys:
        if key not in value:
            raise PriorError(f"{path}: field {where + key!r} is missing; expected {', '.join(keys)}")


def _strings(value: object, path: Path, field: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
        raise PriorError(f"{path}: field {field!r} must be a list of strings")
    return tuple(value)


def _table(value: object, path: Path, field: str) -> EventCounts:
    if not isinstance(value, dict):
        raise PriorError(f"{path}: field {field!r} must be an object with {', '.join(TABLE_KEYS)}")
    _require(value, TABLE_KEYS, path, f"{field}.")
    if not isinstance(value["name"], str):
        raise PriorError(f"{path}: field '{field}.name' must be a string")
    alphabet = _strings(value["alphabet"], path, f"{field}.alphabet")
    fields = _strings(value["fields"], path, f"{field}.fields")
    if not isinstance(value["backoff"], list):
        raise PriorError(f"{path}: field '{field}.backoff' must be a list of lists of field names")
    backoff = tuple(_strings(view, path, f"{field}.backoff[{i}]") for i, view in enumerate(value["backoff"]))
    counts = value["counts"]
    if not isinstance(counts, dict):
        raise PriorError(f"{path}: field '{field}.counts' must be an object {{context: {{symbol: count}}}}")
    rows = []
    for key, by_symbol in counts.items():
        context = tuple(key.split(CONTEXT_SEPARATOR)) if fields else ()
        where = f"{field}.counts[{key!r}]"
        if len(context) != len(fields) or (not fields and key):
            raise PriorError(f"{path}: field {where!r}: the context has {len(context)} values; "
                             f"expected {len(fields)} ({', '.join(fields)})")
        if not isinstance(by_symbol, dict):
            raise PriorError(f"{path}: field {where!r} must be an object {{symbol: count}}")
        for symbol, count in by_symbol.items():
            if symbol not in alphabet:
                raise PriorError(f"{path}: field '{where}[{symbol!r}]': {symbol!r} is not in the table's alphabet")
            if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_COUNT:
                raise PriorError(f"{path}: field '{where}[{symbol!r}]' is {count!r:.40}; "
                                 f"expected a count in 1..{MAX_COUNT:,}")
            rows.append((context, symbol, count))
    return EventCounts(value["name"], alphabet, fields, backoff, tuple(sorted(rows)))


def read_prior(path: str | os.PathLike[str]) -> PriorFile:
    """The prior document at `path`, its structure checked; PriorError names the file and field."""
    path = Path(path)
    if not path.is_file():
        raise PriorError(f"{path}: no such prior file (written by `plans prior`)")
    value = read_json_object(path, PriorError, "a program prior written by `plans prior`")
    if "format" not in value:
        raise PriorError(f"{path}: field 'format' is missing; not a program prior written by `plans prior`")
    if value["format"] != FORMAT:
        raise PriorError(f"{path}: field 'format' is {value['format']!r}; expected {FORMAT!r}")
    _require(value, KEYS, path, "")
    model = value["model"]
    if not isinstance(model, dict):
        raise PriorError(f"{path}: field 'model' must be an object with {', '.join(MODEL_KEYS)}")
    _require(model, MODEL_KEYS, path, "model.")
    for key in ("kind", "env"):
        if not isinstance(model[key], str):
            raise PriorError(f"{path}: field 'model.{key}' must be a string")
    discount = model["discount"]
    if isinstance(discount, bool) or not isinstance(discount, (int, float)) or not 0 < discount < 1:
        raise PriorError(f"{path}: field 'model.discount' is {discount!r}; expected a number in (0, 1)")
    if not isinstance(model["tables"], list):
        raise PriorError(f"{path}: field 'model.tables' must be a list of tables")
    tables = tuple(_table(table, path, f"model.tables[{i}]") for i, table in enumerate(model["tables"]))
    for key in ("training", "dataset", "provenance"):
        if not isinstance(value[key], dict):
            raise PriorError(f"{path}: field {key!r} must be an object")
    return PriorFile(PriorModel(model["kind"], model["env"], float(discount), tables),
                     value["training"], value["dataset"], value["provenance"])


def holds_prior(path: str | os.PathLike[str]) -> bool:
    """Whether an existing file is a prior of some version (a JSON object whose `format` is plans-prior/N):
    `plans prior` replaces only such a file. guards.py knows no prior kind, it sees a JSON file."""
    try:
        value = read_json_object(Path(path), PriorError, "a program prior")
    except (PriorError, OSError):
        return False
    declared = value.get("format")
    return isinstance(declared, str) and declared.startswith("plans-prior/")
