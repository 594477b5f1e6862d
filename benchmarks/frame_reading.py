"""Cost of reading a split's frames per batch (`LazyFrames`, used when a split exceeds the in-memory
limit of plans_py.neural.data) against taking them from memory.

    PYTHONPATH=src python benchmarks/frame_reading.py DATASET_DIR [--split val] [--k 25] [--batch 8] [--batches 10]

Prints the median seconds per batch and per program of both readers, on the same random batches.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from plans_py.neural.data import load_split


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset")
    parser.add_argument("--split", default="val")
    parser.add_argument("--k", type=int, default=25)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--batches", type=int, default=10)
    args = parser.parse_args()
    lazy = load_split(args.dataset, args.split, k=args.k, lazy=True)
    memory = load_split(args.dataset, args.split, k=args.k, lazy=False)
    rng = np.random.default_rng(0)
    times: dict[str, list[float]] = {"per batch (file)": [], "in memory": []}
    for _ in range(args.batches):
        rows = np.sort(rng.choice(len(lazy), min(args.batch, len(lazy)), replace=False))
        for name, split in (("per batch (file)", lazy), ("in memory", memory)):
            start = time.perf_counter()
            split.frames(rows)
            times[name].append(time.perf_counter() - start)
    print(f"{args.dataset} split {args.split}, k={args.k}, batch {args.batch}, {args.batches} batches (medians)")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"{name:18s} {median:.3f} s/batch  {1000 * median / args.batch:.1f} ms/program")


if __name__ == "__main__":
    main()
