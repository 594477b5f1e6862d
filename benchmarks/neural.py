"""Speed of the spec-inference networks on this machine: training throughput and inference time.

    PYTHONPATH=src python benchmarks/neural.py [DATASET_DIR] [--threads N]

For `plans` and `aligned` (Karel sizes, batch 32 programs x k = 10 demos): training throughput in
demonstrations per second (median over steps, after one warm-up step) and greedy inference time per
program at k = 10 (median over batches of 32 programs). Inference runs an untrained `plans` model,
which never emits <e> and so decodes the full maximum length: an upper bound on a trained model's
time. Without DATASET_DIR a small Karel dataset (64 programs) is generated in a temp directory.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_dataset import generate_dataset
from plans_py.neural.data import load_split
from plans_py.neural.model import build_model
from plans_py.neural.train import to_device

BATCH, K = 32, 10
TRAIN_STEPS = {"plans": 4, "aligned": 30}
INFER_REPEATS = {"plans": 4, "aligned": 20}


def train_throughput(arch: str, split) -> float:
    torch.manual_seed(0)
    model = build_model(arch, split.shapes).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    times = []
    for step in range(TRAIN_STEPS[arch] + 1):
        batch = to_device(split, rng.choice(len(split), BATCH, replace=False), torch.device("cpu"))
        start = time.perf_counter()
        losses = model.losses(*batch)
        optimizer.zero_grad()
        losses.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 20.0)
        optimizer.step()
        if step:  # the first step pays for allocation and lazy initialisation
            times.append(time.perf_counter() - start)
    return BATCH * K / statistics.median(times)


def inference_seconds_per_program(arch: str, split) -> float:
    torch.manual_seed(0)
    model = build_model(arch, split.shapes).eval()
    times = []
    for repeat in range(INFER_REPEATS[arch] + 1):
        rows = np.arange(BATCH) + (repeat * BATCH) % max(1, len(split) - BATCH + 1)
        batch = to_device(split, rows % len(split), torch.device("cpu"))
        start = time.perf_counter()
        model.decode(batch[0], batch[1])
        if repeat:
            times.append(time.perf_counter() - start)
    return statistics.median(times) / BATCH


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", nargs="?", type=Path)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        dataset = args.dataset
        if dataset is None:
            dataset = Path(tmp) / "karel"
            generate_dataset(dataset, KarelDatasetConfig(num_train=64, num_test=8, num_val=8))
        split = load_split(dataset, "train", k=K, limit=64)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU; batch {BATCH} programs x k={K}")
    print(f"{'arch':<8} {'train demos/s':>14} {'infer s/program':>16}")
    results = {}
    for arch in ("plans", "aligned"):
        results[arch] = (train_throughput(arch, split), inference_seconds_per_program(arch, split))
        print(f"{arch:<8} {results[arch][0]:>14.1f} {results[arch][1]:>16.4f}")
    (pt, pi), (at, ai) = results["plans"], results["aligned"]
    print(f"aligned / plans: training {at / pt:.0f}x faster, inference {pi / ai:.0f}x faster "
          f"(paper: 1.39 s/program on a GPU for Karel inference)")


if __name__ == "__main__":
    main()
