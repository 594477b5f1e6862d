"""The run directory: `checkpoint.pt` (model, optimiser, step, sizes), `config.json`, `metrics.csv`, and
`checkpoints/step_N.pt`: copies of the checkpoint kept at chosen steps (`keep_checkpoints`), so the
same network can be measured at several points of its training.

A checkpoint is written atomically (temp file + rename), so an interruption leaves either the old
checkpoint or the new one, never half of one.

A checkpoint is read with `torch.load(weights_only=True)`: only tensors and plain values (dicts, lists,
tuples, strings, numbers) are unpickled, so a file that would run code or build other objects on load
is refused with one line naming it, before anything in it is used. Its fields are then checked
(`check_fields`) so that a damaged or foreign checkpoint is one line naming the field, not a KeyError.
"""

from __future__ import annotations

import pickle
import re
from collections.abc import Callable
from pathlib import Path

import torch

from plans_py.neural.data import Shapes
from plans_py.neural.model import ARCHITECTURES
from plans_py.runtime.files import atomic_path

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
        state = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as error:
        raise CheckpointError(f"{path}: refused: {_unsafe_reason(error)}") from None
    except Exception as error:  # torch raises many kinds here; all mean "not a checkpoint we can read"
        reason = str(error).strip().splitlines()[0] if str(error).strip() else ""
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(error).__name__}: {reason})") from None
    check_fields(path, state)
    return state


def _unsafe_reason(error: Exception) -> str:
    """torch's weights-only refusal in one line: which global the file asked to load, when it says."""
    found = re.search(r"GLOBAL ([\w.]+)", str(error))
    what = f" (it asks for {found.group(1)})" if found else ""
    return (f"the file holds objects other than tensors and plain values{what}; plans-py loads checkpoints "
            "with weights_only=True and never runs code from them")


# The fields every consumer reads (train's resume, infer, `plans reproduce`'s stage checks), and their types.
_REQUIRED = {"arch": str, "shapes": dict, "config": dict, "step": int, "model": dict, "optimizer": dict}
_OPTIONAL = {"dataset": str, "dataset_identity": str, "elapsed_s": (int, float), "metrics_window": dict,
             "ema": dict}
# The running loss sums since the last metrics row (neural/train.py `_Window`).
_WINDOW = {"sums": dict, "count": int, "seconds": (int, float)}
_SHAPE_FIELDS = {"env": str, "frame": (list, tuple), "num_actions": int, "num_perceptions": int, "max_len": int}


def _field_type(path: Path, where: str, value: object, expected: type | tuple[type, ...]) -> None:
    if isinstance(value, bool) or not isinstance(value, expected):
        names = " or ".join(t.__name__ for t in (expected if isinstance(expected, tuple) else (expected,)))
        raise CheckpointError(f"{path}: field {where!r} is {type(value).__name__}, expected {names}")


def check_fields(path: Path, state: object) -> None:
    """Refuse, naming the field, a checkpoint that lacks or mistypes what the code reads from it."""
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a plans-py checkpoint (expected field 'format' = {FORMAT!r})")
    for name, expected in _REQUIRED.items():
        if name not in state:
            raise CheckpointError(
                f"{path}: field {name!r} is missing (a plans-py checkpoint has {', '.join(_REQUIRED)})")
        _field_type(path, name, state[name], expected)
    for name, expected in _OPTIONAL.items():
        if name in state:
            _field_type(path, name, state[name], expected)
    window = state.get("metrics_window")
    if window is not None:
        for name, expected in _WINDOW.items():
            if name not in window:
                raise CheckpointError(f"{path}: field 'metrics_window.{name}' is missing")
            _field_type(path, f"metrics_window.{name}", window[name], expected)
        for key, value in window["sums"].items():
            _field_type(path, f"metrics_window.sums.{key}", value, (int, float))
    if state["arch"] not in ARCHITECTURES:
        raise CheckpointError(f"{path}: field 'arch' is {state['arch']!r}, expected one of {', '.join(ARCHITECTURES)}")
    if state["step"] < 0:
        raise CheckpointError(f"{path}: field 'step' is {state['step']}, expected >= 0")
    for name, expected in _SHAPE_FIELDS.items():
        if name not in state["shapes"]:
            raise CheckpointError(f"{path}: field 'shapes.{name}' is missing")
        _field_type(path, f"shapes.{name}", state["shapes"][name], expected)
    k = state["config"].get("k")
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise CheckpointError(f"{path}: field 'config.k' is {k!r}, expected an integer >= 1")
    for field in ("model", "ema"):
        for key, value in (state.get(field) or {}).items():
            if not isinstance(value, torch.Tensor):
                raise CheckpointError(f"{path}: field '{field}.{key}' is {type(value).__name__}, expected a tensor")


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
