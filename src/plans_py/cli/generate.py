"""`plans generate`: benchmark datasets in the demo2program layout."""

from __future__ import annotations

import time
from pathlib import Path

import click

from plans_py.cli.common import Progress, dataset_table
from plans_py.data.defaults import KarelDatasetConfig
from plans_py.guards import check_dataset_dir

DEFAULTS = KarelDatasetConfig()


@click.group()
def generate() -> None:
    """Generate a benchmark dataset (data.hdf5 + id.txt) into OUT_DIR.

    Generation is resumable: re-running the same command after an interruption continues from the
    last completed shard and gives the same files as an uninterrupted run.
    """


@generate.command("karel")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="A TOML file whose [dataset] table sets the sizes and seed (flags override it).")
@click.option("--num-train", type=click.IntRange(0), help=f"Training programs [default: {DEFAULTS.num_train}].")
@click.option("--num-test", type=click.IntRange(0), help=f"Test programs [default: {DEFAULTS.num_test}].")
@click.option("--num-val", type=click.IntRange(0), help=f"Validation programs [default: {DEFAULTS.num_val}].")
@click.option("--seed", type=int, help=f"Seed of the three random streams [default: {DEFAULTS.seed}].")
@click.option(
    "--workers", type=click.IntRange(1), default=1, show_default=True,
    help="1 is bit-exact with demo2program's generator; more runs independent per-shard random "
    "streams in parallel (valid, but not identical to the original dataset).",
)
def karel(out_dir: Path, config_path: Path | None, workers: int, **flags) -> None:
    """The demo2program Karel dataset, bit-exact with the original generator (seed 123 by default).

    Each program has 10 seen and 5 unseen demonstrations with their states (8x8x16 booleans), actions
    and perceptions; splits are id.txt blocks train/test/val in that order.
    """
    from plans_py.data.dataset_config import dataset_config
    from plans_py.data.karel_dataset import generate_dataset

    # Checked before generate_dataset creates anything, so a bad value leaves no output behind.
    config = dataset_config(dataset_table(config_path), "karel", flags)
    check_dataset_dir(out_dir)
    start = time.perf_counter()
    bar = Progress(config.num_total, "generate karel")
    try:
        path = generate_dataset(out_dir, config, workers=workers, progress=bar)
    finally:
        bar.close()
    elapsed = time.perf_counter() - start
    size = sum(f.stat().st_size for f in out_dir.iterdir() if f.is_file())
    click.echo(f"{path}: {config.num_total} programs, {size / 1e6:.1f} MB on disk, {elapsed:.1f} s")
