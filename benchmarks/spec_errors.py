"""What kind of errors a specs file holds, and which of them the solver minded.

    python benchmarks/spec_errors.py DATASET SPECS [RESULTS] [--split val | --split test --final]

SPECS is a `plans infer` output of DATASET's SPLIT, RESULTS (optional) a `plans evaluate` file of a
solve of SPECS (val by default: errors read to design the next setting are not read off the test split
without --final, benchmarks/_split.py; a file of another split is refused). Counts the seen
demonstrations with a wrong action, those with every action right but some perception wrong, and those
that static filtering drops (an action under its action threshold or a perception token under its
perception threshold, plans_py.synth.filtering). With RESULTS, also the
execution-correct programs and how many of them had every seen demonstration exactly right: the rest
were solved through wrong perceptions that the program never reads. Prints markdown; changes nothing.
This is where docs/reproduce.md's explanation of the Karel spec-quality sweep comes from.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from _split import add_split_arguments, check_ids, check_results_split, parse_args  # benchmarks/_split.py
from plans_py.data.dataset import Dataset
from plans_py.formats.specs import Specs
from plans_py.synth.filtering import ACTION_THRESHOLD, PERCEPTION_THRESHOLD


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("specs", type=Path)
    parser.add_argument("results", type=Path, nargs="?")
    add_split_arguments(parser, what="SPECS (and RESULTS)")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()

    correct = None
    if args.results is not None:
        check_results_split(args.results, args.split)
        correct = {p["id"] for p in json.loads(args.results.read_text())["programs"] if p["execution"]}
    demos = wrong_action = wrong_perception_only = static_drops = 0
    solved = solved_all_exact = 0
    with Dataset(args.dataset) as dataset, Specs(args.specs) as specs:
        check_ids(dataset, specs.ids, args.split, args.specs)
        for spec in specs:
            record = dataset.record(spec.id, with_states=False)
            all_exact = True
            for demo in spec.demos:
                demos += 1
                actions_right = list(demo.actions) == record.seen.demo_actions(demo.demo_index)
                perceptions_right = demo.perception_lists() == record.seen.demo_perceptions(demo.demo_index)
                wrong_action += not actions_right
                wrong_perception_only += actions_right and not perceptions_right
                static_drops += demo.actionconf < ACTION_THRESHOLD or demo.perconf < PERCEPTION_THRESHOLD
                all_exact &= actions_right and perceptions_right
            if correct is not None and spec.id in correct:
                solved += 1
                solved_all_exact += all_exact
    print(f"# Errors in {args.specs}\n")
    print("| | demos |\n|---|---|")
    print(f"| seen demos | {demos} |")
    print(f"| a wrong action | {wrong_action} |")
    print(f"| every action right, some perception wrong | {wrong_perception_only} |")
    print(f"| dropped by static filtering (action < {ACTION_THRESHOLD} or perception < {PERCEPTION_THRESHOLD}) "
          f"| {static_drops} |")
    if correct is not None:
        print(f"\n{solved} programs execution-correct in {args.results}, {solved_all_exact} of them with every "
              "seen demo exactly right.")


if __name__ == "__main__":
    main()
