"""`[train] sampling = "pairs"`: shuffled frame pairs from every demo of the training programs (neural/pairs.py)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from plans_py.data.dataset import Dataset, DatasetError
from plans_py.data.loader import IGNORE
from plans_py.neural import data as neural_data
from plans_py.neural.pairs import load_pairs
from plans_py.neural.train import TrainConfig, TrainConfigError, train


def test_every_pair_is_two_consecutive_stored_frames_with_the_action_between(tiny_dataset):
    pairs = load_pairs(tiny_dataset, "train", k=4, unseen=True)
    with Dataset(tiny_dataset) as dataset:
        records = [dataset.record(i) for i in dataset.split("train")]
    demos = [(r.seen, d) for r in records for d in range(4)]
    demos += [(r.unseen, d) for r in records for d in range(len(r.unseen))]
    assert pairs.demos == len(demos)
    assert len(pairs.frames) == sum(int(s.lengths[d]) for s, d in demos)
    assert len(pairs) == sum(int(s.lengths[d]) - 1 for s, d in demos)
    # Pair 0 is demo 0's first transition; the last pair ends the last demo.
    seen = records[0].seen
    assert np.array_equal(pairs.frames[pairs.first[0]], seen.states[0, 0])
    assert np.array_equal(pairs.frames[pairs.first[0] + 1], seen.states[0, 1])
    assert pairs.actions[0] == seen.actions[0, 0]
    assert pairs.last[-1] and pairs.last.sum() == len(demos)
    unseen = records[-1].unseen
    n = int(unseen.lengths[-1])
    assert np.array_equal(pairs.frames[-1], unseen.states[-1, n - 1])


def test_a_batch_makes_each_frame_a_perception_target_once_and_ends_with_the_end_token(tiny_dataset):
    pairs = load_pairs(tiny_dataset, "train", k=3, unseen=False)
    rows = np.arange(len(pairs))
    frames, lengths, actions, percepts = pairs.batch(rows)
    assert frames.shape == (len(pairs), 2, *pairs.shapes.frame) and frames.dtype == torch.float32
    assert (lengths == 2).all()
    assert torch.equal(actions[:, 0], torch.from_numpy(pairs.actions.astype(np.int64)))
    assert (actions[:, 1] == pairs.shapes.num_actions).all()
    # Over all pairs, every frame is a perception target exactly once.
    targeted = np.concatenate([pairs.first, pairs.first[pairs.last] + 1])
    assert sorted(targeted.tolist()) == list(range(len(pairs.frames)))
    assert (percepts[~torch.from_numpy(pairs.last), 1] == IGNORE).all()
    assert torch.equal(percepts[:, 0], torch.from_numpy(pairs.perceptions[pairs.first].astype(np.int64)))


def test_a_pair_set_larger_than_the_memory_limit_is_refused_with_its_size(tiny_dataset, monkeypatch):
    monkeypatch.setattr(neural_data, "IN_MEMORY_FRAMES_LIMIT", 1000)
    with pytest.raises(DatasetError, match=r"holds all \d+ frames of split 'train' in memory"):
        load_pairs(tiny_dataset, "train", k=2, unseen=False)


@pytest.mark.parametrize("changes, message", [
    ({"sampling": "frames"}, "sampling is 'frames'"),
    ({"sampling": "pairs", "arch": "plans"}, "trains a frame-aligned network"),
    ({"pairs_unseen": True}, "pairs_unseen = true needs sampling"),
])
def test_bad_sampling_settings_are_refused(changes, message):
    with pytest.raises(TrainConfigError, match=message):
        TrainConfig(**{"arch": "aligned", **changes})


def test_training_on_pairs_learns_resumes_to_the_same_weights_and_logs_pairs_per_second(tiny_dataset, tmp_path):
    config = TrainConfig(arch="aligned", sampling="pairs", pairs_unseen=True, steps=6, batch_size=64, k=4,
                         checkpoint_every=3, log_every=3, eval_every=6, eval_programs=5)
    train(tiny_dataset, tmp_path / "whole", config)
    train(tiny_dataset, tmp_path / "resumed", config.replace(steps=3))
    train(tiny_dataset, tmp_path / "resumed", config)
    whole = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)["model"]
    resumed = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=True)["model"]
    assert all(torch.equal(whole[key], resumed[key]) for key in whole)
    with (tmp_path / "whole" / "metrics.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [row["step"] for row in rows] == ["3", "6"] and rows[-1]["val_exact_demo"] != ""
    with pytest.raises(Exception, match="sampling='pairs', not 'programs'"):
        train(tiny_dataset, tmp_path / "whole", config.replace(steps=8, sampling="programs", pairs_unseen=False))


def test_a_weight_average_resumes_exactly_and_is_what_inference_reads(tiny_dataset, tmp_path):
    from plans_py.neural.average import decay_at
    from plans_py.neural.checkpoint import load_checkpoint
    from plans_py.neural.infer import model_from_checkpoint

    config = TrainConfig(arch="aligned", ema=0.9, steps=6, batch_size=4, k=3, checkpoint_every=3, log_every=3,
                         eval_every=3, eval_programs=3)
    train(tiny_dataset, tmp_path / "whole", config)
    train(tiny_dataset, tmp_path / "resumed", config.replace(steps=3))
    train(tiny_dataset, tmp_path / "resumed", config)
    whole, resumed = load_checkpoint(tmp_path / "whole"), load_checkpoint(tmp_path / "resumed")
    assert set(whole["ema"]) < set(whole["model"]) and all(torch.equal(whole["ema"][k], resumed["ema"][k])
                                                           for k in whole["ema"])
    weight = next(k for k in whole["ema"] if k.endswith("weight"))
    assert not torch.equal(whole["ema"][weight], whole["model"][weight])
    read = model_from_checkpoint(tmp_path / "whole" / "checkpoint.pt", whole, torch.device("cpu")).state_dict()
    assert torch.equal(read[weight], whole["ema"][weight])
    assert decay_at(0.9, 0) == pytest.approx(0.1) and decay_at(0.9, 1000) == 0.9
    with pytest.raises(TrainConfigError, match=r"ema must be within \[0, 1\)"):
        TrainConfig(ema=1.0)


def test_balanced_class_weights_give_each_class_half_of_a_primitive_and_the_loss_follows_them():
    from plans_py.neural.balance import class_weights
    from plans_py.neural.model import perception_loss

    targets = np.array([[1, 0], [1, 0], [1, 1], [0, 1], [IGNORE, IGNORE]], dtype=np.int8)
    weights = class_weights(targets, 2)
    assert weights[0].tolist() == pytest.approx([4 / 2, 4 / 6])  # one false, three true
    assert weights[1].tolist() == pytest.approx([1.0, 1.0])
    counts = np.array([[1, 3], [2, 2]])
    assert (weights * counts).sum(axis=1).tolist() == pytest.approx([4, 4])
    assert class_weights(np.ones((3, 1), dtype=np.int8), 1).tolist() == [[1.0, 1.0]]  # no false token
    logits = torch.randn(1, 5, 2, 2)
    tensor = torch.from_numpy(targets.astype(np.int64))[None]
    plain, _ = perception_loss(logits, tensor)
    unit, _ = perception_loss(logits, tensor, torch.ones(2, 2))
    assert torch.allclose(plain, unit)
    balanced, _ = perception_loss(logits, tensor, torch.from_numpy(weights))
    assert not torch.allclose(plain, balanced)


def test_training_with_balanced_perceptions_runs_and_is_a_setting_of_the_run(tiny_dataset, tmp_path):
    config = TrainConfig(arch="aligned", balance_perceptions=True, steps=2, batch_size=4, k=3, log_every=2,
                         eval_every=2, eval_programs=3)
    logged = []
    row = train(tiny_dataset, tmp_path / "run", config, log=logged.append)
    assert any(line.startswith("perception class weights") for line in logged) and float(row["loss"]) > 0
    with pytest.raises(Exception, match="balance_perceptions=True, not False"):
        train(tiny_dataset, tmp_path / "run", config.replace(steps=3, balance_perceptions=False))


@pytest.mark.parametrize("line, message", [("ema = 1.0", r"ema must be within \[0, 1\)"),
                                           ("ema = -0.1", "ema"), ('sampling = "frames"', "sampling"),
                                           ("balance_perceptions = 1", "balance_perceptions"),
                                           ('pairs_unseen = "yes"', "pairs_unseen")])
def test_the_train_table_refuses_bad_values_of_the_new_keys(tmp_path, line, message):
    from plans_py.neural.train import read_config

    path = tmp_path / "c.toml"
    path.write_text(f'[train]\narch = "aligned"\n{line}\n')
    with pytest.raises(TrainConfigError, match=message):
        read_config(path)
    path.write_text('[train]\narch = "aligned"\nema = 0.995\nbalance_perceptions = true\nsampling = "pairs"\n'
                    "pairs_unseen = true\n")
    config = read_config(path)
    assert (config.ema, config.balance_perceptions, config.sampling, config.pairs_unseen) == (0.995, True, "pairs",
                                                                                             True)
