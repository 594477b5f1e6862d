"""How the plans-py profile's candidate enumeration settings change program choice, side by side.

    python benchmarks/enumeration.py DATASET OUT --prior PRIOR.json [--split val | --split test --final]
        [--first 1000] [--choose posterior,prior] [--workers 2]
        [--variants "before=widest_candidates=0;widest8=widest_candidates=8"]

On the first N programs of DATASET's SPLIT (the validation split by default, so that settings are not
chosen on the test split; `--split test` is refused without `--final`, benchmarks/_split.py), with
ground-truth specs (`plans infer --oracle`, k = 10), every variant NAME=FIELD=VALUE,... replaces those
fields of the `plans-py` profile (plans_py.synth.sketches.Profile: candidates, extra_cost,
extra_candidates, widest_candidates, likelihood_weight, bayes_likelihood_weight), solves with the Z3
backend for every --choose, and is evaluated (`plans evaluate`, canonical program accuracy, no
semantic check). Prints one markdown table:
execution, program and sequence accuracy, mean candidates, mean solver seconds per program and the
solve wall time, all measured in this one run. Everything lands in OUT and a finished (variant,
choice) is read back rather than solved again (its wall time is then "-").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file
from plans_py.formats.specs import Specs
from plans_py.synth import sketches
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.runner import SolveJob, run_solve

PROFILE = "plans-py"
INT_FIELDS = ("candidates", "extra_cost", "extra_candidates", "widest_candidates")
FLOAT_FIELDS = ("likelihood_weight", "bayes_likelihood_weight")


def parse_variants(text: str) -> list[tuple[str, dict[str, int | float]]]:
    """"a=;b=widest_candidates=8,candidates=16" -> [("a", {}), ("b", {...})], with the fields checked."""
    variants = []
    for item in filter(None, text.split(";")):
        name, _, assignments = item.partition("=")
        fields: dict[str, int | float] = {}
        for assignment in filter(None, assignments.split(",")):
            key, _, value = assignment.partition("=")
            if key not in INT_FIELDS + FLOAT_FIELDS:
                raise SystemExit(f"--variants {name}: unknown field {key!r}; expected one of "
                                 f"{', '.join(INT_FIELDS + FLOAT_FIELDS)}")
            fields[key] = int(value) if key in INT_FIELDS else float(value)
        variants.append((name, fields))
    return variants


def plans(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "plans_py", *args], check=True)


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--prior", type=Path, required=True, help="prior.json of `plans prior` (train split)")
    add_split_arguments(parser, ("train", "val", "test"))
    parser.add_argument("--first", type=int, default=1000)
    parser.add_argument("--choose", default="posterior,prior")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--variants", default="before=widest_candidates=0;widest8=widest_candidates=8")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    variants = parse_variants(args.variants)
    args.out.mkdir(parents=True, exist_ok=True)
    specs = args.out / f"oracle_k10_{args.split}.h5"
    if not specs.exists():
        plans("infer", str(args.dataset), "--oracle", "--split", args.split, "--k", "10", "--out", str(specs))
    with Specs(specs) as opened:
        ids = list(opened.ids)[: args.first]
    base = sketches.PROFILES[PROFILE]
    rows = []
    for name, fields in variants:
        for choose in args.choose.split(","):
            stem = args.out / f"{name}_{choose}"
            solutions, results = Path(f"{stem}.jsonl"), Path(f"{stem}.results.json")
            wall = None
            if not results.exists():
                # The workers get the profile inside the search config, so the override reaches them.
                sketches.PROFILES[PROFILE] = dataclasses.replace(base, **fields)
                start = time.perf_counter()
                try:
                    run_solve(SolveJob(specs, solutions, "z3", profile=PROFILE, filter=FilterConfig("none"),
                              workers=args.workers, timeout_s=args.timeout, ids=ids, choose=choose,
                              prior=args.prior))
                finally:
                    sketches.PROFILES[PROFILE] = base
                wall = time.perf_counter() - start
                plans("evaluate", str(args.dataset), str(solutions), "--split", args.split, "--no-semantic",
                      "--out", str(results))
            rows.append((name, fields, choose, wall, solutions, results))
    print(f"\n`python {' '.join(sys.argv)}`\n")
    print(f"{len(ids)} programs of the {args.split} split, oracle specs, filter none, z3, {args.workers} workers.\n")
    print("| variant | fields | choose | execution | program | sequence | unsat | mean candidates "
          "| solver s/program | solve wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, fields, choose, wall, solutions, results in rows:
        summary = json.loads(results.read_text())["summary"]
        records = [json.loads(line) for line in solutions.read_text().splitlines() if line.strip()]
        records = [r for r in records if "id" in r]
        candidates = [r["candidates"] for r in records if r.get("candidates")]
        acc = summary["accuracy"]
        unsat = sum(r["status"] == "unsat" for r in records)
        described = ", ".join(f"{k}={v}" for k, v in fields.items()) or "today's"
        print(f"| {name} | {described} | {choose} | {100 * acc['execution']:.1f} | {100 * acc['program']:.1f} "
              f"| {100 * acc['sequence']:.1f} | {unsat} | {statistics.fmean(candidates):.2f} "
              f"| {statistics.fmean(r['total_solver_s'] for r in records):.3f} "
              f"| {'-' if wall is None else f'{wall:.0f}'} |")


if __name__ == "__main__":
    main()
