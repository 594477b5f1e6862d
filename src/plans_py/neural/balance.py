"""Class-balanced perception loss (`[train] balance_perceptions`): each primitive's two classes weigh
the same in its loss, whatever their frequency in the training split.

On ViZDoom the rare class of a primitive is where the network errs: on vizdoom-medium's val split a
`paired` network says ISTHERE true for a quarter of the tokens whose monster has no drawn pixel (10 %
of ISTHERE tokens are false), and INTARGET false for a sixth of the tokens whose box holds the centre
(20 % are true), against 1-2 % errors on the common classes (docs/results/vizdoom-medium-perception/
NOTES.md). Weighting class c of primitive p by n_p / (2 n_pc), with n_pc its tokens in the training
split and n_p their sum, gives both classes half of the primitive's loss.
"""

from __future__ import annotations

import numpy as np


def class_weights(perception_targets: np.ndarray, num_perceptions: int) -> np.ndarray:
    """[P, 2] float32 weights from targets [..., P] (0, 1 or IGNORE, which counts for neither); a primitive
    with one class alone keeps weights 1."""
    flat = np.asarray(perception_targets).reshape(-1, num_perceptions)
    weights = np.ones((num_perceptions, 2), dtype=np.float32)
    for p in range(num_perceptions):
        column = flat[:, p]
        counts = np.array([(column == 0).sum(), (column == 1).sum()], dtype=np.float64)
        if counts.all():  # with one class alone there is nothing to balance
            weights[p] = counts.sum() / (2 * counts)
    return weights
