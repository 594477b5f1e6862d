"""Publish a trained network as one of plans-py's shipped networks (plans_py/networks/NAME/;
docs/neural.md, "Shipped networks"): the weights only, its config, and a manifest with the specs'
quality on its dataset's val and test splits.

    PYTHONPATH=src python scripts/publish_network.py RUN_DIR DATASET_DIR NAME [--root src/plans_py/networks]

RUN_DIR is the `plans train` (or `plans reproduce` models/seed_S) directory; DATASET_DIR the dataset it was
trained on (its identity must match the checkpoint's); NAME the config that trained it (karel-full,
vizdoom-medium, ...). Refuses a NAME that exists already. Reads the test split once, to record the
frozen network's spec quality there; nothing is chosen from it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from plans_py.neural.shipped import networks_dir, publish


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("name")
    parser.add_argument("--root", type=Path, default=networks_dir())
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    args.root.mkdir(parents=True, exist_ok=True)
    manifest = publish(args.run_dir, args.dataset, args.name, args.root, device=args.device)
    print(json.dumps(manifest, indent=1))
    size = sum(p.stat().st_size for p in (args.root / args.name).iterdir())
    print(f"{args.root / args.name}: {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
