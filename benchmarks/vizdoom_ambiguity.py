"""How many ViZDoom actions the frames cannot show: transitions whose two frames are the same picture.

    python benchmarks/vizdoom_ambiguity.py DATASET [--split val | --split test --final] [--k 25] [--specs SPECS]

A network reads action t off frames t and t + 1. Where the two are pixel-identical (a step into a wall,
a weapon selected that was already selected, a turn blocked by nothing visible), the pictures say
nothing about which action it was, and the best any reader of those two frames can do is name the
action most often behind an identical pair. Counted on the seen demonstrations (the first k) of
SPLIT, with that most common action taken from the train split:

* per action, its transitions and how many of them are identical pairs;
* the demonstrations with at least one identical pair, and those with an identical pair whose action is
  not the train split's most common one: no frame reader, however good, gets all of such a demo's
  actions right by the pictures alone (a bound on the exact-demo fraction, for actions only);
* with --specs (a `plans infer` output of SPLIT), the network's wrong actions split into those on
  identical pairs and the rest.

SPLIT is val by default (test is refused without --final, benchmarks/_split.py; train is allowed); a
--specs file of another split is refused. Prints markdown; reads only.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from _split import add_split_arguments, check_ids, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.formats.specs import Specs


def identical_pairs(states: np.ndarray, length: int) -> list[bool]:
    """For each of a demo's length - 1 transitions, whether its two frames are the same picture."""
    frames = states[:length].reshape(length, -1)
    return [bool(np.array_equal(frames[t], frames[t + 1])) for t in range(length - 1)]


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    add_split_arguments(parser, ("train", "val", "test"))
    parser.add_argument("--k", type=int, default=None, help="seen demos per program (default: all)")
    parser.add_argument("--specs", type=Path, help="a network's specs of SPLIT, to split its action errors")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()

    with Dataset(args.dataset) as dataset:
        names = dataset.vocab.actions
        behind_identical: Counter[int] = Counter()  # train split: the actions of identical pairs
        for program_id in dataset.split("train"):
            seen = dataset.record(program_id).seen
            for i in range(len(seen) if args.k is None else min(args.k, len(seen))):
                for same, action in zip(identical_pairs(seen.states[i], int(seen.lengths[i])), seen.demo_actions(i),
                                        strict=True):
                    behind_identical[action] += same
        guess = behind_identical.most_common(1)[0][0] if behind_identical else None

        predicted: dict[tuple[str, int], tuple[int, ...]] = {}
        if args.specs is not None:
            with Specs(args.specs) as specs:
                check_ids(dataset, specs.ids, args.split, args.specs)
                predicted = {(spec.id, demo.demo_index): demo.actions for spec in specs for demo in spec.demos}

        transitions: Counter[int] = Counter()
        identical: Counter[int] = Counter()
        demos = with_identical = unreadable = 0
        wrong_on_identical = wrong_elsewhere = 0
        for program_id in dataset.split(args.split):
            seen = dataset.record(program_id).seen
            for i in range(len(seen) if args.k is None else min(args.k, len(seen))):
                demos += 1
                actions = seen.demo_actions(i)
                same = identical_pairs(seen.states[i], int(seen.lengths[i]))
                for action, flag in zip(actions, same, strict=True):
                    transitions[action] += 1
                    identical[action] += flag
                with_identical += any(same)
                unreadable += any(flag and action != guess for action, flag in zip(actions, same, strict=True))
                guessed = predicted.get((program_id, i))
                if guessed is not None:
                    for t, action in enumerate(actions):
                        if t >= len(guessed) or guessed[t] != action:
                            wrong_on_identical += same[t]
                            wrong_elsewhere += not same[t]

    print(f"# Identical frame pairs in {args.dataset}, split {args.split}, {demos} seen demos\n")
    print("| action | transitions | identical pairs | identical pairs in train |\n|---|---|---|---|")
    for action in sorted(transitions):
        print(f"| {names[action]} | {transitions[action]} | {identical[action]} | {behind_identical[action]} |")
    print(f"\nMost common action behind an identical pair in train: "
          f"{'none' if guess is None else names[guess]}.")
    print(f"Demos with an identical pair: {with_identical} ({100 * with_identical / demos:.1f} %); with an identical "
          f"pair whose action is not that one: {unreadable} ({100 * unreadable / demos:.1f} %), so at most "
          f"{100 * (demos - unreadable) / demos:.1f} % of the demos can have every action right from the frames.")
    if predicted:
        print(f"\nThe network's wrong actions ({args.specs}): {wrong_on_identical} on identical pairs, "
              f"{wrong_elsewhere} elsewhere.")


if __name__ == "__main__":
    main()
