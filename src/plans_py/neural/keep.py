"""Which training steps keep a checkpoint copy (`[train] keep_checkpoints`), without importing torch, so
that `plans reproduce` can list its stages cheaply."""

from __future__ import annotations

from collections.abc import Sequence


def keep_steps(fractions: Sequence[float], steps: int) -> tuple[int, ...]:
    """round(fraction * steps) for each fraction, at least step 1, ascending and without repeats."""
    return tuple(sorted({max(1, round(f * steps)) for f in fractions}))
