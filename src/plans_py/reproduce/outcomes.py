"""Per-program outcomes of a published run, so that a reader can recompute every number of its report.

    write_outcomes(RUN_DIR, TARGET)    for every cell's runs, TARGET/solutions/RUN.jsonl.gz (the solutions
                                       file as `plans solve` wrote it) and TARGET/outcomes/RUN.jsonl.gz
                                       (one line per program: id, outcome, execution, program, sequence,
                                       semantic verdict, in_train, from the run's results/RUN.json)
    check_outcomes(TARGET)             recomputes each cell of TARGET/results.json (accuracy_percent,
                                       mean_percent, counts, interval_percent, overlap) from those files; returns
                                       what disagrees, nothing when all agree

    python -m plans_py.reproduce.outcomes check PUBLISHED_DIR...

TARGET is a published run (docs/results/NAME, beside its results.json). The gzip files have a fixed
mtime and no file name in their header, so the same input always gives the same bytes; a solutions
file is copied byte for byte inside the gzip, so its SHA-256 is the one its results file recorded.
"""

from __future__ import annotations

import gzip
import io
import json
import statistics
import sys
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from plans_py.evaluate.intervals import METRICS, cell_intervals, has_metric, row_outcome
from plans_py.evaluate.metrics import overlap_cell
from plans_py.formats.results import read_results
from plans_py.formats.run_layout import RunLayout
from plans_py.runtime.files import atomic_path

OUTCOME_KEYS = ("id", "outcome", "execution", "program", "sequence", "semantic", "in_train")


def gzip_bytes(data: bytes) -> bytes:
    """`data` gzip'd reproducibly: mtime 0, no file name, the same level always."""
    buffer = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buffer, compresslevel=9, mtime=0) as stream:
        stream.write(data)
    return buffer.getvalue()


def outcome_lines(programs: Iterable[dict[str, Any]]) -> bytes:
    """The outcomes file's text: one compact JSON object per program, in the results file's order."""
    return b"".join(
        json.dumps({key: row.get(key) for key in OUTCOME_KEYS}, separators=(",", ":")).encode() + b"\n"
        for row in programs
    )


def run_names(cell: dict[str, Any]) -> list[str]:
    """The runs of a report cell, from its `files` (results/RUN.json)."""
    return [Path(name).stem for name in cell["files"]]


def published_solutions(target: Path, run: str) -> Path:
    return RunLayout(target).published_solutions(run)


def published_outcomes(target: Path, run: str) -> Path:
    return RunLayout(target).published_outcomes(run)


def write_outcomes(run_dir: Path, target: Path) -> list[Path]:
    """Write the solutions and outcomes of every run of `run_dir`'s report cells under `target`; the
    files written, in cell order."""
    layout = RunLayout(run_dir)
    document = json.loads(layout.report_results.read_text())
    written = []
    for cell in document["cells"]:
        for run in run_names(cell):
            results = read_results(layout.results(run))
            for path, data in ((published_solutions(target, run), layout.solutions(run).read_bytes()),
                               (published_outcomes(target, run), outcome_lines(results["programs"]))):
                with atomic_path(path) as tmp:
                    tmp.write_bytes(gzip_bytes(data))
                written.append(path)
    return written


def read_outcomes(path: Path) -> list[dict[str, Any]]:
    with gzip.open(path, "rt") as stream:
        return [json.loads(line) for line in stream if line.strip()]


def recomputed_cell(per_run: list[list[dict[str, Any]]], with_interval: bool = True) -> dict[str, Any]:
    """A cell's numbers, computed from its runs' outcome rows the way `plans evaluate` and the report
    compute them from the results files (fractions of all programs, then percent, mean over runs)."""
    values: dict[str, list[float]] = {m: [] for m in METRICS}
    counts: Counter[str] = Counter()
    for rows in per_run:
        n = len(rows)
        for metric in METRICS:
            if has_metric(rows, metric):
                right = sum(bool(row_outcome(row, metric)) for row in rows)
                values[metric].append(100.0 * (right / n if n else 0.0))
        counts.update(row["outcome"] for row in rows)
    cell = {
        "accuracy_percent": values,
        "mean_percent": {m: statistics.fmean(v) if v else None for m, v in values.items()},
        "counts": dict(counts),
    }
    if with_interval:
        cell["interval_percent"] = cell_intervals(per_run)
    cell["overlap"] = overlap_cell(per_run)
    return cell


def check_outcomes(target: Path) -> list[str]:
    """What in `target`/results.json its outcome files do not reproduce, one line each (empty: all of it)."""
    document = json.loads((target / "results.json").read_text())
    problems = []
    for cell in document["cells"]:
        name = f"cell {cell['source']} k={cell['k']} {cell['filter']} {cell.get('variant', '')}".rstrip()
        per_run = []
        for run in run_names(cell):
            path = published_outcomes(target, run)
            if not path.is_file():
                problems.append(f"{name}: {path} is missing")
                break
            per_run.append(read_outcomes(path))
        else:
            again = recomputed_cell(per_run, with_interval="interval_percent" in cell)
            counts = {o: n for o, n in cell["counts"].items() if n}
            if {o: n for o, n in again["counts"].items() if n} != counts:
                problems.append(f"{name}: counts {again['counts']} from the outcomes, {counts} in results.json")
            for key in ("accuracy_percent", "mean_percent", "interval_percent", "overlap"):
                if key in again and key in cell and again[key] != cell[key]:
                    problems.append(f"{name}: {key} {again[key]} from the outcomes, {cell[key]} in results.json")
    return problems


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] != "check":
        print(__doc__, file=sys.stderr)
        return 2
    failed = False
    for target in map(Path, argv[1:]):
        problems = check_outcomes(target)
        for line in problems:
            print(f"{target}: {line}")
        if not problems:
            print(f"{target}: every cell agrees with its outcomes")
        failed = failed or bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
