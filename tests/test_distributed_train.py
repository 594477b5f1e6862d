"""Issue 12: training under torchrun (neural/distributed.py) gives single-process training's weights.

The pieces are checked in one process (the shares of a batch, the weights of the shares' losses for
every architecture, whole-batch batch norm); then torchrun runs 2 CPU processes (gloo) for a few steps
and its checkpoint is compared with the single-process one.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.distributed as dist

from plans_py.neural.checkpoint import load_checkpoint
from plans_py.neural.data import load_split
from plans_py.neural.distributed import DistributedError, GlobalBatchNorm2d, Rank, global_batch_norm, positions
from plans_py.neural.model import ARCHITECTURES, build_model
from plans_py.neural.train import TrainConfig, train, train_table_values, training_batch
from plans_py.runtime.config_values import ConfigValueError, Table

SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.fixture(scope="module")
def split(tiny_dataset):
    return load_split(tiny_dataset, "train", k=2)


@pytest.mark.parametrize("augment", ["none", "dihedral"])
@pytest.mark.parametrize("world_size", [2, 3])
def test_the_ranks_shares_make_up_the_whole_batch(split, augment, world_size):
    config = TrainConfig(batch_size=5, k=2, augment=augment)  # 5 programs: shares of 3 + 2, or 2 + 2 + 1
    device = torch.device("cpu")
    for step in (0, 7):
        whole = training_batch(config, split, step, device)
        shares = [training_batch(config, split, step, device, Rank(r, world_size)) for r in range(world_size)]
        for name, expected in (("frames", whole[0]), ("lengths", whole[1]), ("actions", whole[2].actions),
                               ("perceptions", whole[2].perceptions)):
            parts = [share[0] if name == "frames" else share[1] if name == "lengths" else
                     getattr(share[2], name) for share in shares]
            assert torch.equal(torch.cat(parts), expected), name


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_the_shares_losses_weighted_by_their_positions_add_up_to_the_batch_loss(split, arch):
    """What each rank backpropagates: its share's mean losses weighted by its part of the positions."""
    config = TrainConfig(arch=arch, batch_size=5, k=2)
    torch.manual_seed(0)
    model = build_model(arch, split.shapes).eval()  # batch norm from running statistics: demos independent
    device = torch.device("cpu")
    frames, lengths, targets = training_batch(config, split, 3, device)
    with torch.no_grad():
        whole = model(frames, lengths, targets)[1]
        shares = [training_batch(config, split, 3, device, Rank(r, 2)) for r in range(2)]
        counts = [positions(arch, share[2]) for share in shares]
        total = counts[0] + counts[1]
        assert torch.equal(total, positions(arch, targets))
        action = perception = 0.0
        for (frames, lengths, targets), count in zip(shares, counts, strict=True):
            losses = model(frames, lengths, targets)[1]
            action = action + losses.action * count[0] / total[0]
            perception = perception + losses.perception * count[1] / total[1]
    torch.testing.assert_close(action, whole.action)
    torch.testing.assert_close(perception, whole.perception)


def test_global_batch_norm_on_one_rank_is_batch_norm(tmp_path):
    dist.init_process_group("gloo", store=dist.HashStore(), rank=0, world_size=1)
    try:
        torch.manual_seed(0)
        plain = torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3), torch.nn.BatchNorm2d(4, eps=1e-3, momentum=0.1))
        synced = global_batch_norm(torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3),
                                                       torch.nn.BatchNorm2d(4, eps=1e-3, momentum=0.1)))
        synced.load_state_dict(plain.state_dict())
        assert isinstance(synced[1], GlobalBatchNorm2d)
        for _ in range(2):
            x, projection = torch.randn(5, 3, 6, 6), torch.randn(5, 4, 4, 4)
            for model in (plain, synced):
                model.zero_grad()
                (model(x) * projection).sum().backward()
            torch.testing.assert_close(synced(x), plain(x))
            for a, b in zip(synced.parameters(), plain.parameters(), strict=True):
                # The same sums in another order (torch's batch norm kernel is one pass, ours two).
                torch.testing.assert_close(a.grad, b.grad, rtol=1e-4, atol=1e-5)
        for key, value in plain.state_dict().items():
            torch.testing.assert_close(synced.state_dict()[key], value)
        synced.eval()
        plain.eval()
        torch.testing.assert_close(synced(x), plain(x))
    finally:
        dist.destroy_process_group()


def test_settings_torchrun_cannot_train_are_refused_naming_them():
    with pytest.raises(DistributedError, match="batch_size 3 is smaller than the 4 processes"):
        Rank(0, 4).programs(3)
    assert [Rank(r, 3).programs(8) for r in range(3)] == [slice(0, 3), slice(3, 6), slice(6, 8)]
    with pytest.raises(DistributedError, match="give device 'cuda'"):
        Rank(1, 2, local_rank=1).device("cuda:0")
    assert Rank(1, 2, local_rank=1).device("cuda") == "cuda:1"
    table = Table(Path("c.toml"), "train", {"nproc_per_node": 0})
    with pytest.raises(ConfigValueError, match="nproc_per_node"):
        train_table_values(table)
    assert "nproc_per_node" not in train_table_values(Table(Path("c.toml"), "train", {"nproc_per_node": 2}))


def test_torchrun_with_two_cpu_processes_trains_the_single_process_weights(tiny_dataset, tmp_path):
    config_file = tmp_path / "train.toml"
    config_file.write_text('[train]\nk = 2\nbatch_size = 5\nsteps = 3\nlog_every = 1\neval_every = 3\n'
                           'eval_programs = 2\naugment = "dihedral"\n')
    single = tmp_path / "single"
    from plans_py.neural.train import read_config

    train(tiny_dataset, single, read_config(config_file))
    ranks = tmp_path / "torchrun"
    # gloo on the loopback interface: the two processes talk over 127.0.0.1 only.
    env = {**os.environ, "PYTHONPATH": SRC, "GLOO_SOCKET_IFNAME": "lo", "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
               "-m", "plans_py", "train", str(tiny_dataset), "--out", str(ranks), "--config", str(config_file)]
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    # The losses logged are the whole batch's, as one process logs them (up to the last printed digit).
    columns = ("step", "loss", "action_loss", "perception_loss", "action_acc", "perception_acc", "val_exact_demo")
    rows = [[[float(row[key] or "nan") for key in columns] for row in csv.DictReader((run / "metrics.csv").open())]
            for run in (single, ranks)]
    assert len(rows[0]) == len(rows[1]) == 3
    torch.testing.assert_close(torch.tensor(rows[1]), torch.tensor(rows[0]), rtol=0, atol=2e-6, equal_nan=True)
    # Weights: equal up to float rounding, which Adam's normalised steps turn into differences up to
    # about lr for the few weights whose gradient is near zero (one process with 2 threads instead of
    # 1 differs as much). Training each rank on its share naively changes nearly every weight.
    a, b = (load_checkpoint(run)["model"] for run in (single, ranks))
    assert a.keys() == b.keys()
    diffs = torch.cat([(a[key].double() - b[key].double()).abs().flatten() for key in a
                       if a[key].is_floating_point()])
    # The figures docs/scaleout.md quotes (pytest -s shows them).
    print(f"\ntorchrun vs one process after 3 steps: largest weight difference {float(diffs.max()):.2g}, "
          f"{int((diffs > 1e-5).sum())} of {diffs.numel():,} weights differ by more than 1e-5, "
          f"{int((diffs > 1e-6).sum())} by more than 1e-6")
    assert float(diffs.max()) < 1e-3
    assert int((diffs > 1e-6).sum()) < 1e-3 * diffs.numel()
