"""`plans train`: train a spec-inference network on a dataset (resumable)."""

from __future__ import annotations

from pathlib import Path

import click

from plans_py.cli.common import check_device_option
from plans_py.neural.model import ARCHITECTURES


@click.command("train")
@click.argument("dataset_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", "run_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Run directory: checkpoint.pt, config.json, metrics.csv.")
@click.option("--config", "config_file", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="TOML file; its [train] table is read (other tables are ignored). Options below override it.")
@click.option("--arch", type=click.Choice(ARCHITECTURES),
              help="plans (the paper's seq2seq, default), aligned (ours: per-frame heads, no decoder) or paired "
                   "(ours: aligned with a CNN over each frame pair, for ViZDoom); docs/neural.md.")
@click.option("--steps", type=click.IntRange(1), help="Total training steps (default 10000).")
@click.option("--batch-size", type=click.IntRange(1),
              help="Programs per step, k demos each (default 32); frame pairs per step with [train] "
                   "sampling = \"pairs\".")
@click.option("--device", callback=check_device_option,
              help="cpu (default), cuda or cuda:N; CUDA trains under bf16 autocast.")
@click.option("--seed", type=int, help="Seed of initialisation and batch order (default 0).")
def train(dataset_dir: Path, run_dir: Path, config_file: Path | None, arch: str | None, steps: int | None,
          batch_size: int | None, device: str | None, seed: int | None) -> None:
    """Train the network that infers actions and perceptions from demonstrations in DATASET_DIR.

    Checkpoints are written atomically every `checkpoint_every` steps and at the end; after an
    interruption, re-run the same command to continue from the last checkpoint with the same batches.
    metrics.csv holds losses, token accuracies and the fraction of validation demos decoded exactly.
    """
    from tqdm import tqdm

    from plans_py import api
    from plans_py.guards import check_run_dir
    from plans_py.neural.distributed import torchrun_rank
    from plans_py.neural.train import TrainConfig, read_config
    from plans_py.neural.train import train as run_training

    check_run_dir(run_dir, dataset_dir)
    config = read_config(config_file) if config_file else TrainConfig()
    config = config.replace(arch=arch, steps=steps, batch_size=batch_size, device=device, seed=seed)
    # Started by torchrun among several processes (docs/scaleout.md): rank 0 holds the lock, shows the
    # progress and writes every file; the other ranks only train.
    rank = torchrun_rank(config.device)
    if rank is not None and not rank.is_first:
        run_training(dataset_dir, run_dir, config, rank=rank)
        return
    from plans_py.runtime.logs import progress_hidden, say

    bar = tqdm(total=config.steps, desc=f"train {config.arch}", unit="step", dynamic_ncols=True,
               disable=progress_hidden())

    started = []

    def progress(step: int, total: int, row: dict) -> None:
        if not started:  # the first call gives the step training starts from (a resumed run's checkpoint)
            started.append(step)
            bar.initial = step  # so the rate counts only this session's steps
        bar.n = step
        if row:
            shown = {"loss": row.get("loss"), "exact": row.get("val_exact_demo") or None}
            bar.set_postfix({k: v for k, v in shown.items() if v}, refresh=False)
        bar.refresh()

    # One trainer per run directory (api.train holds its lock): a second would interleave checkpoints.
    try:
        row = api.train(dataset_dir, run_dir, config, progress=progress, log=say, rank=rank)
    finally:
        bar.close()
    summary = ", ".join(f"{key} {row[key]}" for key in ("step", "loss", "val_exact_demo") if row.get(key))
    click.echo(f"{run_dir}: {summary or 'up to date'}")
