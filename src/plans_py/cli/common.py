"""Helpers shared by the subcommands: clean error lines and progress bars."""

from __future__ import annotations

import sys

import click

from plans_py.data.dataset import DatasetError

# Errors whose message already tells the user what is wrong and where: shown as one line.
USER_ERRORS: tuple[type[BaseException], ...] = (DatasetError, ValueError, FileNotFoundError, OSError)


def run_cli(group: click.Group) -> None:
    from plans_py.processes import Terminated, install_signal_handlers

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
        click.echo(f"Error: {error}", err=True)
        sys.exit(1)


class Progress:
    """A tqdm bar driven by 'n done so far' callbacks."""

    def __init__(self, total: int, description: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc=description, unit="prog", dynamic_ncols=True, file=sys.stderr)

    def __call__(self, done: int) -> None:
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def read_config_table(path, table: str, allowed: set[str]) -> dict:
    """One table of a TOML config (configs/*.toml), or {} without a path; unknown keys are errors."""
    if path is None:
        return {}
    import tomllib

    try:
        values = tomllib.loads(path.read_text()).get(table, {})
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: not valid TOML ({error})") from None
    unknown = sorted(set(values) - allowed)
    if unknown:
        raise ValueError(
            f"{path}: [{table}] has unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}"
        )
    return values
