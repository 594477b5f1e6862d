"""`plans generate vizdoom` and `plans generate vizdoom-ifelse`: the ViZDoom datasets (demo2program's
`vizdoom_env/generator.py` and `generator_ifelse.py`; docs/vizdoom.md)."""

from __future__ import annotations

import time
from pathlib import Path

import click

from plans_py.cli.common import Progress, dataset_table
from plans_py.data.defaults import VizdoomDatasetConfig
from plans_py.guards import check_dataset_dir


def _command(variant: str, name: str, summary: str):
    base = VizdoomDatasetConfig.for_variant(variant)

    @click.command(name, help=summary)
    @click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
    @click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False, path_type=Path),
                  help="A TOML file whose [dataset] table sets the options below (flags override it).")
    @click.option("--num-train", type=click.IntRange(0), help=f"Training programs [default: {base.num_train}].")
    @click.option("--num-test", type=click.IntRange(0), help=f"Test programs [default: {base.num_test}].")
    @click.option("--num-val", type=click.IntRange(0), help=f"Validation programs [default: {base.num_val}].")
    @click.option("--seed", type=int, help=f"Seed of all random streams [default: {base.seed}].")
    @click.option("--max-demo-length", type=click.IntRange(2),
                  help=f"Longest demonstration, in frames [default: {base.max_demo_length}].")
    @click.option("--workers", type=click.IntRange(1), default=1, show_default=True,
                  help="Worker processes, one engine each; the dataset is the same for any number.")
    def command(out_dir: Path, config_path: Path | None, workers: int, **flags) -> None:
        from plans_py.data.dataset_config import dataset_config
        from plans_py.data.vizdoom_dataset import generate_dataset
        from plans_py.envs.vizdoom import EngineUnavailable

        config = dataset_config(dataset_table(config_path), name, flags)
        check_dataset_dir(out_dir)
        start = time.perf_counter()
        bar = Progress(config.num_total, f"generate {name}")
        try:
            path = generate_dataset(out_dir, config, workers=workers, progress=bar)
        except EngineUnavailable as error:
            raise click.ClickException(str(error)) from None
        finally:
            bar.close()
        elapsed = time.perf_counter() - start
        size = sum(f.stat().st_size for f in out_dir.iterdir() if f.is_file())
        click.echo(f"{path}: {config.num_total} programs, {size / 1e6:.1f} MB on disk, {elapsed:.1f} s "
                   f"(statistics in {out_dir / 'stats.json'})")

    return command


vizdoom = _command(
    "main", "vizdoom",
    """The demo2program ViZDoom dataset: programs of 1-2 statements with 40 seen and 10 unseen
    demonstrations (80x80 RGB frames, actions, six perceptions) in a room with friendly, immobile
    monsters. Needs the vizdoom engine (pip install vizdoom==1.3.2); runs headless.

    Resumable: re-run the same command after an interruption to continue. Splits are id.txt blocks
    train/test/val; no (program, initial states) pair is in two splits.""",
)

vizdoom_ifelse = _command(
    "ifelse", "vizdoom-ifelse",
    """The demo2program ViZDoom if-else dataset: one IFELSE statement per program, every
    demonstration exactly one action (weapon selection included). Otherwise as `plans generate vizdoom`.""",
)
