"""Speed of the spec-inference networks on this machine: training throughput and inference time.

    PYTHONPATH=src python benchmarks/neural.py [DATASET_DIR] [--threads N] [--archs plans aligned paired]
        [--batch 32] [--k 10] [--project-steps N]

For each architecture (default `plans` and `aligned`; Karel sizes, batch 32 programs x k = 10 demos):
training throughput in demonstrations per second and seconds per step (median over steps, after one
warm-up step) and greedy inference time per program (median over batches). Inference runs an
untrained `plans` model, which never emits <e> and so decodes the full maximum length: an upper bound
on a trained model's time. Without DATASET_DIR a small Karel dataset (64 programs) is generated in a
temp directory. ViZDoom at the paper's batch (8 programs x k = 25), with the time that
vizdoom-paper's 50,000 steps would take at the measured rate:

    python benchmarks/neural.py VIZDOOM_DATASET --threads 1 --archs plans aligned paired --batch 8 --k 25 \
        --project-steps 50000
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

TRAIN_STEPS = {"plans": 4, "aligned": 30, "paired": 10}
INFER_REPEATS = {"plans": 4, "aligned": 20, "paired": 10}


def train_seconds_per_step(arch: str, split, batch_size: int) -> float:
    torch.manual_seed(0)
    model = build_model(arch, split.shapes).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    times = []
    for step in range(TRAIN_STEPS[arch] + 1):
        batch = to_device(split, rng.choice(len(split), batch_size, replace=False), torch.device("cpu"))
        start = time.perf_counter()
        losses = model.losses(*batch)
        optimizer.zero_grad()
        losses.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 20.0)
        optimizer.step()
        if step:  # the first step pays for allocation and lazy initialisation
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def inference_seconds_per_program(arch: str, split, batch_size: int) -> float:
    torch.manual_seed(0)
    model = build_model(arch, split.shapes).eval()
    times = []
    for repeat in range(INFER_REPEATS[arch] + 1):
        rows = np.arange(batch_size) + (repeat * batch_size) % max(1, len(split) - batch_size + 1)
        batch = to_device(split, rows % len(split), torch.device("cpu"))
        start = time.perf_counter()
        model.decode(batch[0], batch[1])
        if repeat:
            times.append(time.perf_counter() - start)
    return statistics.median(times) / batch_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", nargs="?", type=Path)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--archs", nargs="+", default=["plans", "aligned"])
    parser.add_argument("--batch", type=int, default=32, help="programs per training step")
    parser.add_argument("--k", type=int, default=10, help="demonstrations per program")
    parser.add_argument("--project-steps", type=int, default=0, help="print the hours this many steps would take")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        dataset = args.dataset
        if dataset is None:
            dataset = Path(tmp) / "karel"
            generate_dataset(dataset, KarelDatasetConfig(num_train=64, num_test=8, num_val=8))
        split = load_split(dataset, "train", k=args.k, limit=max(64, 2 * args.batch))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU; {split.shapes.env}, "
          f"batch {args.batch} programs x k={args.k}")
    print(f"{'arch':<8} {'train demos/s':>14} {'s/step':>8} {'infer s/program':>16}"
          + (f" {f'hours for {args.project_steps} steps':>22}" if args.project_steps else ""))
    results = {}
    for arch in args.archs:
        step = train_seconds_per_step(arch, split, args.batch)
        results[arch] = (args.batch * args.k / step, inference_seconds_per_program(arch, split, args.batch))
        line = f"{arch:<8} {results[arch][0]:>14.1f} {step:>8.3f} {results[arch][1]:>16.4f}"
        if args.project_steps:
            line += f" {step * args.project_steps / 3600:>22.1f}"
        print(line, flush=True)
    if "plans" in results and "aligned" in results:
        (pt, pi), (at, ai) = results["plans"], results["aligned"]
        print(f"aligned / plans: training {at / pt:.0f}x faster, inference {pi / ai:.0f}x faster "
              f"(paper: 1.39 s/program on a GPU for Karel inference)")


if __name__ == "__main__":
    main()
