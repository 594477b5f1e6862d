"""Compare the kinds of program prior on one dataset: training time, held-out log-likelihood, choice accuracy.

    python benchmarks/prior.py DATASET_DIR [--orders 4] [--repeats 3] [--scale-to 25000]
        [--split val | --split test --final]

Every model is fitted on the TRAIN split (as `plans prior` does) and judged on the held-out --split, val
by default (test is refused without --final, benchmarks/_split.py; "test programs" below are its
programs):

* fit time: the median of --repeats fits on the train programs, and one fit on the train programs repeated
  up to --scale-to programs (the size `plans prior` must train in under a minute);
* log-likelihood: mean and median of log_prob over the test programs (nats per program), and nats per token;
* choice accuracy: for each test program, the equivalent surface forms `alternatives` builds below; a model
  scores 1 when the ground truth ranks strictly first, 1/k when it ties with k - 1 others for first, else 0,
  averaged over the programs that have at least one alternative. Family `repeat`: runs of 2+ identical
  actions folded into `REPEAT R=k r( a r)` and REPEATs unrolled; `all` adds IFELSE with its branches
  swapped under the negated condition and, for Karel, `markersPresent` <-> `not c( noMarkersPresent c)`.
  The row `fewest tokens` picks the shortest text, what a cost-minimal synthesizer would prefer.

Make a dataset with `plans generate karel DIR --config configs/karel-quick.toml`.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from collections.abc import Callable, Iterator

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.dsl.ast import Action, Block, Cond, If, IfElse, Not, Percept, Program, Repeat, Stmt, While, negate
from plans_py.dsl.syntax import to_string, to_tokens
from plans_py.dsl.vocab import Vocabulary
from plans_py.synth.prior import NGRAM_ORDER, fit, split_programs

MAX_ALTERNATIVES = 64  # per program; the ground truth is always the first one built
MAX_UNROLLED = 20  # statements an unrolled REPEAT may have (the longest Karel demonstrations are ~20 actions)
KAREL_COMPLEMENTS = {"markersPresent": "noMarkersPresent", "noMarkersPresent": "markersPresent"}


# -- equivalent surface forms (a local helper: the synthesizer's own enumeration is not used here) ----


def _cond_forms(cond: Cond, vocab: Vocabulary, everything: bool) -> list[Cond]:
    forms = [cond]
    if everything and vocab.name == "karel" and isinstance(cond, Percept) and cond.name in KAREL_COMPLEMENTS:
        forms.append(Not(Percept(KAREL_COMPLEMENTS[cond.name])))
    if everything and isinstance(cond, Not) and isinstance(cond.cond, Percept) and cond.cond.name in KAREL_COMPLEMENTS:
        forms.append(Percept(KAREL_COMPLEMENTS[cond.cond.name]))
    return forms


def _segments(block: Block) -> Iterator[tuple[Stmt, ...]]:
    """A block cut into maximal runs of one action and single other statements."""
    for _, group in itertools.groupby(block, key=lambda stmt: stmt if isinstance(stmt, Action) else id(stmt)):
        yield tuple(group)


def _segment_forms(segment: tuple[Stmt, ...], vocab: Vocabulary, everything: bool) -> list[tuple[Stmt, ...]]:
    """Equivalent statement sequences for one segment, the original first."""
    first = segment[0]
    if isinstance(first, Action):
        forms = [segment]
        if len(segment) >= 2 and len(segment) in vocab.repeat_counts:
            forms.append((Repeat(len(segment), (first,)),))
        return forms
    if isinstance(first, Repeat):
        bodies = _block_forms(first.body, vocab, everything)
        forms = [(Repeat(first.count, body),) for body in bodies]
        if first.count >= 1 and first.count * len(first.body) <= MAX_UNROLLED:
            forms += [body * first.count for body in bodies]
        return forms
    if isinstance(first, (While, If)):
        return [(type(first)(cond, body),) for cond in _cond_forms(first.cond, vocab, everything)
                for body in _block_forms(first.body, vocab, everything)]
    assert isinstance(first, IfElse)
    forms = []
    for cond in _cond_forms(first.cond, vocab, everything):
        for then, orelse in itertools.product(_block_forms(first.then, vocab, everything),
                                              _block_forms(first.orelse, vocab, everything)):
            forms.append((IfElse(cond, then, orelse),))
            if everything:
                forms.append((IfElse(negate(cond), orelse, then),))
    return forms


def _block_forms(block: Block, vocab: Vocabulary, everything: bool) -> list[Block]:
    choices = [_segment_forms(segment, vocab, everything) for segment in _segments(block)]
    combined = itertools.islice(itertools.product(*choices), MAX_ALTERNATIVES)
    return [tuple(stmt for part in parts for stmt in part) for parts in combined]


def alternatives(program: Program, vocab: Vocabulary, everything: bool) -> list[Program]:
    """The program and its equivalent surface forms (distinct texts, the program first)."""
    seen: dict[str, Program] = {}
    for body in _block_forms(program.body, vocab, everything):
        seen.setdefault(to_string(Program(body)), Program(body))
    return list(seen.values())


# -- measuring ---------------------------------------------------------------------------------------


def choice_score(scores: list[float]) -> float:
    """1 if scores[0] (the ground truth) is strictly the highest, 1/k if it ties with k - 1 others, else 0."""
    best = max(scores)
    return 1.0 / sum(score == best for score in scores) if scores[0] == best else 0.0


def choice_accuracy(score: Callable[[Program], float], sets: list[list[Program]]) -> float:
    return statistics.fmean(choice_score([score(p) for p in candidates]) for candidates in sets)


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset_dir")
    parser.add_argument("--orders", type=int, nargs="+", default=[4], help="n-gram orders to measure")
    parser.add_argument("--repeats", type=int, default=3, help="fits per model for the median fit time")
    parser.add_argument("--scale-to", type=int, default=25000, help="programs of the scaled fit (train repeated)")
    add_split_arguments(parser, what="the held-out programs")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    print("command: python " + " ".join(sys.argv))
    with Dataset(args.dataset_dir) as dataset:
        vocab = dataset.vocab
        train, test = split_programs(dataset, "train"), split_programs(dataset, args.split)
    scaled = (train * (args.scale_to // len(train) + 1))[: args.scale_to]
    sets = {family: [c for c in (alternatives(p, vocab, family == "all") for p in test) if len(c) > 1]
            for family in ("repeat", "all")}
    tokens = sum(len(to_tokens(p)) + 1 for p in test)  # + 1: the end of the program is a choice too
    counts = [f"{family} {len(s)} (mean {statistics.fmean(map(len, s)):.1f} forms)" for family, s in sets.items()]
    print(f"{vocab.name}: {len(train)} train, {len(test)} {args.split} programs; alternatives: {', '.join(counts)}")
    header = (f"{'model':<14} {'fit s':>7} {f'fit {args.scale_to} s':>11} {'mean ll':>8} {'median ll':>9} "
              f"{'nats/tok':>8} {'us/prog':>7} {'choice repeat':>13} {'choice all':>10}")
    print(header)
    print("-" * len(header))
    models = [("pcfg", "pcfg", 0), *((f"ngram-{n}", "ngram", n) for n in args.orders)]
    for label, kind, order in models:
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            model = fit(train, vocab, kind, order=order or NGRAM_ORDER)
            times.append(time.perf_counter() - start)
        start = time.perf_counter()
        fit(scaled, vocab, kind, order=order or NGRAM_ORDER)
        scaled_s = time.perf_counter() - start
        start = time.perf_counter()
        lls = [model.log_prob(p) for p in test]
        per_program_us = (time.perf_counter() - start) / len(test) * 1e6
        choices = [choice_accuracy(model.log_prob, sets[family]) for family in ("repeat", "all")]
        print(f"{label:<14} {statistics.median(times):7.2f} {scaled_s:11.2f} {statistics.fmean(lls):8.3f} "
              f"{statistics.median(lls):9.3f} {-sum(lls) / tokens:8.4f} {per_program_us:7.0f} "
              f"{choices[0]:13.3f} {choices[1]:10.3f}")
    fewest = lambda p: -len(to_tokens(p))  # noqa: E731 - a one-line scorer, named for the table
    print(f"{'fewest tokens':<14} {'':>7} {'':>11} {'':>8} {'':>9} {'':>8} {'':>7} "
          f"{choice_accuracy(fewest, sets['repeat']):13.3f} {choice_accuracy(fewest, sets['all']):10.3f}")


if __name__ == "__main__":
    main()
