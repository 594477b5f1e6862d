"""`plans compare --paired A.json B.json`: two results files of `plans evaluate` on the same programs,
compared program by program (docs/evaluation.md, "Intervals and paired comparisons").

Per metric: both accuracies, the programs only A gets right and only B gets right, the exact McNemar
test's two-sided p-value on those, and a paired-bootstrap 95 % interval of accuracy(A) - accuracy(B).
Programs are matched by id; files whose id sets differ are refused, since the numbers would then
compare different test sets.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plans_py.evaluate.intervals import (
    CONFIDENCE,
    METRICS,
    discordant,
    has_metric,
    mcnemar_exact,
    outcome_vector,
    paired_difference_interval,
)
from plans_py.evaluate.report import _table, label


@dataclass(frozen=True)
class PairedMetric:
    metric: str
    accuracy_a: float  # %
    accuracy_b: float  # %
    only_a: int
    only_b: int
    p_value: float
    difference: float  # accuracy_a - accuracy_b, percentage points
    interval: tuple[float, float]  # of the difference


def _rows_by_id(document: dict[str, Any], path: str | Path) -> dict[str, dict[str, Any]]:
    programs = document.get("programs")
    if not isinstance(programs, list):
        raise ValueError(f"{path}: no per-program rows ('programs'); a paired comparison needs them")
    by_id: dict[str, dict[str, Any]] = {}
    for number, row in enumerate(programs):
        if not isinstance(row, dict) or not all(key in row for key in ("id", "execution", "program", "sequence")):
            raise ValueError(f"{path}: programs[{number}] lacks id, execution, program or sequence")
        if not all(isinstance(row[key], bool) for key in ("execution", "program", "sequence")):
            raise ValueError(f"{path}: programs[{number}]: execution, program and sequence must be true or false")
        if not isinstance(row["id"], str):
            raise ValueError(f"{path}: programs[{number}]: id must be a string")
        if row["id"] in by_id:
            raise ValueError(f"{path}: program id {row['id']!r} appears twice")
        by_id[row["id"]] = row
    return by_id


def matched_rows(
    a: dict[str, Any], b: dict[str, Any], path_a: str | Path, path_b: str | Path
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Both files' program rows in the same (id) order; refused, naming both files, when the ids differ."""
    rows_a, rows_b = _rows_by_id(a, path_a), _rows_by_id(b, path_b)
    if rows_a.keys() != rows_b.keys():
        only_a, only_b = sorted(rows_a.keys() - rows_b.keys()), sorted(rows_b.keys() - rows_a.keys())
        example = f"{only_a[0]!r} only in the first" if only_a else f"{only_b[0]!r} only in the second"
        raise ValueError(f"{path_a} and {path_b} are not results on the same programs "
                         f"({len(only_a)} ids only in the first, {len(only_b)} only in the second, e.g. {example})")
    if not rows_a:
        raise ValueError(f"{path_a} and {path_b} have no programs to compare")
    ids = sorted(rows_a)
    return [rows_a[i] for i in ids], [rows_b[i] for i in ids]


def paired_metrics(rows_a: list[dict[str, Any]], rows_b: list[dict[str, Any]]) -> list[PairedMetric]:
    """One entry per metric both sides have (semantic only when both were checked for it)."""
    out = []
    for metric in METRICS:
        if not (has_metric(rows_a, metric) and has_metric(rows_b, metric)):
            continue
        a, b = outcome_vector(rows_a, metric), outcome_vector(rows_b, metric)
        only_a, only_b = discordant(a, b)
        n = len(a)
        accuracy_a, accuracy_b = 100.0 * sum(a) / n, 100.0 * sum(b) / n
        out.append(PairedMetric(metric, accuracy_a, accuracy_b, only_a, only_b, mcnemar_exact(only_a, only_b),
                                accuracy_a - accuracy_b, paired_difference_interval(a, b)))
    return out


def _p(value: float) -> str:
    return f"{value:.3g}" if value >= 1e-4 else f"{value:.1e}"


def format_paired(a: dict[str, Any], b: dict[str, Any], path_a: str | Path, path_b: str | Path) -> str:
    rows_a, rows_b = matched_rows(a, b, path_a, path_b)
    metrics = paired_metrics(rows_a, rows_b)
    header = ["metric", "A", "B", "only A", "only B", "McNemar p", f"A - B [{100 * CONFIDENCE:g} %]"]
    body = [[m.metric, f"{m.accuracy_a:.2f} %", f"{m.accuracy_b:.2f} %", str(m.only_a), str(m.only_b), _p(m.p_value),
             f"{m.difference:+.2f} [{m.interval[0]:+.2f}, {m.interval[1]:+.2f}]"] for m in metrics]
    lines = [f"A: {path_a} ({label(a, path_a)})", f"B: {path_b} ({label(b, path_b)})",
             f"{len(rows_a)} programs, matched by id", "", _table(header, body), "",
             "only A / only B: programs one side gets right and the other not; McNemar p: exact two-sided test on "
             "those; A - B: percentage points, paired bootstrap over programs."]
    missing = [m for m in METRICS if m not in {p.metric for p in metrics}]
    if missing:
        lines.append(f"not compared: {', '.join(missing)} (not in both files)")
    return "\n".join(lines)
