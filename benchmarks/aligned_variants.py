"""Training settings of the `aligned` network side by side: exact specs per program on val and test.

    plans generate karel /tmp/d5k --num-train 5000 --num-test 200 --num-val 200   # karel-quick's data
    python benchmarks/aligned_variants.py /tmp/d5k /tmp/variants --threads 1 \\
        '{"lr": 2e-3, "steps": 5000, "lr_decay_start": 0.8, "augment": "dihedral"}' '{"steps": 2000}'

Each positional JSON object changes the base settings (karel-quick's batch 32, k 10, seed 0, 2,000
steps, lr 1e-3 constant, no augmentation) and is trained into OUT/<index>; a finished run is only
evaluated again. Prints one JSON line per variant and split: training seconds, the fraction of
demonstrations and of programs (all 10 seen demos) whose specs are exactly right. Two variants with
`--threads 1` can run at once on a 2-core machine (start two processes); this is how the table in
docs/neural.md was made.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from plans_py.neural.checkpoint import load_checkpoint
from plans_py.neural.data import Shapes, load_split
from plans_py.neural.metrics import exact_demos
from plans_py.neural.model import build_model
from plans_py.neural.train import TrainConfig, to_device, train

BASE = dict(arch="aligned", steps=2000, batch_size=32, k=10, checkpoint_every=500, log_every=100,
            eval_every=1000, eval_programs=200, seed=0)


def exactness(dataset: Path, run: Path, split: str) -> tuple[float, float]:
    state = load_checkpoint(run)
    model = build_model(state["arch"], Shapes.from_dict(state["shapes"]))
    model.load_state_dict(state["model"])
    model.eval()
    data = load_split(dataset, split, k=BASE["k"])
    exact = []
    with torch.no_grad():
        for start in range(0, len(data), 32):
            rows = np.arange(start, min(start + 32, len(data)))
            frames, lengths, actions, percepts = to_device(data, rows, torch.device("cpu"))
            prediction = model.decode(frames, lengths)
            exact.append(exact_demos(prediction, lengths, actions, percepts).reshape(len(rows), -1))
    table = torch.cat(exact)
    return float(table.float().mean()), float(table.all(dim=1).float().mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("variants", nargs="+", help="JSON objects of TrainConfig fields")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    for index, text in enumerate(args.variants):
        changes = json.loads(text)
        run = args.out / str(index)
        start = time.perf_counter()
        train(args.dataset, run, TrainConfig(**{**BASE, **changes}))
        seconds = time.perf_counter() - start
        for split in ("val", "test"):
            demos, programs = exactness(args.dataset, run, split)
            print(json.dumps({"variant": changes, "split": split, "train_s": round(seconds),
                              "exact_demos": round(demos, 4), "exact_programs": round(programs, 4)}), flush=True)


if __name__ == "__main__":
    main()
