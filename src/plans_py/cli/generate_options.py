"""What `plans generate karel`, `vizdoom` and `vizdoom-ifelse` share: the output argument, the size and
seed options (a flag overrides the [dataset] table of --config), --workers and --executor, and the run
itself (checks before anything is created, a progress bar, the closing line with size and time)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import click

from plans_py.cli.common import Progress, dataset_table
from plans_py.cli.executor_options import executor_options
from plans_py.executors import LOCAL, ExecutorSpec


def dataset_options(defaults, seed_help: str, workers_help: str) -> Callable:
    """The options every generate command takes; `defaults` (a dataset config) gives the shown defaults."""

    def count(help_text: str, default: int):
        return dict(type=click.IntRange(0), help=f"{help_text} [default: {default}].")

    def decorate(command: Callable) -> Callable:
        options = [
            click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path)),
            click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False, path_type=Path),
                         help="A TOML file whose [dataset] table sets the options below (flags override it)."),
            click.option("--num-train", **count("Training programs", defaults.num_train)),
            click.option("--num-test", **count("Test programs", defaults.num_test)),
            click.option("--num-val", **count("Validation programs", defaults.num_val)),
            click.option("--seed", type=int, help=f"{seed_help} [default: {defaults.seed}]."),
            click.option("--workers", type=click.IntRange(1), default=1, show_default=True, help=workers_help),
            click.option("--exclude-programs", type=click.Path(exists=True, file_okay=False, path_type=Path),
                         help="A dataset whose program strings this one must not contain: each is rejected "
                         "as a repeat is (a locked test split, docs/evaluation.md \"Protocol\")."),
            click.option("--exclude-splits", default="train,test,val", show_default=True,
                         help="The splits of --exclude-programs whose programs are excluded."),
        ]
        command = executor_options(command)  # listed after the options above
        for option in reversed(options):
            command = option(command)
        return command

    return decorate


def run_generation(env: str, out_dir: Path, config_path: Path | None, flags: dict, workers: int, note: str = "",
                   executor: ExecutorSpec = LOCAL) -> None:
    """Check the [dataset] values and OUT_DIR before `api.generate` creates anything (a bad value leaves no
    output behind), run it under a progress bar and print what it wrote."""
    from plans_py import api
    from plans_py.data.dataset_config import dataset_config
    from plans_py.data.exclusion import excluded_programs, parse_splits
    from plans_py.guards import check_dataset_dir

    reference, splits = flags.pop("exclude_programs"), flags.pop("exclude_splits")
    config = dataset_config(dataset_table(config_path), env, flags)
    check_dataset_dir(out_dir)
    if reference is not None and Path(reference).resolve() == Path(out_dir).resolve():
        raise click.BadParameter(f"{reference} is OUT_DIR itself", param_hint="--exclude-programs")
    exclude = None
    if reference is not None:
        from plans_py.formats.dataset import DatasetError
        from plans_py.identity import dataset_identity

        try:
            identity = dataset_identity(reference)
        except DatasetError as error:
            raise DatasetError(f"--exclude-programs: {error}") from None
        exclude = excluded_programs(reference, parse_splits(splits), env, identity)
    start = time.perf_counter()
    bar = Progress(config.num_total, f"generate {env}")
    try:
        path = api.generate(env, out_dir, config, workers=workers, progress=bar, executor=executor,
                            exclude=exclude) / "data.hdf5"
    finally:
        bar.close()
    elapsed = time.perf_counter() - start
    size = sum(f.stat().st_size for f in out_dir.iterdir() if f.is_file())
    excluded = "" if exclude is None else (f", none of the {len(exclude.codes)} program strings of "
                                           f"{reference}'s {'/'.join(exclude.splits)} split(s)")
    click.echo(f"{path}: {config.num_total} programs{excluded}, {size / 1e6:.1f} MB on disk, {elapsed:.1f} s{note}")
