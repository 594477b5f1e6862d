"""How right greedy predictions are: per-demonstration exactness and token accuracies."""

from __future__ import annotations

import numpy as np
import torch

from plans_py.neural.model import Prediction, valid_mask


def exact_demos(prediction: Prediction, lengths: torch.Tensor, action_targets: torch.Tensor,
                perception_targets: torch.Tensor) -> torch.Tensor:
    """[N] bool: <e> emitted exactly after the true actions, every action and every perception right."""
    n, steps = action_targets.shape
    n_actions = lengths - 1
    ends_right = prediction.num_actions == n_actions
    in_actions = valid_mask(n_actions, steps)
    actions_right = ((prediction.actions == action_targets) | ~in_actions).all(dim=1)
    in_states = valid_mask(lengths, steps).unsqueeze(-1)
    percepts_right = ((prediction.perceptions.long() == perception_targets) | ~in_states).flatten(1).all(dim=1)
    return ends_right & actions_right & percepts_right


def token_accuracies(prediction: Prediction, lengths: torch.Tensor, action_targets: torch.Tensor,
                     perception_targets: torch.Tensor) -> tuple[float, float]:
    """Greedy action accuracy over the true positions (actions then <e>) and perception accuracy over the states."""
    steps = action_targets.shape[1]
    in_actions = valid_mask(lengths, steps)  # n actions + <e>
    action_acc = ((prediction.actions == action_targets) & in_actions).sum() / in_actions.sum().clamp(min=1)
    in_states = valid_mask(lengths, steps).unsqueeze(-1).expand_as(perception_targets)
    percept_acc = ((prediction.perceptions.long() == perception_targets) & in_states).sum() / in_states.sum().clamp(
        min=1
    )
    return float(action_acc), float(percept_acc)


# Confidence bins of the calibration counts, finer near 1 where a trained network's confidences lie;
# 0.9 and 0.98 are the filters' thresholds (synth/filtering.py), so each bin is wholly kept or dropped.
CALIBRATION_EDGES = (0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.999, 1.0)


def calibration_counts(prediction: Prediction, lengths: torch.Tensor, action_targets: torch.Tensor,
                       perception_targets: torch.Tensor) -> dict[str, dict[str, list[int]]]:
    """Per confidence bin: how many of the tokens that reach the specs there are, and how many are right.

    The specs' tokens are the predicted actions before the first <e> and the perceptions of the states
    up to it (neural/infer.py); a token past the true end of the demonstration is wrong. Demos without
    <e> are left out, as they are of the specs."""
    steps = action_targets.shape[1]
    n_pred = prediction.num_actions
    kept = n_pred >= 0
    in_pred_actions = valid_mask(n_pred.clamp(min=0), steps) & kept[:, None]
    in_true_actions = valid_mask(lengths - 1, steps)
    action_right = (prediction.actions == action_targets) & in_true_actions
    in_pred_states = (valid_mask((n_pred + 1).clamp(min=0), steps) & kept[:, None]).unsqueeze(-1)
    in_pred_states = in_pred_states.expand_as(perception_targets)
    in_true_states = valid_mask(lengths, steps).unsqueeze(-1)
    percept_right = (prediction.perceptions.long() == perception_targets) & in_true_states
    edges = np.asarray(CALIBRATION_EDGES)
    out = {}
    for name, conf, mask, right in (("action", prediction.action_conf, in_pred_actions, action_right),
                                    ("perception", prediction.perception_conf, in_pred_states, percept_right)):
        values = conf[mask].float().cpu().numpy()
        correct = right[mask].cpu().numpy()
        # The last bin is closed on the right, so a confidence of exactly 1 is counted.
        bins = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
        out[name] = {"tokens": np.bincount(bins, minlength=len(edges) - 1).tolist(),
                     "correct": np.bincount(bins, weights=correct, minlength=len(edges) - 1).astype(int).tolist()}
    return out
