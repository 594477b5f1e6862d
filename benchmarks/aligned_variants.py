"""Training settings of the `aligned` network side by side: exact specs per program on val (and test).

    plans generate karel /tmp/d5k --num-train 5000 --num-test 200 --num-val 200   # karel-quick's data
    python benchmarks/aligned_variants.py /tmp/d5k /tmp/variants --threads 1 \\
        '{"lr": 2e-3, "steps": 5000, "lr_decay_start": 0.8, "augment": "dihedral"}' '{"steps": 2000}'

Each positional JSON object changes the base settings (karel-quick's batch 32, k 10, seed 0, 2,000
steps, lr 1e-3 constant, no augmentation; `--base JSON` changes them for all variants) and is trained
into OUT/<index>; a finished run is only evaluated again. ViZDoom (docs/neural.md), e.g.:

    python benchmarks/aligned_variants.py DATA OUT --threads 1 \
        --base '{"k": 25, "batch_size": 8, "steps": 1500}' '{}' '{"arch": "paired", "augment": "mirror"}'
 Prints one JSON line per variant and split: training seconds, the fraction of
demonstrations and of programs (all 10 seen demos) whose specs are exactly right. Two variants with
`--threads 1` can run at once on a 2-core machine (start two processes); this is how the table in
docs/neural.md was made. The variants are measured on the val split; `--split test --final` measures
the test split too, once the variant is chosen (test is refused without --final, benchmarks/_split.py).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file
from plans_py.dsl.vocab import vocabulary
from plans_py.neural.checkpoint import load_checkpoint
from plans_py.neural.data import Shapes, load_split
from plans_py.neural.metrics import exact_demos
from plans_py.neural.model import build_model, valid_mask
from plans_py.neural.train import TrainConfig, to_device, train

BASE = dict(arch="aligned", steps=2000, batch_size=32, k=10, checkpoint_every=500, log_every=100,
            eval_every=1000, eval_programs=200, seed=0)


def exactness(dataset: Path, run: Path, split: str, k: int) -> dict[str, float]:
    state = load_checkpoint(run)
    model = build_model(state["arch"], Shapes.from_dict(state["shapes"]))
    model.load_state_dict(state["model"])
    model.eval()
    data = load_split(dataset, split, k=k)
    exact, action_right, action_count, percept_right, percept_count = [], 0, 0, 0, 0
    with torch.no_grad():
        for start in range(0, len(data), 8):
            rows = np.arange(start, min(start + 8, len(data)))
            frames, lengths, actions, percepts = to_device(data, rows, torch.device("cpu"))
            prediction = model.decode(frames, lengths)
            exact.append(exact_demos(prediction, lengths, actions, percepts).reshape(len(rows), -1))
            steps = actions.shape[1]
            real = valid_mask(lengths - 1, steps)
            action_right += int(((prediction.actions == actions) & real).sum())
            action_count += int(real.sum())
            states = valid_mask(lengths, steps).unsqueeze(-1)
            percept_right = percept_right + ((prediction.perceptions.long() == percepts) & states).sum(dim=(0, 1))
            percept_count += int(states.sum())
    table = torch.cat(exact)
    result = {"exact_demos": float(table.float().mean()), "exact_programs": float(table.all(dim=1).float().mean()),
              "actions": action_right / max(1, action_count)}
    names = [" ".join(p) for p in vocabulary(state["shapes"]["env"]).perceptions]
    result |= {name: float(right) / max(1, percept_count) for name, right in zip(names, percept_right, strict=True)}
    return {key: round(value, 4) for key, value in result.items()}


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("variants", nargs="+", help="JSON objects of TrainConfig fields")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--base", default="{}", help="JSON object of TrainConfig fields changed for every variant")
    add_split_arguments(parser, what="the exactness figures (test: val and test)")
    return parse_args(parser, argv)


def splits(split: str) -> tuple[str, ...]:
    """The splits measured: val, and with the final test measurement val beside it."""
    return ("val",) if split == "val" else ("val", split)


def main() -> None:
    args = parse_arguments()
    base = {**BASE, **json.loads(args.base)}
    if args.threads:
        torch.set_num_threads(args.threads)
    for index, text in enumerate(args.variants):
        changes = json.loads(text)
        run = args.out / str(index)
        start = time.perf_counter()
        train(args.dataset, run, TrainConfig(**{**base, **changes}))
        seconds = time.perf_counter() - start
        for split in splits(args.split):
            figures = exactness(args.dataset, run, split, base["k"])
            print(json.dumps({"variant": changes, "split": split, "train_s": round(seconds), **figures}), flush=True)


if __name__ == "__main__":
    main()
