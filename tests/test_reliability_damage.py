"""Damaged files found by `make fuzz` (tests/fuzz_cli.py): each is one line naming the file and field,
never an h5py RuntimeError / KeyError or a numpy TypeError from deep inside a reader."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from tests.test_reliability_data import invoke, refused

from plans_py.data.dataset import Dataset, DatasetError
from plans_py.formats.hdf5_reading import reading
from plans_py.formats.specs import Specs, SpecsError
from plans_py.synth.oracle import oracle_specs

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzz_cli  # noqa: E402


@pytest.fixture()
def dataset(tiny_dataset, tmp_path) -> Path:
    copy = tmp_path / "ds"
    shutil.copytree(tiny_dataset, copy)
    return copy


def test_an_h5py_failure_inside_a_reader_becomes_its_error_naming_the_file(tmp_path):
    class Reader:
        path = tmp_path / "x.h5"

        @reading(SpecsError)
        def read(self):
            raise RuntimeError("Unable to synchronously open object (bad object header version number)\nmore")

        @reading(SpecsError)
        def refuse(self):
            raise SpecsError("x.h5: field 'k' is -1")

    with pytest.raises(SpecsError, match=r"x\.h5: damaged .*bad object header") as error:
        Reader().read()
    assert "\n" not in str(error.value)
    with pytest.raises(SpecsError, match="field 'k' is -1"):
        Reader().refuse()


@pytest.mark.parametrize("value", [None, "garbage", [1, 2]])
def test_a_data_info_field_that_is_no_integer_is_named(dataset, value):
    with h5py.File(dataset / "data.hdf5", "a") as f:
        del f["data_info/num_test"]
        if value is not None:
            f["data_info/num_test"] = np.array(value if not isinstance(value, str) else [value.encode()])
        else:
            f["data_info"].create_dataset("num_test", shape=(0,), dtype="i8")
    with pytest.raises(DatasetError, match="data_info/num_test"):
        Dataset(dataset).close()
    refused(invoke("infer", dataset, "--oracle", "--out", dataset.parent / "s.h5"), "data_info/num_test")


def test_a_specs_field_of_strings_is_named(dataset, tmp_path):
    specs = tmp_path / "specs.h5"
    oracle_specs(dataset, specs, k=3)
    with h5py.File(specs, "a") as f:
        group = next(iter(f.values()))
        del group["num_actions"]
        group["num_actions"] = np.array([b"garbage"])
    with pytest.raises(SpecsError, match="'num_actions' holds"):
        list(Specs(specs))
    refused(invoke("solve", specs, "--backend", "z3", "--out", tmp_path / "sol.jsonl"), "num_actions")
    assert not (tmp_path / "sol.jsonl").exists()


@pytest.mark.parametrize("edit,field", [
    (lambda s: s.pop("counts"), "summary.counts"),
    (lambda s: s["counts"].pop("timeout"), "summary.counts"),
    (lambda s: s["accuracy"].pop("execution_env"), "summary.accuracy.execution_env"),
    (lambda s: s.update(num_missing="7"), "summary.num_missing"),
    (lambda s: s.update(semantic_verdicts={"equivalent": 1}), "summary.semantic_verdicts"),
    (lambda s: s["setup"].update(profile=1.5), "summary.setup"),
])
def test_compare_names_a_damaged_summary_field(dataset, tmp_path, edit, field):
    specs, solutions, results = tmp_path / "specs.h5", tmp_path / "sol.jsonl", tmp_path / "r.json"
    oracle_specs(dataset, specs, k=3)
    assert invoke("solve", specs, "--backend", "z3", "--out", solutions).exit_code == 0
    assert invoke("evaluate", dataset, solutions, "--out", results, "--no-semantic").exit_code == 0
    assert invoke("compare", results, results).exit_code == 0
    document = json.loads(results.read_text())
    edit(document["summary"])
    results.write_text(json.dumps(document))
    refused(invoke("compare", results, results), "r.json", field)


def test_a_checkpoint_window_of_another_shape_is_named(karel_dataset, tmp_path):
    base = tmp_path / "inputs"
    fuzz_cli.make_inputs(base)
    state = torch.load(base / "run" / "checkpoint.pt", weights_only=True)
    for window, words in (([1, 2], ("metrics_window", "list")), ({"sums": {}, "count": 1, "seconds": 0.0},
                                                                  ("metrics_window.sums", "loss"))):
        state["metrics_window"] = window
        torch.save(state, base / "run" / "checkpoint.pt")
        refused(invoke("train", base / "ds", "--config", base / "train.toml", "--out", base / "run", "--steps", "3"),
                "checkpoint.pt", *words)


def test_a_checkpoint_average_that_is_not_tensors_is_named(karel_dataset, tmp_path):
    base = tmp_path / "inputs"
    fuzz_cli.make_inputs(base)
    state = torch.load(base / "run" / "checkpoint.pt", weights_only=True)
    for average, words in (([1, 2], ("'ema'", "list")), ({"cnn.net.0.weight": 1.5}, ("ema.cnn.net.0.weight", "float"))):
        state["ema"] = average
        torch.save(state, base / "run" / "checkpoint.pt")
        refused(invoke("infer", base / "ds", base / "run", "--out", tmp_path / "specs.h5"), "checkpoint.pt", *words)


def test_a_prior_count_beyond_any_training_split_is_refused(dataset, tmp_path):
    """A count of 2**63 made one symbol's smoothed probability 1.0 in floats, and the prior divides by
    1 minus it (ZeroDivisionError while choosing)."""
    from plans_py.formats.prior import MAX_COUNT

    prior = tmp_path / "prior.json"
    assert invoke("prior", dataset, "--out", prior).exit_code == 0
    document = json.loads(prior.read_text())
    counts = document["model"]["tables"][0]["counts"]
    context = next(iter(counts))
    symbol = next(iter(counts[context]))
    counts[context][symbol] = 2**63
    prior.write_text(json.dumps(document))
    specs = tmp_path / "specs.h5"
    oracle_specs(dataset, specs, k=3)
    refused(invoke("solve", specs, "--backend", "z3", "--profile", "plans-py", "--choose", "prior", "--prior", prior,
                   "--out", tmp_path / "sol.jsonl"), "prior.json", f"1..{MAX_COUNT:,}")


@pytest.mark.parametrize("field,value", [("profile", ["paper"]), ("filter", {"a": 1}), ("backend", 3)])
def test_a_solutions_setup_field_that_is_no_name_is_refused(dataset, tmp_path, field, value):
    specs, solutions = tmp_path / "specs.h5", tmp_path / "sol.jsonl"
    oracle_specs(dataset, specs, k=3)
    assert invoke("solve", specs, "--backend", "z3", "--out", solutions).exit_code == 0
    lines = solutions.read_text().splitlines()
    records = [json.loads(line) for line in lines]
    at = next(i for i, r in enumerate(records) if "id" in r)
    records[at][field] = value
    solutions.write_text("".join(json.dumps(r) + "\n" for r in records))
    refused(invoke("evaluate", dataset, solutions, "--out", tmp_path / "r.json"), "sol.jsonl", f"'{field}'")
