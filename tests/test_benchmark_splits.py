"""The comparison benchmarks measure on val: `--split test` is refused unless `--final` is given too
(benchmarks/_split.py, docs/evaluation.md "Protocol")."""

from __future__ import annotations

import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"

# Each benchmark that takes a split, with the arguments its parser requires (paths are only parsed).
REQUIRED = {
    "aligned_variants": ["DATA", "OUT", "{}"],
    "canonical": ["DATA"],
    "choice": ["DATA", "OUT"],
    "choice_misses": ["DATA", "SOLUTIONS", "RESULTS"],
    "choice_sweep": ["DATA", "SPECS", "--prior", "PRIOR"],
    "enumeration": ["DATA", "OUT", "--prior", "PRIOR"],
    "nested_coverage": ["DATA"],
    "neural_specs": ["DATA", "RUN"],
    "prior": ["DATA"],
    "results_diff": ["BEFORE", "AFTER"],
    "rosette_speed": ["DATA"],
    "solver": ["--dataset", "DATA"],
    "spec_errors": ["DATA", "SPECS"],
    "tta": ["DATA", "RUN", "OUT"],
    "vizdoom_ceiling": ["DATA"],
    "vizdoom_ambiguity": ["DATA"],
    "wrong_programs": ["DATA", "SPECS", "SOLUTIONS", "RESULTS"],
}

# Benchmarks with a split option of their own, and why no split of theirs needs guarding.
OWN_SPLIT = {"frame_reading": "times reading a split's frames from the file; it measures no setting's accuracy"}


@pytest.fixture(autouse=True)
def importable(monkeypatch):
    """The benchmarks import `_split` as their sibling, as `python benchmarks/NAME.py` lets them."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))


def parse(name: str, *extra: str):
    return importlib.import_module(name).parse_arguments([*REQUIRED[name], *extra])


def test_every_benchmark_with_a_split_uses_the_shared_helper_and_is_listed_here():
    uses = {path.stem for path in BENCHMARKS.glob("*.py") if re.search(r"^from _split import", path.read_text(), re.M)}
    assert uses == set(REQUIRED)
    own = {path.stem for path in BENCHMARKS.glob("*.py")
           if path.stem != "_split" and re.search(r"add_argument\(\s*\"--split\"", path.read_text())}
    # A split option of its own would not refuse the test split.
    assert own == set(OWN_SPLIT)


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_the_default_split_is_val(name):
    args = parse(name)
    assert args.split == "val" and not args.final


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_the_test_split_without_final_is_refused_in_one_line_naming_the_flag(name):
    with pytest.raises(SystemExit) as refused:
        parse(name, "--split", "test")
    message = str(refused.value.code)
    assert "--final" in message and "\n" not in message


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_the_test_split_with_final_is_accepted(name):
    args = parse(name, "--split", "test", "--final")
    assert args.split == "test" and args.final


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_final_without_the_test_split_is_refused(name):
    with pytest.raises(SystemExit, match="--final is for --split test only"):
        parse(name, "--final")


def test_the_refusal_comes_before_any_work_on_the_command_line(tmp_path):
    """As a user runs it: exit status 1, one line on stderr, nothing written."""
    result = subprocess.run([sys.executable, str(BENCHMARKS / "choice.py"), str(tmp_path / "missing"),
                             str(tmp_path / "out"), "--split", "test"], capture_output=True, text=True)
    assert result.returncode == 1 and result.stderr.strip().count("\n") == 0 and "--final" in result.stderr
    assert not (tmp_path / "out").exists()


def test_files_of_another_split_are_refused(tiny_dataset, tmp_path):
    """A specs, solutions or results file made from the test split is not read as the val split's."""
    from _split import check_ids, check_results_split
    from plans_py.data.dataset import Dataset

    with Dataset(tiny_dataset) as dataset:
        test_ids, val_ids = dataset.split("test"), dataset.split("val")
        check_ids(dataset, val_ids, "val", "specs.h5")
        with pytest.raises(SystemExit, match=r"specs.h5: program .* is not in the val split"):
            check_ids(dataset, [*val_ids, test_ids[0]], "val", "specs.h5")
    results = tmp_path / "results.json"
    results.write_text(json.dumps({"provenance": {"split": "test"}, "programs": []}))
    check_results_split(results, "test")
    with pytest.raises(SystemExit, match="evaluated on the test split, not val; give --split test --final"):
        check_results_split(results, "val")


def test_results_diff_refuses_results_of_the_test_split_by_default(tmp_path):
    before, after = tmp_path / "before.json", tmp_path / "after.json"
    for path in (before, after):
        path.write_text(json.dumps({"provenance": {"split": "test"}, "programs": []}))
    refused = subprocess.run([sys.executable, str(BENCHMARKS / "results_diff.py"), str(before), str(after)],
                             capture_output=True, text=True)
    assert refused.returncode == 1 and "give --split test --final" in refused.stderr
    final = subprocess.run([sys.executable, str(BENCHMARKS / "results_diff.py"), str(before), str(after),
                            "--split", "test", "--final"], capture_output=True, text=True)
    assert final.returncode == 0, final.stderr


def test_aligned_variants_measures_val_alone_until_the_final_run():
    module = importlib.import_module("aligned_variants")
    assert module.splits("val") == ("val",) and module.splits("test") == ("val", "test")
