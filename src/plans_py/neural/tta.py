"""Test-time augmentation: read each ViZDoom demonstration twice, as recorded and mirrored left-right,
and decode the average of the two readings (`plans infer --tta mirror`).

A mirrored first-person view is the view of the mirrored room, in which every step mirrors too
(neural/augment.py: MOVE_LEFT <-> MOVE_RIGHT, TURN_LEFT <-> TURN_RIGHT, perceptions unchanged). So
the network's reading of the mirrored demonstration, with its action classes mapped back through the
mirror, is a second opinion on the same tokens, with errors of its own where the network is not
exactly symmetric. Averaging the two softmax distributions per token (then taking the argmax and its
probability as the confidence, as for one reading) removes some of those errors and tempers
confidences where the two readings disagree, which is what the filters rely on.

Only the frame-aligned networks (`aligned`, `paired`) are read this way: their logits are one
distribution per action and per state, fixed by the frame count. The seq2seq `plans` network decodes
greedily, token by token, so two readings need not even have the same length. It costs a second
forward pass: about twice the inference time (`benchmarks/tta.py` measures it with the gain).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from plans_py.neural.augment import mirror_action_table, mirror_batch
from plans_py.neural.model import AlignedModel, Prediction

if TYPE_CHECKING:
    from plans_py.neural.calibrate import Temperatures

TTA_MODES = ("none", "mirror")
TTA_ENVS = {"mirror": "vizdoom"}


def check_tta(mode: str, env: str, arch: str) -> None:
    """Refuse a mode the network or the frames cannot be read with, naming what would work."""
    if mode not in TTA_MODES:
        raise ValueError(f"tta is {mode!r}; expected one of {', '.join(TTA_MODES)}")
    if mode == "none":
        return
    if env != TTA_ENVS[mode]:
        raise ValueError(f"tta {mode!r} is for {TTA_ENVS[mode]} frames; this dataset is {env} (use tta 'none')")
    if arch not in ("aligned", "paired"):
        raise ValueError(f"tta {mode!r} needs a frame-aligned network (aligned or paired); this one is {arch!r}, "
                         "whose greedy decoding gives no per-token distributions to average")


def _mean_log_probs(first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """log((softmax(first) + softmax(second)) / 2) over the last axis: logits of the averaged distribution."""
    mean = (torch.softmax(first.float(), dim=-1) + torch.softmax(second.float(), dim=-1)) / 2
    return mean.clamp_min(torch.finfo(mean.dtype).tiny).log()


@torch.no_grad()
def token_logits(model: AlignedModel, frames: torch.Tensor, lengths: torch.Tensor,
                 mode: str = "none") -> tuple[int, torch.Tensor, torch.Tensor]:
    """A frame-aligned network's (steps, action logits, perception logits), with `mode` "mirror" the
    logarithms of both readings' averaged distributions."""
    steps, actions, perceptions = model._logits(frames, lengths)
    if mode == "none":
        return steps, actions, perceptions
    everyone = np.ones(len(frames), dtype=bool)
    no_targets = torch.zeros(frames.shape[:2], dtype=torch.long, device=frames.device)
    mirrored_frames, _, _ = mirror_batch(everyone, frames, no_targets, no_targets)
    _, mirrored_actions, mirrored_perceptions = model._logits(mirrored_frames, lengths)
    # The mirrored reading's class j is action mirror(j) of the recorded demo; the mirror is its own
    # inverse, so column a of the recorded reading is column mirror(a) of the mirrored one.
    table = mirror_action_table(actions.shape[-1]).to(actions.device)
    mirrored_actions = mirrored_actions.index_select(-1, table)
    return steps, _mean_log_probs(actions, mirrored_actions), _mean_log_probs(perceptions, mirrored_perceptions)


@torch.no_grad()
def decode(model: torch.nn.Module, frames: torch.Tensor, lengths: torch.Tensor, mode: str = "none",
           temperatures: Temperatures | None = None) -> Prediction:
    """`model.decode(frames, lengths)`, or with `mode` "mirror" the decoding of both readings averaged;
    with `temperatures` (neural/calibrate.py) each head's logits divided by its temperature first."""
    if mode == "none" and temperatures is None:
        return model.decode(frames, lengths)
    if not isinstance(model, AlignedModel):
        what = f"tta {mode!r}" if mode != "none" else "--calibrate"
        raise ValueError(f"{what} needs a frame-aligned network (aligned or paired)")
    steps, actions, perceptions = token_logits(model, frames, lengths, mode)
    if temperatures is not None:
        actions, perceptions = actions / temperatures.action, perceptions / temperatures.perception
    return model.decode_logits(lengths, steps, actions, perceptions)
