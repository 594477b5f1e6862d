"""`plans reproduce`: the paper's tables from one config, resumable, ending in a report."""

from __future__ import annotations

import json
import time
from pathlib import Path

import click


@click.command()
@click.option("--config", "config_path", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="An experiment config, e.g. configs/karel-quick.toml.")
@click.option("--out", "run_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="The run directory; re-running with the same --out continues where it stopped.")
@click.option("--dry-run", is_flag=True, help="List the stages and whether each is done, run nothing.")
@click.option("--stop-after", metavar="STAGE",
              help="Stop after the first stage whose name starts with STAGE (e.g. 'train'); re-run to go on.")
def reproduce(config_path: Path, run_dir: Path, dry_run: bool, stop_after: str | None) -> None:
    """Run generate -> train -> infer -> solve -> evaluate for every seed, k and filter of the config,
    then write RUN_DIR/report.md, RUN_DIR/results.json and RUN_DIR/plots/.

    Stages whose outputs exist and are complete are skipped, so an interrupted run re-run with the same
    command finishes without redoing them and gives the same results.json.
    """
    from plans_py.reproduce.config import check_demo_counts, load_config
    from plans_py.reproduce.report import summary_table, write_report
    from plans_py.reproduce.stages import check_run_dir, clean_incomplete, prepare_run_dir, run_stages, stages

    # Everything that can be checked before a stage runs is checked here, --dry-run included.
    config = load_config(config_path)
    check_demo_counts(config, run_dir)
    stage_list = stages(config, run_dir)
    check_run_dir(config, run_dir, stage_list)
    if dry_run:
        for stage in stage_list:
            click.echo(f"{'done' if stage.complete() else 'todo'}  {stage.name}")
        return
    prepare_run_dir(config, run_dir, stage_list)
    clean_incomplete(run_dir)
    timing_path = run_dir / "timing.json"
    timing = json.loads(timing_path.read_text()) if timing_path.exists() else {"stages_s": {}}

    def record(name: str, seconds: float) -> None:
        from plans_py.files import write_json_atomic

        timing["stages_s"][name] = timing["stages_s"].get(name, 0.0) + seconds
        write_json_atomic(timing_path, timing)

    if stop_after is not None:
        names = [stage.name for stage in stage_list]
        matches = [i for i, name in enumerate(names) if name.startswith(stop_after)]
        if not matches:
            raise click.BadParameter(f"no stage starts with {stop_after!r}; stages: {', '.join(names)}",
                                     param_hint="--stop-after")
        run_stages(stage_list[: matches[0] + 1], click.echo, record)
        click.echo(f"stopped after '{names[matches[0]]}'; re-run without --stop-after to finish")
        return
    run_stages(stage_list, click.echo, record)
    timing.update(_derived_timing(config, run_dir, timing))
    from plans_py.files import write_json_atomic

    write_json_atomic(timing_path, timing)
    report = write_report(config, run_dir, timing)
    click.echo(f"\n{summary_table(run_dir)}\n\nreport: {report}")


def _derived_timing(config, run_dir: Path, timing: dict) -> dict:
    """Per-model training time, per-program inference time, mean longest solver call per filter."""
    from plans_py.reproduce.stages import solve_runs

    stages_s = timing["stages_s"]
    train = [stages_s[f"train seed {s}"] for s in config.seeds if f"train seed {s}" in stages_s]
    infer = []
    for seed in config.seeds:
        for k in config.infer_k:
            summary_path = run_dir / "specs" / f"seed_{seed}_k{k}.h5.summary.json"
            if summary_path.exists():
                infer.append(json.loads(summary_path.read_text()).get("seconds_per_program"))
    longest: dict[str, list[float]] = {}
    for run in solve_runs(config):
        path = run_dir / "results" / f"{run.name}.json"
        if path.exists():
            label = "oracle specs" if run.source == "oracle" else f"{run.filter}, k={run.k}"
            summary = json.loads(path.read_text())["summary"]
            longest.setdefault(label, []).append(summary["timing"]["mean_longest_call_s"])
    mean = lambda xs: sum(xs) / len(xs) if xs else None  # noqa: E731
    return {
        "train_s_per_model": mean(train),
        "infer_s_per_program": mean([x for x in infer if x is not None]),
        "mean_longest_call_s": {label: mean(values) for label, values in longest.items()},
        "measured_at": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
