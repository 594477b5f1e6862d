"""RUN_DIR/results.json, RUN_DIR/report.md and RUN_DIR/plots/*.png from the stages' outputs.

`results.json` holds only what the seeds determine (accuracies, outcome counts, kept demos), so an
interrupted and resumed run gives the same file as an uninterrupted one; wall-clock figures go to
`timing.json`. Every number in report.md names the file it comes from.
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plans_py.envs import benchmark_environment
from plans_py.evaluate import intervals, published
from plans_py.evaluate.metrics import OVERLAP_METRICS, overlap_cell
from plans_py.formats.results import read_results
from plans_py.formats.run_layout import RunLayout
from plans_py.formats.specs import read_summary
from plans_py.reproduce.config import ExperimentConfig
from plans_py.reproduce.stages import SolveRun, quality_runs, solve_runs
from plans_py.runtime.files import write_json_atomic, write_text_atomic

METRICS = ("execution", "program", "sequence", "semantic")
PAPER_BENCHMARK = {"karel": "karel", "vizdoom": "vizdoom", "vizdoom-ifelse": "vizdoom-ifelse"}


@dataclass(frozen=True)
class Cell:
    """One (specs source, k, filter, [solve] variant) combination, aggregated over seeds."""

    source: str
    k: int
    filter: str
    values: dict[str, list[float]]  # metric -> one value (in %) per seed
    counts: dict[str, int]  # outcome -> summed over seeds
    files: tuple[str, ...]
    variant: str = ""  # "" for the config's first [solve] variant, else "PROFILE_CHOICE"
    interval: dict[str, list[float] | None] = dataclasses.field(default_factory=dict)  # metric -> [lo, hi] %
    overlap: dict[str, Any] | None = None  # in_train / novel test programs apart (metrics.overlap_cell)

    @property
    def label(self) -> str:
        """The row name in the report's tables."""
        base = "ours: oracle specs (ceiling)" if self.source == "oracle" else f"ours: PLANS ({self.filter})"
        return base if not self.variant else f"{base}, {variant_words(self.variant)}"

    def mean(self, metric: str) -> float | None:
        values = self.values.get(metric) or []
        return statistics.fmean(values) if values else None

    def std(self, metric: str) -> float | None:
        values = self.values.get(metric) or []
        return statistics.pstdev(values) if len(values) > 1 else None


def variant_words(variant: str) -> str:
    """"plans-py_prior" -> "plans-py profile, prior choice"."""
    profile, _, choose = variant.rpartition("_")
    return f"{profile} profile, {choose} choice"


def _load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def _solutions(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def collect(config: ExperimentConfig, run_dir: Path) -> list[Cell]:
    groups: dict[tuple[str, int, str, str], list[SolveRun]] = {}
    for run in solve_runs(config):
        groups.setdefault((run.source, run.k, run.filter, run.variant), []).append(run)
    cells = []
    for (source, k, filter_mode, variant), runs in groups.items():
        values: dict[str, list[float]] = {m: [] for m in METRICS}
        counts: Counter[str] = Counter()
        files = []
        rows = []
        for run in runs:
            path = RunLayout(run_dir).results(run.name)
            document = read_results(path)
            summary = document["summary"]
            rows.append(document["programs"])
            for metric in METRICS:
                value = summary["accuracy"].get(metric)
                if value is not None:
                    values[metric].append(100.0 * value)
            counts.update(summary["counts"])
            files.append(str(path.relative_to(run_dir)))
        cells.append(Cell(source, k, filter_mode, values, dict(counts), tuple(files), variant,
                          intervals.cell_intervals(rows), overlap_cell(rows)))
    return cells


def kept_k(config: ExperimentConfig) -> int:
    """The k of the kept-demonstrations plot: the network's training k when inferred at, else the largest."""
    return config.quality_k if config.quality_k in config.infer_k else max(config.infer_k)


def kept_demos(config: ExperimentConfig, run_dir: Path) -> dict[str, dict[str, list[int]]]:
    """Per filter and outcome (`status`): how many demonstrations the solver was given, one entry per
    program and seed, sorted (solutions files list programs in the order they finished). Outcomes stay
    apart: a solved program's count is its winning filter step's, a failed one's what the solver was
    shown before giving up (docs/synthesizer.md). Only the runs at `kept_k(config)`: counts at different
    k are not comparable."""
    kept: dict[str, dict[str, list[int]]] = {}
    for run in solve_runs(config):
        if run.source != "network" or run.k != kept_k(config) or not run.main:
            continue
        by_status = kept.setdefault(run.filter, {})
        for row in _solutions(RunLayout(run_dir).solutions(run.name)):
            by_status.setdefault(row["status"], []).append(len(row["kept_demos"]))
    return {mode: {status: sorted(v) for status, v in sorted(by_status.items())} for mode, by_status in kept.items()}


def longest_calls(config: ExperimentConfig, run_dir: Path) -> dict[str, list[float]]:
    calls: dict[str, list[float]] = {}
    for run in solve_runs(config):
        rows = _solutions(RunLayout(run_dir).solutions(run.name))
        label = "oracle" if run.source == "oracle" else run.filter
        label += f", {variant_words(run.variant)}" if run.variant else ""
        calls.setdefault(label, []).extend(float(row["longest_call_s"]) for row in rows)
    return calls


@dataclass(frozen=True)
class QualityPoint:
    """One (specs of some quality, filter) run of the spec-quality sweep."""

    source: str  # "checkpoint" (the network at a kept training step) or "noise" (oracle + noise)
    seed: int | None
    level: float  # the training step, or the noise probability
    filter: str
    quality: float | None  # % of the specs' demonstrations exactly right
    execution: float | None  # %
    counts: dict[str, int]
    specs: str
    results: str


def quality_points(config: ExperimentConfig, run_dir: Path) -> list[QualityPoint]:
    points = []
    layout = RunLayout(run_dir)
    for run in quality_runs(config):
        specs = layout.relative(layout.specs_summary(run.specs_name))
        results = layout.relative(layout.results(run.name))
        exact = read_summary(layout.specs(run.specs_name)).get("exact_demo_fraction")
        summary = read_results(layout.results(run.name))["summary"]
        execution = summary["accuracy"].get("execution")
        level = run.step if run.source == "checkpoint" else run.noise
        points.append(QualityPoint(
            run.source, run.seed, float(level), run.filter, None if exact is None else 100.0 * exact,
            None if execution is None else 100.0 * execution, dict(summary["counts"]), str(specs), str(results),
        ))
    return points


def calibration(config: ExperimentConfig, run_dir: Path) -> dict[str, dict[str, Any]]:
    """The token calibration of the network's specs (from `plans infer`'s summaries), per specs file: those
    of the kept checkpoints when there are, else the main runs'."""
    names = sorted({p.specs_name for p in quality_runs(config) if p.source == "checkpoint"})
    if not names:
        names = sorted({r.specs_name for r in solve_runs(config) if r.source == "network"})
    out = {}
    for name in names:
        summary = read_summary(RunLayout(run_dir).specs(name))
        if "calibration" in summary:
            out[name] = {"checkpoint_step": summary.get("checkpoint_step"), **summary["calibration"]}
    return out


def results_document(
    config: ExperimentConfig, cells: list[Cell], kept: dict[str, dict[str, list[int]]],
    quality: list[QualityPoint] = (), calibrated: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    return {
        "experiment": config.name,
        "env": config.env,
        "seeds": list(config.seeds),
        "interval": {"confidence": intervals.CONFIDENCE, "replicates": intervals.REPLICATES,
                     "rng_seed": intervals.RNG_SEED, "method": intervals.METHOD},
        "cells": [
            {
                "source": c.source, "k": c.k, "filter": c.filter, **({"variant": c.variant} if c.variant else {}),
                "accuracy_percent": {m: c.values[m] for m in METRICS},
                "mean_percent": {m: c.mean(m) for m in METRICS},
                "std_percent": {m: c.std(m) for m in METRICS},
                "interval_percent": {m: c.interval.get(m) for m in METRICS},
                "overlap": c.overlap,
                "counts": c.counts,
                "files": list(c.files),
            }
            for c in cells
        ],
        "kept_demos": kept,
        "spec_quality": [dataclasses.asdict(p) for p in quality],
        "calibration": calibrated or {},
    }


def _fmt(mean: float | None, std: float | None = None, interval: list[float] | None = None) -> str:
    if mean is None:
        return "-"
    text = f"{mean:.1f} ± {std:.1f}" if std is not None else f"{mean:.1f}"
    return text if interval is None else f"{text} [{interval[0]:.1f}, {interval[1]:.1f}]"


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
        lines.append(
            f"| {cell.label} | " + " | ".join(_fmt(cell.mean(m), cell.std(m), cell.interval.get(m)) for m in METRICS)
            + f" | {', '.join(cell.files)} |"
        )
    return lines


def _overlap_table(cells: list[Cell]) -> list[str]:
    """Each cell's accuracies on the test programs whose string is a train-split program, and on the
    others; [] when no cell knows which are which."""
    known = [c for c in cells if c.overlap is not None]
    if not known:
        return []
    lines = ["| specs | k | filter | variant | in train: programs | execution | program | sequence "
             "| novel: programs | execution | program | sequence |", "|---" * 12 + "|"]
    for c in known:
        variant = variant_words(c.variant) if c.variant else "-"
        groups = [c.overlap[name] for name in ("in_train", "novel")]
        lines.append(f"| {c.source} | {c.k} | {c.filter} | {variant} | " + " | ".join(
            f"{g['num_programs']} | " + " | ".join(_fmt(g["mean_percent"][m]) for m in OVERLAP_METRICS)
            for g in groups) + " |")
    return lines


def _failure_table(cells: list[Cell]) -> list[str]:
    outcomes = sorted({o for c in cells for o in c.counts})
    lines = ["| specs | k | filter | variant | " + " | ".join(outcomes) + " |", "|---" * (4 + len(outcomes)) + "|"]
    for c in cells:
        variant = variant_words(c.variant) if c.variant else "-"
        lines.append(f"| {c.source} | {c.k} | {c.filter} | {variant} | "
                     + " | ".join(str(c.counts.get(o, 0)) for o in outcomes) + " |")
    return lines


def has_paper_k_curve(config: ExperimentConfig) -> bool:
    return config.env == "vizdoom"


def k_curves(config: ExperimentConfig, cells: list[Cell]) -> list[tuple[str, str, list[int], list[float]]]:
    """(label, line style, k values, execution %) of each curve of the k plot."""
    curves = []
    # Figure 3 is the main ViZDoom benchmark only; a curve of another environment (or of the if-else
    # benchmark) beside it would compare unlike with unlike, so those plots show ours alone.
    if has_paper_k_curve(config):
        for model, values in published.FIGURE_3.items():
            curves.append((f"paper: {model}", "--o", list(published.FIGURE_3_K), list(values)))
    ours = [(f"ours: {f}", "-s", "network", f) for f in config.filters] + [("ours: oracle specs", ":^", "oracle", None)]
    for label, style, source, filter_mode in ours:
        points = sorted((c.k, c.mean("execution")) for c in cells if c.source == source and not c.variant
                        and (filter_mode is None or c.filter == filter_mode) and c.mean("execution") is not None)
        if points:
            curves.append((label, style, [p[0] for p in points], [p[1] for p in points]))
    return curves


def plot_execution_vs_k(config: ExperimentConfig, cells: list[Cell], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, style, ks, values in k_curves(config, cells):
        ax.plot(ks, values, style, alpha=0.6 if label.startswith("paper") else 1.0, label=label)
    _axes(ax, f"{config.env}: execution accuracy against k", "observed demonstrations k", "execution accuracy (%)",
          ylim=(0, 100), legend=7)
    _save(plt, fig, path)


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
    _save(plt, fig, path)


def plot_kept_demos(kept: dict[str, dict[str, list[int]]], k: int, path: Path) -> None:
    """One panel per filter, the programs' kept-demo counts stacked by outcome (solved, unsat, ...)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = list(kept) or ["-"]
    fig, axes = plt.subplots(1, len(modes), figsize=(4 * len(modes), 3.5), squeeze=False, sharey=True)
    for ax, mode in zip(axes[0], modes, strict=True):
        groups = kept.get(mode, {})
        counts = [v for values in groups.values() for v in values]
        if counts:
            bins = [b - 0.5 for b in range(max(counts) + 2)]
            ax.hist(list(groups.values()), bins=bins, stacked=True,
                    label=[f"{status} (n={len(v)})" for status, v in groups.items()])
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no data in this run", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(f"filter: {mode}, k = {k}")
        ax.set_xlim(-0.5, k + 0.5)
        ax.set_xlabel("demonstrations given to the solver")
    axes[0][0].set_ylabel("programs")
    _save(plt, fig, path)


LABEL_GAP = 6.0  # percent of an axis: quality points nearer than this to each other share one label


def plot_execution_vs_quality(config: ExperimentConfig, points: list[QualityPoint], path: Path) -> None:
    """Execution accuracy against spec quality, one line per filter joined in training-step or noise order
    (the last filter's points labelled with it); the network's kept checkpoints and the noisy oracle in
    separate panels (different sources of error)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(s, t) for s, t in (("checkpoint", "network at kept checkpoints"), ("noise", "oracle + noise"))
              if any(p.source == s for p in points)] or [("-", "no spec-quality runs in this config")]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (source, title) in zip(axes[0], panels, strict=True):
        for filter_mode in config.filters:
            # Joined in the order of their level (training step, noise p), not of their quality: a network's
            # exact-demo fraction can stall while its confidences still improve, and the line shows that.
            mine = sorted((p.level, p.quality, p.execution) for p in points if p.source == source
                          and p.filter == filter_mode and p.quality is not None and p.execution is not None)
            if mine:
                ax.plot([m[1] for m in mine], [m[2] for m in mine], "-o", label=filter_mode)
                if filter_mode == config.filters[-1]:
                    # Points closer than LABEL_GAP (in axis percent) to the last labelled one share its
                    # label ("step 1250, 2500"), so that neighbouring labels never print over each other.
                    groups: list[tuple[float, float, list[str]]] = []
                    for level, quality, execution in mine:
                        text = f"{int(level)}" if source == "checkpoint" else f"{level:g}"
                        if groups and math.dist(groups[-1][:2], (quality, execution)) < LABEL_GAP:
                            groups[-1][2].append(text)
                        else:
                            groups.append((quality, execution, [text]))
                    for quality, execution, texts in groups:
                        text = ("step " if source == "checkpoint" else "p=") + ", ".join(texts)
                        ax.annotate(text, (quality, execution), textcoords="offset points", xytext=(4, 4),
                                    fontsize=7)
        if ax.lines:
            ax.legend(fontsize=8)
        _axes(ax, f"{config.env}: {title}", "demonstrations exactly right (%)", "execution accuracy (%)",
              xlim=(0, 100), ylim=(0, 100))
    _save(plt, fig, path)


def plot_calibration(config: ExperimentConfig, calibrated: dict[str, dict[str, Any]], path: Path) -> None:
    """Token accuracy per confidence bin against the bin's middle; the diagonal is perfect calibration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), squeeze=False)
    for ax, kind in zip(axes[0], ("action", "perception"), strict=True):
        ax.plot([0, 1], [0, 1], ":", color="grey", label="perfectly calibrated")
        for name, data in calibrated.items():
            edges = data["edges"]
            xs, ys = [], []
            for i, (tokens, right) in enumerate(zip(data[kind]["tokens"], data[kind]["correct"], strict=True)):
                if tokens:
                    xs.append((edges[i] + edges[i + 1]) / 2)
                    ys.append(right / tokens)
            ax.plot(xs, ys, "-o", label=f"{name} (step {data.get('checkpoint_step')})")
        _axes(ax, f"{config.env}: {kind} tokens", "confidence (bin middle)", "fraction right (dataset ground truth)",
              xlim=(0, 1.02), ylim=(0, 1.02), legend=7)
    _save(plt, fig, path)


# A difference of execution accuracy below this (percentage points) is reported as no difference.
SAME_WITHIN = 0.5


def _level(point: QualityPoint) -> str:
    return f"step {int(point.level)}" if point.source == "checkpoint" else f"noise p = {point.level:g}"


def quality_section(config: ExperimentConfig, points: list[QualityPoint]) -> list[str]:
    """The spec-quality table and, computed from it, where filtering helps and where it does not."""
    if not points:
        return []
    groups: dict[tuple[str, int | None, float], dict[str, QualityPoint]] = {}
    for p in points:
        groups.setdefault((p.source, p.seed, p.level), {})[p.filter] = p
    lines = ["## Filtering against spec quality", "",
             "The same pipeline on specs of several qualities: the network at its kept checkpoints "
             "(`[train] keep_checkpoints`) and the ground truth with each token corrupted with probability p "
             "(`[infer] noise`, docs/specs.md). Quality is the fraction of demonstrations whose actions and "
             "perceptions are all right (from the specs' `.summary.json`); execution accuracy (%) from the results "
             "files; `no_demos` counts programs for which the filter kept no demonstration.", "",
             "| specs | seed | demos exactly right (%) | " + " | ".join(config.filters) + " | no_demos | files |",
             "|---" * (5 + len(config.filters)) + "|"]
    verdicts = []
    for (_, seed, _), by_filter in sorted(groups.items(), key=lambda g: (g[0][0], g[0][1] or 0, g[0][2])):
        first = next(iter(by_filter.values()))
        no_demos = ", ".join(f"{f}: {by_filter[f].counts.get('no_demos', 0)}" for f in config.filters if f in by_filter)
        lines.append(f"| {_level(first)} | {'-' if seed is None else seed} | {_fmt(first.quality)} | "
                     + " | ".join(_fmt(by_filter[f].execution) if f in by_filter else "-" for f in config.filters)
                     + f" | {no_demos} | {first.specs} |")
        verdicts.append(_verdict(first, by_filter))
    lines += ["", f"Where filtering helps (a difference under {SAME_WITHIN} points counts as none):", "",
              *[f"* {v}" for v in verdicts], ""]
    return lines


def _verdict(first: QualityPoint, by_filter: dict[str, QualityPoint]) -> str:
    where = f"{_level(first)} ({_fmt(first.quality)} % of demos exactly right)"
    none = by_filter.get("none")
    others = {f: p for f, p in by_filter.items() if f != "none" and p.execution is not None}
    if none is None or none.execution is None or not others:
        return f"{where}: no `none` run to compare with"
    best_filter, best = max(others.items(), key=lambda item: item[1].execution)
    gain = best.execution - none.execution
    text = f"{where}: none {_fmt(none.execution)}, " + ", ".join(f"{f} {_fmt(p.execution)}" for f, p in others.items())
    if gain >= SAME_WITHIN:
        text += f"; filtering helps ({best_filter} +{gain:.1f} points)"
    elif gain > -SAME_WITHIN:
        text += "; filtering makes no difference"
        if first.quality is not None and first.quality >= 100 - SAME_WITHIN:
            text += " (the specs are right, there is nothing to filter out)"
    else:
        text += f"; filtering hurts (best {best_filter} {gain:.1f} points)"
    emptied = {f: p.counts.get("no_demos", 0) for f, p in others.items() if p.counts.get("no_demos", 0)}
    if emptied and gain < SAME_WITHIN:
        # Why it did not help: the confidences ruled out every demonstration of these programs.
        text += "; the filter kept no demonstration of " + ", ".join(f"{n} programs ({f})" for f, n in emptied.items())
    order = [by_filter[f].execution for f in ("none", "static", "dynamic") if f in by_filter]
    if len(order) == 3 and not (order[0] <= order[1] + SAME_WITHIN and order[1] <= order[2] + SAME_WITHIN):
        text += "; the ordering none <= static <= dynamic fails here"
    return text


def code_versions(run_dir: Path) -> list[str]:
    """The code versions (plans_py.runtime.provenance) that solved and evaluated the run's cells, sorted: one
    where the run was made in one go, several where it was resumed or extended by other versions."""
    found: set[str] = set()
    for path in sorted(RunLayout(run_dir).results_dir.glob("*.json")):
        try:
            made = json.loads(path.read_text())["provenance"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        for record in (made, made.get("solutions_provenance") or {}):
            if isinstance(record.get("code_version"), str):
                found.add(record["code_version"])
    return sorted(found)


def write_report(config: ExperimentConfig, run_dir: Path, timing: dict[str, Any]) -> Path:
    cells = collect(config, run_dir)
    kept = kept_demos(config, run_dir)
    quality = quality_points(config, run_dir)
    calibrated = calibration(config, run_dir)
    layout = RunLayout(run_dir)
    write_json_atomic(layout.report_results, results_document(config, cells, kept, quality, calibrated))
    _plot(config, layout.plots, cells, kept, longest_calls(config, run_dir), quality, calibrated)
    lines = _header(config, run_dir)
    for k in config.infer_k:
        lines += [f"## Accuracy (%), k = {k}", "", *_accuracy_table(config, cells, k), ""]
    lines += quality_section(config, quality)
    overlap = _overlap_table(cells)
    if overlap:
        lines += ["## Test programs also in the train split, and novel ones (%)", "",
                  "A test program is *in train* when its ground truth's token string is also a program of the "
                  "train split (a prior or a vote may recall it); programs of the first seed, accuracies "
                  "mean over seeds of each group's own accuracy (docs/evaluation.md).", "", *overlap, ""]
    lines += ["## Outcomes (programs, summed over seeds)", "",
              "From the same results files; `correct` = execution-correct.", "", *_failure_table(cells), ""]
    lines += _timing_section(config, timing) + _plots_section(config, bool(quality), bool(calibrated))
    write_text_atomic(layout.report, "\n".join(lines))
    return layout.report


def _plot(config: ExperimentConfig, plots: Path, cells, kept, calls, quality, calibrated) -> None:
    plots.mkdir(exist_ok=True)
    plot_execution_vs_k(config, cells, plots / "execution_vs_k.png")
    plot_histograms(calls, "longest solver call per program (s)", "Longest solver call", plots / "longest_call.png",
                    log=True)
    plot_kept_demos(kept, kept_k(config), plots / "kept_demos.png")
    if quality:
        plot_execution_vs_quality(config, quality, plots / "execution_vs_quality.png")
    if calibrated:
        plot_calibration(config, calibrated, plots / "calibration.png")


def _header(config: ExperimentConfig, run_dir: Path) -> list[str]:
    """The report's title and what it measured: config, split, seeds, intervals, code versions."""
    lines = [f"# {config.name}: results", "",
             f"Config: `{config.path}` (copied to `config.toml`); environment `{config.env}`; seeds "
             f"{list(config.seeds)}; inference on the `{config.infer_split}` split. Ours are mean ± std over seeds "
             f"(std only with several seeds) [{100 * intervals.CONFIDENCE:g} % bootstrap interval over programs and "
             "seeds, docs/evaluation.md]; the paper's PLANS rows are mean ± std over 3 trained models. "
             "Program (semantic) counts execution-correct programs that are semantically equivalent to the ground "
             "truth (docs/evaluation.md). Each row names the files its numbers come from (relative to the run "
             "directory); paper rows name the table they come from.", ""]
    if config.locked is not None:
        lines += [f"Test split: **locked** (`locked/`, {config.locked.num_test:,} programs from seed "
                  f"{config.locked.seed}, none of whose program strings is in the {'/'.join(config.locked.exclude)} "
                  "split(s) of `dataset/`); the network, the prior and the in-train marks come from `dataset/`. "
                  "A locked split is evaluated once per frozen config (docs/evaluation.md, \"Protocol\").", ""]
    versions = code_versions(run_dir)
    if versions:
        lines += [f"Solved and evaluated by plans-py {', '.join(f'`{v}`' for v in versions)} (the stages' "
                  "provenance).", ""]
    return lines


def _timing_section(config: ExperimentConfig, timing: dict[str, Any]) -> list[str]:
    paper_timing = published.TIMING.get(benchmark_environment(PAPER_BENCHMARK[config.env]), {})
    lines = ["## Timing", "", f"From `timing.json`; paper: {published.TIMING_SOURCE}.", "",
             "| | ours | paper |", "|---|---|---|"]
    lines.append(f"| training (per model) | {_fmt_seconds(timing.get('train_s_per_model'))} | "
                 f"{paper_timing.get('training', '-')} |")
    lines.append(f"| inference of specifications, per program | {_fmt_seconds(timing.get('infer_s_per_program'))} | "
                 f"{paper_timing.get('inference_s', '-')} s |")
    for label, value in sorted(timing.get("mean_longest_call_s", {}).items()):
        lines.append(f"| mean longest solver call ({label}) | {_fmt_seconds(value)} | "
                     f"{paper_timing.get('longest_solver_call_s', '-')} s |")
    reused = timing.get("reused", {})
    if reused:
        lines += ["", "Copied from another run (`plans reproduce --reuse-from`, made there with the same config "
                  "values; the times are that run's): "
                  + "; ".join(f"{name} from `{record['from']}` ({_fmt_seconds(record.get('seconds_there'))})"
                              for name, record in sorted(reused.items())) + "."]
    return lines


def _plots_section(config: ExperimentConfig, quality: bool, calibrated: bool) -> list[str]:
    lines = ["", "## Plots", "",
             "![Execution accuracy against k](plots/execution_vs_k.png)", "",
             "Execution accuracy against the number of observed demonstrations (k = "
             f"{', '.join(map(str, config.infer_k))}); "
             + (f"the paper's curves are {published.FIGURE_3_SOURCE}." if has_paper_k_curve(config) else
                f"ours only: the paper's k-curve ({published.FIGURE_3_SOURCE}) is of the ViZDoom benchmark, "
                "not this one."), "",
             "![Longest solver call](plots/longest_call.png)", "",
             "Distribution of the longest solver call per program (from the solutions files).", "",
             "![Demonstrations kept](plots/kept_demos.png)", "",
             f"How many of the k = {kept_k(config)} seen demonstrations each filter gave the solver, per outcome "
             "(from the solutions files' `kept_demos`: the winning filter step's set when solved, the first "
             "step's set otherwise).", ""]
    if quality:
        lines += ["![Execution accuracy against spec quality](plots/execution_vs_quality.png)", "",
                  "Execution accuracy against the fraction of demonstrations exactly right, per filter (the table "
                  "under *Filtering against spec quality*).", ""]
    if calibrated:
        lines += ["![Calibration](plots/calibration.png)", "",
                  "Fraction of the specs' tokens that are right (against the dataset's ground truth) per confidence "
                  "bin, from `plans infer`'s summaries; points under the diagonal are overconfident.", ""]
    return lines


def _fmt_seconds(value: float | None) -> str:
    if value is None:
        return "-"
    if value >= 120:
        return f"{value / 60:.1f} min"
    return f"{value:.3g} s"


def summary_table(run_dir: Path) -> str:
    """The headline table of a finished run, for the terminal and the README."""
    document = _load(RunLayout(run_dir).report_results)
    config_env = document["env"]
    lines = ["| model | k | execution | program | sequence | program (semantic) |", "|---|---|---|---|---|---|"]
    benchmark = PAPER_BENCHMARK[config_env]
    for row in published.rows(benchmark):
        if row.model.startswith("PLANS"):
            lines.append(f"| paper: {row.model} | {published.DATASETS.get(benchmark, {}).get('observed', '-')} | "
                         f"{row.execution:.1f} | {row.program:.1f} | {row.sequence:.1f} | - |")
    for cell in document["cells"]:
        label = "ours: oracle specs" if cell["source"] == "oracle" else f"ours: PLANS ({cell['filter']})"
        if cell.get("variant"):  # [solve] variants: the rows of one cell must not look alike
            label += f", {variant_words(cell['variant'])}"
        mean, std = cell["mean_percent"], cell["std_percent"]
        lines.append(f"| {label} | {cell['k']} | " + " | ".join(_fmt(mean[m], std[m]) for m in METRICS) + " |")
    return "\n".join(lines)


def _axes(ax, title: str, xlabel: str, ylabel: str, xlim=None, ylim=None, legend: int | None = None) -> None:
    """The set-up every plot of the report shares: title, labels, limits, a light grid, a small legend."""
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if xlim is not None:
        ax.set_xlim(*xlim)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    if legend is not None:
        ax.legend(fontsize=legend)


def _save(plt, fig, path: Path) -> None:
    """Every plot of the report is written the same way, and its figure closed (no leak over plots)."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
