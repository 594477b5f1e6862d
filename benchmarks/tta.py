"""Test-time augmentation side by side: one trained ViZDoom network's specs read once and read twice
(as recorded and mirrored, `plans infer --tta mirror`), and what each filter makes of them.

    python benchmarks/tta.py DATASET RUN OUT [--k 25] [--split val | --split test --final]
                             [--filters none,static,dynamic] [--calibrate]
                             [--backend rosette|z3] [--workers 2] [--timeout 30] [--no-solve]

RUN is a `plans train` directory (aligned or paired). SPLIT is val by default (test is refused without
--final, benchmarks/_split.py). Both inferences run one after the other in this
process tree, so their times compare; then, unless --no-solve, each specs file is solved with every
filter (`plans solve --profile paper`) and evaluated. Prints one markdown table: demos and programs
exactly right, the action and perception token accuracy (from the calibration counts, against the
dataset's ground truth), inference seconds per program, and per filter execution / program /
sequence accuracy. With --calibrate, both readings are also made with temperatures fitted on val
(`plans infer --calibrate`), two more rows. Everything lands in OUT and every step resumes (a
finished step's time is then read back from its summary, a solve's as "-").
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file


def plans(*args: str) -> float:
    """Run one `plans` command; its wall seconds."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "plans_py", *args], check=True)
    return time.perf_counter() - start


def token_accuracy(calibration: dict, kind: str) -> float:
    """Fraction of `kind` tokens that are right, summed over the confidence bins."""
    tokens, right = sum(calibration[kind]["tokens"]), sum(calibration[kind]["correct"])
    return right / tokens if tokens else float("nan")


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("run", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--k", type=int, default=25)
    add_split_arguments(parser)
    parser.add_argument("--filters", default="none,static,dynamic")
    parser.add_argument("--backend", default=None, choices=("rosette", "z3"), help="default: plans solve's own")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", default="30")
    parser.add_argument("--no-solve", action="store_true")
    parser.add_argument("--calibrate", action="store_true", help="also read with temperatures fitted on val")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    args.out.mkdir(parents=True, exist_ok=True)
    filters = args.filters.split(",")
    rows = []
    readings = [(mode, calibrated) for calibrated in (False, True)[: 1 + args.calibrate] for mode in ("none", "mirror")]
    for tta, calibrated in readings:
        mode = f"{tta}+calibrate" if calibrated else tta
        specs = args.out / f"specs_tta_{mode}_{args.split}.h5"
        if not specs.exists():
            plans("infer", str(args.dataset), str(args.run), "--split", args.split, "--k", str(args.k),
                  "--tta", tta, *(["--calibrate"] if calibrated else []), "--out", str(specs))
        summary = json.loads(Path(f"{specs}.summary.json").read_text())
        accuracy = {}
        for filter_mode in [] if args.no_solve else filters:
            stem = args.out / f"tta_{mode}_{filter_mode}_{args.split}"
            solutions, results = stem.with_suffix(".jsonl"), stem.with_suffix(".json")
            if not results.exists():
                backend = [] if args.backend is None else ["--backend", args.backend]
                plans("solve", str(specs), "--filter", filter_mode, *backend, "--profile", "paper", "--workers",
                      str(args.workers), "--timeout", args.timeout, "--out", str(solutions))
                plans("evaluate", str(args.dataset), str(solutions), "--split", args.split, "--out", str(results))
            accuracy[filter_mode] = json.loads(results.read_text())["summary"]["accuracy"]
        rows.append((mode, summary, accuracy))
    print(f"\n`{' '.join(sys.argv)}`\n")
    header = "| tta | demos exact | programs exact | action tokens | perception tokens | infer s/program |"
    header += "".join(f" {f}: exec / prog / seq |" for f in ([] if args.no_solve else filters))
    print(header)
    print("|---" * (header.count("|") - 1) + "|")
    for mode, summary, accuracy in rows:
        calibration = summary["calibration"]
        line = (f"| {mode} | {100 * summary['exact_demo_fraction']:.1f} % "
                f"| {100 * summary['exact_program_fraction']:.1f} % "
                f"| {100 * token_accuracy(calibration, 'action'):.1f} % "
                f"| {100 * token_accuracy(calibration, 'perception'):.1f} % | {summary['seconds_per_program']:.3f} |")
        for filter_mode in accuracy:
            a = accuracy[filter_mode]
            line += f" {100 * a['execution']:.1f} / {100 * a['program']:.1f} / {100 * a['sequence']:.1f} |"
        print(line)


if __name__ == "__main__":
    main()
