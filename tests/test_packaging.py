"""Package data: the Racket files and the named configs ship inside plans_py, and a bare config name
resolves to the packaged file."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from plans_py.reproduce.config import ConfigError, load_config, packaged_configs, resolve_config
from plans_py.synth.rosette_backend import CHECK, WORKER

ROOT = Path(__file__).resolve().parents[1]


def test_the_worker_and_the_check_are_package_files():
    assert WORKER.is_file() and CHECK.is_file()
    assert WORKER.parent.name == "rosette" and WORKER.parent.parent.name == "plans_py"


def test_packaged_configs_are_the_repository_configs():
    names = packaged_configs()
    assert "karel-quick" in names and "vizdoom-paper" in names
    assert {p.name for p in names.values()} == {p.name for p in (ROOT / "configs").glob("*.toml")}
    assert names["karel-quick"].read_bytes() == (ROOT / "configs" / "karel-quick.toml").read_bytes()


@pytest.mark.parametrize("name", ["karel-quick", "karel-quick.toml"])
def test_a_bare_name_is_the_packaged_config(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no configs/ here, as after a plain pip install
    assert resolve_config(name) == packaged_configs()["karel-quick"]
    assert load_config(name).name == load_config(ROOT / "configs" / "karel-quick.toml").name


def test_a_path_that_exists_wins_over_a_packaged_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("karel-quick").write_text('[experiment]\nname = "mine"\nseeds = []\n')
    assert load_config("karel-quick").name == "mine"


def test_an_unknown_name_lists_the_packaged_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"karel-quik: no such config file.*expected one of: .*karel-quick"):
        load_config("karel-quik")
    with pytest.raises(ConfigError, match=r"no such config file \(see configs/"):
        load_config("elsewhere/karel-quick.toml")


def test_the_wheel_holds_the_rkt_and_toml_files(tmp_path):
    # Build from a copy, so that the build's own folders (build/, *.egg-info) stay out of the tree.
    source = tmp_path / "src-copy"
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "configs"):
        (shutil.copytree if (ROOT / name).is_dir() else shutil.copy)(ROOT / name, source / name)
    shutil.copytree(ROOT / "src", source / "src", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "compiled"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path / "wheel")], cwd=source, check=True, capture_output=True, timeout=300)
    (wheel,) = (tmp_path / "wheel").glob("plans_py-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"plans_py/rosette/worker.rkt", "plans_py/rosette/check.rkt"} <= names
    assert {f"plans_py/configs/{p.name}" for p in (ROOT / "configs").glob("*.toml")} <= names
