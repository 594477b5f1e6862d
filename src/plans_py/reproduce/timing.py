"""RUN_DIR/timing.json: wall time per stage (accumulated over re-runs), and the figures derived from it
and from the stages' own summaries once a run is complete. Kept apart from results.json, which holds
only what the seeds determine."""

from __future__ import annotations

import json
import time
from typing import Any

from plans_py.formats.results import read_results
from plans_py.formats.run_layout import RunLayout
from plans_py.formats.specs import read_summary
from plans_py.reproduce.config import ExperimentConfig
from plans_py.reproduce.stages import solve_runs
from plans_py.runtime.files import write_json_atomic


def load_timing(layout: RunLayout) -> dict[str, Any]:
    """timing.json of the run, or a fresh record."""
    return json.loads(layout.timing.read_text()) if layout.timing.exists() else {"stages_s": {}}


def record_stage(layout: RunLayout, timing: dict[str, Any], name: str, seconds: float, fresh: bool = False) -> None:
    """Add one stage run's wall time to `timing` (in place) and write it, so an interrupted run keeps it;
    `fresh` (the stage started with no output to resume) replaces what was recorded instead."""
    timing["stages_s"][name] = seconds if fresh else timing["stages_s"].get(name, 0.0) + seconds
    write_json_atomic(layout.timing, timing)


def derived_timing(config: ExperimentConfig, layout: RunLayout, timing: dict[str, Any]) -> dict[str, Any]:
    """Per-model training time, per-program inference time, mean longest solver call per filter."""
    stages_s = timing["stages_s"]
    # A network copied from another run (--reuse-from) counts with the time it took to train there.
    reused = {name: record.get("seconds_there") for name, record in timing.get("reused", {}).items()}
    train = [stages_s.get(f"train seed {s}", reused.get(f"train seed {s}")) for s in config.seeds]
    train = [seconds for seconds in train if seconds is not None]
    infer = []
    for seed in config.seeds:
        for k in config.infer_k:
            specs = layout.specs(f"seed_{seed}_k{k}")
            if layout.specs_summary(f"seed_{seed}_k{k}").exists():
                infer.append(read_summary(specs).get("seconds_per_program"))
    longest: dict[str, list[float]] = {}
    for run in solve_runs(config):
        path = layout.results(run.name)
        if path.exists():
            label = "oracle specs" if run.source == "oracle" else f"{run.filter}, k={run.k}"
            label += f", {run.profile} profile, {run.choose} choice" if run.variant else ""
            summary = read_results(path)["summary"]
            longest.setdefault(label, []).append(summary["timing"]["mean_longest_call_s"])
    mean = lambda xs: sum(xs) / len(xs) if xs else None  # noqa: E731
    return {
        "train_s_per_model": mean(train),
        "infer_s_per_program": mean([x for x in infer if x is not None]),
        "mean_longest_call_s": {label: mean(values) for label, values in longest.items()},
        "measured_at": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
