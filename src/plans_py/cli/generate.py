"""`plans generate`: benchmark datasets in the demo2program layout."""

from __future__ import annotations

import time
from pathlib import Path

import click

from plans_py.cli.common import Progress
from plans_py.data.defaults import KarelDatasetConfig

DEFAULTS = KarelDatasetConfig()


@click.group()
def generate() -> None:
    """Generate a benchmark dataset (data.hdf5 + id.txt) into OUT_DIR.

    Generation is resumable: re-running the same command after an interruption continues from the
    last completed shard and gives the same files as an uninterrupted run.
    """


@generate.command("karel")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--num-train", type=click.IntRange(0), default=DEFAULTS.num_train, show_default=True)
@click.option("--num-test", type=click.IntRange(0), default=DEFAULTS.num_test, show_default=True)
@click.option("--num-val", type=click.IntRange(0), default=DEFAULTS.num_val, show_default=True)
@click.option("--seed", type=int, default=DEFAULTS.seed, show_default=True)
@click.option(
    "--workers", type=click.IntRange(1), default=1, show_default=True,
    help="1 is bit-exact with demo2program's generator; more runs independent per-shard random "
    "streams in parallel (valid, but not identical to the original dataset).",
)
def karel(out_dir: Path, num_train: int, num_test: int, num_val: int, seed: int, workers: int) -> None:
    """The demo2program Karel dataset, bit-exact with the original generator (seed 123 by default).

    Each program has 10 seen and 5 unseen demonstrations with their states (8x8x16 booleans), actions
    and perceptions; splits are id.txt blocks train/test/val in that order.
    """
    from plans_py.data.karel_dataset import generate_dataset

    config = KarelDatasetConfig(num_train=num_train, num_test=num_test, num_val=num_val, seed=seed)
    start = time.perf_counter()
    bar = Progress(config.num_total, "generate karel")
    try:
        path = generate_dataset(out_dir, config, workers=workers, progress=bar)
    finally:
        bar.close()
    elapsed = time.perf_counter() - start
    size = sum(f.stat().st_size for f in out_dir.iterdir() if f.is_file())
    click.echo(f"{path}: {config.num_total} programs, {size / 1e6:.1f} MB on disk, {elapsed:.1f} s")
