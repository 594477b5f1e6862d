"""ViZDoom generation speed and size: programs per second with 1 and 2 workers, bytes per program.

    PYTHONPATH=src python benchmarks/generate_vizdoom.py [--programs 20] [--variant main]

Each run generates the same dataset (shards depend only on the seed), into a temporary directory,
through the real writer (`generate_dataset`), so the figures include engine start-up, HDF5
compression and the merge. Worker counts are run side by side in one invocation.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from plans_py.data.defaults import VizdoomDatasetConfig
from plans_py.data.vizdoom_dataset import generate_dataset


def run(variant: str, programs: int, workers: int, seed: int) -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench-vizdoom-")) / "ds"
    config = VizdoomDatasetConfig.for_variant(variant, num_train=programs, num_test=0, num_val=0, seed=seed)
    start = time.perf_counter()
    generate_dataset(out, config, workers=workers)
    elapsed = time.perf_counter() - start
    size = (out / "data.hdf5").stat().st_size
    stats = json.loads((out / "stats.json").read_text())
    shutil.rmtree(out.parent)
    return {"workers": workers, "seconds": elapsed, "programs_per_s": programs / elapsed,
            "bytes_per_program": size / programs, "acceptance_rate": stats["acceptance_rate"],
            "mean_seen_states": stats["seen_demo_states"]["mean"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--programs", type=int, default=20, help="programs per run (default 20: two shards)")
    parser.add_argument("--variant", choices=("main", "ifelse"), default="main")
    parser.add_argument("--seed", type=int, default=123)
    args = parser.parse_args()
    rows = [run(args.variant, args.programs, workers, args.seed) for workers in (1, 2)]
    print(f"ViZDoom {args.variant}, {args.programs} programs, 40 seen + 10 unseen demos each")
    print(f"{'workers':>7} {'seconds':>8} {'programs/s':>11} {'MB/program':>11} {'accepted':>9} {'mean T':>7}")
    for row in rows:
        print(f"{row['workers']:>7} {row['seconds']:>8.1f} {row['programs_per_s']:>11.3f} "
              f"{row['bytes_per_program'] / 1e6:>11.2f} {row['acceptance_rate']:>9.2f} {row['mean_seen_states']:>7.2f}")
    print(f"speed-up with 2 workers: {rows[1]['programs_per_s'] / rows[0]['programs_per_s']:.2f}x")


if __name__ == "__main__":
    main()
