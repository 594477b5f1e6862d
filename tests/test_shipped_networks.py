"""Shipped networks (plans_py.neural.shipped): a trained run published as weights, config and manifest
reads back as the same network, `plans infer --checkpoint NAME` finds it, and a damaged file is refused."""

from __future__ import annotations

import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from plans_py.neural.checkpoint import CheckpointError
from plans_py.neural.shipped import MANIFEST, publish, resolve_network, shipped_networks
from plans_py.neural.train import TrainConfig, train


def plans(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "plans_py", "-q", *args], capture_output=True, text=True)


def tokens(path) -> dict[str, np.ndarray]:
    """Every array of a specs file's programs, by path (provenance aside)."""
    out = {}
    with h5py.File(path, "r") as file:
        file.visititems(lambda name, item: out.__setitem__(name, item[()]) if isinstance(item, h5py.Dataset)
                        else None)
    return out


@pytest.fixture(scope="module")
def published(karel_dataset, tmp_path_factory):
    dataset = karel_dataset(30, 6, 4)
    root = tmp_path_factory.mktemp("shipped")
    run = root.parent / "run"
    train(dataset, run, TrainConfig(arch="aligned", steps=4, batch_size=4, k=10, checkpoint_every=2, log_every=2,
                                    eval_every=4, eval_programs=4))
    manifest = publish(run, dataset, "tiny", root)
    return dataset, run, root, manifest


def test_a_published_network_is_the_trained_one_in_a_few_files(published, tmp_path):
    dataset, run, root, manifest = published
    assert sorted(p.name for p in (root / "tiny").iterdir()) == ["checkpoint.pt", "config.json", MANIFEST]
    assert (root / "tiny" / "checkpoint.pt").stat().st_size < (run / "checkpoint.pt").stat().st_size  # no optimiser
    assert manifest["arch"] == "aligned" and manifest["step"] == 4 and manifest["dataset"]["num_train"] == 30
    assert set(manifest["spec_quality"]) == {"val", "test"}
    assert 0 <= manifest["spec_quality"]["test"]["exact_demo_fraction"] <= 1
    assert manifest["config"]["steps"] == 4 and manifest["config"]["arch"] == "aligned"  # the [train] settings
    assert str(run) not in (root / "tiny" / MANIFEST).read_text()  # no local paths published
    directory = resolve_network("tiny", root)
    for source, name in ((run, "trained.h5"), (directory, "shipped.h5")):
        result = plans("infer", str(dataset), str(source), "--k", "10", "--out", str(tmp_path / name))
        assert result.returncode == 0, result.stderr
    trained, shipped = tokens(tmp_path / "trained.h5"), tokens(tmp_path / "shipped.h5")
    assert trained.keys() == shipped.keys() and all(np.array_equal(trained[k], shipped[k]) for k in trained)
    assert shipped_networks(root)["tiny"].line().startswith("tiny: aligned on karel (seed 123, 30 training")


def test_a_damaged_or_unknown_network_is_refused(published, tmp_path):
    _, _, root, _ = published
    copy = tmp_path / "root"
    shutil.copytree(root / "tiny", copy / "tiny")
    data = bytearray((copy / "tiny" / "checkpoint.pt").read_bytes())
    data[-10] ^= 0xFF
    (copy / "tiny" / "checkpoint.pt").write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="SHA-256 is not the one"):
        resolve_network("tiny", copy)
    with pytest.raises(CheckpointError, match="no shipped network of that name.*shipped: tiny"):
        resolve_network("karel-huge", copy)
    with pytest.raises(CheckpointError, match="exists; remove it"):
        publish(published[1], published[0], "tiny", root)


def test_infer_takes_a_run_directory_as_checkpoint_and_refuses_both(published, tmp_path):
    dataset, run, _, _ = published
    out = tmp_path / "s.h5"
    assert plans("infer", str(dataset), "--checkpoint", str(run), "--k", "10", "--out", str(out)).returncode == 0
    result = plans("infer", str(dataset), str(run), "--checkpoint", str(run), "--out", str(tmp_path / "t.h5"))
    assert result.returncode == 2 and "not both" in result.stderr
    result = plans("infer", str(dataset), "--checkpoint", "no-such-network", "--out", str(tmp_path / "u.h5"))
    assert result.returncode == 1 and "no shipped network of that name" in result.stderr
    listing = plans("infer", "--list-checkpoints")
    assert listing.returncode == 0 and listing.stdout.strip()
