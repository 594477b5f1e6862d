"""Helpers shared by the subcommands: clean error lines (with -v, their traceback above) and progress bars."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from plans_py.data.dataset import DatasetError
from plans_py.runtime.config_values import Table, read_table

# Errors whose message already tells the user what is wrong and where: shown as one line.
USER_ERRORS: tuple[type[BaseException], ...] = (DatasetError, ValueError, FileNotFoundError, OSError)


def run_cli(group: click.Group) -> None:
    from plans_py.runtime.processes import Terminated, install_signal_handlers

    # SIGTERM unwinds like Ctrl-C (children killed, outputs valid), and SIGINT works even when a shell
    # script started us in the background with SIGINT ignored.
    install_signal_handlers()
    try:
        group.main(standalone_mode=False)
    except (Terminated, click.exceptions.Abort) as error:
        # click turns a KeyboardInterrupt (Terminated included) raised in a command into Abort.
        if isinstance(error, Terminated) or isinstance(error.__cause__, Terminated):
            click.echo("Terminated (re-run the same command to continue where it stopped).", err=True)
            sys.exit(143)
        click.echo("Aborted (re-run the same command to continue where it stopped).", err=True)
        sys.exit(130)
    except click.ClickException as error:
        error.show()
        sys.exit(error.exit_code)
    except KeyboardInterrupt:
        click.echo("Interrupted (re-run the same command to continue where it stopped).", err=True)
        sys.exit(130)
    except USER_ERRORS as error:
        from plans_py.runtime.logs import VERBOSE, verbosity

        if verbosity() == VERBOSE:  # -v: where it was raised, above the one line
            import traceback

            traceback.print_exception(error, file=sys.stderr)
        click.echo(f"Error: {error}", err=True)
        sys.exit(1)


class Progress:
    """A tqdm bar driven by 'n done so far' callbacks."""

    def __init__(self, total: int, description: str) -> None:
        from tqdm import tqdm

        from plans_py.runtime.logs import progress_hidden

        self.bar = tqdm(total=total, desc=description, unit="prog", dynamic_ncols=True, file=sys.stderr,
                        disable=progress_hidden())

    def __call__(self, done: int) -> None:
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def dataset_table(path: Path | None) -> Table:
    """The [dataset] table of a config file, or an empty one without a file (its keys are checked by
    plans_py.data.dataset_config, per environment)."""
    if path is None:
        return Table(Path("(no --config)"), "dataset")
    return read_table(path, "dataset", None)


class FiniteFloat(click.ParamType):
    """A finite number above `minimum`: click's FloatRange lets inf through (a solver timeout that never
    fires) and reports nan without naming the option."""

    name = "number"

    def __init__(self, minimum: float) -> None:
        self.minimum = minimum

    def convert(self, value, param, ctx) -> float:
        import math

        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number) or number <= self.minimum:
            self.fail(f"{value!r}: expected a finite number > {self.minimum:g}", param, ctx)
        return number


def check_device_option(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """--device: refused at once when torch could not use it, instead of a traceback after loading data."""
    from plans_py.runtime.config_values import check_device

    if value is not None and (expected := check_device(value)) is not None:
        raise click.BadParameter(f"{value!r}: expected {expected}", ctx, param)
    return value
