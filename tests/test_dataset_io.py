"""Writing, reading and validating demo2program-layout datasets; resumption; parallel mode."""

import json

import h5py
import numpy as np
import pytest

from plans_py.data import karel_dataset
from plans_py.data.dataset import ID_FILE, Dataset, DatasetError, split_ids
from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_dataset import generate_dataset
from plans_py.data.loader import IGNORE, make_example
from plans_py.data.shards import GenerationMismatch
from plans_py.dsl.semantics import consistent
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import KAREL
from plans_py.envs.karel import from_tensor

SMALL = KarelDatasetConfig(num_train=24, num_test=8, num_val=8)


def test_layout_matches_demo2program(tiny_dataset, stream_prefix):
    with h5py.File(tiny_dataset / "data.hdf5", "r") as f:
        ids = (tiny_dataset / "id.txt").read_text().split()
        assert ids[:3] == [p.id for p in stream_prefix(3)]
        group = f[ids[1]]
        expected = {"program": np.int8, "s_h": bool, "s_h_len": np.int16, "a_h": np.int8, "a_h_len": np.int16,
                    "per": bool, "test_s_h": bool, "test_s_h_len": np.int16, "test_a_h": np.int8,
                    "test_a_h_len": np.int16, "test_per": bool}
        assert {name: group[name].dtype for name in group} == {k: np.dtype(v) for k, v in expected.items()}
        assert group["s_h"].shape == (10, 10, 8, 8, 16)
        assert group["a_h"].shape == (10, 9) and group["per"].shape == (10, 10, 5)
        assert group["test_s_h"].shape == (5, 10, 8, 8, 16)
        assert (group["a_h_len"][()] == group["s_h_len"][()] - 1).all()
        info = {k: v[()] for k, v in f["data_info"].items()}
        assert info["num_program_tokens"] == 50 and info["num_action_tokens"] == 5
        assert info["num_demo_per_program"] == 10 and info["num_test_demo_per_program"] == 5
        assert (info["num_train"], info["num_test"], info["num_val"]) == (40, 10, 10)
        assert info["dsl_type"] == b"prob"


def test_reader_round_trips_the_generator(tiny_dataset, stream_prefix):
    with Dataset(tiny_dataset) as dataset:
        assert dataset.env == "karel" and len(dataset.ids) == 60
        for generated in stream_prefix(60):
            record = dataset.record(generated.id)
            program = parse(record.program.tolist(), KAREL)
            assert " ".join(generated.code.split()) == " ".join(
                KAREL.tokens[t] for t in record.program.tolist())
            for demos, stored in ((generated.seen, record.seen), (generated.unseen, record.unseen)):
                for i, demo in enumerate(demos):
                    assert stored.demo_actions(i) == list(demo.actions)
                    assert from_tensor(stored.states[i, 0]) == demo.initial
                    assert not stored.states[i, demo.num_states:].any()  # zero padding after the end
                    assert consistent(program, KAREL, stored.demo_actions(i), stored.demo_perceptions(i))


def test_splits_follow_dataset_karel():
    ids = [f"id{i}" for i in range(20)]
    splits = split_ids(ids, 10, 5, 5)
    rng = np.random.RandomState(123)
    train, test, val = ids[:10], ids[10:15], ids[15:]
    for block in (train, test, val):
        rng.shuffle(block)
    assert splits == {"train": train, "test": test, "val": val}


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_bad_datasets_fail_with_group_and_field(tiny_dataset, tmp_path):
    broken = _copy(tiny_dataset, tmp_path / "broken")
    with h5py.File(broken / "data.hdf5", "r+") as f:
        first = (broken / "id.txt").read_text().split()[0]
        del f[first]["per"]
        f[(broken / "id.txt").read_text().split()[1]]["s_h_len"][...] = 99
    with Dataset(broken) as dataset, pytest.raises(DatasetError, match=rf"group '{first}': field 'per' is missing"):
        dataset.record(first)
    vocab = _copy(tiny_dataset, tmp_path / "vocab")
    with h5py.File(vocab / "data.hdf5", "r+") as f:
        del f["data_info"]["num_program_tokens"]
        f["data_info"]["num_program_tokens"] = 51
    with pytest.raises(DatasetError, match="num_program_tokens is 51"):
        Dataset(vocab)
    with pytest.raises(DatasetError, match="missing"):
        Dataset(tmp_path)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "data.hdf5").write_text("not hdf5")
    (tmp_path / "x" / "id.txt").write_text("a\n")
    with pytest.raises(DatasetError, match="not a readable HDF5"):
        Dataset(tmp_path / "x")


def test_reader_tolerates_original_dtypes(tiny_dataset, tmp_path):
    """The original stores `per` as float64 when padded, and scalars may come back as bytes."""
    copy = _copy(tiny_dataset, tmp_path / "orig")
    first = (copy / "id.txt").read_text().split()[0]
    with h5py.File(copy / "data.hdf5", "r+") as f:
        per = f[first]["per"][()].astype(np.float64)
        del f[first]["per"]
        f[first]["per"] = per
    with Dataset(copy) as dataset:
        assert dataset.record(first).seen.perceptions.dtype == bool


def test_interrupted_generation_resumes_to_identical_files(tmp_path, monkeypatch):
    monkeypatch.setattr(karel_dataset, "SHARD_SIZE", 10)
    whole = tmp_path / "whole"
    generate_dataset(whole, SMALL)

    class Stop(Exception):
        pass

    def interrupt(done):
        if done >= 20:
            raise Stop

    resumed = tmp_path / "resumed"
    with pytest.raises(Stop):
        generate_dataset(resumed, SMALL, progress=interrupt)
    checkpoint = json.loads((resumed / ".partial" / "checkpoint.json").read_text())
    assert checkpoint["programs"] == 20 and not (resumed / "data.hdf5").exists()
    generate_dataset(resumed, SMALL)
    assert (resumed / "id.txt").read_text() == (whole / "id.txt").read_text()
    assert not (resumed / ".partial").exists()
    with Dataset(whole) as a, Dataset(resumed) as b:
        for program_id in a.ids:
            ra, rb = a.record(program_id), b.record(program_id)
            assert np.array_equal(ra.seen.states, rb.seen.states)
            assert np.array_equal(ra.unseen.actions, rb.unseen.actions)
    # A finished directory is left alone; other settings are refused with a clear message.
    generate_dataset(resumed, SMALL)
    with pytest.raises(GenerationMismatch, match="other settings"):
        generate_dataset(resumed, KarelDatasetConfig(num_train=24, num_test=8, num_val=8, seed=5))


def test_partial_run_with_other_settings_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(karel_dataset, "SHARD_SIZE", 10)

    def interrupt(done):
        if done >= 10:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(tmp_path / "d", SMALL, progress=interrupt)
    with pytest.raises(GenerationMismatch, match="seed: 123 -> 7"):
        generate_dataset(tmp_path / "d", KarelDatasetConfig(num_train=24, num_test=8, num_val=8, seed=7))


def test_parallel_mode_gives_distinct_valid_programs(tmp_path, monkeypatch):
    monkeypatch.setattr(karel_dataset, "PARALLEL_SHARD_CANDIDATES", 20)
    out = tmp_path / "par"
    generate_dataset(out, SMALL, workers=2)
    with Dataset(out) as dataset:
        codes = [tuple(dataset.program_tokens(i)) for i in dataset.ids]
        assert len(codes) == 40 and len(set(codes)) == 40
        record = dataset.record(dataset.ids[-1])
        program = parse(record.program.tolist(), KAREL)
        assert consistent(program, KAREL, record.seen.demo_actions(0), record.seen.demo_perceptions(0))



def test_parallel_mode_does_not_depend_on_the_number_of_workers_nor_on_interruptions(tmp_path, monkeypatch):
    monkeypatch.setattr(karel_dataset, "PARALLEL_SHARD_CANDIDATES", 20)
    generate_dataset(tmp_path / "two", SMALL, workers=2)
    generate_dataset(tmp_path / "one", SMALL, workers=1, independent_shards=True)
    assert (tmp_path / "one" / ID_FILE).read_text() == (tmp_path / "two" / ID_FILE).read_text()

    def interrupt(done):
        if done >= 15:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(tmp_path / "resumed", SMALL, workers=2, progress=interrupt)
    assert json.loads((tmp_path / "resumed" / ".partial" / "checkpoint.json").read_text())["shards"]
    generate_dataset(tmp_path / "resumed", SMALL, workers=2)
    assert (tmp_path / "resumed" / ID_FILE).read_text() == (tmp_path / "two" / ID_FILE).read_text()
    with Dataset(tmp_path / "one") as one, Dataset(tmp_path / "two") as two:
        for program_id in one.ids[::7]:
            assert np.array_equal(one.record(program_id).seen.states, two.record(program_id).seen.states)

def test_training_example_puts_the_end_token_at_each_demos_own_length(tiny_dataset):
    with Dataset(tiny_dataset) as dataset:
        record = dataset.record(dataset.ids[1])  # seen demo lengths 9, 10, 9, 8, ...
        example = make_example(record, k=10, max_len=dataset.max_demo_length, num_actions=5)
    assert example.states.shape == (10, 20, 8, 8, 16)
    for i, n_states in enumerate(record.seen.lengths):
        n = int(n_states) - 1
        assert example.action_targets[i, :n].tolist() == record.seen.demo_actions(i)
        assert example.action_targets[i, n] == 5  # <e> right after the demo's own last action
        assert (example.action_targets[i, n + 1:] == IGNORE).all()
        assert (example.perception_targets[i, n_states:] == IGNORE).all()
        assert not example.states[i, n_states:].any()
