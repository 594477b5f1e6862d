"""Where program accuracy is lost among execution-correct programs: a breakdown of one evaluated run.

    python benchmarks/choice_misses.py DATASET SOLUTIONS RESULTS [--prior prior.json] [--examples 3]
        [--split val | --split test --final]

SOLUTIONS is a `plans solve` output, RESULTS its `plans evaluate` file, both of DATASET's SPLIT (val by
default: a breakdown read to design the next setting is not read off the test split without --final,
benchmarks/_split.py; a file of another split is refused). Every program that reproduces
all its unseen demonstrations but is not program-correct (canonical form, docs/evaluation.md) is put in
one class:

* `equivalent, form reachable`: semantically equivalent to the ground truth, and the ground truth's form
  is among the rewrites of ours (`plans_py.dsl.rewrites.surface_forms`, the limit `plans solve --choose
  prior` uses): the choice among forms lost it;
* `equivalent, form not reachable`: equivalent, but no rewrite of ours writes the ground truth's form;
* `different`: behaves differently from the ground truth on some world (it fits every demonstration we
  have, seen and unseen): the demonstrations did not pin the program down;
* `unknown`: the equivalence check gave up (its bounds).

With --prior, a column counts the programs of each class whose ground truth the prior scores above ours
(with --posterior also, the prior times the generator's likelihood of the seen worlds that `--choose
posterior` ranks by, plans_py.synth.likelihood).
Where the form was reachable, those are the prior's ranking at fault; elsewhere the ground truth (which
fits every demonstration) was never among the candidates although the prior would have chosen it: the
enumeration, not the ranking, lost it. The rest are programs the prior itself would not have won.

Each class is split by how the control statements differ (the multiset of WHILE / REPEAT / IF / IFELSE
of the ground truth against ours), and a few examples are printed. Prints markdown; changes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

from _split import add_split_arguments, check_ids, check_results_split, parse_args  # benchmarks/_split.py
from plans_py.data.dataset import Dataset
from plans_py.dsl.ast import If, IfElse, Program, Repeat, While
from plans_py.dsl.canonical import program_equal
from plans_py.dsl.rewrites import surface_forms
from plans_py.dsl.syntax import parse, to_string
from plans_py.dsl.vocab import Vocabulary
from plans_py.synth import likelihood
from plans_py.synth.prior import ProgramPrior

KINDS = ((While, "WHILE"), (Repeat, "REPEAT"), (IfElse, "IFELSE"), (If, "IF"))


def control(node: object) -> Counter[str]:
    """How many statements of each control kind a program (or block, or statement) holds, nested included."""
    counts: Counter[str] = Counter()
    if isinstance(node, tuple | list):
        for item in node:
            counts += control(item)
        return counts
    for kind, name in KINDS:
        if isinstance(node, kind):
            counts[name] += 1
            break
    for field in ("body", "then", "orelse"):
        if hasattr(node, field):
            counts += control(getattr(node, field))
    return counts


def shape_difference(truth: Counter[str], ours: Counter[str]) -> str:
    """E.g. "truth +REPEAT" or "truth +IFELSE -IF"; "same control" when the multisets agree."""
    parts = [f"+{name}" * (truth[name] - ours[name]) for _, name in KINDS if truth[name] > ours[name]]
    parts += [f"-{name}" * (ours[name] - truth[name]) for _, name in KINDS if ours[name] > truth[name]]
    return "truth " + " ".join(parts) if parts else "same control"


def score(program: Program, prior: ProgramPrior, posterior: bool, seen: int, vocab: Vocabulary) -> float:
    """The prior's log-probability of `program`, plus with `posterior` the log-likelihood of `seen` worlds."""
    fit = likelihood.log_likelihood(program, seen, vocab) if posterior else 0.0
    return prior.log_prob(program) + fit


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("solutions", type=Path)
    parser.add_argument("results", type=Path)
    parser.add_argument("--prior", type=Path, help="prior.json: also compare the prior's scores")
    parser.add_argument("--posterior", action="store_true",
                        help="with --prior: compare `--choose posterior` scores (prior and likelihood) instead")
    parser.add_argument("--examples", type=int, default=3)
    add_split_arguments(parser, what="SOLUTIONS and RESULTS")
    args = parse_args(parser, argv)
    if args.posterior and args.prior is None:
        parser.error("--posterior needs --prior")
    return args


def main() -> None:
    args = parse_arguments()
    check_results_split(args.results, args.split)
    prior = None if args.prior is None else ProgramPrior.load(args.prior)
    rows = {row["id"]: row for row in json.loads(args.results.read_text())["programs"]}
    programs, kept = {}, {}
    for line in args.solutions.read_text().splitlines():
        record = json.loads(line)
        if "id" in record and record.get("program"):
            programs[record["id"]] = record["program"]
            kept[record["id"]] = len(record["kept_demos"])
    classes: dict[str, Counter[str]] = defaultdict(Counter)
    examples: dict[tuple[str, str], list[str]] = defaultdict(list)
    prior_prefers_truth: Counter[str] = Counter()
    total = len(rows)
    with Dataset(args.dataset) as dataset:
        check_ids(dataset, rows, args.split, args.results)
        vocab = dataset.vocab
        for program_id, row in rows.items():
            if not row["execution"] or row["program"]:
                continue
            ours = parse(programs[program_id], vocab)
            truth = parse(dataset.program_tokens(program_id), vocab)
            verdict = row["semantic"] or "unknown"
            name = verdict
            if verdict == "equivalent":
                reachable = any(program_equal(form, truth, vocab) for form in surface_forms(ours, vocab))
                name = "equivalent, form reachable" if reachable else "equivalent, form not reachable"
            if prior is not None and score(truth, prior, args.posterior, kept[program_id], vocab) > score(
                    ours, prior, args.posterior, kept[program_id], vocab):
                prior_prefers_truth[name] += 1
            shape = shape_difference(control(truth.body), control(ours.body))
            classes[name][shape] += 1
            if len(examples[name, shape]) < args.examples:
                examples[name, shape].append(f"truth `{to_string(truth)}`<br>ours `{to_string(ours)}`")
    correct = sum(row["execution"] for row in rows.values())
    program = sum(row["program"] for row in rows.values())
    print(f"\n`python {' '.join(sys.argv)}`\n")
    print(f"{total} programs, {correct} execution-correct, {program} program-correct, "
          f"{correct - program} execution-correct but not program-correct:\n")
    scorer = "the prior and likelihood score" if args.posterior else "the prior scores"
    prior_column = f" {scorer} the truth above ours |" if prior is not None else ""
    print(f"| class | programs | % of all |{prior_column} how the control statements differ (programs) |")
    print("|---|---|---|" + ("---|" if prior is not None else "") + "---|")
    for name, shapes in sorted(classes.items(), key=lambda item: -sum(item[1].values())):
        count = sum(shapes.values())
        detail = ", ".join(f"{shape}: {n}" for shape, n in shapes.most_common())
        prior_cell = f" {prior_prefers_truth[name]} |" if prior is not None else ""
        print(f"| {name} | {count} | {100 * count / total:.1f} |{prior_cell} {detail} |")
    print("\nExamples:\n")
    for (name, shape), texts in sorted(examples.items()):
        for text in texts:
            print(f"* {name}, {shape}: {text}")


if __name__ == "__main__":
    main()
