"""Trained networks shipped with plans-py, so that specs can be read off demonstrations without training
first (`plans infer DATASET --checkpoint NAME`, `plans infer --list-checkpoints`; docs/neural.md,
"Shipped networks").

Each lives in plans_py/networks/NAME/, NAME being the config that trained it, as a run directory that
`plans infer` reads like any other: `checkpoint.pt` (the weights only: the optimiser state and the
weight average are folded away, so a few MB), `config.json`, and `manifest.json` with the checkpoint's
SHA-256, the [train] settings, the dataset it was trained on (environment, seed, sizes, identity), the
step, and the specs' quality on that dataset's val and test splits. The SHA-256 is checked before a
shipped network is used: a damaged or replaced file is refused, naming it.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from plans_py.identity import dataset_identity, file_sha256
from plans_py.neural.checkpoint import CHECKPOINT, CONFIG, CheckpointError, load_checkpoint, save_checkpoint
from plans_py.runtime.files import write_json_atomic

MANIFEST = "manifest.json"
QUALITY_KEYS = ("exact_demo_fraction", "exact_program_fraction", "programs", "demos")


@dataclass(frozen=True)
class ShippedNetwork:
    name: str
    directory: Path
    manifest: dict

    def line(self) -> str:
        """One line for `plans infer --list-checkpoints`."""
        quality = self.manifest.get("spec_quality", {})
        shown = ", ".join(f"{split} {100 * q['exact_demo_fraction']:.1f} % demos exact"
                          for split, q in quality.items())
        data = self.manifest.get("dataset", {})
        return (f"{self.name}: {self.manifest.get('arch')} on {data.get('env')} (seed {data.get('seed')}, "
                f"{data.get('num_train', '?'):,} training programs), step {self.manifest.get('step')}; {shown}")


def networks_dir() -> Path:
    from importlib import resources

    return Path(str(resources.files("plans_py") / "networks"))


def shipped_networks(root: Path | None = None) -> dict[str, ShippedNetwork]:
    """The shipped networks by name (the folders of `root` that hold a manifest)."""
    root = networks_dir() if root is None else root
    if not root.is_dir():
        return {}
    return {folder.name: ShippedNetwork(folder.name, folder, json.loads((folder / MANIFEST).read_text()))
            for folder in sorted(root.iterdir()) if (folder / MANIFEST).is_file()}


def resolve_network(name: str, root: Path | None = None) -> Path:
    """The run directory of shipped network `name`, its checkpoint's SHA-256 checked against the manifest."""
    networks = shipped_networks(root)
    if name not in networks:
        known = ", ".join(networks) or "none in this installation"
        raise CheckpointError(f"--checkpoint {name!r}: no shipped network of that name and no run directory "
                              f"there; shipped: {known}")
    network = networks[name]
    path = network.directory / CHECKPOINT
    if not path.is_file() or file_sha256(path) != network.manifest.get("sha256"):
        raise CheckpointError(f"{path}: its SHA-256 is not the one {network.directory / MANIFEST} records; "
                              "the shipped network is damaged or was replaced (reinstall plans-py)")
    return network.directory


def publish(run_dir: Path, dataset_dir: Path, name: str, root: Path, device: str = "cpu") -> dict:
    """Write RUN_DIR's network as shipped network `name` under `root`: the weights only, its config, and a
    manifest with the specs' quality on DATASET_DIR's val and test splits (the dataset it was trained on)."""
    from plans_py.data.dataset import Dataset
    from plans_py.neural.average import averaged_state
    from plans_py.neural.infer import infer_specs

    state = load_checkpoint(run_dir)
    identity = dataset_identity(dataset_dir)
    if state.get("dataset_identity") not in (None, identity):
        raise CheckpointError(f"{run_dir}: trained on another dataset than {dataset_dir} (its identity differs): "
                              "the manifest's spec quality would describe other data")
    target = root / name
    if target.exists():
        raise CheckpointError(f"{target}: exists; remove it to publish {name!r} again")
    # Local paths stay out of a file that is published; the dataset's identity stays in.
    dropped = ("optimizer", "ema", "metrics_window", "dataset", "format")
    weights = {key: value for key, value in state.items() if key not in dropped}
    weights["model"] = averaged_state(state["model"], state.get("ema"))
    weights["optimizer"] = {}  # a shipped network is read, never resumed
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        staged = Path(tmp) / name
        save_checkpoint(staged, weights)
        shutil.copyfile(Path(run_dir) / CONFIG, staged / CONFIG)
        quality = {}
        for split in ("val", "test"):
            summary = infer_specs(dataset_dir, staged, Path(tmp) / f"{split}.h5", split=split, device=device)
            quality[split] = {key: summary[key] for key in QUALITY_KEYS}
        with Dataset(dataset_dir) as dataset:
            data = {"env": dataset.env, "identity": identity, **{f"num_{s}": len(dataset.split(s))
                                                               for s in ("train", "test", "val")}}
        generation = json.loads((Path(dataset_dir) / "generation.json").read_text())
        data["seed"] = generation.get("seed")
        manifest = {"name": name, "arch": state["arch"], "step": state["step"],
                    "sha256": file_sha256(staged / CHECKPOINT), "config": state["config"], "dataset": data,
                    "spec_quality": quality}
        write_json_atomic(staged / MANIFEST, manifest)
        staged.rename(target)
    return manifest
