"""`plans compare`: several results.json side by side (ablations of backend, profile, network, filter)."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--paired", is_flag=True, help="Two results files of the same programs: per metric, the programs only "
              "one gets right, the exact McNemar p-value and a bootstrap interval of the difference.")
def compare(results: tuple[Path, ...], paired: bool) -> None:
    """Print the accuracies, outcome counts and timings of RESULTS (files from `plans evaluate`)
    in one table, one column each, labelled by `--label` or by their solver setup. With --paired, two
    files compared program by program (matched by id)."""
    from plans_py.evaluate.report import check_summary, format_comparison
    from plans_py.formats.results import read_results

    loaded = [read_results(path) for path in results]
    if paired:
        from plans_py.evaluate.paired import format_paired

        if len(loaded) != 2:
            raise ValueError(f"--paired compares two results files, not {len(loaded)}")
        click.echo(format_paired(*loaded, *results))
        return
    for path, document in zip(results, loaded, strict=True):  # the summaries the table prints
        check_summary(path, document)
    click.echo(format_comparison(loaded, list(results)))
