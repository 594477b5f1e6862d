"""The run directory: `checkpoint.pt` (model, optimiser, step, sizes), `config.json`, `metrics.csv`, and
`checkpoints/step_N.pt`: copies of the checkpoint kept at chosen steps (`keep_checkpoints`), so the
same network can be measured at several points of its training.

A checkpoint is written atomically (temp file + rename), so an interruption leaves either the old
checkpoint or the new one, never half of one.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from plans_py.files import atomic_path
from plans_py.neural.data import Shapes

CHECKPOINT = "checkpoint.pt"
CONFIG = "config.json"
METRICS = "metrics.csv"
KEPT = "checkpoints"
FORMAT = "plans-checkpoint/1"


class CheckpointError(ValueError):
    """A run directory without a usable checkpoint, or one that does not fit the data or architecture."""


def kept_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / KEPT / f"step_{step}.pt"


def kept_steps(run_dir: Path) -> list[int]:
    """The steps of RUN_DIR's kept checkpoint copies, ascending."""
    folder = Path(run_dir) / KEPT
    names = folder.glob("step_*.pt") if folder.is_dir() else []
    return sorted(int(p.stem.removeprefix("step_")) for p in names if p.stem.removeprefix("step_").isdigit())


def save_checkpoint(run_dir: Path, state: dict, path: Path | None = None) -> Path:
    path = Path(run_dir) / CHECKPOINT if path is None else Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        torch.save({"format": FORMAT, **state}, tmp)
    return path


def load_checkpoint(run_dir: Path, map_location: str | torch.device = "cpu", step: int | None = None) -> dict:
    """RUN_DIR's checkpoint, or with `step` its kept copy of that step."""
    path = Path(run_dir) / CHECKPOINT if step is None else kept_path(run_dir, step)
    if not path.exists() and step is not None:
        kept = kept_steps(run_dir)
        raise CheckpointError(f"{path}: no checkpoint kept at step {step}; kept steps: "
                              f"{', '.join(map(str, kept)) or 'none (see [train] keep_checkpoints)'}")
    if not path.exists():
        raise CheckpointError(f"{path}: no checkpoint; train one with `plans train DATASET_DIR --out {run_dir}`")
    try:
        state = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as error:  # torch raises many kinds here; all mean "not a checkpoint we can read"
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(error).__name__}: {error})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a plans-py checkpoint (expected format {FORMAT!r})")
    return state


def restore(path: Path, module: torch.nn.Module | torch.optim.Optimizer, saved: dict) -> None:
    """load_state_dict, with one clear line when the checkpoint's tensors do not fit this code's model."""
    try:
        module.load_state_dict(saved)
    except (RuntimeError, ValueError, KeyError) as error:
        first = str(error).strip().splitlines()[-1].strip()
        raise CheckpointError(
            f"{path}: the checkpoint does not fit this version's {type(module).__name__} ({first})"
        ) from None


def check_compatible(path: Path, state: dict, shapes: Shapes, arch: str | None = None) -> None:
    """Fail with one line if the checkpoint was made for another architecture or dataset shape."""
    if arch is not None and state["arch"] != arch:
        raise CheckpointError(f"{path}: checkpoint is of architecture {state['arch']!r}, not {arch!r}")
    saved = Shapes.from_dict(state["shapes"])
    for field in ("env", "frame", "num_actions", "num_perceptions", "max_len"):
        if getattr(saved, field) != getattr(shapes, field):
            raise CheckpointError(
                f"{path}: checkpoint was trained on data with {field}={getattr(saved, field)}, "
                f"the dataset has {field}={getattr(shapes, field)}"
            )


def check_same_dataset(
    path: Path, state: dict, dataset_dir: Path, identity: str, log: Callable[[str], None] = lambda _: None,
) -> str:
    """Refuse to resume a run trained on another dataset; returns the dataset path the run recorded.

    Checkpoints record `dataset_identity` (identity.dataset_identity). Older ones without it are
    resumed, with a warning, only when their recorded `dataset` path is `dataset_dir`.
    """
    recorded_path = str(state.get("dataset", ""))
    recorded = state.get("dataset_identity")
    if recorded is None:
        if not recorded_path or Path(recorded_path).resolve() != Path(dataset_dir).resolve():
            raise CheckpointError(
                f"{path}: field 'dataset' is {recorded_path!r}, not {dataset_dir} (and no 'dataset_identity' "
                "is recorded); use another --out"
            )
        log(f"warning: {path} records no dataset identity (an older checkpoint); resuming on the same path "
            f"{dataset_dir}, which is not checked to hold the same data")
        return recorded_path
    if recorded != identity:
        raise CheckpointError(
            f"{path}: field 'dataset_identity' says the run was trained on another dataset ({recorded_path}) "
            f"than {dataset_dir}; use another --out"
        )
    return recorded_path


def checkpoint_step(run_dir: Path) -> int | None:
    """The training step of RUN_DIR's checkpoint, or None when there is none yet."""
    if not (Path(run_dir) / CHECKPOINT).exists():
        return None
    return int(load_checkpoint(run_dir)["step"])
