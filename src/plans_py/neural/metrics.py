"""How right greedy predictions are: per-demonstration exactness and token accuracies."""

from __future__ import annotations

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
