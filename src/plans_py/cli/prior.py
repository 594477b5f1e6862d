"""`plans prior`: learn a program prior from a dataset's train split, written to prior.json."""

from __future__ import annotations

from pathlib import Path

import click

from plans_py.synth.prior import DEFAULT_KIND, KINDS


@click.command()
@click.argument("dataset_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("prior.json"),
              show_default=True, help="Where to write the prior (JSON, written atomically).")
@click.option("--kind", type=click.Choice(KINDS), default=DEFAULT_KIND, show_default=True,
              help="pcfg: AST productions in context; ngram: a token n-gram (docs/synthesizer.md).")
def prior(dataset_dir: Path, out: Path, kind: str) -> None:
    """Learn a prior over programs from the TRAIN split of DATASET_DIR (Karel or ViZDoom).

    The prior scores a program by how likely the dataset's generator is to write it, so that the
    synthesizer can pick, among programs consistent with the demonstrations, the surface form the
    generator prefers. Same dataset and kind: a byte-identical file. See docs/synthesizer.md,
    "The program prior".
    """
    from plans_py.api import prior as fit_prior

    result = fit_prior(dataset_dir, out, kind)
    click.echo(f"{result.kind} prior of {result.programs} {result.env} train programs "
               f"({result.choices} choices counted)")
    click.echo(f"wrote {out}")
