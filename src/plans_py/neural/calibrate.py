"""Temperature scaling of a frame-aligned network's confidences, fitted on the validation split
(`plans infer --calibrate`).

PLANS' dynamic filter drops the demos whose least confident token is lowest, so what it needs from
a confidence is its order and its level: a network that is 99 % sure of tokens it gets right 95 % of
the time misleads it. Dividing a head's logits by one temperature T (one for the actions, one for the
perceptions) keeps every argmax, hence every token, and moves the confidences towards the accuracy:
T is the value that minimises the negative log-likelihood of the true tokens of the val split's
demos (Guo et al., 2017). Two numbers, fitted on val, read on any split.

Only `aligned` and `paired` have per-token distributions fixed by the frame count (neural/tta.py);
the fit reads them through the same `tta` mode the specs are read with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from plans_py.data.loader import IGNORE
from plans_py.neural.data import SplitArrays
from plans_py.neural.model import AlignedModel
from plans_py.neural.train import to_device
from plans_py.neural.tta import token_logits

LOG_T_RANGE = (math.log(0.05), math.log(20.0))  # temperatures searched
SEARCH_STEPS = 60  # golden-section steps: the bracket shrinks by 0.618 per step, far below 1e-6 in log T


@dataclass(frozen=True)
class Temperatures:
    action: float = 1.0
    perception: float = 1.0

    def to_dict(self) -> dict[str, float]:
        return {"action": self.action, "perception": self.perception}


def nll(logits: torch.Tensor, targets: torch.Tensor, temperature: float) -> float:
    """Mean negative log-likelihood of `targets` [M] under softmax(logits [M, C] / temperature)."""
    return float(F.cross_entropy(logits.double() / temperature, targets))


def fit_temperature(logits: torch.Tensor, targets: torch.Tensor) -> float:
    """The temperature within LOG_T_RANGE that minimises `nll` (golden-section search in log T; the NLL is
    convex in 1/T, so it has one minimum). 1.0 when there is nothing to fit."""
    if len(targets) == 0:
        return 1.0
    low, high = LOG_T_RANGE
    ratio = (math.sqrt(5) - 1) / 2
    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = nll(logits, targets, math.exp(a)), nll(logits, targets, math.exp(b))
    for _ in range(SEARCH_STEPS):
        if fa <= fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = nll(logits, targets, math.exp(a))
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = nll(logits, targets, math.exp(b))
    return math.exp((low + high) / 2)


@torch.no_grad()
def fit_temperatures(model: torch.nn.Module, split: SplitArrays, device: torch.device, tta: str,
                     batch_size: int = 32) -> Temperatures:
    """One temperature per head, fitted on every real token of `split` (read with `tta`)."""
    if not isinstance(model, AlignedModel):
        raise ValueError("--calibrate needs a frame-aligned network (aligned or paired), whose tokens each have "
                         f"one distribution; this one is {getattr(model, 'arch', type(model).__name__)!r}")
    gathered: dict[str, list[torch.Tensor]] = {"action": [], "action_t": [], "perception": [], "perception_t": []}
    for begin in range(0, len(split), batch_size):
        rows = np.arange(begin, min(begin + batch_size, len(split)))
        frames, lengths, actions, percepts = to_device(split, rows, device)
        steps, action_logits, perception_logits = token_logits(model, frames, lengths, tta)
        action_targets = actions[:, : steps - 1]
        real = (action_targets != IGNORE) & (action_targets != model.end_token)
        gathered["action"].append(action_logits[real].float().cpu())
        gathered["action_t"].append(action_targets[real].cpu())
        perception_targets = percepts[:, :steps]
        real = perception_targets != IGNORE
        gathered["perception"].append(perception_logits[real].float().cpu())
        gathered["perception_t"].append(perception_targets[real].cpu())
    joined = {key: torch.cat(values) for key, values in gathered.items()}
    return Temperatures(fit_temperature(joined["action"], joined["action_t"]),
                        fit_temperature(joined["perception"], joined["perception_t"]))
