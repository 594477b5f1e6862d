"""How fast `plans generate karel` is, and how big its files are.

    python benchmarks/generate.py                 # 2,000 programs: 1 worker (bit-exact) vs 2 workers
    python benchmarks/generate.py --full          # also the full default dataset (35,000 programs)

The original generator needs about 0.8 s per program on one core (benchmark.md 2.7-bis), i.e. about
8 hours for the default 35,000-program dataset. Figures are printed, not asserted.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_dataset import generate_dataset

ORIGINAL_SECONDS_PER_PROGRAM = 0.8


def disk_bytes(directory: Path) -> int:
    return sum(f.stat().st_size for f in directory.rglob("*") if f.is_file())


def timed_run(config: KarelDatasetConfig, workers: int, keep: Path | None = None) -> tuple[float, int]:
    out = keep or Path(tempfile.mkdtemp(prefix="plans-bench-")) / "ds"
    start = time.perf_counter()
    generate_dataset(out, config, workers=workers)
    elapsed = time.perf_counter() - start
    size = disk_bytes(out)
    if keep is None:
        shutil.rmtree(out.parent)
    return elapsed, size


def report(label: str, programs: int, seconds: float, size: int) -> None:
    per_program = seconds / programs
    print(f"{label:<34} {programs:>6} programs {seconds:8.1f} s  {programs / seconds:7.1f} prog/s  "
          f"{per_program * 1e3:6.1f} ms/prog  {ORIGINAL_SECONDS_PER_PROGRAM / per_program:5.0f}x original  "
          f"{size / 1e6:8.1f} MB ({size / programs / 1e3:.1f} kB/prog)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--programs", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=1, help="runs per setting; the median is printed")
    parser.add_argument("--full", action="store_true", help="also generate the full 35,000-program dataset")
    parser.add_argument("--keep", type=Path, help="where to keep the full dataset (default: a temp dir)")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores")
    small = KarelDatasetConfig(num_train=args.programs, num_test=0, num_val=0)
    results = {}
    for workers in (1, 2):
        runs = [timed_run(small, workers) for _ in range(args.repeats)]
        seconds = statistics.median(r[0] for r in runs)
        results[workers] = seconds
        mode = "bit-exact" if workers == 1 else "parallel streams"
        report(f"workers={workers} ({mode})", args.programs, seconds, runs[0][1])
    print(f"speed-up with 2 workers: {results[1] / results[2]:.2f}x")
    if args.full:
        full = KarelDatasetConfig()
        seconds, size = timed_run(full, 1, keep=args.keep)
        report("full default dataset (bit-exact)", full.num_total, seconds, size)
        print(f"full dataset: {seconds / 60:.1f} min, {size / 1e9:.2f} GB on disk")


if __name__ == "__main__":
    main()
