"""How fast `plans generate karel` is, and how big its files are.

    python benchmarks/generate.py                 # 2,000 programs: 1 worker (bit-exact) vs 2 workers
    python benchmarks/generate.py --full          # also the full default dataset (35,000 programs)

It prints, on the same machine in one run: where the time of one program goes (drawing and running
it, then building its arrays and writing its HDF5 group), the bit-exact mode (`--workers 1`), the
parallel mode with 1 and with 2 worker processes (its scaling), and the speed-ups between them.

The original generator needs about 0.8 s per program on one core (docs/datasets.md, "Reference values"), i.e. about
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
from plans_py.data.karel_dataset import generate_dataset, write_shard
from plans_py.data.karel_generator import GeneratorStreams, generate

ORIGINAL_SECONDS_PER_PROGRAM = 0.8


def disk_bytes(directory: Path) -> int:
    return sum(f.stat().st_size for f in directory.rglob("*") if f.is_file())


def timed_run(
    config: KarelDatasetConfig, workers: int, keep: Path | None = None, independent_shards: bool | None = None
) -> tuple[float, int]:
    out = keep or Path(tempfile.mkdtemp(prefix="plans-bench-")) / "ds"
    start = time.perf_counter()
    generate_dataset(out, config, workers=workers, independent_shards=independent_shards)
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


def cost_breakdown(programs: int) -> None:
    """Per-program cost of the two halves of the work, in this process, one after the other."""
    config = KarelDatasetConfig(num_train=programs, num_test=0, num_val=0)
    start = time.perf_counter()
    generated = list(generate(config, GeneratorStreams.from_seed(config.seed)))
    drawn = time.perf_counter() - start
    with tempfile.TemporaryDirectory(prefix="plans-bench-") as tmp:
        start = time.perf_counter()
        write_shard(Path(tmp) / "shard.h5", generated)
        written = time.perf_counter() - start
    print(f"per program: draw and run {drawn / programs * 1e3:.1f} ms, "
          f"arrays and HDF5 {written / programs * 1e3:.1f} ms ({programs} programs)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--programs", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=1, help="runs per setting; the median is printed")
    parser.add_argument("--full", action="store_true", help="also generate the full 35,000-program dataset")
    parser.add_argument("--keep", type=Path, help="where to keep the full dataset (default: a temp dir)")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores")
    small = KarelDatasetConfig(num_train=args.programs, num_test=0, num_val=0)
    cost_breakdown(min(args.programs, 500))
    settings = {  # label: (workers, independent_shards)
        "--workers 1 (bit-exact)": (1, False),
        "parallel mode, 1 process": (1, True),
        "--workers 2 (parallel mode)": (2, True),
    }
    results = {}
    for label, (workers, independent) in settings.items():
        runs = [timed_run(small, workers, independent_shards=independent) for _ in range(args.repeats)]
        results[label] = statistics.median(r[0] for r in runs)
        report(label, args.programs, results[label], runs[0][1])
    one, parallel_one, two = results.values()
    print(f"speed-up of --workers 2 over --workers 1: {one / two:.2f}x")
    print(f"parallel mode, 2 processes over 1: {parallel_one / two:.2f}x (ideal on this machine: "
          f"{min(2, os.cpu_count() or 1)}x)")
    if args.full:
        full = KarelDatasetConfig()
        seconds, size = timed_run(full, 1, keep=args.keep)
        report("full default dataset (bit-exact)", full.num_total, seconds, size)
        print(f"full dataset: {seconds / 60:.1f} min, {size / 1e9:.2f} GB on disk")


if __name__ == "__main__":
    main()
