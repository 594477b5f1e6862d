"""Training on several processes with torchrun: DistributedDataParallel, each rank its own share of
every batch, giving single-process training's weights within float tolerance.

    torchrun --standalone --nproc-per-node 2 -m plans_py train DATASET --out RUN [options]
    (plans reproduce: `[train] nproc_per_node = 2` launches the train stages so; docs/scaleout.md)

What keeps it equal to one process (tests/test_distributed_train.py):

* The batch. Step s draws its programs and augmentation from (seed, s) exactly as one process does;
  rank r then takes a contiguous share of the programs and the augmentation draws of their demos.
* The loss. The training loss is a mean over the valid positions of the whole batch (actions, and
  states for the perceptions), not of one share: each rank weights its share's mean by its share of
  the positions (counted on every rank, then all-reduced), and by the number of ranks because DDP
  averages the ranks' gradients. The ranks' gradients then add up to the whole batch's. The losses
  and accuracies logged are the whole batch's too.
* Batch norm. Its training statistics are those of the whole batch: every BatchNorm2d becomes a
  `GlobalBatchNorm2d`, which all-reduces its sums (torch's own SyncBatchNorm refuses CPU tensors,
  so gloo could not run it). Running statistics are updated from the whole batch on every rank.

Everything else is `neural/train.py` unchanged: the same resume checks and checkpoints, written by
rank 0 alone (with config.json and metrics.csv; rank 0 also evaluates), from which every rank resumes.
Each rank is tied to the torchrun process that started it: if torchrun dies, so do the ranks.
"""

from __future__ import annotations

import atexit
import os
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from plans_py.data.loader import IGNORE
from plans_py.neural.model import Losses, Targets
from plans_py.runtime.processes import die_with_parent


class DistributedError(ValueError):
    """A torchrun setting that cannot train as asked."""


@dataclass(frozen=True)
class Rank:
    """One process of a torchrun job."""

    rank: int
    world_size: int
    local_rank: int = 0

    @property
    def is_first(self) -> bool:
        """Rank 0: the one that holds the run directory's lock, shows progress and writes every file."""
        return self.rank == 0

    def device(self, name: str) -> str:
        """This rank's device for the configured `name`: each rank takes its own GPU (cuda:LOCAL_RANK)."""
        if name == "cpu":
            return name
        if name != "cuda":
            raise DistributedError(f"device is {name!r}; under torchrun give device 'cuda' (each rank takes "
                                   f"cuda:LOCAL_RANK) or 'cpu'")
        return f"cuda:{self.local_rank}"

    def programs(self, batch_size: int) -> slice:
        """This rank's contiguous share of a batch's programs (the first ranks take one more when the
        batch does not divide evenly)."""
        if batch_size < self.world_size:
            raise DistributedError(f"batch_size {batch_size} is smaller than the {self.world_size} processes: "
                                   "every process needs at least one program of each batch")
        base, extra = divmod(batch_size, self.world_size)
        start = self.rank * base + min(self.rank, extra)
        return slice(start, start + base + (self.rank < extra))

    def share(self, rows: np.ndarray, rng: np.random.Generator, k: int) -> tuple[np.ndarray, _DrawsShare]:
        """This rank's programs of a batch `rows` (k demos each), and the step's random draws seen from
        them: the augmentation's per-demo draws are made for the whole batch and cut to this share."""
        part = self.programs(len(rows))
        return rows[part], _DrawsShare(rng, len(rows) * k, slice(part.start * k, part.stop * k))

    def wrap(self, model: nn.Module, device: torch.device) -> nn.Module:
        """`model` (in place) with whole-batch batch norm, wrapped for DDP's gradient averaging. The
        parameters and buffers stay the same tensors, so the optimizer and checkpoints are unaffected."""
        global_batch_norm(model)
        ids = [device.index] if device.type == "cuda" else None
        return nn.parallel.DistributedDataParallel(model, device_ids=ids)

    def batch_losses(self, arch: str, losses: Losses, targets: Targets) -> tuple[torch.Tensor, Losses]:
        """(what this rank backpropagates, the whole batch's losses) from its share's `losses`."""
        counts = positions(arch, targets).to(losses.total.device, torch.float32)
        totals = counts.clone()
        dist.all_reduce(totals)
        weights = counts / totals  # this share's part of the batch's action and state positions
        action, perception = losses.action * weights[0], losses.perception * weights[1]
        # DDP averages the ranks' gradients; the whole batch's gradient is their sum.
        backprop = (action + perception) * self.world_size
        parts = torch.stack([action, perception, losses.action_accuracy * weights[0],
                             losses.perception_accuracy * weights[1]]).detach()
        dist.all_reduce(parts)
        return backprop, Losses(parts[0] + parts[1], parts[0], parts[1], parts[2], parts[3])


class _DrawsShare:
    """Stands in for a step's random generator in `augment`: a per-demo draw is made for the whole
    batch (so the stream is used exactly as by one process) and this rank's demos' part returned."""

    def __init__(self, rng: np.random.Generator, total: int, part: slice) -> None:
        self._rng, self._total, self._part = rng, total, part

    def integers(self, high: int, size: int) -> np.ndarray:
        if size != self._part.stop - self._part.start:
            raise RuntimeError(f"internal: a draw of {size} values for a share of "
                               f"{self._part.stop - self._part.start} demos")
        return self._rng.integers(high, size=self._total)[self._part]


def positions(arch: str, targets: Targets) -> torch.Tensor:
    """[action positions, state positions] that the losses of `arch` average over (model.py): every
    valid action target of `plans` (<e> included); `aligned` and `paired` learn only the real actions,
    one fewer per demo; the perception losses average over the valid states."""
    actions = (targets.actions != IGNORE).sum()
    if arch != "plans":
        actions = actions - targets.actions.shape[0]
    return torch.stack([actions, (targets.perceptions[..., 0] != IGNORE).sum()])


class _Summed(torch.autograd.Function):
    """The sum of a tensor over the ranks, differentiable: the gradient of a sum shared by every rank
    is the sum of the ranks' gradients. (torch.distributed.nn's version of this is deprecated.)"""

    @staticmethod
    def forward(ctx, tensor: torch.Tensor) -> torch.Tensor:
        summed = tensor.clone()
        dist.all_reduce(summed)
        return summed

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        summed = grad.clone()
        dist.all_reduce(summed)
        return summed


def summed(tensor: torch.Tensor) -> torch.Tensor:
    return _Summed.apply(tensor)


class GlobalBatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d whose training statistics are those of the whole batch, summed over the ranks by a
    differentiable all-reduce (so the gradient flows through the shared mean and variance as in one
    process). Evaluation uses the running statistics, as BatchNorm2d does."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            return super().forward(x)
        if self.momentum is None:
            raise DistributedError("internal: GlobalBatchNorm2d needs a momentum (the models set one)")
        x = x.float()  # the statistics in full precision, as F.batch_norm keeps them under autocast
        dims = (0, 2, 3)
        sums = summed(torch.cat([x.sum(dims), x.new_tensor([x.numel() / x.shape[1]])]))
        n = sums[-1]
        centred = x - (sums[:-1] / n)[None, :, None, None]
        variance = summed((centred * centred).sum(dims)) / n  # biased, for normalising
        with torch.no_grad():
            self.num_batches_tracked.add_(1)
            self.running_mean.lerp_(sums[:-1] / n, self.momentum)
            self.running_var.lerp_(variance * n / (n - 1), self.momentum)  # unbiased, as BatchNorm2d
        y = centred * torch.rsqrt(variance + self.eps)[None, :, None, None]
        return y * self.weight[None, :, None, None] + self.bias[None, :, None, None]


def global_batch_norm(model: nn.Module) -> nn.Module:
    """Every BatchNorm2d of `model` replaced, in place, by a GlobalBatchNorm2d holding the same
    parameter and buffer tensors (state-dict keys unchanged)."""
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if type(child) is nn.BatchNorm2d:
                synced = GlobalBatchNorm2d(child.num_features, child.eps, child.momentum,
                                           device=child.weight.device)
                synced.weight, synced.bias = child.weight, child.bias
                synced.running_mean, synced.running_var = child.running_mean, child.running_var
                synced.num_batches_tracked = child.num_batches_tracked
                setattr(parent, name, synced)
    return model


def torchrun_rank(device: str) -> Rank | None:
    """This process's rank when torchrun started it among several (None otherwise): joins the process
    group (gloo on the CPU, NCCL on GPUs) and ties this process to torchrun."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        return None
    # torchrun's workers are its children; one left running after torchrun died would go on training.
    die_with_parent(os.getppid())
    rank = Rank(int(os.environ["RANK"]), world_size, int(os.environ.get("LOCAL_RANK", "0")))
    backend = "gloo" if device == "cpu" else "nccl"
    if backend == "nccl":
        torch.cuda.set_device(rank.local_rank)
    dist.init_process_group(backend)
    atexit.register(dist.destroy_process_group)
    return rank
