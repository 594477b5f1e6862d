"""`plans generate`: benchmark datasets in the demo2program layout."""

from __future__ import annotations

from pathlib import Path

import click

from plans_py.cli.generate_options import dataset_options, run_generation
from plans_py.data.defaults import KarelDatasetConfig

DEFAULTS = KarelDatasetConfig()


@click.group()
def generate() -> None:
    """Generate a benchmark dataset (data.hdf5 + id.txt) into OUT_DIR.

    Generation is resumable: re-running the same command after an interruption continues from the
    last completed shard and gives the same files as an uninterrupted run.
    """


@generate.command("karel")
@dataset_options(
    DEFAULTS, "Seed of the three random streams",
    "1 is bit-exact with demo2program's generator; more runs independent per-shard random "
    "streams in parallel (valid, but not identical to the original dataset; the same for any N > 1 and "
    "any --executor). The bit-exact stream runs in this process only.",
)
def karel(out_dir: Path, config_path: Path | None, workers: int, executor, **flags) -> None:
    """The demo2program Karel dataset, bit-exact with the original generator (seed 123 by default).

    Each program has 10 seen and 5 unseen demonstrations with their states (8x8x16 booleans), actions
    and perceptions; splits are id.txt blocks train/test/val in that order.
    """
    run_generation("karel", out_dir, config_path, flags, workers, executor=executor)
