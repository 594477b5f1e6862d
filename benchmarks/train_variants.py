"""Training variants side by side: one config's [train] table with a few fields changed, each variant
trained for every seed on the same dataset, one run after the other.

    PYTHONPATH=src python benchmarks/train_variants.py DATASET_DIR OUT_DIR --config configs/vizdoom-medium.toml
        --variants "base=;balanced=balance_perceptions=true" [--set steps=1800 --set eval_every=150]
        [--seeds 0 1] [--threads 2]

A variant is NAME=FIELD=VALUE,FIELD=VALUE (an empty list is the config as it is); VALUE is a TOML value
(`true`, `0.995`, `"pairs"`). `--set FIELD=VALUE` changes every variant. Each field is checked as
`plans train --config` checks its [train] table, so a misspelt field or a bad value stops the benchmark
before the first step. Every run goes to OUT_DIR/NAME/seedS and resumes, so an interrupted benchmark
continues where it stopped; then `benchmarks/tta.py DATASET_DIR OUT_DIR/NAME/seedS ...` reads and
solves each network's val specs. Prints, per variant and seed, the validation exact-demo fraction of
every evaluation against elapsed minutes, and writes them to OUT_DIR/curves.json. Validation only:
training reads the train split, its evaluations the val split.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import tomllib
from pathlib import Path

import torch

from plans_py.neural.train import TrainConfig, train, train_table_values
from plans_py.runtime.config_values import ConfigValueError, Table, read_table
from plans_py.runtime.files import write_json_atomic


def parse_assignments(text: str, what: str) -> dict:
    """FIELD=VALUE,FIELD=VALUE as a dict of TOML values."""
    fields = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SystemExit(f"{what}: {item!r} is not FIELD=VALUE")
        try:
            fields[key.strip()] = tomllib.loads(f"value = {value.strip()}")["value"]
        except tomllib.TOMLDecodeError:
            raise SystemExit(f"{what}: {value.strip()!r} is not a TOML value (strings need quotes)") from None
    return fields


def parse_variants(text: str) -> list[tuple[str, dict]]:
    """NAME=FIELDS;NAME=FIELDS as (name, fields) pairs, names unique."""
    variants = []
    for part in filter(None, (chunk.strip() for chunk in text.split(";"))):
        name, sep, fields = part.partition("=")
        if not sep or not name.strip().isidentifier():
            raise SystemExit(f"--variants: {part!r} is not NAME=FIELD=VALUE,... (NAME a plain word)")
        variants.append((name.strip(), parse_assignments(fields, f"--variants {name.strip()}")))
    names = [name for name, _ in variants]
    if not names or len(set(names)) != len(names):
        raise SystemExit(f"--variants: expected distinct names, got {names}")
    return variants


def variant_config(table: Table, changes: dict, what: str) -> TrainConfig:
    """The [train] table with `changes`, checked field by field."""
    try:
        changed = Table(table.path, table.name, {**table.values, **changes})
        return TrainConfig(**train_table_values(changed))
    except ConfigValueError as error:
        raise SystemExit(f"{what}: {error}") from None


def curve(run_dir: Path) -> list[dict]:
    """Every evaluated metrics row: step, elapsed minutes, val exact-demo fraction."""
    with (run_dir / "metrics.csv").open(newline="") as handle:
        return [{"step": int(row["step"]), "minutes": float(row["elapsed_s"]) / 60,
                 "val_exact_demo": float(row["val_exact_demo"])}
                for row in csv.DictReader(handle) if row["val_exact_demo"]]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--config", type=Path, required=True, help="TOML file whose [train] table every run takes")
    parser.add_argument("--variants", required=True, help='"NAME=FIELD=VALUE,...;NAME=..." (NAME= for the config)')
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="a change to every variant")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    common = parse_assignments(",".join(args.set), "--set")
    if "seed" in common:
        raise SystemExit("--set seed: give seeds with --seeds")
    try:
        table = read_table(args.config, "train", None)
    except ConfigValueError as error:
        raise SystemExit(str(error)) from None
    runs = {}
    for name, changes in parse_variants(args.variants):
        if "seed" in changes:
            raise SystemExit(f"--variants {name}: give seeds with --seeds")
        for seed in args.seeds:
            runs[(name, seed)] = variant_config(table, {**common, **changes, "seed": seed}, f"--variants {name}")
    torch.set_num_threads(max(1, min(args.threads, torch.get_num_threads())))
    for (name, seed), config in runs.items():
        print(f"training {name} seed {seed}: {config}", flush=True)
        train(args.dataset, args.out / name / f"seed{seed}", config, log=print)
    curves = {f"{name}/seed{seed}": curve(args.out / name / f"seed{seed}") for name, seed in runs}
    print(f"\n{args.dataset}: validation exact-demo fraction against elapsed minutes ({args.threads} threads)")
    for key, points in curves.items():
        print(f"  {key:16s} " + "  ".join(f"{p['minutes']:5.1f} min {100 * p['val_exact_demo']:5.1f} %"
                                          for p in points))
    write_json_atomic(args.out / "curves.json", {
        "dataset": str(args.dataset), "config": str(args.config), "threads": args.threads,
        "runs": {f"{name}/seed{seed}": dataclasses.asdict(config) for (name, seed), config in runs.items()},
        "curves": curves,
    })


if __name__ == "__main__":
    main()
