"""benchmarks/train_variants.py: [train] variants with overrides, checked as `plans train --config` checks
its table, trained side by side on the same data."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import train_variants  # noqa: E402  (benchmarks/ is not a package)

CONFIG = """
[train]
arch = "aligned"
steps = 2
batch_size = 2
k = 4
checkpoint_every = 2
log_every = 1
eval_every = 2
eval_programs = 2
"""


def test_variants_parse_to_checked_train_configs(tmp_path):
    assert train_variants.parse_variants("base=;fast=lr=0.01,augment=\"dihedral\"") == [
        ("base", {}), ("fast", {"lr": 0.01, "augment": "dihedral"})]
    for text, message in (("a=;a=", "distinct names"), ("x y=steps=1", "NAME a plain word"),
                          ("a=steps", "is not FIELD=VALUE"), ("a=augment=dihedral", "strings need quotes")):
        with pytest.raises(SystemExit, match=message):
            train_variants.parse_variants(text)
    config = tmp_path / "c.toml"
    config.write_text(CONFIG)
    with pytest.raises(SystemExit, match=r"--variants b: .*\[train\] unknown key 'stpes'"):
        train_variants.main(["DATA", str(tmp_path / "out"), "--config", str(config), "--variants", "b=stpes=3"])
    with pytest.raises(SystemExit, match="give seeds with --seeds"):
        train_variants.main(["DATA", str(tmp_path / "out"), "--config", str(config), "--variants", "b=seed=3"])


def test_every_variant_and_seed_is_trained_and_its_curve_written(karel_dataset, tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text(CONFIG)
    out = tmp_path / "out"
    train_variants.main([str(karel_dataset(8, 6, 4)), str(out), "--config", str(config), "--variants",
                         "base=;slow=lr=1e-4", "--seeds", "0", "1", "--threads", "1"])
    curves = json.loads((out / "curves.json").read_text())
    assert sorted(curves["curves"]) == ["base/seed0", "base/seed1", "slow/seed0", "slow/seed1"]
    assert curves["runs"]["slow/seed1"]["lr"] == 1e-4 and curves["runs"]["slow/seed1"]["seed"] == 1
    assert all(points and points[-1]["step"] == 2 for points in curves["curves"].values())
    assert "validation exact-demo fraction" in capsys.readouterr().out
