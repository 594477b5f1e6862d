"""`plans compare`: several results.json side by side (ablations of backend, profile, network, filter)."""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.command()
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path))
def compare(results: tuple[Path, ...]) -> None:
    """Print the accuracies, outcome counts and timings of RESULTS (files from `plans evaluate`)
    in one table, one column each, labelled by `--label` or by their solver setup."""
    from plans_py.evaluate.report import format_comparison

    loaded = []
    for path in results:
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{path}: not valid JSON ({error.msg} at line {error.lineno})") from None
        if not isinstance(data, dict) or "summary" not in data or "provenance" not in data:
            raise ValueError(f"{path}: not a results file of `plans evaluate` (needs 'summary' and 'provenance')")
        loaded.append(data)
    click.echo(format_comparison(loaded, list(results)))
