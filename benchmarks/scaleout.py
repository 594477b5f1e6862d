"""Local processes against Ray, side by side: ViZDoom generation and Karel solving, programs per second.

    PYTHONPATH=src python benchmarks/scaleout.py [--vizdoom-programs 20] [--solve-programs 200]
        [--paper-programs 89000] [--cores-per-node 16] [--nodes 1,4,16,64]

Every run goes through the real code (`generate_dataset`, `run_solve`) on this machine: local with 1
worker (this process) and 2 worker processes, then Ray with 1 and 2 CPUs (actors) on one Ray instance
with 2 CPUs, started once on 127.0.0.1 and timed on its own (a command that starts its own instance
pays it once; joining a running cluster does not). Each run's time includes starting its workers (a
ViZDoom engine, a z3 backend), as a real command's does, and, for generation, the merge of the shards
into data.hdf5, which this process does alone and which is timed separately.

The last table is a simulation, not a measurement: a paper-size ViZDoom set on N nodes of C cores is
estimated as programs / (N x C x the per-core rate measured here with 1 local worker) for the shards,
plus the measured per-program merge cost times the programs (the merge stays on one machine), plus
Ray's start-up. docs/scaleout.md has the figures and what they leave out (shared storage, stragglers).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from plans_py.data import vizdoom_dataset
from plans_py.data.defaults import KarelDatasetConfig, VizdoomDatasetConfig
from plans_py.data.karel_dataset import generate_dataset as generate_karel
from plans_py.executors import LOCAL, ExecutorSpec
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.runner import SolveJob, run_solve

RUNS = ((LOCAL, 1), (LOCAL, 2), (ExecutorSpec("ray"), 1), (ExecutorSpec("ray"), 2))


def start_ray() -> float:
    """Start the Ray instance every Ray run below joins (2 CPUs, 127.0.0.1); returns its start-up time."""
    from plans_py.executors.ray_cluster import connect, import_ray

    spec = ExecutorSpec("ray")
    ray = import_ray(spec)
    start = time.perf_counter()
    reaper = connect(ray, spec)  # started here: closed with this process, or by `ray.shutdown()`
    seconds = time.perf_counter() - start
    if reaper is not None:
        import atexit

        atexit.register(reaper.release)
        atexit.register(ray.shutdown)
    return seconds


def vizdoom_runs(programs: int, seed: int, max_demo_length: int | None) -> list[dict]:
    extra = {} if max_demo_length is None else {"max_demo_length": max_demo_length}
    config = VizdoomDatasetConfig.for_variant("main", num_train=programs, num_test=0, num_val=0, seed=seed, **extra)
    merges: list[float] = []
    merge = vizdoom_dataset._merge

    def timed_merge(*args, **kwargs) -> None:
        start = time.perf_counter()
        merge(*args, **kwargs)
        merges.append(time.perf_counter() - start)

    vizdoom_dataset._merge = timed_merge  # the merge's own time, inside the real run
    rows = []
    try:
        for executor, cpus in RUNS:
            out = Path(tempfile.mkdtemp(prefix="bench-scaleout-")) / "ds"
            start = time.perf_counter()
            vizdoom_dataset.generate_dataset(out, config, workers=cpus, executor=executor)
            seconds = time.perf_counter() - start
            rows.append({"executor": executor.kind, "cpus": cpus, "seconds": seconds, "merge_s": merges[-1],
                         "programs_per_s": programs / seconds,
                         "bytes_per_program": (out / "data.hdf5").stat().st_size / programs})
            shutil.rmtree(out.parent)
    finally:
        vizdoom_dataset._merge = merge
    return rows


def solve_runs(programs: int) -> list[dict]:
    folder = Path(tempfile.mkdtemp(prefix="bench-scaleout-solve-"))
    dataset = folder / "ds"
    generate_karel(dataset, KarelDatasetConfig(num_train=programs, num_test=0, num_val=0))
    specs = folder / "specs.h5"
    oracle_specs(dataset, specs, split="train", k=5)
    rows = []
    for executor, cpus in RUNS:
        out = folder / f"{executor.kind}-{cpus}.jsonl"
        start = time.perf_counter()
        run_solve(SolveJob(specs, out, "z3", workers=cpus, timeout_s=60.0, executor=executor))
        seconds = time.perf_counter() - start
        rows.append({"executor": executor.kind, "cpus": cpus, "seconds": seconds,
                     "programs_per_s": programs / seconds})
    shutil.rmtree(folder)
    return rows


def print_rows(title: str, rows: list[dict], merge: bool) -> None:
    print(title)
    print(f"{'executor':>8} {'cpus':>4} {'seconds':>8} {'programs/s':>11}" + (f" {'merge s':>8}" if merge else ""))
    for row in rows:
        line = f"{row['executor']:>8} {row['cpus']:>4} {row['seconds']:>8.1f} {row['programs_per_s']:>11.3f}"
        print(line + (f" {row['merge_s']:>8.2f}" if merge else ""))
    local = {row["cpus"]: row for row in rows if row["executor"] == "local"}
    ray = {row["cpus"]: row for row in rows if row["executor"] == "ray"}
    for cpus in sorted(ray):
        print(f"  Ray / local at {cpus} CPU: {ray[cpus]['programs_per_s'] / local[cpus]['programs_per_s']:.2f}x "
              f"throughput ({ray[cpus]['seconds'] - local[cpus]['seconds']:+.1f} s)")
    print()


def cluster_estimate(rows: list[dict], programs: int, paper_programs: int, cores: int, nodes: list[int],
                     ray_start_s: float) -> None:
    one = next(row for row in rows if row["executor"] == "local" and row["cpus"] == 1)
    per_core = programs / (one["seconds"] - one["merge_s"])  # shards only
    merge_per_program = sum(row["merge_s"] for row in rows) / len(rows) / programs
    print(f"Simulated: {paper_programs:,} ViZDoom programs at {per_core:.2f} programs/s per core (measured, "
          f"1 local worker) and {merge_per_program * 1e3:.1f} ms merge per program (measured, one machine)")
    print(f"{'nodes':>5} {'cores':>6} {'shards h':>9} {'merge h':>8} {'total h':>8} {'programs/s':>11}")
    merge_h = paper_programs * merge_per_program / 3600
    for n in nodes:
        shards_h = paper_programs / (n * cores * per_core) / 3600
        total_h = shards_h + merge_h + ray_start_s / 3600
        print(f"{n:>5} {n * cores:>6} {shards_h:>9.2f} {merge_h:>8.2f} {total_h:>8.2f} "
              f"{paper_programs / (total_h * 3600):>11.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vizdoom-programs", type=int, default=20, help="programs per generation run (2 shards)")
    parser.add_argument("--solve-programs", type=int, default=200, help="Karel programs per solving run")
    parser.add_argument("--max-demo-length", type=int, default=None, help="ViZDoom frames (default: the main set's)")
    parser.add_argument("--seed", type=int, default=123)
    parser.add_argument("--paper-programs", type=int, default=89_000)
    parser.add_argument("--cores-per-node", type=int, default=16)
    parser.add_argument("--nodes", default="1,4,16,64")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    ray_start_s = start_ray()
    print(f"Ray instance start-up (2 CPUs, 127.0.0.1): {ray_start_s:.1f} s\n")
    rows = vizdoom_runs(args.vizdoom_programs, args.seed, args.max_demo_length)
    print_rows(f"ViZDoom generation, {args.vizdoom_programs} programs, 40 seen + 10 unseen demos each "
               f"({rows[0]['bytes_per_program'] / 1e6:.2f} MB per program)", rows, merge=True)
    print_rows(f"Karel solving (z3, oracle specs k=5), {args.solve_programs} programs", solve_runs(args.solve_programs),
               merge=False)
    nodes = [int(n) for n in args.nodes.split(",")]
    cluster_estimate(rows, args.vizdoom_programs, args.paper_programs, args.cores_per_node, nodes, ray_start_s)
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
