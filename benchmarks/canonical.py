"""What the canonical answer costs and changes: z3's first model against the least filling, side by side.

    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/canonical.py DATASET [--programs 100] [--k 10]
        [--profiles paper,plans-py] [--no-rosette] [--split val | --split test --final]

On the first PROGRAMS programs of DATASET's split (val by default; test is refused without --final,
benchmarks/_split.py), with ground-truth specs of k seen demos, every profile solves every program with
`--filter none` three ways, one after the other in this one process: the z3 backend answering z3's
first model (what plans-py answered before answers were canonical), the z3 backend answering the
least filling (docs/synthesizer.md, "Canonical answers"), and the Rosette backend (where Racket and
Rosette are installed; --no-rosette leaves it out). It prints one markdown table: solve seconds in all
and the median per program, execution and program accuracy on the unseen demos, and how many programs
are the same as the z3 least filling's (1.000 for Rosette is the claim: the answer is the query's).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.dsl.vocab import vocabulary
from plans_py.evaluate.metrics import evaluate_solution
from plans_py.formats.solutions import Solution
from plans_py.formats.specs import Specs
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import profile as get_profile
from plans_py.synth.z3_backend import Z3Backend


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    add_split_arguments(parser)
    parser.add_argument("--programs", type=int, default=100, help="the split's first N programs")
    parser.add_argument("--k", type=int, default=10, help="seen demos of the oracle specs")
    parser.add_argument("--profiles", default="paper,plans-py")
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--no-rosette", action="store_true", help="leave the Rosette backend out")
    return parse_args(parser, argv)


def backends(no_rosette: bool) -> list[tuple[str, object]]:
    # The least filling first: the rows after it are compared with its programs.
    made: list[tuple[str, object]] = [("z3, least", Z3Backend()), ("z3, first model", Z3Backend(first_model=True))]
    if not no_rosette:
        from plans_py.synth.rosette_backend import RosetteBackend, rosette_available

        usable, reason = rosette_available()
        if usable:
            made.append(("rosette, least", RosetteBackend()))
        else:
            print(f"rosette left out: {reason}", file=sys.stderr)
    return made


def main() -> None:
    args = parse_arguments()
    dataset = Dataset(args.dataset)
    vocab = vocabulary(dataset.env)
    with tempfile.TemporaryDirectory() as tmp:
        specs_path = Path(tmp) / "oracle.h5"
        oracle_specs(args.dataset, specs_path, split=args.split, k=args.k)
        with Specs(specs_path) as specs:
            ids = list(specs.ids)[: args.programs]
            programs = [specs[program_id] for program_id in ids]
    records = {program_id: dataset.record(program_id) for program_id in ids}
    solvers = backends(args.no_rosette)
    print(f"{len(ids)} programs of {args.dataset}'s {args.split} split, oracle specs k = {args.k}, filter none\n")
    print("| profile | answer | solve s | median s / program | execution % | program % | same as z3 least |")
    print("|---|---|---|---|---|---|---|")
    for profile_name in args.profiles.split(","):
        config = SearchConfig(dataset.env, vocab, get_profile(profile_name), FilterConfig(), args.timeout)
        answers: dict[str, list[str | None]] = {}
        for label, backend in solvers:
            times, results, chosen = [], [], []
            for spec in programs:
                start = time.perf_counter()
                record = solve_program(spec, backend, config)
                times.append(time.perf_counter() - start)
                chosen.append(record["program"])
                solution = Solution(record["id"], record["status"], record["program"], 0.0, 0.0, {}, None, 0)
                results.append(evaluate_solution(solution, records[spec.id], vocab))
            answers[label] = chosen
            same = sum(a == b for a, b in zip(chosen, answers["z3, least"], strict=True))
            execution = 100.0 * sum(r.execution for r in results) / len(results)
            program = 100.0 * sum(r.program for r in results) / len(results)
            print(f"| {profile_name} | {label} | {sum(times):.1f} | {statistics.median(times):.3f} | {execution:.1f} | "
                  f"{program:.1f} | {same / len(ids):.3f} |", flush=True)
    for _, backend in solvers:
        backend.close()


if __name__ == "__main__":
    main()
