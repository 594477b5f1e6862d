"""An exponential moving average of the network's weights (`[train] ema`), the weights that evaluation,
the checkpoints' readers and inference then use.

On ViZDoom a step's weights are a noisy draw: validation exact demos swing by 10-20 points between
evaluations 150 steps apart until the learning-rate decay settles them (docs/neural.md, "ViZDoom:
frame pairs against programs"). Averaging the weights over the last few hundred steps (Polyak
averaging) reads the centre of that swing instead of wherever the last step left it. Every
floating-point entry of the state dict is averaged, batch-norm running statistics included; integer
counters are taken from the model. The decay ramps up as min(ema, (1 + step) / (10 + step)), so the
first steps do not pin the average to the initial weights; it is a function of the step alone, so a
resumed run averages exactly as an uninterrupted one.
"""

from __future__ import annotations

import torch
from torch import nn


def decay_at(ema: float, step: int) -> float:
    """The averaging weight of the old average after 0-based step `step`."""
    return min(ema, (1 + step) / (10 + step))


def start_average(model: nn.Module) -> dict[str, torch.Tensor]:
    return {key: value.detach().clone() for key, value in model.state_dict().items() if value.is_floating_point()}


@torch.no_grad()
def update_average(average: dict[str, torch.Tensor], model: nn.Module, ema: float, step: int) -> None:
    decay = decay_at(ema, step)
    for key, value in model.state_dict().items():
        if key in average:
            average[key].mul_(decay).add_(value.detach(), alpha=1 - decay)


def averaged_state(model_state: dict[str, torch.Tensor], average: dict[str, torch.Tensor] | None) -> dict:
    """The state dict to read the network with: the model's, its averaged entries replaced."""
    return dict(model_state) if not average else {**model_state, **average}
