"""Text tables of results.json summaries: one result (`plans evaluate`) or several side by side
(`plans compare`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from plans_py.evaluate.metrics import OUTCOMES

ACCURACY_ROWS = (
    ("execution", "Execution accuracy (replay)"),
    ("execution_env", "Execution accuracy (environment)"),
    ("program", "Program accuracy (canonical form)"),
    ("sequence", "Sequence accuracy"),
    ("semantic", "Program accuracy (semantic)"),
)
TIMING_ROWS = (
    ("mean_longest_call_s", "Mean longest solver call (s)"),
    ("max_longest_call_s", "Max longest solver call (s)"),
    ("mean_total_solver_s", "Mean total solver time (s)"),
    ("max_total_solver_s", "Max total solver time (s)"),
)


class SummaryError(ValueError):
    """A results file whose summary lacks or mistypes what the tables print."""


def _number(value: object, optional: bool = False) -> bool:
    return (value is None and optional) or (isinstance(value, int | float) and not isinstance(value, bool))


def _counts(value: object, keys: tuple[str, ...]) -> bool:
    return isinstance(value, dict) and all(isinstance(value.get(k), int) and not isinstance(value.get(k), bool)
                                           for k in keys)


def check_summary(path: str | Path, results: dict[str, Any]) -> None:
    """Refuse, naming the file and field, a results document whose summary the tables cannot print."""
    summary = results["summary"]
    checks: list[tuple[str, bool, str]] = [
        ("provenance", isinstance(results.get("provenance"), dict), "an object"),
        *((f"summary.{key}", _counts({key: summary.get(key)}, (key,)), "an integer")
          for key in ("num_programs", "num_split_programs", "num_missing")),
        ("summary.accuracy", isinstance(summary.get("accuracy"), dict), "an object"),
        ("summary.counts", _counts(summary.get("counts"), OUTCOMES), f"integer counts of {', '.join(OUTCOMES)}"),
        ("summary.timing", isinstance(summary.get("timing"), dict), "an object"),
        ("summary.execution_disagreements", isinstance(summary.get("execution_disagreements"), list), "a list"),
        ("summary.setup", isinstance(summary.get("setup", {}), dict)
         and all(isinstance(v, list) for v in summary.get("setup", {}).values()), "an object of lists"),
    ]
    verdicts = summary.get("semantic_verdicts")
    checks.append(("summary.semantic_verdicts", verdicts is None or _counts(verdicts, ("equivalent", "different",
                   "unknown")), "null or counts of equivalent, different, unknown"))
    for where, ok, expected in checks:
        if not ok:
            raise SummaryError(f"{path}: field {where!r} is missing or not {expected}")
    for key, _ in ACCURACY_ROWS:
        if key not in summary["accuracy"] or not _number(summary["accuracy"][key], optional=True):
            raise SummaryError(f"{path}: field 'summary.accuracy.{key}' is missing or not a number or null")
    for key, _ in TIMING_ROWS:
        if not _number(summary["timing"].get(key)):
            raise SummaryError(f"{path}: field 'summary.timing.{key}' must be a number")


def label(results: dict[str, Any], path: str | Path | None = None) -> str:
    """A column label: --label if one was given, else the solver setup, else the file name."""
    given = results.get("provenance", {}).get("label")
    if given:
        return str(given)
    setup = results.get("summary", {}).get("setup", {})
    parts = [f"{key}={'+'.join(map(str, values))}" for key, values in setup.items() if values]
    if parts:
        return " ".join(parts)
    return Path(path).stem if path else "results"


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.2f} %"


def _seconds(value: float) -> str:
    return f"{value:.3f}"


def _rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    n = summary["num_programs"]
    of_split = f" (of {summary['num_split_programs']})" if summary["num_missing"] else ""
    rows = [("Programs evaluated", f"{n}{of_split}")]
    rows += [(name, _percent(summary["accuracy"][key])) for key, name in ACCURACY_ROWS]
    rows += [(f"  {outcome}", str(summary["counts"][outcome])) for outcome in OUTCOMES]
    verdicts = summary.get("semantic_verdicts")
    if verdicts:
        rows += [(f"  semantic {v}", str(verdicts[v])) for v in ("equivalent", "different", "unknown")]
    rows += [(name, _seconds(summary["timing"][key])) for key, name in TIMING_ROWS]
    return rows


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        pairs = enumerate(zip(cells, widths, strict=True))
        return "  ".join(cell.ljust(w) if i == 0 else cell.rjust(w) for i, (cell, w) in pairs)

    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)])


def format_summary(results: dict[str, Any]) -> str:
    summary = results["summary"]
    text = _table(["metric", label(results)], [[name, value] for name, value in _rows(summary)])
    notes = []
    if summary["num_missing"]:
        notes.append(f"note: {summary['num_missing']} programs of the split have no solution; "
                     "accuracies divide by the programs in the solutions file")
    if summary["execution_disagreements"]:
        ids = ", ".join(summary["execution_disagreements"][:5])
        notes.append(f"warning: replay and environment disagree on {len(summary['execution_disagreements'])} "
                     f"programs ({ids}); the environment is not deterministic or the traces are not its own")
    return "\n".join([text, *notes])


def format_comparison(results: list[dict[str, Any]], paths: list[str | Path]) -> str:
    labels = [label(r, p) for r, p in zip(results, paths, strict=True)]
    if len(set(labels)) < len(labels):  # ambiguous: fall back to the file paths
        labels = [f"{lab} ({p})" for lab, p in zip(labels, paths, strict=True)]
    header = ["metric", *labels]
    per_result = [_rows(r["summary"]) for r in results]
    names = [name for name, _ in per_result[0]]
    for rows in per_result[1:]:
        for name, _ in rows:
            if name not in names:
                names.append(name)
    lookup = [dict(rows) for rows in per_result]
    context = [
        ["dataset", *(str(r["provenance"].get("dataset", "-")) for r in results)],
        ["split", *(str(r["provenance"].get("split", "-")) for r in results)],
    ]
    body = context + [[name, *(values.get(name, "-") for values in lookup)] for name in names]
    return _table(header, body)
