"""The `plans` command. Each subcommand lives in its own module here and only parses arguments,
shows progress and calls the packages; errors users can fix are shown as one line, not a traceback."""

from __future__ import annotations

import click

from plans_py import __version__
from plans_py.cli.common import run_cli
from plans_py.cli.generate import generate
from plans_py.cli.generate_vizdoom import vizdoom, vizdoom_ifelse
from plans_py.cli.show import show


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="plans")
def cli() -> None:
    """plans-py: learn programs from demonstration videos (PLANS, Dang-Nhu, NeurIPS 2020).

    The pipeline is a chain of files, one command per stage:

    \b
      plans generate   benchmark datasets (demo2program layout)
      plans show       print a program and render its demonstrations
    """


cli.add_command(generate)
generate.add_command(vizdoom)
generate.add_command(vizdoom_ifelse)
cli.add_command(show)


def main() -> None:
    run_cli(cli)
