"""How many ground-truth programs each ladder can express and solves: profile `paper` (the paper's ladder)
against profile `plans-py` (the paper's ladder, then the nested ladder, plans_py.synth.sketches).

    PYTHONPATH=src python benchmarks/nested_coverage.py DATASET [--split val | --split test --final] [--shapes 25]
        [--solve z3|rosette] [--k 10] [--n N] [--timeout 60] [--noise P --filter none|static|dynamic]

SPLIT is val by default: a ladder is designed on val (test is refused without --final,
benchmarks/_split.py; train is allowed).

Coverage (syntactic, `in_search_space`): for each ground-truth program of the split, whether it lies in
the paper ladder, else in which sketch of `nested_ladder(env)`, else in neither; then the shapes of the
programs in neither (runs of actions written `a`, W/I/E/R for WHILE/IF/IFELSE/REPEAT, negated
conditions `~`), most frequent first, with their largest action run.

With --solve, oracle specs of the split (k seen demonstrations each, written to a temporary file) of
the first n programs are solved with `paper`, and again with `plans-py` (`--choose first`) those where
the paper's ladder was unsat on some filter step (unsolved, or solved on a later step): only there does
plans-py walk its nested ladder, and elsewhere its first candidate is the paper's program
(tests/test_choice.py checks this). It prints per profile the programs solved and how many of them are
also right on every unseen demonstration (the dsl replay, as `plans evaluate`'s execution accuracy),
the solver seconds, the programs plans-py changed; for the nested steps the queries per sketch with
their statuses and mean and max seconds (wall clock, as solutions.jsonl records them), and the ids
still unsolved. --noise corrupts the specs (`plans infer --oracle --noise`)
and --filter picks the confidence filter, to see what the nested steps cost where the paper ladder is
unsat on most filter steps (each such step then walks the nested ladder too).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.dsl.ast import Action, If, IfElse, Not, Program, Repeat, Stmt, While
from plans_py.dsl.semantics import consistent
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import vocabulary
from plans_py.formats.specs import Specs
from plans_py.synth.backend import Candidates, Opening, Outcome, Query
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.runner import make_backend
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import in_search_space, nested_ladder, profile


def shape(block: tuple[Stmt, ...]) -> str:
    """The control structure of a block: action runs as `a`, statements as W/I/E/R(...)."""
    parts: list[str] = []
    for stmt in block:
        if isinstance(stmt, Action):
            if not parts or parts[-1] != "a":
                parts.append("a")
            continue
        neg = "~" if hasattr(stmt, "cond") and isinstance(stmt.cond, Not) else ""
        if isinstance(stmt, While):
            parts.append(f"W{neg}({shape(stmt.body)})")
        elif isinstance(stmt, If):
            parts.append(f"I{neg}({shape(stmt.body)})")
        elif isinstance(stmt, IfElse):
            parts.append(f"E{neg}({shape(stmt.then)}|{shape(stmt.orelse)})")
        elif isinstance(stmt, Repeat):
            parts.append(f"R{stmt.count}({shape(stmt.body)})")
    return " ".join(parts)


def longest_run(block: tuple[Stmt, ...]) -> int:
    """The longest run of consecutive actions anywhere in a block (REPEATs of actions not unrolled)."""
    best = run = 0
    for stmt in block:
        run = run + 1 if isinstance(stmt, Action) else 0
        best = max(best, run)
        for inner in (getattr(stmt, name, None) for name in ("body", "then", "orelse")):
            if isinstance(inner, tuple):
                best = max(best, longest_run(inner))
    return best


class TimedBackend:
    """A backend that records every query's sketch, status and seconds (a candidates call: its checks)."""

    def __init__(self, backend) -> None:
        self.backend = backend
        self.name = backend.name
        self.calls: list[tuple[str, str, float]] = []

    def solve(self, query: Query, timeout_s: float) -> Outcome:
        outcome = self.backend.solve(query, timeout_s)
        self.calls.append((query.sketch.name, outcome.status, outcome.seconds))
        return outcome

    def candidates(self, query: Query, limit: int, timeout_s: float) -> Candidates:
        answer = self.backend.candidates(query, limit, timeout_s)
        self.calls.append((query.sketch.name, f"candidates {answer.status}", sum(answer.calls)))
        return answer

    def opening(self, query: Query, limit: int, timeout_s: float) -> Opening:
        opening = self.backend.opening(query, limit, timeout_s)
        self.calls.append((query.sketch.name, opening.first.status, opening.first.seconds))
        if opening.more is not None:
            self.calls.append((query.sketch.name, f"candidates {opening.more.status}", sum(opening.more.calls)))
        return opening

    def close(self) -> None:
        self.backend.close()


def coverage(programs: dict[str, Program], env: str, shapes: int) -> None:
    """Print the coverage table."""
    vocab = vocabulary(env)
    paper, nested = profile("paper").ladder(env), nested_ladder(env)
    in_paper, by_sketch, neither = 0, Counter(), []
    for program in programs.values():
        if in_search_space(program, paper, vocab) is not None:
            in_paper += 1
        elif (sketch := in_search_space(program, nested, vocab)) is not None:
            by_sketch[sketch.name] += 1
        else:
            neither.append(program)
    added = sum(by_sketch.values())
    print(f"{len(programs)} ground-truth programs ({env}) expressible: paper ladder {in_paper}, plans-py "
          f"{in_paper + added} (the nested ladder adds {added}), in neither {len(neither)}")
    for sketch in nested:
        if by_sketch[sketch.name]:
            print(f"  {sketch.name:<28} {by_sketch[sketch.name]}")
    groups: dict[str, list[int]] = defaultdict(list)
    for program in neither:
        groups[shape(program.body)].append(longest_run(program.body))
    print(f"shapes in neither (count, largest action run), {min(shapes, len(groups))} of {len(groups)}:")
    for text, runs in sorted(groups.items(), key=lambda item: (-len(item[1]), item[0]))[:shapes]:
        print(f"  {len(runs):>4}  run<={max(runs):<3} {text}")


def right_on_unseen(record: dict, dataset: Dataset) -> bool:
    """Whether a solved program reproduces every unseen demonstration (the dsl replay)."""
    program, unseen, vocab = parse(record["program"], dataset.vocab), dataset.record(record["id"]).unseen, dataset.vocab
    return all(consistent(program, vocab, unseen.demo_actions(i), unseen.demo_perceptions(i))
               for i in range(len(unseen)))


def solve(args, dataset: Dataset) -> None:
    env, vocab = dataset.env, dataset.vocab
    specs_path = Path(tempfile.mkdtemp()) / "oracle.h5"
    oracle_specs(args.dataset, specs_path, split=args.split, k=args.k, noise=args.noise)
    with Specs(specs_path) as specs:
        program_specs = {i: specs[i] for i in list(specs.ids)[: args.n]}
    backend = TimedBackend(make_backend(args.solve))

    def solve_all(name: str, ids: list[str]) -> tuple[list[dict], str]:
        """The records, and the wall and CPU seconds of this process (all of z3's, none of Racket's)."""
        config = SearchConfig(env, vocab, profile(name), FilterConfig(args.filter), args.timeout)
        wall, cpu = time.perf_counter(), time.process_time()
        records = [solve_program(program_specs[i], backend, config) for i in ids]
        return records, f"wall {time.perf_counter() - wall:.1f} s, CPU {time.process_time() - cpu:.1f} s"

    paper, paper_time = solve_all("paper", list(program_specs))
    # plans-py differs only where the paper ladder was unsat on a filter step, which then walks the nested
    # ladder too: elsewhere its first candidate is the paper's program.
    again = [r["id"] for r in paper if r["status"] != "solved" or len(r["filter_kept"]) > 1]
    backend.calls.clear()
    redone, mine_time = solve_all("plans-py", again)
    backend.close()
    by_id = {r["id"]: r for r in redone}
    mine = [by_id.get(r["id"], r) for r in paper]
    print(f"solved ({args.solve}, k={args.k}, noise {args.noise:g}, filter {args.filter}, timeout {args.timeout:g} s, "
          f"{len(program_specs)} programs):")
    for name, records in (("paper", paper), ("plans-py", mine)):
        solved = [r for r in records if r["status"] == "solved"]
        right = sum(right_on_unseen(r, dataset) for r in solved)
        print(f"  {name:<9} solved {len(solved):>4}, right on every unseen demo {right:>4}, "
              f"statuses {dict(Counter(r['status'] for r in records))}")
    print(f"  paper: {paper_time}; plans-py re-solved the {len(again)} programs where a filter step's paper ladder "
          f"was unsat: {mine_time}")
    paper_by_id = {r["id"]: r for r in paper}
    if redone:
        for name, records in (("paper", [paper_by_id[r["id"]] for r in redone]), ("plans-py", redone)):
            totals = [r["total_solver_s"] for r in records]
            print(f"  on those, {name} solver seconds per program mean {statistics.mean(totals):.2f}, "
                  f"max {max(totals):.2f}, longest call {max(r['longest_call_s'] for r in records):.2f} s")
        print("  programs that plans-py changed:")
    for r in redone:
        if r.get("program") != paper_by_id[r["id"]].get("program"):
            print(f"    {r['id']}: {r['status']} {r['sketch']} {r['program']} "
                  f"(paper: {paper_by_id[r['id']]['status']} {paper_by_id[r['id']]['sketch']})")
    nested_names = {s.name for s in nested_ladder(env)}
    per_sketch: dict[str, list[float]] = defaultdict(list)
    statuses: dict[str, Counter] = defaultdict(Counter)
    for name, status, spent in backend.calls:
        if name in nested_names:
            per_sketch[name].append(spent)
            statuses[name][status] += 1
    print("  nested sketch                 queries  mean s   max s  statuses")
    for sketch in nested_ladder(env):
        if times := per_sketch.get(sketch.name):
            print(f"  {sketch.name:<28}{len(times):>8}{statistics.mean(times):>8.3f}{max(times):>8.3f}  "
                  f"{dict(statuses[sketch.name])}")
    unsolved = [r["id"] for r in mine if r["status"] != "solved"]
    print(f"  not solved by plans-py ({len(unsolved)}): {' '.join(unsolved)}")


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    add_split_arguments(parser, ("train", "val", "test"))
    parser.add_argument("--shapes", type=int, default=25, help="how many shapes in neither ladder to list")
    parser.add_argument("--solve", choices=("z3", "rosette"), help="also solve oracle specs")
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--n", type=int, default=None, help="solve only the first n programs")
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--noise", type=float, default=0.0, help="corrupt the oracle specs (plans infer --noise)")
    parser.add_argument("--filter", choices=("none", "static", "dynamic"), default="none")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    with Dataset(args.dataset) as dataset:
        vocab = vocabulary(dataset.env)
        programs = {i: parse(dataset.program_tokens(i), vocab) for i in dataset.split(args.split)}
        coverage(programs, dataset.env, args.shapes)
        if args.solve:
            solve(args, dataset)


if __name__ == "__main__":
    main()
