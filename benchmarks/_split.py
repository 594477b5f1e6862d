"""The split a comparison benchmark measures on: val, unless the final measurement is asked for.

A setting chosen by its figures on the test split has seen the test split, and its test figure no
longer says how it does on programs it was not tuned on. So the benchmarks that compare settings (or
read a run's failures to design the next setting) measure on the validation split by default, and
refuse `--split test` without `--final`: the flag says that every setting has been fixed on val and
this is the one measurement reported (docs/evaluation.md, "Protocol").

Benchmarks import it as `from _split import ...`: `python benchmarks/NAME.py` puts this directory
first on sys.path, as for `from solver import timing_table`.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterable, Sequence
from pathlib import Path

DEFAULT = "val"
FINAL = "test"
FLAG = "--final"


def add_split_arguments(parser: argparse.ArgumentParser, choices: Sequence[str] = ("val", "test"),
                        what: str = "the programs measured") -> None:
    """--split (default val) and --final, the flag without which --split test is refused."""
    parser.add_argument("--split", default=DEFAULT, choices=tuple(choices),
                        help=f"the dataset split of {what} (default: {DEFAULT}; {FINAL} needs {FLAG})")
    parser.add_argument(FLAG, dest="final", action="store_true",
                        help=f"allow --split {FINAL}: the final measurement, once every setting is chosen on {DEFAULT}")


def check_split(args: argparse.Namespace) -> str:
    """args.split, or SystemExit with one line when it is the test split without --final (or --final
    is given for another split, where it would mean nothing)."""
    if args.split == FINAL and not args.final:
        raise SystemExit(f"--split {FINAL} is the final measurement: choose settings on --split {DEFAULT}, "
                         f"and add {FLAG} to measure on {FINAL}")
    if args.final and args.split != FINAL:
        raise SystemExit(f"{FLAG} is for --split {FINAL} only (this run measures {args.split})")
    return args.split


def parse_args(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """parser.parse_args(argv), its split checked."""
    args = parser.parse_args(argv)
    check_split(args)
    return args


def check_ids(dataset, ids: Iterable[str], split: str, source: object) -> None:
    """SystemExit (one line) unless every program of `source` (a specs, solutions or results file) is one
    of `dataset`'s `split`: a file of another split must not be read as this one's."""
    members = set(dataset.split(split))
    outside = [program_id for program_id in ids if program_id not in members]
    if outside:
        raise SystemExit(f"{source}: program {outside[0]!r} (and {len(outside) - 1} more) is not in the {split} "
                         f"split; give the --split it was made from ({FLAG} for {FINAL})")


def results_split(path: Path) -> str | None:
    """The split a `plans evaluate` results file was scored on (its provenance), or None if unrecorded."""
    return (json.loads(Path(path).read_text()).get("provenance") or {}).get("split")


def check_results_split(path: Path, split: str) -> None:
    """SystemExit (one line) when the results file records another split than `split`."""
    recorded = results_split(path)
    if recorded is not None and recorded != split:
        raise SystemExit(f"{path}: evaluated on the {recorded} split, not {split}; give --split {recorded}"
                         + (f" {FLAG}" if recorded == FINAL else ""))
