"""`plans evaluate`: accuracies of a solutions file against a dataset split, written to results.json."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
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
    from plans_py.cli.common import Progress
    from plans_py.data.dataset import Dataset
    from plans_py.evaluate.metrics import SemanticOptions, check_ids, evaluate_solutions, result_rows, summarize
    from plans_py.evaluate.report import format_summary
    from plans_py.formats.results import write_results
    from plans_py.formats.solutions import read_solutions
    from plans_py.provenance import provenance

    options = SemanticOptions(enabled=semantic)
    if semantic_max_actions is not None:
        options = dataclasses.replace(options, max_actions=semantic_max_actions)
    if semantic_max_nodes is not None:
        options = dataclasses.replace(options, max_nodes=semantic_max_nodes)
    from plans_py.formats.solutions import check_dataset_identity
    from plans_py.guards import check_output, dataset_files
    from plans_py.identity import dataset_identity

    reference_files = [] if train_from is None else dataset_files(train_from)
    check_output(out, "results", [*dataset_files(dataset_dir), *reference_files, solutions,
                                  f"{solutions}.meta.json"])
    parsed = read_solutions(solutions)
    identity = dataset_identity(dataset_dir)
    if dataset_check:
        warning = check_dataset_identity(solutions, dataset_dir, identity)
        if warning is not None:
            click.echo(f"warning: {warning}", err=True)
    with Dataset(dataset_dir) as dataset, contextlib.ExitStack() as stack:
        trained_on = None if train_from is None else stack.enter_context(Dataset(train_from))
        num_split = len(dataset.split(split))
        check_ids(dataset, parsed, split)  # before the progress bar, so an error is one clean line
        bar = Progress(len(parsed.solutions), "evaluate")
        try:
            results = evaluate_solutions(dataset, parsed, split, options, bar, trained_on=trained_on)
        finally:
            bar.close()
        env = dataset.env
    record = {
        "provenance": provenance(
            "plans evaluate",
            dataset=str(dataset_dir),
            dataset_identity=identity,
            env=env,
            split=split,
            **({} if train_from is None else {"train_from": str(train_from),
                                             "train_from_identity": dataset_identity(train_from)}),
            solutions=str(solutions),
            solutions_sha256=hashlib.sha256(solutions.read_bytes()).hexdigest(),
            solutions_provenance=parsed.provenance,
            label=label,
            semantic={"enabled": options.enabled, "max_actions": options.max_actions,
                      "max_nodes": options.max_nodes},
            # Only a skipped check is recorded, so that the provenance of a checked run is what it was.
            **({} if dataset_check else {"dataset_check": "skipped (--no-dataset-check)"}),
        ),
        "summary": summarize(results, parsed, num_split),
        "programs": result_rows(results),
    }
    write_results(out, record)
    click.echo(format_summary(record))
    click.echo(f"wrote {out}")
