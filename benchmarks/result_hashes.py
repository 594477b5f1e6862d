"""Fingerprints of every result file of a tiny end-to-end run, to show that a refactor changed no output.

    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/result_hashes.py OUT_DIR [--backend z3|rosette] > hashes.txt

Runs `plans reproduce` on a tiny Karel config (30 training programs, 6 training steps, the none and
dynamic filters) into OUT_DIR, then prints one line per file: its path in OUT_DIR and the SHA-256 of its
content. Files that hold wall-clock figures are hashed without them: JSON keys that name a time
(`*_s`, `seconds*`, `elapsed*`, `time*`, `created*`) and the command line (`argv`, `code_version`) are
dropped, HDF5 files and checkpoints are hashed by content (not their bytes, which hold creation times),
and logs, timing.json, report.md and the plots are skipped. Paths are part of the results, so run it
with the same OUT_DIR on two commits (removing it between) and `diff` the outputs: identical lines mean
identical results.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CONFIG = """
[experiment]
name = "hashes"
env = "karel"
seeds = [0]

[dataset]
num_train = 30
num_test = 6
num_val = 4
seed = 123

[train]
arch = "aligned"
steps = 6
batch_size = 4
k = 10
checkpoint_every = 3
log_every = 3
eval_every = 6
eval_programs = 4

[infer]
k = [10]

[solve]
filters = ["none", "dynamic"]
backend = "BACKEND"
timeout = 20
workers = 1
"""

SKIPPED_NAMES = {"timing.json", "report.md", "config.toml"}
SKIPPED_SUFFIXES = (".log", ".png", ".lock")
# Keys whose values differ between any two runs of the same code (clocks, the command line's paths, the
# commit, where the Rosette worker file is installed, hashes of files that hold those): left out of the
# fingerprint.
RUN_KEYS = ("seconds", "elapsed", "time", "created", "started", "finished", "argv", "code_version", "worker")


def _is_run_key(key: str) -> bool:
    return key.endswith(("_s", "sha256")) or key.startswith(RUN_KEYS)


def _untimed(value):
    """`value` without the keys that hold wall-clock figures or the command line (also inside strings
    that hold JSON, such as the provenance attribute of specs.h5)."""
    if isinstance(value, dict):
        return {key: _untimed(item) for key, item in value.items() if not _is_run_key(key)}
    if isinstance(value, list):
        items = [_untimed(item) for item in value]
        # Per-program records come in the order parallel workers finished them: not a result.
        if items and all(isinstance(item, dict) and "id" in item for item in items):
            items.sort(key=lambda item: str(item["id"]))
        return items
    if isinstance(value, str) and value.startswith("{"):
        try:
            return _untimed(json.loads(value))
        except json.JSONDecodeError:
            return value
    return value


def _hdf5_bytes(path: Path) -> bytes:
    """Every group's and dataset's attributes and every dataset's dtype, shape and values, in name order
    (the file's own bytes also hold creation times)."""
    import h5py
    import numpy as np

    parts: list[bytes] = []

    def visit(name: str, item) -> None:
        attrs = {key: repr(_untimed(item.attrs[key])) for key in sorted(item.attrs) if not _is_run_key(key)}
        parts.append(f"{name} {json.dumps(attrs, sort_keys=True)}".encode())
        if isinstance(item, h5py.Dataset):
            values = np.asarray(item[()])
            parts.append(f"{values.dtype} {values.shape}".encode() + values.tobytes())

    with h5py.File(path, "r") as f:
        visit("/", f)
        f.visititems(visit)
    return b"\0".join(parts)


def _checkpoint_bytes(path: Path) -> bytes:
    """Tensors by name (dtype, shape, values) and the other entries by value, without run keys."""
    import torch

    state = torch.load(path, map_location="cpu", weights_only=True)  # never run code from a file it hashes
    parts: list[bytes] = []

    def visit(prefix: str, value) -> None:
        if isinstance(value, torch.Tensor):
            parts.append(f"{prefix} {value.dtype} {tuple(value.shape)}".encode() + value.numpy().tobytes())
        elif isinstance(value, dict):
            for key in sorted(value, key=str):
                if not _is_run_key(str(key)):
                    visit(f"{prefix}/{key}", value[key])
        elif isinstance(value, list | tuple):
            for i, item in enumerate(value):
                visit(f"{prefix}/{i}", item)
        else:
            parts.append(f"{prefix} {_untimed(value)!r}".encode())

    visit("", state)
    return b"\0".join(parts)


def _csv_bytes(path: Path) -> bytes:
    """The CSV without its run columns (throughput, elapsed time)."""
    rows = [line.split(",") for line in path.read_text().splitlines()]
    keep = [i for i, name in enumerate(rows[0]) if not _is_run_key(name)] if rows else []
    return "\n".join(",".join(row[i] for i in keep if i < len(row)) for row in rows).encode()


def fingerprint(path: Path, root: Path) -> str:
    """SHA-256 of the file's content without run keys, with the run directory's path written as OUT."""
    if path.suffix == ".json":
        data = json.dumps(_untimed(json.loads(path.read_bytes())), sort_keys=True).encode()
    elif path.suffix == ".jsonl":
        lines = sorted(json.dumps(_untimed(json.loads(line)), sort_keys=True)
                       for line in path.read_text().splitlines() if line.strip())  # finishing order: not a result
        data = "\n".join(lines).encode()
    elif path.suffix in (".h5", ".hdf5"):
        data = _hdf5_bytes(path)
    elif path.suffix == ".pt":
        data = _checkpoint_bytes(path)
    elif path.suffix == ".csv":
        data = _csv_bytes(path)
    else:
        data = path.read_bytes()
    return hashlib.sha256(data.replace(str(root.resolve()).encode(), b"OUT")).hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path, help="run directory to create (must not exist)")
    parser.add_argument("--backend", choices=("z3", "rosette"), default="z3")
    parser.add_argument("--existing", action="store_true", help="fingerprint OUT_DIR as it is, run nothing")
    args = parser.parse_args()
    if args.existing:
        if not args.out.is_dir():
            parser.error(f"{args.out}: no such run directory")
    elif args.out.exists():
        parser.error(f"{args.out} exists: give a new directory (or --existing)")
    else:
        _run(args.out, args.backend)
    for path in sorted(p for p in args.out.rglob("*") if p.is_file()):
        if path.name in SKIPPED_NAMES or path.suffix in SKIPPED_SUFFIXES or "plots" in path.parts:
            continue
        print(f"{path.relative_to(args.out)}  {fingerprint(path, args.out)}")


def _run(out: Path, backend: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / "hashes.toml"
        config.write_text(CONFIG.replace("BACKEND", backend))
        subprocess.run([sys.executable, "-m", "plans_py", "reproduce", "--config", str(config), "--out", str(out)],
                       check=True, stdout=subprocess.DEVNULL)


if __name__ == "__main__":
    main()
