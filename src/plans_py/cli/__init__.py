"""The `plans` command. Each subcommand lives in its own module here and only parses arguments,
shows progress and calls the packages; errors users can fix are shown as one line, not a traceback."""

from __future__ import annotations

import click

from plans_py import __version__
from plans_py.cli.common import run_cli
from plans_py.cli.compare import compare
from plans_py.cli.evaluate import evaluate
from plans_py.cli.generate import generate
from plans_py.cli.generate_vizdoom import vizdoom, vizdoom_ifelse
from plans_py.cli.infer import infer
from plans_py.cli.prior import prior
from plans_py.cli.reproduce import reproduce
from plans_py.cli.show import show
from plans_py.cli.solve import solve
from plans_py.cli.train import train
from plans_py.runtime.logs import add_verbosity_options


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="plans")
def cli() -> None:
    """plans-py: learn programs from demonstration videos (PLANS, Dang-Nhu, NeurIPS 2020).

    The pipeline is a chain of files, one command per stage:

    \b
      plans generate   benchmark datasets (demo2program layout): karel, vizdoom, vizdoom-ifelse
      plans show       print a program and render its demonstrations
      plans train      train the network that infers specifications from demonstrations
      plans infer      specifications (actions, perceptions, confidences) per demo: network or --oracle
      plans solve      synthesize one program per specs entry (filter x sketch ladder)
      plans evaluate   execution / program / sequence accuracy of solutions
      plans compare    several results.json side by side
      plans reproduce  all of the above from one config, ending in the paper's tables

    -q (before or after the command's name) prints only results, warnings and errors; -v adds debug lines.
    """
    import sys

    from plans_py.runtime.logs import log

    log.debug(f"plans-py {__version__}, Python {sys.version.split()[0]} at {sys.executable}")


generate.add_command(vizdoom)
generate.add_command(vizdoom_ifelse)
for command in (generate, show, train, infer, solve, evaluate, compare, reproduce, prior):
    cli.add_command(command)
# -v/-q on the group and on every command under it (`plans -q solve ...` and `plans solve ... -q`).
add_verbosity_options(cli)


def main() -> None:
    run_cli(cli)
