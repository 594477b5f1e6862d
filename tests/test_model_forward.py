"""The networks' `forward(frames, lengths, targets=None) -> (logits, losses)`: what training calls."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_dataset import generate_dataset
from plans_py.neural.data import load_split
from plans_py.neural.model import Logits, Targets, build_model
from plans_py.neural.train import TrainConfig, train, training_batch, training_step


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("karel")
    generate_dataset(out, KarelDatasetConfig(num_train=8, num_test=2, num_val=2))
    return out


def setup(dataset: Path, arch: str):
    config = TrainConfig(arch=arch, steps=1, batch_size=2, k=2, seed=3, augment="dihedral")
    split = load_split(dataset, "train", k=config.k)
    torch.manual_seed(config.seed)
    model = build_model(arch, split.shapes)
    model.train()
    return config, split, model, torch.optim.Adam(model.parameters(), lr=config.lr)


@pytest.mark.parametrize("arch", ["plans", "aligned", "paired"])
def test_forward_with_targets_gives_the_loss_training_uses(dataset, arch):
    config, split, model, optimizer = setup(dataset, arch)
    before = copy.deepcopy(model)  # the weights and batch-norm statistics the step starts from
    frames, lengths, targets = training_batch(config, split, 0, torch.device("cpu"))
    logits, expected = before(frames, lengths, targets)
    losses = training_step(model, optimizer, config, split, 0, torch.device("cpu"))
    assert isinstance(logits, Logits) and expected is not None
    assert torch.equal(losses.total, expected.total) and torch.equal(losses.action, expected.action)
    # The old entry point is the same computation.
    assert torch.equal(copy.deepcopy(before).losses(frames, lengths, targets.actions, targets.perceptions).total,
                       expected.total)


@pytest.mark.parametrize("arch", ["plans", "aligned"])
def test_forward_without_targets_gives_the_logits_decode_reads(dataset, arch):
    _, split, model, _ = setup(dataset, arch)
    model.eval()
    frames, lengths, targets = training_batch(TrainConfig(arch=arch, batch_size=2, k=2), split, 0, torch.device("cpu"))
    with torch.no_grad():
        logits, losses = model(frames, lengths)
    assert losses is None
    prediction = model.decode(frames, lengths)
    steps = int(lengths.max())
    actions = logits.actions.argmax(-1)[:, : steps - 1]
    assert torch.equal(actions, prediction.actions[:, : steps - 1])
    inside = torch.arange(steps)[None, :] < lengths[:, None]
    perceptions = logits.perceptions.argmax(-1)[:, :steps].bool() & inside[..., None]
    assert torch.equal(perceptions, prediction.perceptions[:, :steps] & inside[..., None])


def test_a_forward_hook_fires_during_a_training_step(dataset):
    config, split, model, optimizer = setup(dataset, "aligned")
    seen = []
    model.register_forward_hook(lambda module, inputs, output: seen.append(output[1].total.detach()))
    losses = training_step(model, optimizer, config, split, 0, torch.device("cpu"))
    assert len(seen) == 1 and torch.equal(seen[0], losses.total.detach())


def test_train_runs_through_the_model_call(dataset, tmp_path, monkeypatch):
    """`train` calls the model (so hooks and wrappers apply), not a method that bypasses `__call__`."""
    calls = []
    original = torch.nn.Module.__call__

    def counting(self, *args, **kwargs):
        if getattr(self, "arch", None) == "aligned" and len(args) == 3 and isinstance(args[2], Targets):
            calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(torch.nn.Module, "__call__", counting)
    train(dataset, tmp_path / "run", TrainConfig(arch="aligned", steps=2, batch_size=2, k=2, eval_programs=2))
    assert len(calls) == 2
