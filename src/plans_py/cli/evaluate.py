"""`plans evaluate`: accuracies of a solutions file against a dataset split, written to results.json."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.argument("dataset_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.argument("solutions", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("results.json"),
              show_default=True, help="Where to write the results (JSON, written atomically).")
@click.option("--split", type=click.Choice(["train", "test", "val"]), default="test", show_default=True,
              help="The dataset split the solutions were computed on.")
@click.option("--train-from", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="The dataset whose train split marks each program in_train or novel [default: DATASET_DIR]; "
              "for a locked test split, the dataset the network and the prior were made from.")
@click.option("--label", help="Column label for `plans compare` (default: backend, profile and filter).")
@click.option("--semantic/--no-semantic", default=True, show_default=True,
              help="Also check semantic equivalence with the ground truth (Karel only).")
@click.option("--semantic-max-actions", type=click.IntRange(1), default=None,
              help="Action bound of the equivalence check [default: 19, the longest demonstration].")
@click.option("--semantic-max-nodes", type=click.IntRange(1), default=None,
              help="Give up ('unknown') after this many explored branches [default: 200000].")
@click.option("--no-dataset-check", "dataset_check", is_flag=True, flag_value=False, default=True,
              help="Skip the check that SOLUTIONS were solved from specs of DATASET_DIR (the dataset identity "
              "`plans solve` records in SOLUTIONS.meta.json), e.g. for a hand-made file without that meta file: "
              "solutions of another dataset are then scored against the wrong ground truth without a word.")
def evaluate(dataset_dir: Path, solutions: Path, out: Path, split: str, train_from: Path | None,
             label: str | None, semantic: bool,
             semantic_max_actions: int | None, semantic_max_nodes: int | None, dataset_check: bool) -> None:
    """Score SOLUTIONS (solutions.jsonl from `plans solve`) against DATASET_DIR's ground truth.

    A program is execution-correct when it reproduces every unseen demonstration (replayed against
    its ground-truth trace and, for Karel, run in the environment); program and sequence accuracy
    count execution-correct programs whose canonical form / tokens equal the ground truth's, as PLANS
    does. Every accuracy divides by the number of programs in SOLUTIONS, failures included.
    SOLUTIONS.meta.json, written by `plans solve`, must say they were solved for DATASET_DIR
    (or give --no-dataset-check). See docs/evaluation.md.
    """
    from plans_py.api import evaluate as run_evaluation
    from plans_py.api import semantic_options
    from plans_py.cli.common import Progress
    from plans_py.evaluate.report import format_summary

    bars: list[Progress] = []
    try:
        result = run_evaluation(
            dataset_dir, solutions, out, split=split, train_from=train_from, label=label,
            semantic=semantic_options(semantic, semantic_max_actions, semantic_max_nodes),
            dataset_check=dataset_check, warn=lambda warning: click.echo(f"warning: {warning}", err=True),
            on_start=lambda total: bars.append(Progress(total, "evaluate")), progress=lambda done: bars[0](done))
    finally:
        for bar in bars:
            bar.close()
    click.echo(format_summary(result.record))
    click.echo(f"wrote {out}")
