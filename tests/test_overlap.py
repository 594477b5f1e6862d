"""Test programs whose string is also a train-split program, and novel ones: marked per program by
`plans evaluate`, counted and scored apart in its summary, in a report and in published outcomes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import h5py
import numpy as np

from plans_py.data.dataset import Dataset
from plans_py.evaluate.metrics import overlap_cell
from plans_py.reproduce.outcomes import OUTCOME_KEYS, recomputed_cell


def plans(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "plans_py", "-q", *args], check=True, capture_output=True)


def test_evaluate_marks_and_scores_the_test_programs_that_are_train_programs(karel_dataset, tmp_path):
    """In a copy whose first two test programs are given two train programs' token strings (the
    demonstrations stay theirs: the marking reads the string only), exactly those two are in_train."""
    dataset = tmp_path / "ds"
    shutil.copytree(karel_dataset(8, 6, 1), dataset)
    with Dataset(dataset) as reader:
        train, test = reader.split("train"), reader.split("test")
        copied = {test[0]: reader.program_tokens(train[0]), test[1]: reader.program_tokens(train[5])}
    with h5py.File(dataset / "data.hdf5", "r+") as file:
        for program_id, tokens in copied.items():
            del file[program_id]["program"]
            file[program_id]["program"] = np.asarray(tokens, dtype=np.int64)
    specs, solutions, results = tmp_path / "specs.h5", tmp_path / "sol.jsonl", tmp_path / "results.json"
    plans("infer", str(dataset), "--oracle", "--out", str(specs))
    plans("solve", str(specs), "--backend", "z3", "--out", str(solutions))
    plans("evaluate", str(dataset), str(solutions), "--out", str(results))
    document = json.loads(results.read_text())
    rows = document["programs"]
    assert {row["id"] for row in rows if row["in_train"]} == set(copied)
    overlap = document["summary"]["overlap"]
    assert overlap["in_train"]["num_programs"] == 2 and overlap["novel"]["num_programs"] == len(rows) - 2
    for name, wanted in (("in_train", True), ("novel", False)):
        group = [row for row in rows if row["in_train"] is wanted]
        for metric in ("execution", "program", "sequence"):
            assert overlap[name]["accuracy"][metric] == sum(row[metric] for row in group) / len(group)
    # The ground truths of the two were replaced, so their solver programs (from their own demos) are
    # not program-correct against the train strings: the split shows it.
    assert overlap["in_train"]["accuracy"]["sequence"] == 0.0
    # The train split's own programs are all "in train" trivially: not marked at all.
    train_specs, train_solutions, train_results = (tmp_path / name for name in ("t.h5", "t.jsonl", "t.json"))
    plans("infer", str(dataset), "--oracle", "--split", "train", "--out", str(train_specs))
    plans("solve", str(train_specs), "--backend", "z3", "--out", str(train_solutions))
    plans("evaluate", str(dataset), str(train_solutions), "--split", "train", "--out", str(train_results))
    trained = json.loads(train_results.read_text())
    assert trained["summary"]["overlap"] is None and all(row["in_train"] is None for row in trained["programs"])


def test_a_cells_overlap_is_the_mean_over_seeds_and_is_recomputed_from_outcomes():
    def row(i: int, in_train: bool, right: bool) -> dict:
        return {"id": f"p{i}", "outcome": "correct" if right else "unsat", "execution": right, "program": right,
                "sequence": False, "semantic": None, "in_train": in_train}

    seed0 = [row(0, True, True), row(1, True, False), row(2, False, True), row(3, False, True)]
    seed1 = [row(0, True, True), row(1, True, True), row(2, False, False), row(3, False, True)]
    cell = overlap_cell([seed0, seed1])
    assert cell["in_train"] == {"num_programs": 2, "mean_percent": {"execution": 75.0, "program": 75.0,
                                                                     "sequence": 0.0}}
    assert cell["novel"]["mean_percent"]["execution"] == 75.0
    # Published outcomes keep the marking, so a reader recomputes the same overlap.
    outcomes = [[{key: r[key] for key in OUTCOME_KEYS} for r in rows] for rows in (seed0, seed1)]
    assert recomputed_cell(outcomes)["overlap"] == cell
    # Rows that do not say (results from before the marking) give no overlap rather than a wrong one.
    assert overlap_cell([[{**r, "in_train": None} for r in seed0]]) is None
    assert overlap_cell([[{k: v for k, v in r.items() if k != "in_train"} for r in seed0]]) is None
