"""`plans generate vizdoom` and `plans generate vizdoom-ifelse`: the ViZDoom datasets (demo2program's
`vizdoom_env/generator.py` and `generator_ifelse.py`; docs/vizdoom.md)."""

from __future__ import annotations

from pathlib import Path

import click

from plans_py.cli.generate_options import dataset_options, run_generation
from plans_py.data.defaults import VizdoomDatasetConfig


def _command(variant: str, name: str, summary: str):
    base = VizdoomDatasetConfig.for_variant(variant)

    @click.command(name, help=summary)
    @dataset_options(base, "Seed of all random streams",
                     "Worker processes, one engine each; the dataset is the same for any number.")
    @click.option("--max-demo-length", type=click.IntRange(2),
                  help=f"Longest demonstration, in frames [default: {base.max_demo_length}].")
    def command(out_dir: Path, config_path: Path | None, workers: int, executor, **flags) -> None:
        from plans_py.envs.vizdoom import EngineUnavailable

        try:
            run_generation(name, out_dir, config_path, flags, workers,
                           note=f" (statistics in {out_dir / 'stats.json'})", executor=executor)
        except EngineUnavailable as error:
            raise click.ClickException(str(error)) from None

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
