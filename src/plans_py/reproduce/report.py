"""RUN_DIR/results.json, RUN_DIR/report.md and RUN_DIR/plots/*.png from the stages' outputs.

`results.json` holds only what the seeds determine (accuracies, outcome counts, kept demos), so an
interrupted and resumed run gives the same file as an uninterrupted one; wall-clock figures go to
`timing.json`. Every number in report.md names the file it comes from.
"""

from __future__ import annotations

import json
import statistics
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plans_py.evaluate import published
from plans_py.files import write_json_atomic, write_text_atomic
from plans_py.reproduce.config import ExperimentConfig
from plans_py.reproduce.stages import SolveRun, solve_runs

METRICS = ("execution", "program", "sequence", "semantic")
PAPER_BENCHMARK = {"karel": "karel", "vizdoom": "vizdoom", "vizdoom-ifelse": "vizdoom-ifelse"}


@dataclass(frozen=True)
class Cell:
    """One (specs source, k, filter) combination, aggregated over seeds."""

    source: str
    k: int
    filter: str
    values: dict[str, list[float]]  # metric -> one value (in %) per seed
    counts: dict[str, int]  # outcome -> summed over seeds
    files: tuple[str, ...]

    def mean(self, metric: str) -> float | None:
        values = self.values.get(metric) or []
        return statistics.fmean(values) if values else None

    def std(self, metric: str) -> float | None:
        values = self.values.get(metric) or []
        return statistics.pstdev(values) if len(values) > 1 else None


def _load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def _solutions(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def collect(config: ExperimentConfig, run_dir: Path) -> list[Cell]:
    groups: dict[tuple[str, int, str], list[SolveRun]] = {}
    for run in solve_runs(config):
        groups.setdefault((run.source, run.k, run.filter), []).append(run)
    cells = []
    for (source, k, filter_mode), runs in groups.items():
        values: dict[str, list[float]] = {m: [] for m in METRICS}
        counts: Counter[str] = Counter()
        files = []
        for run in runs:
            path = run_dir / "results" / f"{run.name}.json"
            summary = _load(path)["summary"]
            for metric in METRICS:
                value = summary["accuracy"].get(metric)
                if value is not None:
                    values[metric].append(100.0 * value)
            counts.update(summary["counts"])
            files.append(str(path.relative_to(run_dir)))
        cells.append(Cell(source, k, filter_mode, values, dict(counts), tuple(files)))
    return cells


def kept_demos(config: ExperimentConfig, run_dir: Path) -> dict[str, list[int]]:
    """Per filter: how many demonstrations the solver kept, one entry per program and seed, sorted
    (solutions files list programs in the order they finished)."""
    kept: dict[str, list[int]] = {}
    for run in solve_runs(config):
        if run.source != "network":
            continue
        rows = _solutions(run_dir / "solutions" / f"{run.name}.jsonl")
        kept.setdefault(run.filter, []).extend(len(row["kept_demos"]) for row in rows)
    return {mode: sorted(values) for mode, values in kept.items()}


def longest_calls(config: ExperimentConfig, run_dir: Path) -> dict[str, list[float]]:
    calls: dict[str, list[float]] = {}
    for run in solve_runs(config):
        rows = _solutions(run_dir / "solutions" / f"{run.name}.jsonl")
        label = "oracle" if run.source == "oracle" else run.filter
        calls.setdefault(label, []).extend(float(row["longest_call_s"]) for row in rows)
    return calls


def results_document(config: ExperimentConfig, cells: list[Cell], kept: dict[str, list[int]]) -> dict[str, Any]:
    return {
        "experiment": config.name,
        "env": config.env,
        "seeds": list(config.seeds),
        "cells": [
            {
                "source": c.source, "k": c.k, "filter": c.filter,
                "accuracy_percent": {m: c.values[m] for m in METRICS},
                "mean_percent": {m: c.mean(m) for m in METRICS},
                "std_percent": {m: c.std(m) for m in METRICS},
                "counts": c.counts,
                "files": list(c.files),
            }
            for c in cells
        ],
        "kept_demos": kept,
    }


def _fmt(mean: float | None, std: float | None = None) -> str:
    if mean is None:
        return "-"
    return f"{mean:.1f} ± {std:.1f}" if std is not None else f"{mean:.1f}"


def _accuracy_table(config: ExperimentConfig, cells: list[Cell], k: int) -> list[str]:
    benchmark = PAPER_BENCHMARK[config.env]
    lines = [
        "| model | execution | program | sequence | program (semantic) | source |",
        "|---|---|---|---|---|---|",
    ]
    for row in published.rows(benchmark):
        lines.append(f"| paper: {row.model} | {_fmt(row.execution, row.execution_std)} | "
                     f"{_fmt(row.program, row.program_std)} | {_fmt(row.sequence, row.sequence_std)} | - | "
                     f"{row.source} |")
    for cell in cells:
        if cell.k != k:
            continue
        label = "ours: oracle specs (ceiling)" if cell.source == "oracle" else f"ours: PLANS ({cell.filter})"
        lines.append(
            f"| {label} | " + " | ".join(_fmt(cell.mean(m), cell.std(m)) for m in METRICS)
            + f" | {', '.join(cell.files)} |"
        )
    return lines


def _failure_table(cells: list[Cell]) -> list[str]:
    outcomes = sorted({o for c in cells for o in c.counts})
    lines = ["| specs | k | filter | " + " | ".join(outcomes) + " |", "|---" * (3 + len(outcomes)) + "|"]
    for c in cells:
        lines.append(f"| {c.source} | {c.k} | {c.filter} | " + " | ".join(str(c.counts.get(o, 0)) for o in outcomes)
                     + " |")
    return lines


def plot_execution_vs_k(config: ExperimentConfig, cells: list[Cell], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for model, values in published.FIGURE_3.items():
        ax.plot(published.FIGURE_3_K, values, "--o", alpha=0.6, label=f"paper: {model} (ViZDoom)")
    for filter_mode in config.filters:
        points = sorted((c.k, c.mean("execution")) for c in cells if c.source == "network" and c.filter == filter_mode)
        if points:
            ax.plot([p[0] for p in points], [p[1] for p in points], "-s", label=f"ours: {filter_mode} ({config.env})")
    oracle = sorted((c.k, c.mean("execution")) for c in cells if c.source == "oracle")
    if oracle:
        ax.plot([p[0] for p in oracle], [p[1] for p in oracle], ":^", label=f"ours: oracle specs ({config.env})")
    ax.set_xlabel("observed demonstrations k")
    ax.set_ylabel("execution accuracy (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_histograms(data: dict[str, list[float]], xlabel: str, title: str, path: Path, log: bool = False) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    drawn = False
    for label, values in data.items():
        if values:
            ax.hist(values, bins=30, alpha=0.5, label=f"{label} (n={len(values)})")
            drawn = True
    if drawn:
        ax.legend(fontsize=8)
        if log:
            ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no data in this run", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("programs")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(config: ExperimentConfig, run_dir: Path, timing: dict[str, Any]) -> Path:
    cells = collect(config, run_dir)
    kept = kept_demos(config, run_dir)
    calls = longest_calls(config, run_dir)
    write_json_atomic(run_dir / "results.json", results_document(config, cells, kept))
    plots = run_dir / "plots"
    plots.mkdir(exist_ok=True)
    plot_execution_vs_k(config, cells, plots / "execution_vs_k.png")
    plot_histograms(calls, "longest solver call per program (s)", "Longest solver call", plots / "longest_call.png",
                    log=True)
    plot_histograms({f: [float(v) for v in vs] for f, vs in kept.items()}, "demonstrations kept",
                    "Demonstrations kept by the filter", plots / "kept_demos.png")
    benchmark = PAPER_BENCHMARK[config.env]
    lines = [f"# {config.name}: results", "",
             f"Config: `{config.path}` (copied to `config.toml`); environment `{config.env}`; seeds "
             f"{list(config.seeds)}; inference on the `{config.infer_split}` split. Ours are mean ± std over seeds "
             "(std only with several seeds); the paper's PLANS rows are mean ± std over 3 trained models. "
             "Program (semantic) counts execution-correct programs that are semantically equivalent to the ground "
             "truth (docs/evaluation.md). Each row names the files its numbers come from (relative to the run "
             "directory); paper rows name the table they come from.", ""]
    for k in config.infer_k:
        lines += [f"## Accuracy (%), k = {k}", "", *_accuracy_table(config, cells, k), ""]
    lines += ["## Outcomes (programs, summed over seeds)", "",
              "From the same results files; `correct` = execution-correct.", "", *_failure_table(cells), ""]
    paper_timing = published.TIMING.get("vizdoom" if benchmark.startswith("vizdoom") else "karel", {})
    lines += ["## Timing", "", f"From `timing.json`; paper: {published.TIMING_SOURCE}.", "",
              "| | ours | paper |", "|---|---|---|"]
    lines.append(f"| training (per model) | {_fmt_seconds(timing.get('train_s_per_model'))} | "
                 f"{paper_timing.get('training', '-')} |")
    lines.append(f"| inference of specifications, per program | {_fmt_seconds(timing.get('infer_s_per_program'))} | "
                 f"{paper_timing.get('inference_s', '-')} s |")
    for label, value in sorted(timing.get("mean_longest_call_s", {}).items()):
        lines.append(f"| mean longest solver call ({label}) | {_fmt_seconds(value)} | "
                     f"{paper_timing.get('longest_solver_call_s', '-')} s |")
    lines += ["", "## Plots", "",
              "![Execution accuracy against k](plots/execution_vs_k.png)", "",
              f"Execution accuracy against the number of observed demonstrations; the paper's curve is "
              f"{published.FIGURE_3_SOURCE} (ViZDoom).", "",
              "![Longest solver call](plots/longest_call.png)", "",
              "Distribution of the longest solver call per program (from the solutions files).", "",
              "![Demonstrations kept](plots/kept_demos.png)", "",
              "How many seen demonstrations each filter kept (from the solutions files' `kept_demos`).", ""]
    report = run_dir / "report.md"
    write_text_atomic(report, "\n".join(lines))
    return report


def _fmt_seconds(value: float | None) -> str:
    if value is None:
        return "-"
    if value >= 120:
        return f"{value / 60:.1f} min"
    return f"{value:.3g} s"


def summary_table(run_dir: Path) -> str:
    """The headline table of a finished run, for the terminal and the README."""
    document = _load(run_dir / "results.json")
    config_env = document["env"]
    lines = ["| model | k | execution | program | sequence | program (semantic) |", "|---|---|---|---|---|---|"]
    benchmark = PAPER_BENCHMARK[config_env]
    for row in published.rows(benchmark):
        if row.model.startswith("PLANS"):
            lines.append(f"| paper: {row.model} | {published.DATASETS.get(benchmark, {}).get('observed', '-')} | "
                         f"{row.execution:.1f} | {row.program:.1f} | {row.sequence:.1f} | - |")
    for cell in document["cells"]:
        label = "ours: oracle specs" if cell["source"] == "oracle" else f"ours: PLANS ({cell['filter']})"
        mean, std = cell["mean_percent"], cell["std_percent"]
        lines.append(f"| {label} | {cell['k']} | " + " | ".join(_fmt(mean[m], std[m]) for m in METRICS) + " |")
    return "\n".join(lines)
