"""Which programs two evaluations of the same test programs disagree on (e.g. `--choose prior` vs `vote`).

    python benchmarks/results_diff.py BEFORE.json AFTER.json [--solutions BEFORE.jsonl AFTER.jsonl]
        [--split val | --split test --final]

BEFORE and AFTER are `plans evaluate` files over the same program ids, of SPLIT (val by default: two
settings are not compared on the test split without --final, benchmarks/_split.py; files that record
another split are refused). For execution, program and
sequence accuracy it counts the programs right in AFTER only (fixed) and in BEFORE only (broken); with
--solutions (the `plans solve` files they evaluate), also how many programs got another program text.
This is where docs/synthesizer.md's "fixing N, breaking M" figures come from. Prints markdown; changes
nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from _split import add_split_arguments, check_results_split, parse_args  # benchmarks/_split.py, beside this file

METRICS = ("execution", "program", "sequence")


def by_id(path: Path, key: str) -> dict[str, dict]:
    """The records of a results file ("programs") or a solutions file (one JSON object per line), by id."""
    if key == "programs":
        records = json.loads(path.read_text())["programs"]
    else:
        records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {record["id"]: record for record in records}


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--solutions", type=Path, nargs=2, metavar=("BEFORE", "AFTER"))
    add_split_arguments(parser, what="BEFORE and AFTER")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    for path in (args.before, args.after):
        check_results_split(path, args.split)

    before, after = by_id(args.before, "programs"), by_id(args.after, "programs")
    if set(before) != set(after):
        raise SystemExit(f"{args.before} and {args.after} cover different programs; compare runs of one split")
    print(f"# {args.before.name} -> {args.after.name} ({len(before)} programs)\n")
    print("| metric | fixed | broken |\n|---|---|---|")
    for metric in METRICS:
        fixed = sum(bool(after[i][metric]) and not before[i][metric] for i in before)
        broken = sum(bool(before[i][metric]) and not after[i][metric] for i in before)
        print(f"| {metric} | {fixed} | {broken} |")
    if args.solutions:
        old, new = (by_id(path, "lines") for path in args.solutions)
        changed = sum(old[i].get("program") != new[i].get("program") for i in before)
        print(f"\n{changed} programs have another program text.")


if __name__ == "__main__":
    main()
