"""The ceiling of ViZDoom's 80x80 frames: which perception tokens sit at the frame's resolution limit,
the highest exact-demo fraction they leave, and how a network's errors fall into those buckets.

    PYTHONPATH=src python benchmarks/vizdoom_ceiling.py DATASET_DIR [--split val] [--k 25] [--limit N]
        [--specs NAME=SPECS.h5 ...] [--out ceiling.json]

Every seen demo of the split is replayed in the engine from its stored initial state and actions; the
replayed perceptions must equal the stored ones (a mismatch is counted and printed). For each state it
measures, at 160x120, the drawn pixels of each monster class and the margin of the screen centre from
the edge of each class's box (plans_py.envs.vizdoom_visibility), and puts each of the six tokens in a
bucket: `faint` (ISTHERE true from 1-2 pixels), `edge` (INTARGET with margin -1..1), `small`, `plain`.

Two ceilings follow, each the exact-demo fraction of a reader that gets every other token right:
* strict: it misses every `faint` token and every demo with two identical consecutive frames (its
  action cannot be read): less than one frame pixel of monster, or no picture of the action at all;
* at the resolution limit: it also misses every `edge` token, whose deciding column or row reaches
  the frame only as half of a pixel's blend.
With --specs, each network's perception errors are counted per bucket, per drawn-pixel count and per
margin, so the error rate at the limit can be read against the rate elsewhere: where a network gets
`edge` tokens right far above chance, the frame does show them and the strict ceiling is the bound.

The split defaults to val; measuring the test split needs --final (benchmarks/_split.py): the
ceiling chooses nothing, but a breakdown of a network's test errors must not steer its design.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from _split import add_split_arguments, check_ids, parse_args
from plans_py.data.dataset import Dataset
from plans_py.envs.vizdoom import DoomGame, DoomInit
from plans_py.envs.vizdoom_visibility import BUCKETS, EDGE, FAINT, Visibility, token_buckets, visibility
from plans_py.formats.specs import Specs
from plans_py.runtime.files import write_json_atomic

KINDS = ("ISTHERE", "INTARGET")


@dataclass(frozen=True)
class DemoTokens:
    program: str
    demo: int
    actions: tuple[int, ...]
    truth: np.ndarray  # [n + 1, 6] bool, as stored
    states: tuple[Visibility, ...]
    buckets: tuple[tuple[str, ...], ...]  # per state, per token
    identical_pair: bool  # two consecutive frames are the same picture
    replay_mismatch: bool  # the replayed perceptions differ from the stored ones

    def has(self, bucket: str) -> bool:
        return any(bucket in state for state in self.buckets)

    @property
    def strict_miss(self) -> bool:
        """Beyond any reader: a faint monster, or an action with no picture of it."""
        return self.identical_pair or self.has(FAINT)

    @property
    def limit_miss(self) -> bool:
        """Beyond a reader that cannot use half a pixel's blend: also an INTARGET edge."""
        return self.strict_miss or self.has(EDGE)


def parse_arguments(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset")
    add_split_arguments(parser, choices=("train", "val", "test"), what="the demos replayed")
    parser.add_argument("--k", type=int, default=25, help="seen demos per program (default 25, the paper's k)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N programs of the split")
    parser.add_argument("--specs", nargs="*", default=[], metavar="NAME=SPECS.h5",
                        help="specs files of the same split whose errors are broken down by bucket")
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    return parse_args(parser, argv)


def replay(dataset_dir: str, split: str, k: int, limit: int | None) -> list[DemoTokens]:
    demos: list[DemoTokens] = []
    with Dataset(dataset_dir) as dataset, DoomGame() as game:
        if dataset.env != "vizdoom":
            raise SystemExit(f"{dataset.path}: a {dataset.env} dataset; the ceiling is measured on ViZDoom frames")
        ids = dataset.split(split)[:limit]
        k = min(k, dataset.num_seen)
        for count, program_id in enumerate(ids, 1):
            record = dataset.record(program_id)
            positions, lengths = record.extra["vizdoom_init_pos"], record.extra["vizdoom_init_pos_len"]
            for demo in range(k):
                actions = record.seen.demo_actions(demo)
                init = DoomInit.from_arrays(positions[demo], lengths[demo])
                observations = [game.reset(init)] + [game.step(action) for action in actions]
                truth = record.seen.perceptions[demo, : len(actions) + 1].astype(bool)
                replayed = np.array([o.perceptions for o in observations], dtype=bool)
                frames = record.seen.states[demo, : len(actions) + 1]
                states = tuple(visibility(o.labels) for o in observations)
                demos.append(DemoTokens(
                    program_id, demo, tuple(actions), truth, states, tuple(token_buckets(state) for state in states),
                    any(np.array_equal(frames[t], frames[t + 1]) for t in range(len(actions))),
                    not np.array_equal(replayed, truth),
                ))
            if count % 20 == 0 or count == len(ids):
                print(f"replayed {count}/{len(ids)} programs", file=sys.stderr, flush=True)
    return demos


def token_table(demos: list[DemoTokens]) -> dict:
    """Tokens per kind, truth value and bucket."""
    table: dict[str, Counter] = {f"{kind} {value}": Counter() for kind in KINDS for value in (True, False)}
    for demo in demos:
        for state, truth in zip(demo.buckets, demo.truth, strict=True):
            for index, bucket in enumerate(state):
                table[f"{KINDS[index // 3]} {bool(truth[index])}"][bucket] += 1
    return {name: {bucket: counts[bucket] for bucket in BUCKETS} for name, counts in table.items()}


def ceiling(demos: list[DemoTokens]) -> dict:
    n = len(demos)
    strict = sum(demo.strict_miss for demo in demos)
    limit = sum(demo.limit_miss for demo in demos)
    return {
        "demos": n,
        "demos_with_a_faint_token": sum(demo.has(FAINT) for demo in demos),
        "demos_with_an_edge_token": sum(demo.has(EDGE) for demo in demos),
        "demos_with_identical_frames": sum(demo.identical_pair for demo in demos),
        "ceiling_strict": (n - strict) / n if n else None,
        "ceiling_at_resolution_limit": (n - limit) / n if n else None,
        "replay_mismatches": sum(demo.replay_mismatch for demo in demos),
    }


PIXEL_CAP, MARGIN_CAP = 12, 6  # the fine tallies: drawn pixels 1..12 (more: 12), margins -6..6 (clipped)


def fine_key(kind: str, state: Visibility, index: int) -> str | None:
    """The fine tally a token belongs to: ISTHERE true by drawn pixels, INTARGET with a box by margin."""
    if kind == "ISTHERE":
        pixels = state.pixels[index % 3]
        return f"{min(pixels, PIXEL_CAP)}" if pixels else None
    margin = state.margins[index % 3]
    return None if margin is None else f"{max(-MARGIN_CAP, min(MARGIN_CAP, margin))}"


ECE_BINS = 15


def expected_calibration_error(confidence: np.ndarray, correct: np.ndarray, bins: int = ECE_BINS) -> float:
    """sum over equal-width confidence bins of (share of tokens) x |accuracy - mean confidence|."""
    which = np.minimum((confidence * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        inside = which == b
        if inside.any():
            total += inside.mean() * abs(correct[inside].mean() - confidence[inside].mean())
    return float(total)


def network_errors(demos: list[DemoTokens], specs_path: Path, dataset, split: str) -> dict:
    """A specs file's perception errors per kind and bucket, and its exact demos, all and within each ceiling."""
    groups = [f"{kind} {value}" for kind in KINDS for value in (True, False)]
    errors = {group: Counter() for group in groups}
    tokens = {group: Counter() for group in groups}
    fine_errors = {kind: Counter() for kind in KINDS}
    fine_tokens = {kind: Counter() for kind in KINDS}
    exact = exact_strict = exact_limit = wrong_length = missing = 0
    confidences: dict[str, list[np.ndarray]] = {"actions": [], "perceptions": []}
    correct: dict[str, list[np.ndarray]] = {"actions": [], "perceptions": []}
    by_program: dict[str, list[DemoTokens]] = {}
    for demo in demos:
        by_program.setdefault(demo.program, []).append(demo)
    with Specs(specs_path) as specs:
        check_ids(dataset, specs.ids, split, specs_path)
        for program_id, program_demos in by_program.items():
            inferred = {spec.demo_index: spec for spec in specs[program_id].demos}
            for demo in program_demos:
                spec = inferred.get(demo.demo)
                if spec is None:
                    missing += 1
                    continue
                if len(spec.actions) != len(demo.actions):
                    wrong_length += 1
                    continue
                right = spec.actions == demo.actions
                confidences["actions"].append(spec.action_conf)
                correct["actions"].append(np.asarray(spec.actions) == np.asarray(demo.actions))
                confidences["perceptions"].append(spec.perception_conf.ravel())
                correct["perceptions"].append((spec.perceptions == demo.truth).ravel())
                for state, buckets, truth, guess in zip(demo.states, demo.buckets, demo.truth, spec.perceptions,
                                                        strict=True):
                    for index, bucket in enumerate(buckets):
                        kind = KINDS[index // 3]
                        wrong = bool(guess[index]) != bool(truth[index])
                        group = f"{kind} {bool(truth[index])}"
                        tokens[group][bucket] += 1
                        errors[group][bucket] += wrong
                        if (key := fine_key(kind, state, index)) is not None:
                            fine_tokens[kind][key] += 1
                            fine_errors[kind][key] += wrong
                        right = right and not wrong
                exact += right
                exact_strict += right and not demo.strict_miss
                exact_limit += right and not demo.limit_miss
    n = len(demos)
    return {
        "exact_demo_fraction": exact / n,
        # Of the demos that each ceiling counts as readable, the fraction this network gets exactly right.
        "exact_within_strict": exact_strict / max(1, sum(not d.strict_miss for d in demos)),
        "exact_within_limit": exact_limit / max(1, sum(not d.limit_miss for d in demos)),
        "demos_missing": missing,
        "demos_of_wrong_length": wrong_length,
        "perception_errors": {group: {b: errors[group][b] for b in BUCKETS} for group in groups},
        "perception_tokens": {group: {b: tokens[group][b] for b in BUCKETS} for group in groups},
        "token_accuracy": {name: float(np.concatenate(correct[name]).mean()) for name in correct},
        "ece": {name: expected_calibration_error(np.concatenate(confidences[name]), np.concatenate(correct[name]))
                for name in correct},
        "fine": {kind: {key: [fine_errors[kind][key], fine_tokens[kind][key]]
                        for key in sorted(fine_tokens[kind], key=int)} for kind in KINDS},
    }


def main(argv=None) -> None:
    args = parse_arguments(argv)
    demos = replay(args.dataset, args.split, args.k, args.limit)
    figures = {"dataset": args.dataset, "split": args.split, "k": args.k, "programs": len({d.program for d in demos}),
               "tokens": token_table(demos), **ceiling(demos), "networks": {}}
    with Dataset(args.dataset) as dataset:
        for item in args.specs:
            name, _, path = item.rpartition("=")
            figures["networks"][name or path] = network_errors(demos, Path(path), dataset, args.split)
    print(f"{args.dataset} split {args.split}: {figures['programs']} programs, {figures['demos']} demos, k={args.k}")
    print(f"replayed perceptions differing from the stored ones: {figures['replay_mismatches']} demos")
    print("tokens by bucket:        " + "  ".join(f"{b:>8s}" for b in BUCKETS))
    for name, counts in figures["tokens"].items():
        print(f"  {name:22s}" + "  ".join(f"{counts[b]:8d}" for b in BUCKETS))
    print(f"demos with a faint token {figures['demos_with_a_faint_token']}, with an edge token "
          f"{figures['demos_with_an_edge_token']}, with identical frames {figures['demos_with_identical_frames']}")
    print(f"ceiling, strict: {100 * figures['ceiling_strict']:.1f} % of demos; at the resolution limit: "
          f"{100 * figures['ceiling_at_resolution_limit']:.1f} %")
    for name, net in figures["networks"].items():
        strict, limit = 100 * net["exact_within_strict"], 100 * net["exact_within_limit"]
        print(f"network {name}: exact demos {100 * net['exact_demo_fraction']:.1f} % (of the strictly readable "
              f"{strict:.1f} %, of those within the limit {limit:.1f} %"
              f"; {net['demos_of_wrong_length']} of wrong length, {net['demos_missing']} dropped)")
        print("  token accuracy " + ", ".join(f"{k} {100 * v:.2f} %" for k, v in net["token_accuracy"].items())
              + "; ECE " + ", ".join(f"{k} {100 * v:.2f} %" for k, v in net["ece"].items()))
        for group, counts in net["perception_errors"].items():
            rates = [f"{b} {counts[b]}/{net['perception_tokens'][group][b]}" for b in BUCKETS]
            print(f"  {group:14s} errors: " + ", ".join(rates))
        for kind, what in (("ISTHERE", "ISTHERE true by drawn pixels"), ("INTARGET", "INTARGET by box margin")):
            print(f"  {what}: " + ", ".join(f"{key} {e}/{t}" for key, (e, t) in net["fine"][kind].items()))
    if args.out is not None:
        write_json_atomic(args.out, figures)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
