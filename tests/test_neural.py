"""Spec-inference networks: training, resume, inference into specs.h5, bad input."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from plans_py.data.dataset import DatasetError
from plans_py.formats.specs import Specs
from plans_py.neural.checkpoint import CheckpointError, check_compatible, kept_steps, load_checkpoint
from plans_py.neural.data import Shapes, load_split
from plans_py.neural.infer import demo_specs, infer_specs
from plans_py.neural.metrics import calibration_counts, exact_demos
from plans_py.neural.model import Prediction, build_model
from plans_py.neural.train import (
    TrainConfig,
    TrainConfigError,
    keep_steps,
    lr_at,
    read_config,
    to_device,
    train,
)

ROOT = Path(__file__).resolve().parents[1]
K = 3


@pytest.fixture(scope="module")
def dataset(karel_dataset) -> Path:
    return karel_dataset(24, 4, 4)


def tiny(arch: str, steps: int, **changes) -> TrainConfig:
    settings = dict(arch=arch, steps=steps, batch_size=4, k=K, checkpoint_every=steps, log_every=5,
                    eval_every=10, eval_programs=4, seed=1)
    settings.update(changes)
    return TrainConfig(**settings)


def metric_rows(run: Path) -> list[dict]:
    with (run / "metrics.csv").open() as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("arch,steps", [("aligned", 30), ("plans", 10), ("paired", 30)])
def test_loss_falls(dataset, tmp_path, arch, steps):
    train(dataset, tmp_path / "run", tiny(arch, steps, log_every=2 if arch == "plans" else 5))
    rows = metric_rows(tmp_path / "run")
    assert float(rows[-1]["loss"]) < float(rows[0]["loss"])
    assert rows[-1]["val_exact_demo"] != ""  # the final row always carries the greedy validation


@pytest.mark.parametrize("options", [{}, {"augment": "dihedral", "lr_decay_start": 0.25}])
def test_resume_continues_with_same_weights(dataset, tmp_path, options):
    whole = tmp_path / "whole"
    train(dataset, whole, tiny("aligned", 8, checkpoint_every=4, **options))
    parts = tmp_path / "parts"

    def interrupt(step, total, row):
        if step == 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(dataset, parts, tiny("aligned", 8, checkpoint_every=4, **options), progress=interrupt)
    assert load_checkpoint(parts)["step"] == 4
    train(dataset, parts, tiny("aligned", 8, checkpoint_every=4, **options))  # the same command: resumes at 4
    a, b = load_checkpoint(whole), load_checkpoint(parts)
    assert a["step"] == b["step"] == 8
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name
    assert [r["step"] for r in metric_rows(parts)] == [r["step"] for r in metric_rows(whole)]


def test_kept_checkpoints_are_the_same_after_a_resume(dataset, tmp_path):
    config = tiny("aligned", 8, checkpoint_every=4, keep_checkpoints=[0.25, 0.5, 1.0])
    assert keep_steps(config) == (2, 4, 8)
    whole = tmp_path / "whole"
    train(dataset, whole, config)
    assert kept_steps(whole) == [2, 4, 8]
    parts = tmp_path / "parts"

    def interrupt(step, total, row):
        if step == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(dataset, parts, config, progress=interrupt)
    # Step 2 is no multiple of checkpoint_every, but a kept step is always checkpointed.
    assert kept_steps(parts) == [2] and load_checkpoint(parts)["step"] == 2
    train(dataset, parts, config)
    assert kept_steps(parts) == [2, 4, 8]
    for step in (2, 4, 8):
        a, b = load_checkpoint(whole, step=step), load_checkpoint(parts, step=step)
        assert a["step"] == b["step"] == step
        for name, tensor in a["model"].items():
            assert torch.equal(tensor, b["model"][name]), (step, name)
    early, final = load_checkpoint(whole, step=2)["model"], load_checkpoint(whole)["model"]
    assert any(not torch.equal(early[n], final[n]) for n in final)  # a copy of its step, not of the end
    with pytest.raises(CheckpointError, match="kept steps: 2, 4, 8"):
        load_checkpoint(whole, step=3)
    summary = infer_specs(dataset, whole, tmp_path / "early.h5", k=2, step=2)
    assert summary["checkpoint_step"] == 2


@pytest.mark.parametrize("fractions", [[0.0], [1.5], ["half"], [True]])
def test_keep_checkpoints_must_be_fractions(fractions):
    with pytest.raises(TrainConfigError, match="keep_checkpoints"):
        tiny("aligned", 8, keep_checkpoints=fractions)


def test_resume_refuses_another_architecture(dataset, tmp_path):
    train(dataset, tmp_path / "run", tiny("aligned", 2))
    with pytest.raises(CheckpointError, match="arch"):
        train(dataset, tmp_path / "run", tiny("plans", 4))


def test_padded_frames_do_not_change_anything(dataset):
    split = load_split(dataset, "train", k=K, limit=4)
    frames, lengths, actions, percepts = to_device(split, np.arange(4), torch.device("cpu"))
    noisy = frames.clone()
    pad = torch.arange(frames.shape[1])[None, :] >= lengths[:, None]
    noisy[pad] = torch.rand_like(noisy[pad])
    for arch in ("plans", "aligned", "paired"):
        torch.manual_seed(0)
        model = build_model(arch, split.shapes).train()  # batch statistics: padding must stay out of them
        clean_loss = model.losses(frames, lengths, actions, percepts).total
        noisy_loss = model.losses(noisy, lengths, actions, percepts).total
        assert torch.allclose(clean_loss, noisy_loss), arch



@pytest.mark.parametrize("arch", ["aligned", "paired"])
def test_aligned_decodes_each_demo_as_it_would_alone(dataset, arch):
    """The aligned heads run on packed real frames: a demo's outputs must not depend on its batch."""
    split = load_split(dataset, "train", k=K, limit=4)
    frames, lengths, _, _ = to_device(split, np.arange(4), torch.device("cpu"))
    torch.manual_seed(0)
    model = build_model(arch, split.shapes).eval()
    batch = model.decode(frames, lengths)
    assert len(set(lengths.tolist())) > 1  # the batch is padded for some demo
    for i in range(len(lengths)):
        alone = model.decode(frames[i : i + 1, : lengths[i]], lengths[i : i + 1])
        n = int(lengths[i])
        assert torch.equal(alone.actions[0], batch.actions[i])
        assert torch.allclose(alone.action_conf[0], batch.action_conf[i], atol=1e-5)
        assert torch.equal(alone.perceptions[0, :n], batch.perceptions[i, :n])
        assert torch.allclose(alone.perception_conf[0], batch.perception_conf[i], atol=1e-5)

def ground_truth_prediction(split, rows) -> tuple[Prediction, tuple]:
    frames, lengths, actions, percepts = to_device(split, rows, torch.device("cpu"))
    n = lengths - 1
    return Prediction(
        actions=actions.clamp(min=0), action_conf=torch.ones(actions.shape), num_actions=n,
        perceptions=percepts.clamp(min=0).bool(), perception_conf=torch.ones(percepts.shape),
    ), (lengths, actions, percepts)


def test_calibration_counts_the_specs_tokens_by_confidence(dataset):
    split = load_split(dataset, "val", k=K)
    prediction, (lengths, actions, percepts) = ground_truth_prediction(split, np.arange(2))
    n = (lengths - 1).tolist()
    total_actions, total_states = sum(n), sum(length for length in lengths.tolist())
    exact = calibration_counts(prediction, lengths, actions, percepts)
    assert sum(exact["action"]["tokens"]) == exact["action"]["tokens"][-1] == total_actions
    assert exact["action"]["correct"] == exact["action"]["tokens"]
    assert sum(exact["perception"]["tokens"]) == total_states * percepts.shape[-1]
    # One wrong action at confidence 0.55, and demo 1 ends one step late (a token past the true end).
    prediction.actions[0, 0] = (prediction.actions[0, 0] + 1) % 5
    prediction.action_conf[0, 0] = 0.55
    prediction.num_actions[1] += 1
    counts = calibration_counts(prediction, lengths, actions, percepts)["action"]
    assert counts["tokens"][1] == 1 and counts["correct"][1] == 0  # bin [0.5, 0.6)
    assert sum(counts["tokens"]) == total_actions + 1
    assert sum(counts["tokens"]) - sum(counts["correct"]) == 2


def test_exactness_of_predictions(dataset):
    split = load_split(dataset, "val", k=K)
    prediction, (lengths, actions, percepts) = ground_truth_prediction(split, np.arange(2))
    assert exact_demos(prediction, lengths, actions, percepts).all()
    prediction.perceptions[0, int(lengths[0]) - 1, 2] ^= True  # the final state counts too
    prediction.num_actions[1] += 1  # ending one step late is wrong
    assert exact_demos(prediction, lengths, actions, percepts).tolist() == [False, False] + [True] * (2 * K - 2)


def test_demo_without_end_token_is_dropped(dataset):
    split = load_split(dataset, "val", k=K)
    prediction, _ = ground_truth_prediction(split, np.arange(1))
    prediction.num_actions[1] = -1
    demos, dropped = demo_specs(prediction, 0, K)
    assert dropped == 1 and [d.demo_index for d in demos] == [0, 2]
    assert len(demos[0].actions) + 1 == len(demos[0].perceptions) == int(split.lengths[0, 0])


@pytest.mark.parametrize("arch", ["aligned", "plans"])
def test_infer_writes_specs(dataset, tmp_path, arch):
    run = tmp_path / "run"
    train(dataset, run, tiny(arch, 2))
    seen = []
    summary = infer_specs(dataset, run, tmp_path / "specs.h5", split="test", k=2, batch_size=3,
                          progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (4, 4)
    assert summary["programs"] == 4 and summary["demos"] == 8
    with Specs(tmp_path / "specs.h5") as specs:
        assert specs.source == f"network:{arch}" and specs.k == 2 and len(specs) == 4
        programs = list(specs)
    assert sum(p.dropped for p in programs) == summary["dropped_demos"]
    for program in programs:
        assert len(program.demos) + program.dropped == 2
        for demo in program.demos:
            assert ((demo.action_conf > 0) & (demo.action_conf <= 1)).all()
            assert ((demo.perception_conf >= 0.5) & (demo.perception_conf <= 1)).all()  # 2-way softmax
    if arch == "aligned":  # the end follows from the frame count: never dropped
        assert summary["dropped_demos"] == 0
    # The calibration counts exactly the tokens that reached the specs.
    calibration = summary["calibration"]
    assert sum(calibration["action"]["tokens"]) == sum(len(d.actions) for p in programs for d in p.demos)
    assert sum(calibration["perception"]["tokens"]) == sum(d.perceptions.size for p in programs for d in p.demos)


def test_bad_inputs_raise_clear_errors(dataset, tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint"):
        infer_specs(dataset, tmp_path / "empty", tmp_path / "specs.h5")
    train(dataset, tmp_path / "run", tiny("aligned", 1))
    state = load_checkpoint(tmp_path / "run")
    other = Shapes.from_dict({**state["shapes"], "frame": (80, 80, 3), "env": "vizdoom"})
    with pytest.raises(CheckpointError, match="env"):
        check_compatible(tmp_path / "run", state, other)
    state["model"]["perception_head.0.weight"] = torch.zeros(3, 3)  # e.g. a checkpoint of another code version
    torch.save(state, tmp_path / "run" / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="does not fit"):
        infer_specs(dataset, tmp_path / "run", tmp_path / "specs.h5")
    broken = tmp_path / "broken"
    shutil.copytree(dataset, broken)
    with h5py.File(broken / "data.hdf5", "a") as f:
        for program_id in f:
            if program_id != "data_info":
                del f[program_id]["per"]
    with pytest.raises(DatasetError, match="'per' is missing"):
        load_split(broken, "test")


def test_cli_shows_one_line(dataset, tmp_path):
    result = subprocess.run(
        [sys.executable, "-c", "from plans_py.cli import main; main()", "train", str(dataset), "--out",
         str(tmp_path / "run"), "--device", "cuda:7" if torch.cuda.is_available() else "cuda", "--steps", "1"],
        capture_output=True, text=True, env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"},
    )
    if torch.cuda.is_available():
        pytest.skip("this check needs a machine without CUDA")
    assert result.returncode == 1
    assert result.stderr.strip().splitlines()[-1].startswith("Error: device 'cuda'")
    assert "Traceback" not in result.stderr


def test_configs_read_only_the_train_table(tmp_path):
    quick = read_config(ROOT / "configs" / "karel-quick.toml")
    paper = read_config(ROOT / "configs" / "karel-paper.toml")
    assert quick.arch == "aligned" and paper == TrainConfig(log_every=100, device="cuda")
    for name in ("vizdoom-paper.toml", "vizdoom-ifelse-paper.toml"):
        config = read_config(ROOT / "configs" / name)
        assert (config.k, config.batch_size) == (25, 8)
    bad = tmp_path / "bad.toml"
    bad.write_text("[solve]\nbackend = 'z3'\n[train]\nstep = 3\n")
    with pytest.raises(TrainConfigError, match="unknown key 'step'"):
        read_config(bad)


def test_learning_rate_is_constant_then_falls_linearly_to_zero():
    constant = TrainConfig(steps=100, lr=2e-3)
    assert {lr_at(constant, step) for step in range(100)} == {2e-3}
    late = TrainConfig(steps=100, lr=1.0, lr_decay_start=0.8)
    rates = [lr_at(late, step) for step in range(100)]
    assert rates[:81] == [1.0] * 81 and rates[90] == pytest.approx(0.5) and rates[99] == pytest.approx(0.05)
    assert all(a > b for a, b in zip(rates[80:], rates[81:], strict=False))
    with pytest.raises(TrainConfigError, match="lr_decay_start"):
        TrainConfig(lr_decay_start=1.5)


def test_a_split_too_large_for_memory_is_read_per_batch(dataset, tmp_path, monkeypatch):
    whole = load_split(dataset, "train", k=K)
    lazy = load_split(dataset, "train", k=K, lazy=True)
    assert not isinstance(lazy.states, np.ndarray)
    rows = np.array([5, 0, 17, 5])
    assert np.array_equal(lazy.frames(rows), whole.frames(rows))
    for name in ("lengths", "action_targets", "perception_targets"):
        assert np.array_equal(getattr(lazy, name), getattr(whole, name)), name
    # Training picks the lazy reader by itself when the frames exceed the limit, with the same result.
    monkeypatch.setattr("plans_py.neural.data.IN_MEMORY_FRAMES_LIMIT", 1000)
    assert not isinstance(load_split(dataset, "train", k=K).states, np.ndarray)
    train(dataset, tmp_path / "lazy", tiny("aligned", 4))
    monkeypatch.setattr("plans_py.neural.data.IN_MEMORY_FRAMES_LIMIT", 2**40)
    train(dataset, tmp_path / "memory", tiny("aligned", 4))
    a, b = load_checkpoint(tmp_path / "lazy"), load_checkpoint(tmp_path / "memory")
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name


def test_frames_limit_is_half_the_available_memory_unless_fixed(tmp_path, monkeypatch):
    from plans_py.neural import data

    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:       24000000 kB\nMemAvailable:   20000000 kB\n")
    assert data.frames_limit(meminfo) == 20000000 * 1024 // 2
    assert data.frames_limit(tmp_path / "absent") == data.FALLBACK_FRAMES_LIMIT
    monkeypatch.setattr("plans_py.neural.data.IN_MEMORY_FRAMES_LIMIT", 1000)
    assert data.frames_limit(meminfo) == 1000
