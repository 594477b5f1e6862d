"""Locked test splits (docs/evaluation.md, "Protocol"): a dataset generated with none of another
dataset's program strings (`plans generate --exclude-programs`), evaluated with the in-train marks of
the dataset the network was trained on (`plans evaluate --train-from`), read by a network trained on
longer demonstrations, and run by `plans reproduce` from a [locked] table with --reuse-from."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tests.test_reproduce import TINY, reproduce

from plans_py.data.dataset import Dataset
from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.exclusion import ExclusionError, excluded_programs, parse_splits
from plans_py.data.karel_dataset import generate_dataset
from plans_py.formats.dataset import DatasetError
from plans_py.identity import dataset_identity
from plans_py.neural.data import load_split
from plans_py.reproduce.config import ConfigError, load_config


def plans(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "plans_py", "-q", *args], capture_output=True, text=True)


def codes(directory: Path, split: str | None = None) -> list[str]:
    """Program strings of a dataset (of one split, or all), in id order."""
    with Dataset(directory) as dataset:
        ids = dataset.ids if split is None else dataset.split(split)
        return [" ".join(dataset.vocab.tokens[i] for i in dataset.program_tokens(p)) for p in ids]


def excluding(reference: Path, *splits: str):
    return excluded_programs(reference, splits, "karel", dataset_identity(reference))


TEST_ONLY = dict(num_train=0, num_test=150, num_val=0, seed=7)


@pytest.fixture(scope="module")
def reference(karel_dataset):
    return karel_dataset(150, 25, 25)


@pytest.fixture(scope="module")
def unlocked(reference, tmp_path_factory):
    """The locked split's stream without the exclusion: it does repeat some of the reference's programs,
    so the tests below can fail."""
    out = tmp_path_factory.mktemp("unlocked") / "ds"
    generate_dataset(out, KarelDatasetConfig(**TEST_ONLY))
    assert set(codes(out)) & set(codes(reference)), "the stream repeats none of the reference: pick other sizes"
    return out


@pytest.mark.parametrize("workers", [1, 2], ids=["bit-exact", "parallel"])
def test_a_locked_karel_split_holds_none_of_the_excluded_programs(reference, unlocked, tmp_path, workers):
    out = tmp_path / "locked"
    result = plans("generate", "karel", str(out), *(f"--{k.replace('_', '-')}={v}" for k, v in TEST_ONLY.items()),
                   "--exclude-programs", str(reference), "--workers", str(workers))
    assert result.returncode == 0, result.stderr
    locked = codes(out)
    assert len(locked) == 150 and not set(locked) & set(codes(reference))
    # Up to the first program the exclusion skips, the two streams draw the same.
    first = next(i for i, code in enumerate(codes(unlocked)) if code in set(codes(reference)))
    if workers == 1:
        assert locked[:first] == codes(unlocked)[:first]
    info = json.loads((out / "generation.json").read_text())
    assert info["exclude"]["splits"] == ["train", "test", "val"] and info["exclude"]["programs"] == 200
    assert info["exclude"]["dataset"] == str(reference)


def test_only_the_named_splits_are_excluded(reference, unlocked, tmp_path):
    out = tmp_path / "locked"
    generate_dataset(out, KarelDatasetConfig(**TEST_ONLY), exclude=excluding(reference, "val"))
    assert not set(codes(out)) & set(codes(reference, "val"))
    # train programs are allowed: the unlocked stream's repeats of them are still there
    repeats = set(codes(unlocked)) & set(codes(reference, "train"))
    assert repeats and repeats <= set(codes(out))


def test_a_finished_locked_split_refuses_another_exclusion(reference, tmp_path):
    out = tmp_path / "locked"
    config = KarelDatasetConfig(num_train=0, num_test=20, num_val=0, seed=7)
    generate_dataset(out, config, exclude=excluding(reference, "train", "test", "val"))
    generate_dataset(out, config, exclude=excluding(reference, "train", "test", "val"))  # done
    with pytest.raises(ValueError, match="other settings"):
        generate_dataset(out, config, exclude=excluding(reference, "val"))
    with pytest.raises(ValueError, match="other settings"):
        generate_dataset(out, config)


def test_bad_exclusions_are_one_line(reference, tmp_path):
    with pytest.raises(ExclusionError, match="expected a comma-separated list"):
        parse_splits("val,tset")
    assert parse_splits("val, test") == ("test", "val")
    with pytest.raises(ExclusionError, match="a karel dataset; expected a vizdoom one"):
        excluded_programs(reference, ("val",), "vizdoom-ifelse", dataset_identity(reference))
    result = plans("generate", "karel", str(tmp_path / "x"), "--num-test", "5", "--exclude-programs", str(tmp_path))
    assert result.returncode == 1 and "--exclude-programs" in result.stderr and "data.hdf5" in result.stderr
    assert not (tmp_path / "x").exists()


def test_a_network_reads_demonstrations_shorter_than_it_was_trained_on(karel_dataset):
    """data_info max_demo_length is the longest demonstration a dataset holds, so a small test split has
    a shorter one than the training set: padded to the network's length, its demos read as they are."""
    dataset = karel_dataset(150, 25, 25)
    with Dataset(dataset) as reader:
        longest = reader.max_demo_length
    padded = load_split(dataset, "test", k=4, max_len=longest + 3)
    plain = load_split(dataset, "test", k=4)
    assert padded.shapes.max_len == longest + 3 and padded.states.shape[2] == longest + 3
    assert np.array_equal(padded.states[:, :, :longest], plain.states)
    assert not padded.states[:, :, longest:].any() and np.array_equal(padded.lengths, plain.lengths)
    assert (padded.action_targets[:, :, longest:] < 0).all()
    with pytest.raises(DatasetError, match=f"longer than the {longest - 1} states the network was trained on"):
        load_split(dataset, "test", k=4, max_len=longest - 1)


def test_evaluate_marks_in_train_against_the_dataset_trained_on(reference, unlocked, tmp_path):
    specs, solutions = tmp_path / "specs.h5", tmp_path / "sol.jsonl"
    assert plans("infer", str(unlocked), "--oracle", "--k", "4", "--out", str(specs)).returncode == 0
    assert plans("solve", str(specs), "--backend", "z3", "--out", str(solutions)).returncode == 0
    alone, marked = tmp_path / "alone.json", tmp_path / "marked.json"
    assert plans("evaluate", str(unlocked), str(solutions), "--out", str(alone), "--no-semantic").returncode == 0
    result = plans("evaluate", str(unlocked), str(solutions), "--out", str(marked), "--no-semantic",
                   "--train-from", str(reference))
    assert result.returncode == 0, result.stderr
    # A dataset without a train split cannot say what is in train: unknown, not "all novel".
    document = json.loads(alone.read_text())
    assert document["summary"]["overlap"] is None and {row["in_train"] for row in document["programs"]} == {None}
    document = json.loads(marked.read_text())
    trained = set(codes(reference, "train"))
    wanted = {program_id for program_id, code in zip(Dataset(unlocked).ids, codes(unlocked), strict=True)
              if code in trained}
    assert wanted and {row["id"] for row in document["programs"] if row["in_train"]} == wanted
    assert document["summary"]["overlap"]["in_train"]["num_programs"] == len(wanted)
    assert document["provenance"]["train_from"] == str(reference)


LOCKED = TINY.replace('name = "tiny"', 'name = "tiny-locked"') + """
[locked]
seed = 7
num_test = 8
exclude = ["test", "val"]
"""


def test_reproduce_tests_a_reused_network_on_its_locked_split(tmp_path, capsys, monkeypatch):
    source, config = tmp_path / "source.toml", tmp_path / "locked.toml"
    source.write_text(TINY)
    config.write_text(LOCKED)
    first = tmp_path / "first"
    reproduce(source, first, "--stop-after", "train", capsys=capsys, monkeypatch=monkeypatch)
    run = tmp_path / "run"
    out = reproduce(config, run, "--reuse-from", str(first), capsys=capsys, monkeypatch=monkeypatch)
    assert "reuse generate: copying" in out and "reuse train seed 0: copying" in out
    excluded = set(codes(run / "dataset", "test")) | set(codes(run / "dataset", "val"))
    with Dataset(run / "locked") as locked:
        ids = locked.split("test")
    assert len(ids) == 8 and not set(codes(run / "locked")) & excluded
    for name in ("oracle_k10", "seed_0_k10"):
        summary = json.loads((run / "specs" / f"{name}.h5.summary.json").read_text())
        assert summary["programs"] == 8
    results = json.loads((run / "results" / "seed_0_k10_dynamic.json").read_text())
    assert sorted(row["id"] for row in results["programs"]) == sorted(ids)
    assert results["provenance"]["train_from"] == str(run / "dataset")
    assert all(row["in_train"] is not None for row in results["programs"])
    report = (run / "report.md").read_text()
    assert "Test split: **locked**" in report
    from plans_py.runtime.provenance import code_version

    assert f"Solved and evaluated by plans-py `{code_version()}`" in report  # which version ran the locked split
    stages = json.loads((run / "stages.json").read_text())["stages"]
    assert stages["infer seed 0 k=10"]["[locked] seed"] == 7
    # The locked split's settings are frozen with it: another seed is refused, not silently mixed.
    config.write_text(LOCKED.replace("seed = 7", "seed = 8"))
    with pytest.raises(ConfigError, match=r"\[locked\] seed = 8.*'generate locked'"):
        from plans_py.reproduce.stages import check_run_dir
        from plans_py.reproduce.stages import stages as stage_list

        loaded = load_config(config)
        check_run_dir(loaded, run, stage_list(loaded, run))


@pytest.mark.parametrize("text, message", [
    ("[locked]\nnum_test = 5\n", r"\[locked\] seed: missing"),
    ("[locked]\nseed = 1\nnum_test = 0\n", r"\[locked\] num_test"),
    ("[locked]\nseed = 1\nnum_test = 5\nexclude = []\n", r"\[locked\] exclude"),
    ("[locked]\nseed = 1\nnum_test = 5\nexclude = [\"dev\"]\n", r"\[locked\] exclude"),
    ("[locked]\nseed = 1\nnum_test = 5\nsize = 3\n", r"\[locked\] unknown key 'size'"),
])
def test_bad_locked_tables_name_the_key(tmp_path, text, message):
    path = tmp_path / "c.toml"
    path.write_text(TINY + text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_a_locked_split_is_read_on_its_test_split_without_val_temperatures(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(LOCKED.replace("[infer]\n", "[infer]\nsplit = \"val\"\n"))
    with pytest.raises(ConfigError, match=r"\[infer\] split: expected 'test'"):
        load_config(path)
    path.write_text(LOCKED.replace("[infer]\n", "[infer]\ncalibrate = true\n"))
    with pytest.raises(ConfigError, match=r"\[infer\] calibrate"):
        load_config(path)
