"""How often a trained network's specs are exactly right: `infer_specs` on a split, summary printed.

    PYTHONPATH=src python benchmarks/neural_specs.py DATASET_DIR RUN_DIR [--split val | --split test --final]
        [--k 10]

(The same figures as `plans infer DATASET_DIR RUN_DIR --out specs.h5` reports; the specs go to a
temp file here.) Per demonstration: the whole action sequence, the end token and all perceptions
exactly right; per program: all k demonstrations exactly right. SPLIT is val by default, where networks
are compared (test is refused without --final, benchmarks/_split.py; train is allowed).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file
from plans_py.neural.infer import infer_specs


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("run", type=Path)
    add_split_arguments(parser, ("train", "val", "test"))
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--device", default="cpu")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    with tempfile.TemporaryDirectory() as tmp:
        summary = infer_specs(args.dataset, args.run, Path(tmp) / "specs.h5", split=args.split, k=args.k,
                              device=args.device)
    summary.pop("out")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
