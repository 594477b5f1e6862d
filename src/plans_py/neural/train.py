"""Training loop for the spec-inference networks: resumable, atomic checkpoints, a metrics CSV.

Each step draws `batch_size` training programs with a generator seeded by (seed, step), so a run
resumed from a checkpoint at step s sees exactly the batches an uninterrupted run would have seen.
Every `eval_every` steps (and at the end) the model decodes up to `eval_programs` validation programs
greedily and the metrics CSV records the fraction of demonstrations whose whole action sequence and
all perceptions are exactly right.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import io
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from plans_py.identity import dataset_identity
from plans_py.neural.augment import AUGMENTATIONS, augment, check_augmentation
from plans_py.neural.average import averaged_state, start_average, update_average
from plans_py.neural.balance import class_weights
from plans_py.neural.checkpoint import (
    CHECKPOINT,
    CONFIG,
    METRICS,
    CheckpointError,
    check_compatible,
    check_same_dataset,
    kept_path,
    restore,
    save_checkpoint,
)
from plans_py.neural.checkpoint import load_checkpoint as read_checkpoint
from plans_py.neural.data import Shapes, SplitArrays, load_split
from plans_py.neural.keep import keep_steps as fraction_steps
from plans_py.neural.metrics import exact_demos, token_accuracies
from plans_py.neural.model import ARCHITECTURES, Losses, Targets, build_model
from plans_py.neural.pairs import FramePairs, load_pairs
from plans_py.runtime.config_values import (
    ConfigValueError,
    Table,
    check_device,
    check_keys,
    expect_bool,
    expect_choice,
    expect_device,
    expect_float,
    expect_int,
    is_int,
    read_table,
)
from plans_py.runtime.files import AppendFile, write_json_atomic, write_text_atomic
from plans_py.runtime.provenance import provenance

if TYPE_CHECKING:
    from plans_py.neural.distributed import Rank

METRIC_FIELDS = (
    "step", "loss", "action_loss", "perception_loss", "action_acc", "perception_acc",
    "val_action_acc", "val_perception_acc", "val_exact_demo", "demos_per_s", "elapsed_s",
)


_POSITIVE_INTS = ("steps", "batch_size", "k", "checkpoint_every", "log_every", "eval_every", "eval_programs")
# [train] keys that say how to launch training, not what it computes: read by `plans reproduce`
# (torchrun processes, neural/distributed.py), accepted and checked here, never part of TrainConfig.
LAUNCH_KEYS = ("nproc_per_node",)
# How a step's batch is drawn: `batch_size` programs with k demos each, or `batch_size` frame pairs from
# every demo of every training program (neural/pairs.py; only for the frame-aligned networks).
SAMPLINGS = ("programs", "pairs")
PAIR_ARCHITECTURES = ("aligned", "paired")


class TrainConfigError(ValueError):
    """A training configuration with an unknown key or a bad value."""


@dataclass(frozen=True)
class TrainConfig:
    """Training settings; defaults are the paper's Karel settings (PLANS' `trainer.py` and `train.sh`)."""

    arch: str = "plans"
    steps: int = 10000
    batch_size: int = 32  # programs per step, each with k demonstrations (sampling "pairs": frame pairs per step)
    k: int = 10
    sampling: str = "programs"  # or "pairs" (SAMPLINGS)
    pairs_unseen: bool = False  # sampling "pairs": draw from the training programs' unseen demos too
    lr: float = 1e-3  # Adam
    # From this fraction of `steps` on, the learning rate falls linearly to 0 at the last step; 1.0 keeps
    # it constant, as in the paper. (For `aligned`, a decay over the whole run measured far worse than
    # a late one: docs/neural.md.)
    lr_decay_start: float = 1.0
    # "dihedral": each Karel demo in one of the grid's 8 symmetries; "mirror": each ViZDoom demo mirrored
    # left-right or not (neural/augment.py)
    augment: str = "none"
    clip_norm: float = 20.0  # global gradient-norm clipping
    # Decay of an exponential moving average of the weights, which evaluation and inference then read
    # (neural/average.py); 0: none, the last step's weights.
    ema: float = 0.0
    # Weigh each perception primitive's false and true tokens equally in the loss (neural/balance.py).
    balance_perceptions: bool = False
    checkpoint_every: int = 200
    # Fractions of `steps` at which a copy of the checkpoint is kept as checkpoints/step_N.pt (N =
    # round(fraction * steps), at least 1): the same network at several points of its training, i.e.
    # specs of several qualities for measuring the filters (docs/reproduce.md). Empty: none kept.
    keep_checkpoints: tuple[float, ...] = ()
    log_every: int = 50  # metrics CSV row (training losses averaged since the last row)
    eval_every: int = 200  # greedy validation
    eval_programs: int = 200  # validation programs decoded per evaluation
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self) -> None:
        # TOML and JSON give lists; a tuple keeps the dataclass hashable and resume comparisons exact.
        object.__setattr__(self, "keep_checkpoints", tuple(self.keep_checkpoints))
        if any(isinstance(f, bool) or not isinstance(f, int | float) or not 0 < f <= 1 for f in self.keep_checkpoints):
            raise TrainConfigError(f"keep_checkpoints must be fractions of steps in (0, 1], got "
                                   f"{list(self.keep_checkpoints)}")
        if self.arch not in ARCHITECTURES:
            raise TrainConfigError(f"arch is {self.arch!r}; expected one of {', '.join(ARCHITECTURES)}")
        for name in _POSITIVE_INTS:
            # bool is an int in Python: `steps=True` would otherwise train for one step.
            if not is_int(getattr(self, name)):
                raise TrainConfigError(f"{name} must be an integer, got {getattr(self, name)!r}")
            if getattr(self, name) < 1:
                raise TrainConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if isinstance(self.ema, bool) or not isinstance(self.ema, int | float) or not 0.0 <= self.ema < 1.0:
            raise TrainConfigError(f"ema must be within [0, 1), got {self.ema!r}")
        if not 0.0 <= self.lr_decay_start <= 1.0:
            raise TrainConfigError(f"lr_decay_start must be within [0, 1], got {self.lr_decay_start}")
        if self.sampling not in SAMPLINGS:
            raise TrainConfigError(f"sampling is {self.sampling!r}; expected one of {', '.join(SAMPLINGS)}")
        if self.sampling == "pairs" and self.arch not in PAIR_ARCHITECTURES:
            raise TrainConfigError(f"sampling = \"pairs\" trains a frame-aligned network "
                                   f"({' or '.join(PAIR_ARCHITECTURES)}), not arch {self.arch!r}")
        if self.pairs_unseen and self.sampling != "pairs":
            raise TrainConfigError("pairs_unseen = true needs sampling = \"pairs\"")
        if self.augment not in AUGMENTATIONS:
            raise TrainConfigError(f"augment is {self.augment!r}; expected one of {', '.join(AUGMENTATIONS)}")
        if (expected := check_device(self.device)) is not None:
            raise TrainConfigError(f"device is {self.device!r}; expected {expected}")

    def replace(self, **changes) -> TrainConfig:
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})


def train_table_values(table: Table) -> dict:
    """The [train] table's values, each checked for its type and range (unknown keys are errors), so that
    `plans reproduce` can refuse a bad [train] table before its first stage, not when training starts."""
    known = [f.name for f in dataclasses.fields(TrainConfig)]
    check_keys(table, [*known, *LAUNCH_KEYS])
    expect_int(table, "nproc_per_node", None, minimum=1)
    values = {name: expect_int(table, name, None, minimum=1) for name in _POSITIVE_INTS}
    values.update(
        arch=expect_choice(table, "arch", ARCHITECTURES, None),
        augment=expect_choice(table, "augment", AUGMENTATIONS, None),
        sampling=expect_choice(table, "sampling", SAMPLINGS, None),
        pairs_unseen=expect_bool(table, "pairs_unseen", None),
        lr=expect_float(table, "lr", None, minimum=0, min_open=True),
        lr_decay_start=expect_float(table, "lr_decay_start", None, minimum=0, maximum=1),
        clip_norm=expect_float(table, "clip_norm", None, minimum=0, min_open=True),
        ema=expect_float(table, "ema", None, minimum=0, maximum=1),  # 1 itself: refused by TrainConfig
        balance_perceptions=expect_bool(table, "balance_perceptions", None),
        seed=expect_int(table, "seed", None, minimum=0),
        device=expect_device(table, "device", None),
        keep_checkpoints=expect_fractions(table, "keep_checkpoints"),
    )
    return {name: value for name, value in values.items() if value is not None}


def expect_fractions(table: Table, key: str) -> tuple[float, ...] | None:
    """`table[key]`: fractions of the steps in (0, 1] (None when absent)."""
    if key not in table.values:
        return None
    values = table.values[key]
    if not isinstance(values, list) or any(
        isinstance(f, bool) or not isinstance(f, int | float) or not 0 < f <= 1 for f in values
    ):
        raise ConfigValueError(f"{table.where(key)} = {values!r}: expected a list of fractions of the steps in (0, 1]")
    return tuple(float(f) for f in values)


def read_config(path: Path) -> TrainConfig:
    """The [train] table of a TOML file (other tables, e.g. [dataset] or [solve], are ignored)."""
    try:
        return TrainConfig(**train_table_values(read_table(path, "train", None)))
    except ConfigValueError as error:
        raise TrainConfigError(str(error)) from None


def resolve_device(name: str) -> torch.device:
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise TrainConfigError(f"device {name!r} asked for, but this torch build sees no CUDA GPU")
    return device


def autocast(device: torch.device):
    """bf16 autocast on CUDA; full precision on the CPU."""
    if device.type == "cuda":
        return torch.autocast(device_type="cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def to_device(split: SplitArrays, rows: np.ndarray, device: torch.device):
    """Programs `rows` packed as len(rows) * k sequences: frames, lengths, action and perception targets."""
    frames = torch.from_numpy(split.frames(rows)).flatten(0, 1)
    lengths = torch.from_numpy(split.lengths[rows]).flatten()
    actions = torch.from_numpy(split.action_targets[rows].astype(np.int64)).flatten(0, 1)
    percepts = torch.from_numpy(split.perception_targets[rows].astype(np.int64)).flatten(0, 1)
    return frames.to(device), lengths.to(device), actions.to(device), percepts.to(device)


def batch_rng(seed: int, step: int) -> np.random.Generator:
    """The randomness of one training step (its programs, its symmetries), fixed by (seed, step)."""
    return np.random.default_rng([seed, step])


def batch_rows(rng: np.random.Generator, num_programs: int, batch_size: int) -> np.ndarray:
    return rng.choice(num_programs, size=batch_size, replace=num_programs < batch_size)


def keep_steps(config: TrainConfig) -> tuple[int, ...]:
    """The steps whose checkpoints are kept: round(fraction * steps), at least step 1, ascending."""
    return fraction_steps(config.keep_checkpoints, config.steps)


def lr_at(config: TrainConfig, step: int) -> float:
    """The learning rate of 0-based step `step`: lr until lr_decay_start * steps, then down to 0 linearly."""
    start = config.lr_decay_start * config.steps
    if step < start:
        return config.lr
    return config.lr * max(0.0, config.steps - step) / max(1.0, config.steps - start)


def evaluate(model, split: SplitArrays, device: torch.device, batch_size: int = 32) -> dict[str, float]:
    """Greedy decoding of `split`: exact-demo fraction and token accuracies."""
    was_training = model.training
    model.eval()
    exact, action_acc, percept_acc, weights = [], [], [], []
    with torch.no_grad(), autocast(device):
        for start in range(0, len(split), batch_size):
            rows = np.arange(start, min(start + batch_size, len(split)))
            frames, lengths, actions, percepts = to_device(split, rows, device)
            prediction = model.decode(frames, lengths)
            exact.append(exact_demos(prediction, lengths, actions, percepts).cpu())
            a, p = token_accuracies(prediction, lengths, actions, percepts)
            action_acc.append(a)
            percept_acc.append(p)
            weights.append(len(rows))
    model.train(was_training)
    return {
        "val_exact_demo": float(torch.cat(exact).float().mean()),
        "val_action_acc": float(np.average(action_acc, weights=weights)),
        "val_perception_acc": float(np.average(percept_acc, weights=weights)),
    }


def _csv_lines(rows: list[dict], header: bool = False) -> str:
    """Metrics rows as CSV text, formatted alike whether written as training goes or kept by a resume."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=METRIC_FIELDS, restval="")
    if header:
        writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _trim_metrics(path: Path, step: int) -> None:
    """Drop metric rows written after the checkpoint we resume from (they will be written again)."""
    if not path.exists():
        return
    with path.open(newline="") as handle:
        rows = [row for row in csv.DictReader(handle) if int(row["step"]) <= step]
    write_text_atomic(path, _csv_lines(rows, header=True))


def _resume_state(run_dir: Path, config: TrainConfig) -> dict | None:
    """The checkpoint to resume from (None for a new run), refused if it was trained with other settings."""
    if not (run_dir / "checkpoint.pt").exists():
        return None
    state = read_checkpoint(run_dir)
    try:
        saved = TrainConfig(**state["config"])
    except (TypeError, ValueError) as error:  # an unknown or invalid field of a damaged or foreign checkpoint
        raise CheckpointError(f"{run_dir / 'checkpoint.pt'}: field 'config' does not hold a training config "
                              f"({error})") from None
    # steps (to train further), device and the kept copies may change on resume; anything else
    # would silently mix runs.
    for field in dataclasses.fields(TrainConfig):
        if field.name in ("steps", "device", "keep_checkpoints"):
            continue
        if getattr(saved, field.name) != getattr(config, field.name):
            raise CheckpointError(
                f"{run_dir / 'checkpoint.pt'}: the run was started with {field.name}="
                f"{getattr(saved, field.name)!r}, not {getattr(config, field.name)!r}; use another --out"
            )
    return state


def _build(
    config: TrainConfig, shapes: Shapes, device: torch.device, run_dir: Path, state: dict | None,
    log: Callable[[str], None],
) -> tuple[nn.Module, torch.optim.Optimizer, int]:
    """The model and its optimizer, fresh from the seed or restored from `state`, and the step they are at."""
    torch.manual_seed(config.seed)
    model = build_model(config.arch, shapes).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    if state is None:
        return model, optimizer, 0
    check_compatible(run_dir / "checkpoint.pt", state, shapes, config.arch)
    restore(run_dir / "checkpoint.pt", model, state["model"])
    restore(run_dir / "checkpoint.pt", optimizer, state["optimizer"])
    step = int(state["step"])
    log(f"resuming {run_dir} at step {step}")
    return model, optimizer, step


def training_batch(
    config: TrainConfig, split: SplitArrays | FramePairs, step: int, device: torch.device, rank: Rank | None = None,
    weights: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, Targets]:
    """The (augmented) batch of 0-based step `step`: frames, lengths and targets, fixed by (seed, step);
    under torchrun `rank`'s share of it (neural/distributed.py); `weights` [P, 2] the perception
    classes' loss weights (`balance_perceptions`)."""
    rng = batch_rng(config.seed, step)
    rows = batch_rows(rng, len(split), config.batch_size)
    if isinstance(split, FramePairs):
        frames, lengths, actions, percepts = (t.to(device) for t in split.batch(rows))
    else:
        if rank is not None:
            rows, rng = rank.share(rows, rng, config.k)
        frames, lengths, actions, percepts = to_device(split, rows, device)
    frames, actions, percepts = augment(config.augment, rng, frames, actions, percepts)
    return frames, lengths, Targets(actions, percepts, weights)


def training_step(
    model: nn.Module, optimizer: torch.optim.Optimizer, config: TrainConfig, split: SplitArrays | FramePairs, step: int,
    device: torch.device, rank: Rank | None = None, weights: torch.Tensor | None = None,
) -> Losses:
    """One optimiser step on step `step`'s batch through `model(...)` (so hooks, DDP and torch.compile see
    it); returns the losses of the batch before the update."""
    frames, lengths, targets = training_batch(config, split, step, device, rank, weights)
    for group in optimizer.param_groups:
        group["lr"] = lr_at(config, step)
    with autocast(device):
        _, losses = model(frames, lengths, targets)
    backprop = losses.total
    if rank is not None:  # this rank's share, weighted so that the ranks' gradients sum to the batch's
        backprop, losses = rank.batch_losses(config.arch, losses, targets)
    optimizer.zero_grad(set_to_none=True)
    backprop.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), config.clip_norm)
    optimizer.step()
    return losses


class _Window:
    """Training losses summed since the last metrics row, and the training time they took. A checkpoint
    carries them (`state`), so that the first row after a resume averages the same steps, to the same
    bits, as an uninterrupted run's: plain floats and an int, loadable with torch.load(weights_only=True)."""

    FIELDS = ("loss", "action_loss", "perception_loss", "action_acc", "perception_acc")

    def __init__(self, saved: dict | None = None) -> None:
        self.sums = dict.fromkeys(self.FIELDS, 0.0)
        self.count = 0
        self.seconds_before = 0.0
        if saved is not None:  # a checkpoint from before windows were saved has none: start afresh
            missing = [key for key in self.FIELDS if key not in saved["sums"]]
            if missing:  # the types were checked on load (checkpoint.check_fields), the keys are ours
                raise CheckpointError(f"field 'metrics_window.sums' lacks {', '.join(missing)}")
            self.sums.update({key: float(saved["sums"][key]) for key in self.FIELDS})
            self.count = int(saved["count"])
            self.seconds_before = float(saved["seconds"])
        self.started = time.perf_counter()

    def state(self) -> dict:
        return {"sums": dict(self.sums), "count": self.count,
                "seconds": self.seconds_before + time.perf_counter() - self.started}

    def add(self, losses: Losses) -> None:
        values = (losses.total, losses.action, losses.perception, losses.action_accuracy, losses.perception_accuracy)
        for key, value in zip(self.FIELDS, values, strict=True):
            self.sums[key] += float(value.detach())
        self.count += 1

    def row(self, step: int, demos_per_step: int) -> dict:
        seconds = self.seconds_before + time.perf_counter() - self.started
        row: dict = {"step": step, **{key: f"{value / self.count:.6f}" for key, value in self.sums.items()}}
        row["demos_per_s"] = f"{self.count * demos_per_step / seconds:.1f}"
        return row


def _checkpoint_state(
    config: TrainConfig, shapes: Shapes, step: int, model: nn.Module, optimizer: torch.optim.Optimizer,
    dataset: str, identity: str, elapsed_s: float, window: dict | None = None,
    average: dict | None = None,
) -> dict:
    return {
        "arch": config.arch, "shapes": shapes.to_dict(), "config": dataclasses.asdict(config), "step": step,
        "model": model.state_dict(), "optimizer": optimizer.state_dict(),
        # The path the run was started with stays recorded; the identity is what resumes check.
        "dataset": dataset, "dataset_identity": identity,
        "elapsed_s": elapsed_s,
        # The losses summed since the last metrics row (_Window.state).
        "metrics_window": window,
        **({"ema": average} if average is not None else {}),
    }


def _open_metrics(path: Path, step: int) -> AppendFile:
    """The metrics CSV opened for appending after `step` (later rows of an earlier run cut). A row the
    disk refuses is cut off again and stops training with one line naming the file."""
    _trim_metrics(path, step)
    new_file = not path.exists()
    metrics = AppendFile(path)
    if new_file:
        metrics.write(_csv_lines([], header=True))
    return metrics


def train(
    dataset_dir: Path, run_dir: Path, config: TrainConfig,
    progress: Callable[[int, int, dict], None] | None = None, log: Callable[[str], None] = lambda _: None,
    rank: Rank | None = None,
) -> dict:
    """Train (or resume training) into `run_dir`; returns the last metrics row. Under torchrun `rank` is
    this process's (neural/distributed.py): every rank trains, rank 0 alone evaluates and writes."""
    run_dir = Path(run_dir)
    device = resolve_device(config.device if rank is None else rank.device(config.device))
    writes = rank is None or rank.is_first
    state = _resume_state(run_dir, config)
    identity = dataset_identity(dataset_dir)
    recorded_dataset = str(dataset_dir)
    if state is not None:
        recorded_dataset = check_same_dataset(run_dir / "checkpoint.pt", state, dataset_dir, identity, log)
    if config.sampling == "pairs":
        if rank is not None:
            raise TrainConfigError("sampling = \"pairs\" runs in one process; torchrun shares program batches only")
        train_split: SplitArrays | FramePairs = load_pairs(dataset_dir, "train", config.k, config.pairs_unseen)
        log(f"sampling pairs: {len(train_split)} frame pairs of {train_split.demos} demos")
    else:
        train_split = load_split(dataset_dir, "train", k=config.k)
    val_split = load_split(dataset_dir, "val", k=config.k, limit=config.eval_programs)
    shapes = train_split.shapes
    try:
        check_augmentation(config.augment, shapes.env)
    except ValueError as error:
        raise TrainConfigError(str(error)) from None
    model, optimizer, step = _build(config, shapes, device, run_dir, state, log)
    trained = model if rank is None else rank.wrap(model, device)
    if writes:
        run_dir.mkdir(parents=True, exist_ok=True)
        write_json_atomic(run_dir / CONFIG, {
            "config": dataclasses.asdict(config), "shapes": shapes.to_dict(),
            "provenance": provenance("plans train", dataset=recorded_dataset, dataset_identity=identity),
        })
        metrics_file = _open_metrics(run_dir / METRICS, step)
    elapsed_before = float(state.get("elapsed_s", 0.0)) if state else 0.0
    started = time.perf_counter()
    keep = set(keep_steps(config))

    weights = None
    if config.balance_perceptions and rank is not None:
        raise TrainConfigError("balance_perceptions runs in one process: torchrun's ranks weigh their shares by "
                               "token counts, which class weights would change")
    if config.balance_perceptions:
        targets = train_split.perceptions if isinstance(train_split, FramePairs) else train_split.perception_targets
        weights = torch.from_numpy(class_weights(targets, shapes.num_perceptions)).to(device)
        log(f"perception class weights (false, true): {weights.tolist()}")
    average = None
    if config.ema:
        saved_average = None if state is None else state.get("ema")
        average = start_average(model) if saved_average is None else {
            key: value.to(device) for key, value in saved_average.items()}

    def evaluated() -> nn.Module:
        """The network validation reads: the model, or a copy holding the averaged weights."""
        if average is None:
            return model
        reader = copy.deepcopy(model)
        reader.load_state_dict(averaged_state(model.state_dict(), average))
        return reader

    def checkpoint() -> None:
        saved = _checkpoint_state(config, shapes, step, model, optimizer, recorded_dataset, identity,
                                  elapsed_before + time.perf_counter() - started, window.state(), average)
        # The copy first: a crash between the two writes resumes from an earlier step and redoes this one
        # with the same batches, rewriting the same copy.
        if step in keep:
            save_checkpoint(run_dir, saved, kept_path(run_dir, step))
        save_checkpoint(run_dir, saved)

    model.train()
    try:
        window, last_row = _Window(state.get("metrics_window") if state else None), {}
    except CheckpointError as error:
        raise CheckpointError(f"{run_dir / CHECKPOINT}: {error}") from None
    if progress is not None:
        progress(step, config.steps, {})
    try:
        while step < config.steps:
            window.add(training_step(trained, optimizer, config, train_split, step, device, rank, weights))
            if average is not None:
                update_average(average, model, config.ema, step)
            step += 1
            last = step == config.steps
            if writes and (step % config.log_every == 0 or last):
                row = window.row(step, config.batch_size * (1 if config.sampling == "pairs" else config.k))
                if step % config.eval_every == 0 or last:
                    row.update({key: f"{value:.6f}" for key, value in evaluate(evaluated(), val_split, device).items()})
                row["elapsed_s"] = f"{elapsed_before + time.perf_counter() - started:.1f}"
                metrics_file.write(_csv_lines([row]))
                last_row = row
                window = _Window()
            if writes and (step % config.checkpoint_every == 0 or last or step in keep):
                checkpoint()
            if progress is not None:
                progress(step, config.steps, last_row)
    finally:
        if writes:
            metrics_file.close()
    if state is not None and int(state["step"]) >= config.steps:
        log(f"{run_dir}: already trained for {state['step']} steps (>= {config.steps}); nothing to do")
    return last_row
