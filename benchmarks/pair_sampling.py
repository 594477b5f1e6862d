"""Learning curves of one network trained on whole programs against the same network trained on shuffled
frame pairs (`[train] sampling = "pairs"`, neural/pairs.py), one after the other on the same data.

    PYTHONPATH=src python benchmarks/pair_sampling.py DATASET_DIR OUT_DIR --config configs/vizdoom-medium.toml
        [--steps 900] [--pair-steps 900] [--pair-batch 512] [--unseen] [--eval-every 150] [--threads 2]

Both runs take the config's [train] table; the second changes `sampling` to "pairs", `batch_size` to
--pair-batch pairs and `pairs_unseen` to --unseen. The table gives, per evaluation, the elapsed minutes
and the validation exact-demo fraction (the metrics.csv of each run), and the fraction each run had
reached by the time the shorter one ended: the comparison at equal CPU minutes on this machine (run it
on a quiet machine: the two runs share its cores with nothing else). Runs resume, so an interrupted
benchmark continues where it stopped. Validation only: nothing here reads the test split.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import torch

from plans_py.neural.train import read_config, train
from plans_py.runtime.files import write_json_atomic


def curve(run_dir: Path) -> list[tuple[int, float, float]]:
    """(step, elapsed minutes, val exact-demo fraction) of every evaluated metrics row."""
    with (run_dir / "metrics.csv").open(newline="") as handle:
        return [(int(row["step"]), float(row["elapsed_s"]) / 60, float(row["val_exact_demo"]))
                for row in csv.DictReader(handle) if row["val_exact_demo"]]


def reached(points: list[tuple[int, float, float]], minutes: float) -> float | None:
    """The exact-demo fraction of the last evaluation at or before `minutes`."""
    before = [exact for _, elapsed, exact in points if elapsed <= minutes + 1e-9]
    return before[-1] if before else None


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--config", type=Path, required=True, help="TOML file whose [train] table both runs take")
    parser.add_argument("--steps", type=int, default=900, help="steps of the program-sampled run")
    parser.add_argument("--pair-steps", type=int, default=900, help="steps of the pair-sampled run")
    parser.add_argument("--pair-batch", type=int, default=512, help="frame pairs per step of the pair-sampled run")
    parser.add_argument("--unseen", action="store_true", help="pairs from the unseen demos of training programs too")
    parser.add_argument("--eval-every", type=int, default=150)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    base = read_config(args.config).replace(eval_every=args.eval_every, log_every=args.eval_every,
                                            checkpoint_every=args.eval_every)
    runs = {
        "programs": base.replace(steps=args.steps),
        "pairs": base.replace(steps=args.pair_steps, sampling="pairs", batch_size=args.pair_batch,
                              pairs_unseen=args.unseen),
    }
    for name, config in runs.items():
        print(f"training {name}: {config}", flush=True)
        train(args.dataset, args.out / name, config, log=print)
    curves = {name: curve(args.out / name) for name in runs}
    print(f"\n{args.dataset}: validation exact-demo fraction against elapsed minutes ({args.threads} threads)")
    for name, points in curves.items():
        print(f"  {name:8s} " + "  ".join(f"{elapsed:5.1f} min {100 * exact:5.1f} %" for _, elapsed, exact in points))
    budget = min(points[-1][1] for points in curves.values())
    at_budget = {name: reached(points, budget) for name, points in curves.items()}
    print(f"at {budget:.1f} min: " + ", ".join(f"{name} {100 * value:.1f} %" for name, value in at_budget.items()
                                                 if value is not None))
    write_json_atomic(args.out / "curves.json", {
        "dataset": str(args.dataset), "config": str(args.config), "threads": args.threads,
        "runs": {name: dataclasses.asdict(config) for name, config in runs.items()},
        "curves": {name: [{"step": s, "minutes": m, "val_exact_demo": e} for s, m, e in points]
                   for name, points in curves.items()},
        "budget_minutes": budget, "at_budget": at_budget,
    })


if __name__ == "__main__":
    main()
