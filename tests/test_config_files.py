"""Configs that compose (plans_py.runtime.config_files): `extends` takes a base config's tables, `unset` drops
some of its keys, a table overrides key by key; the shipped variants are written that way, and each
expands to exactly the settings recorded for it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from tests.test_reproduce import TINY, reproduce

from plans_py.reproduce.config import load_config
from plans_py.runtime.config_files import ConfigFileError, copy_text, expanded_text, parse_toml, read_config_file
from plans_py.runtime.config_values import ConfigValueError, read_table

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "tests" / "data" / "config_contents.json"
REWRITE = "PLANS_WRITE_CONFIGS"


def test_every_shipped_config_expands_to_its_recorded_settings():
    """A base config's change reaches every config that extends it: this test names each one that
    changed, so that the change is made on purpose (`PLANS_WRITE_CONFIGS=1` records the new settings)."""
    expanded = {path.stem: read_config_file(path) for path in sorted((ROOT / "configs").glob("*.toml"))}
    if os.environ.get(REWRITE):
        RECORD.write_text(json.dumps(expanded, indent=1, sort_keys=True) + "\n")
    recorded = json.loads(RECORD.read_text())
    assert sorted(expanded) == sorted(recorded), f"configs added or removed; record them with {REWRITE}=1"
    changed = [name for name in expanded if expanded[name] != recorded[name]]
    assert not changed, f"these configs now expand to other settings: {changed}; if meant, {REWRITE}=1"


def test_the_variants_extend_their_base():
    assert "extends" in parse_toml(ROOT / "configs" / "vizdoom-medium-locked.toml")
    medium = read_config_file(ROOT / "configs" / "vizdoom-medium.toml")
    locked = read_config_file(ROOT / "configs" / "vizdoom-medium-locked.toml")
    assert locked["train"] == medium["train"] and locked["dataset"] == medium["dataset"]
    assert "profile" not in locked["solve"] and locked["solve"]["variants"][0] == "paper"


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def test_tables_override_key_by_key_and_unset_drops_keys(tmp_path):
    write(tmp_path, "base", '[train]\nsteps = 10\nlr = 1e-3\n\n[solve]\nprofile = "paper"\ntimeout = 30\n')
    write(tmp_path, "middle", 'extends = "base"\n[train]\nsteps = 20\n')
    child = write(tmp_path, "child", 'extends = "middle.toml"\nunset = ["solve.profile"]\n'
                                     '[solve]\nvariants = ["paper"]\n[prior]\nkind = "pcfg"\n')
    assert read_config_file(child) == {"train": {"steps": 20, "lr": 1e-3}, "solve": {"timeout": 30,
                                       "variants": ["paper"]}, "prior": {"kind": "pcfg"}}
    assert read_table(child, "train", None).values == {"steps": 20, "lr": 1e-3}  # as `plans train --config` reads it


@pytest.mark.parametrize("text, message", [
    ('extends = "nowhere"\n', r"extends = 'nowhere': no such config"),
    ('extends = "me"\n', r"extends makes a cycle"),
    ('extends = "base"\nunset = ["solve.profile"]\n', r"unset 'solve.profile': its base does not set"),
    ('extends = "base"\nunset = "train.steps"\n', r"expected a list of \"TABLE.KEY\" strings"),
    ('unset = ["train.steps"]\n', r"unset without extends"),
    ('extends = "base"\nsteps = 3\n', r"steps = 3: expected a table"),
    ('extends = 3\n', r"extends = 3: expected a config name"),
])
def test_bad_compositions_are_one_line_naming_the_file(tmp_path, text, message):
    write(tmp_path, "base", "[train]\nsteps = 10\n")
    path = write(tmp_path, "me", text)
    with pytest.raises(ConfigFileError, match=message) as error:
        read_config_file(path)
    assert str(path) in str(error.value)
    with pytest.raises(ConfigValueError, match=message):  # as every command reading a config sees it
        load_config(path)


def test_a_bare_name_not_beside_the_file_is_the_packaged_config(tmp_path):
    path = write(tmp_path, "mine", 'extends = "karel-quick"\n[experiment]\nname = "mine"\n')
    config = load_config(path)
    assert config.name == "mine" and config.train == load_config(ROOT / "configs" / "karel-quick.toml").train


def test_expanded_text_reads_back_as_the_same_settings(tmp_path):
    write(tmp_path, "base", '[experiment]\nname = "a \\"quoted\\" name"\n[train]\nlr = 1e-3\nclip_norm = 20.0\n'
                            'steps = 7\naugment = "mirror"\n[infer]\nk = [1, 5]\noracle = false\nnoise = [0.001]\n')
    child = write(tmp_path, "child", 'extends = "base"\n[train]\nsteps = 8\n')
    copy = tmp_path / "copy.toml"
    copy.write_text(expanded_text(child))
    assert read_config_file(copy) == read_config_file(child) and "extends" not in parse_toml(copy)
    assert copy_text(tmp_path / "base.toml") == (tmp_path / "base.toml").read_text()  # comments and all


def test_reproduce_copies_the_expanded_config_into_the_run(tmp_path, capsys, monkeypatch):
    write(tmp_path, "tiny", TINY)
    child = write(tmp_path, "child", 'extends = "tiny"\n[experiment]\nname = "child"\n[train]\nsteps = 3\n')
    run = tmp_path / "run"
    reproduce(child, run, "--stop-after", "train", capsys=capsys, monkeypatch=monkeypatch)
    copied = run / "config.toml"
    assert "extends" not in parse_toml(copied) and read_config_file(copied) == read_config_file(child)
    state = json.loads((run / "models" / "seed_0" / "metrics.csv").read_text().splitlines()[-1].split(",")[0])
    assert state == 3  # the child's steps, read by `plans train --config RUN_DIR/config.toml`
