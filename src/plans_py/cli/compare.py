"""`plans compare`: several results.json side by side (ablations of backend, profile, network, filter)."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path))
def compare(results: tuple[Path, ...]) -> None:
    """Print the accuracies, outcome counts and timings of RESULTS (files from `plans evaluate`)
    in one table, one column each, labelled by `--label` or by their solver setup."""
    from plans_py.evaluate.report import format_comparison
    from plans_py.formats.results import read_results

    loaded = [read_results(path) for path in results]
    click.echo(format_comparison(loaded, list(results)))
