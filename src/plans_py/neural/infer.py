"""Network inference: greedy decoding of every seen demonstration of a split into specs.h5.

For each demonstration: the predicted actions up to the first <e> (dropped), the perceptions of the
n + 1 states up to and including the one at which <e> was emitted, and the confidence (softmax
probability of the chosen class) of every one of those tokens. A demonstration for which no <e> is
produced within the maximum length is left out of the specs and counted in `ProgramSpec.dropped`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from plans_py.formats.specs import DemoSpec, ProgramSpec, SpecsWriter
from plans_py.identity import dataset_identity
from plans_py.neural.average import averaged_state
from plans_py.neural.calibrate import fit_temperatures
from plans_py.neural.checkpoint import CHECKPOINT, check_compatible, kept_path, load_checkpoint, restore
from plans_py.neural.data import Shapes, load_split
from plans_py.neural.metrics import CALIBRATION_EDGES, calibration_counts, exact_demos
from plans_py.neural.model import Prediction, build_model
from plans_py.neural.train import autocast, resolve_device, to_device
from plans_py.neural.tta import check_tta, decode
from plans_py.runtime.provenance import provenance


def model_from_checkpoint(path: Path, state: dict, device: torch.device) -> torch.nn.Module:
    """The trained model of a loaded checkpoint, in eval mode (batch norm on its moving averages), with
    the averaged weights where the run kept an average (`[train] ema`, neural/average.py)."""
    model = build_model(state["arch"], Shapes.from_dict(state["shapes"]))
    restore(path, model, averaged_state(state["model"], state.get("ema")))
    return model.to(device).eval()


def demo_specs(prediction: Prediction, row: int, k: int) -> tuple[list[DemoSpec], int]:
    """The DemoSpecs of the k demos of program `row` of a batch (sequences row*k ... row*k + k - 1)."""
    ended = prediction.num_actions.cpu().numpy()
    actions = prediction.actions.cpu().numpy()
    action_conf = prediction.action_conf.float().cpu().numpy()
    percepts = prediction.perceptions.cpu().numpy()
    percept_conf = prediction.perception_conf.float().cpu().numpy()
    demos, dropped = [], 0
    for j in range(k):
        i = row * k + j
        n = int(ended[i])
        if n < 0:
            dropped += 1
            continue
        demos.append(DemoSpec(
            demo_index=j, actions=tuple(int(a) for a in actions[i, :n]),
            action_conf=action_conf[i, :n].astype(np.float64), perceptions=percepts[i, : n + 1].astype(bool),
            perception_conf=percept_conf[i, : n + 1].astype(np.float64),
        ))
    return demos, dropped


def infer_specs(
    dataset_dir: Path, run_dir: Path, out: Path, split: str = "test", k: int | None = None, batch_size: int = 32,
    device: str = "cpu", progress: Callable[[int, int], None] | None = None, step: int | None = None,
    tta: str = "none", calibrate: bool = False,
) -> dict:
    """Decode the first k seen demos of every program of `split` into `out` (specs.h5); return a summary,
    with the confidence calibration of the specs' tokens against the dataset's ground truth.

    k defaults to the k the network was trained with (capped by what the dataset stores); `step` takes
    the checkpoint kept at that step (checkpoints/step_N.pt) instead of the last one; `tta` "mirror" reads
    every ViZDoom demonstration mirrored as well and decodes the average (neural/tta.py); `calibrate`
    first fits one temperature per head on the val split's first k demos and divides the logits by it
    (neural/calibrate.py): the tokens stay, the confidences move towards the accuracy."""
    torch_device = resolve_device(device)
    state = load_checkpoint(run_dir, step=step)
    checkpoint_file = Path(run_dir) / CHECKPOINT if step is None else kept_path(run_dir, step)
    if k is None:
        k = int(state["config"]["k"])
    trained = Shapes.from_dict(state["shapes"])
    data = load_split(dataset_dir, split, k=k, max_len=trained.max_len)
    check_compatible(checkpoint_file, state, data.shapes)
    arch = state["arch"]
    check_tta(tta, data.shapes.env, arch)
    if calibrate and arch not in ("aligned", "paired"):
        raise ValueError(f"--calibrate needs a frame-aligned network (aligned or paired); this one is {arch!r}, "
                         "whose greedy decoding gives no per-token distributions to scale")
    model = model_from_checkpoint(checkpoint_file, state, torch_device)
    temperatures = _temperatures(model, dataset_dir, k, trained.max_len, torch_device, tta) if calibrate else None
    calibrated = {} if temperatures is None else {"temperatures": temperatures.to_dict()}
    meta = provenance("plans infer", dataset=str(dataset_dir), run=str(run_dir), split=split, k=k,
                      checkpoint_step=int(state["step"]), arch=arch, tta=tta, **calibrated)
    tally = _Tally()
    started = time.perf_counter()
    with SpecsWriter(out, env=data.shapes.env, k=k, source=f"network:{arch}", num_actions=data.shapes.num_actions,
                     num_perceptions=data.shapes.num_perceptions, provenance=meta,
                     dataset_identity=dataset_identity(dataset_dir)) as writer:
        for begin in range(0, len(data), batch_size):
            rows = np.arange(begin, min(begin + batch_size, len(data)))
            frames, lengths, actions, percepts = to_device(data, rows, torch_device)
            with torch.no_grad(), autocast(torch_device):
                prediction = decode(model, frames, lengths, tta, temperatures)
            tally.add(prediction, lengths, actions, percepts, k)
            for r, program in enumerate(rows):
                demos, dropped = demo_specs(prediction, r, k)
                tally.dropped += dropped
                writer.write(ProgramSpec(data.ids[program], tuple(demos), dropped))
            if progress is not None:
                progress(int(rows[-1]) + 1, len(data))
    seconds = time.perf_counter() - started
    programs = len(data)
    return {
        "programs": programs, "demos": programs * k, "dropped_demos": tally.dropped,
        "exact_demo_fraction": tally.exact_demos / (programs * k),
        "exact_program_fraction": tally.exact_programs / programs,
        "seconds_per_program": seconds / programs, "arch": arch, "k": k, "split": split, "out": str(out),
        "checkpoint_step": int(state["step"]), "tta": tta, **calibrated,
        "calibration": {"edges": list(CALIBRATION_EDGES), **tally.calibration},
    }


def _temperatures(model, dataset_dir: Path, k: int, max_len: int, device: torch.device, tta: str):
    """One temperature per head, fitted on the val split's first k demos (neural/calibrate.py)."""
    with autocast(device):
        return fit_temperatures(model, load_split(dataset_dir, "val", k=k, max_len=max_len), device, tta)


class _Tally:
    """What the summary counts over the batches: exact demos and programs, dropped demos, and the
    calibration counts per confidence bin."""

    def __init__(self) -> None:
        self.exact_demos = self.exact_programs = self.dropped = 0
        bins = len(CALIBRATION_EDGES) - 1
        self.calibration = {name: {"tokens": [0] * bins, "correct": [0] * bins} for name in ("action", "perception")}

    def add(self, prediction: Prediction, lengths, actions, percepts, k: int) -> None:
        exact = exact_demos(prediction, lengths, actions, percepts).view(-1, k).cpu()
        self.exact_demos += int(exact.sum())
        self.exact_programs += int(exact.all(dim=1).sum())
        for name, counts in calibration_counts(prediction, lengths, actions, percepts).items():
            for key, values in counts.items():
                self.calibration[name][key] = [a + b for a, b in zip(self.calibration[name][key], values, strict=True)]
