"""Program choice side by side: the paper's first model against candidates chosen by a learned prior.

    python benchmarks/choice.py DATASET OUT [--specs SPECS] [--backend z3|rosette] [--workers 2]
                                [--variants paper:first,plans-py:first,plans-py:prior] [--k 10]
                                [--split val | --split test --final]

On DATASET's SPLIT (val by default; test is refused without --final, benchmarks/_split.py), with
ground-truth specs (`plans infer --oracle`, k seen demos) unless --specs names a network's specs of that
split, it learns the prior from the train split (`plans prior`), then for every variant
PROFILE:CHOICE runs `plans solve --filter none` and `plans evaluate`, one after the other in this one
process tree (so the wall times compare), and prints one markdown table: execution, program and
sequence accuracy, unsat programs, mean and max longest solver call, solve wall time, and the mean
number of candidates. Everything lands in OUT and every step resumes, so a cut run goes on where it
stopped (a finished variant's wall time is then not re-measured: it is read back as "-").
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _split import add_split_arguments, check_ids, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.formats.specs import Specs


def plans(*args: str) -> float:
    """Run one `plans` command; its wall seconds."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "plans_py", *args], check=True)
    return time.perf_counter() - start


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--specs", type=Path, help="specs.h5 of a network (default: oracle specs of the split)")
    add_split_arguments(parser)
    parser.add_argument("--k", type=int, default=10, help="seen demos of the oracle specs")
    parser.add_argument("--backend", default="z3", choices=("z3", "rosette"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", default="30")
    parser.add_argument("--prior-kind", default=None, help="--kind of `plans prior` (default: its own)")
    parser.add_argument("--variants", default="paper:first,plans-py:first,plans-py:prior")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    args.out.mkdir(parents=True, exist_ok=True)
    specs = args.specs
    if specs is None:
        specs = args.out / f"oracle_k{args.k}_{args.split}.h5"
        if not specs.exists():
            plans("infer", str(args.dataset), "--oracle", "--split", args.split, "--k", str(args.k),
                  "--out", str(specs))
    with Dataset(args.dataset) as dataset, Specs(specs) as opened:
        check_ids(dataset, opened.ids, args.split, specs)
    prior = args.out / "prior.json"
    if not prior.exists():
        kind = ["--kind", args.prior_kind] if args.prior_kind else []
        seconds = plans("prior", str(args.dataset), "--out", str(prior), *kind)
        print(f"prior: {seconds:.1f} s", file=sys.stderr)
    rows = []
    for variant in args.variants.split(","):
        profile, choose = variant.split(":")
        name = f"{profile}_{choose}_{args.backend}_{args.split}"
        solutions, results = args.out / f"{name}.jsonl", args.out / f"{name}.results.json"
        done = results.exists()
        wall = None
        if not done:
            extra = ["--choose", choose] if profile != "paper" else []
            if choose == "prior":
                extra += ["--prior", str(prior)]
            wall = plans("solve", str(specs), "--filter", "none", "--backend", args.backend, "--profile", profile,
                         *extra, "--workers", str(args.workers), "--timeout", args.timeout, "--out", str(solutions))
            plans("evaluate", str(args.dataset), str(solutions), "--split", args.split, "--out", str(results))
        rows.append((variant, wall, solutions, results))
    print(f"\n`{' '.join(sys.argv)}`\n")
    print(f"The {args.split} split.\n")
    print("| variant | execution | program | sequence | unsat | mean longest call (s) | max longest call (s) "
          "| solve wall (s) | mean candidates |")
    print("|---|---|---|---|---|---|---|---|---|")
    for variant, wall, solutions, results in rows:
        summary = json.loads(results.read_text())["summary"]
        lines = [json.loads(line) for line in solutions.read_text().splitlines() if line.strip()]
        records = [r for r in lines if "id" in r]
        longest = [r["longest_call_s"] or 0.0 for r in records]
        candidates = [r["candidates"] for r in records if r.get("candidates")]
        acc = summary["accuracy"]
        unsat = sum(r["status"] == "unsat" for r in records)
        mean_candidates = f"{statistics.mean(candidates):.2f}" if candidates else "1"
        print(f"| {variant} | {100 * acc['execution']:.1f} | {100 * acc['program']:.1f} | {100 * acc['sequence']:.1f} "
              f"| {unsat} | {statistics.mean(longest):.4f} | {max(longest):.3f} "
              f"| {'-' if wall is None else f'{wall:.0f}'} | {mean_candidates} |")


if __name__ == "__main__":
    main()
