"""Why a filtered run returned wrong programs: what the dropped seen demonstrations say about each.

    python benchmarks/wrong_programs.py DATASET SPECS SOLUTIONS RESULTS [--examples 3]
        [--split val | --split test --final]

SPECS is the `plans infer` output that SOLUTIONS (a `plans solve` output) was solved from, RESULTS its
`plans evaluate` file, all of DATASET's SPLIT (val by default: failures read to design the next setting
are not read off the test split without --final, benchmarks/_split.py; a file of another split is
refused). For every program whose outcome is `wrong_program` (it fits the kept
demonstrations, not the unseen ones) it counts:

* how many of the kept demonstrations' specs are not the ground truth's (a wrong demo kept);
* whether the ground truth program fits every kept spec (if not, no search could have returned it);
* how many of the seen demonstrations the filter dropped are reproduced exactly, from their specs, by
  the returned program and by the ground truth: the evidence `plans solve --choose vote` counts;
* whether the returned program differs from the ground truth only by IFs written as WHILEs or back
  (the loop neighbours of `plans_py.synth.choice.loop_neighbours`).

This is how docs/synthesizer.md ("How `vote` was chosen") read vizdoom-medium's failures. Only seen
demonstrations are compared with their specs; the unseen ones enter through RESULTS' outcome alone.
Prints markdown; changes nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from _split import add_split_arguments, check_ids, check_results_split, parse_args  # benchmarks/_split.py
from plans_py.data.dataset import Dataset
from plans_py.dsl.ast import If, IfElse, Program, Repeat, While
from plans_py.dsl.semantics import consistent
from plans_py.dsl.syntax import parse, to_string
from plans_py.dsl.vocab import Vocabulary
from plans_py.formats.specs import DemoSpec, Specs


def loops_as_ifs(program: Program) -> Program:
    """The program with every WHILE written as an IF over the same condition and body."""

    def block(stmts: tuple) -> tuple:
        return tuple(stmt_of(s) for s in stmts)

    def stmt_of(stmt):
        if isinstance(stmt, (While, If)):
            return If(stmt.cond, block(stmt.body))
        if isinstance(stmt, Repeat):
            return Repeat(stmt.count, block(stmt.body))
        if isinstance(stmt, IfElse):
            return IfElse(stmt.cond, block(stmt.then), block(stmt.orelse))
        return stmt

    return Program(block(program.body))


def fits(program: Program, vocab: Vocabulary, demo: DemoSpec) -> bool:
    return consistent(program, vocab, demo.actions, demo.perception_lists())


def exact(demo: DemoSpec, record) -> bool:
    """Are the demo's specs its ground truth (record: the dataset's ProgramRecord)?"""
    i = demo.demo_index
    return (list(demo.actions) == record.seen.demo_actions(i)
            and demo.perception_lists() == record.seen.demo_perceptions(i))


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("specs", type=Path)
    parser.add_argument("solutions", type=Path)
    parser.add_argument("results", type=Path)
    parser.add_argument("--examples", type=int, default=3)
    add_split_arguments(parser, what="SPECS, SOLUTIONS and RESULTS")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    check_results_split(args.results, args.split)

    outcomes = {p["id"]: p["outcome"] for p in json.loads(args.results.read_text())["programs"]}
    lines = [json.loads(line) for line in args.solutions.read_text().splitlines()]
    rows = []
    with Dataset(args.dataset) as dataset, Specs(args.specs) as specs:
        check_ids(dataset, specs.ids, args.split, args.specs)
        check_ids(dataset, outcomes, args.split, args.results)
        vocab = dataset.vocab
        for line in lines:
            if outcomes.get(line["id"]) != "wrong_program":
                continue
            record = dataset.record(line["id"], with_states=False)
            truth = parse(" ".join(vocab.tokens[t] for t in record.program), vocab)
            ours = parse(line["program"], vocab)
            by_index = {d.demo_index: d for d in specs[line["id"]].demos}
            kept = [by_index[i] for i in line["kept_demos"]]
            dropped = [d for i, d in by_index.items() if i not in line["kept_demos"]]

            rows.append({
                "id": line["id"], "kept": len(kept), "kept_wrong": sum(not exact(d, record) for d in kept),
                "truth_fits_kept": all(fits(truth, vocab, d) for d in kept), "dropped": len(dropped),
                "ours_votes": sum(fits(ours, vocab, d) for d in dropped),
                "truth_votes": sum(fits(truth, vocab, d) for d in dropped),
                "loops_only": to_string(loops_as_ifs(ours)) == to_string(loops_as_ifs(truth)),
                "ours": line["program"], "truth": to_string(truth),
            })
    n = len(rows)
    count = lambda key: sum(bool(key(r)) for r in rows)  # noqa: E731
    print(f"# Wrong programs of {args.solutions}\n")
    print(f"{n} programs with outcome `wrong_program`.\n")
    print("| | programs |\n|---|---|")
    print(f"| a kept demo's spec is wrong | {count(lambda r: r['kept_wrong'])} |")
    print(f"| the ground truth does not fit the kept specs | {count(lambda r: not r['truth_fits_kept'])} |")
    more = count(lambda r: r["truth_votes"] > r["ours_votes"])
    print(f"| dropped demos: the ground truth fits more than ours | {more} |")
    print(f"| dropped demos: as many | {count(lambda r: r['truth_votes'] == r['ours_votes'])} |")
    print(f"| dropped demos: ours fits more | {count(lambda r: r['truth_votes'] < r['ours_votes'])} |")
    print(f"| ours differs from the ground truth only by IF / WHILE | {count(lambda r: r['loops_only'])} |")
    if rows and args.examples:
        print("\n| id | kept (wrong) | dropped: votes ours / truth | ours | ground truth |\n|---|---|---|---|---|")
        for r in rows[: args.examples]:
            print(f"| {r['id']} | {r['kept']} ({r['kept_wrong']}) | {r['dropped']}: {r['ours_votes']} / "
                  f"{r['truth_votes']} | `{r['ours']}` | `{r['truth']}` |")


if __name__ == "__main__":
    main()
