"""How often a trained network's specs are exactly right: `infer_specs` on a split, summary printed.

    PYTHONPATH=src python benchmarks/neural_specs.py DATASET_DIR RUN_DIR [--split test] [--k 10]

(The same figures as `plans infer DATASET_DIR RUN_DIR --out specs.h5` reports; the specs go to a
temp file here.) Per demonstration: the whole action sequence, the end token and all perceptions
exactly right; per program: all k demonstrations exactly right.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from plans_py.neural.infer import infer_specs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("run", type=Path)
    parser.add_argument("--split", default="test")
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        summary = infer_specs(args.dataset, args.run, Path(tmp) / "specs.h5", split=args.split, k=args.k,
                              device=args.device)
    summary.pop("out")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
