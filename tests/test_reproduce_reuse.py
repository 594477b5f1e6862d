"""`plans reproduce --reuse-from OTHER_RUN`: a run starts from another run's dataset and network when, and
only when, they were made with the same config values; the other run is never changed."""

import hashlib
import json
import sys
from pathlib import Path

import pytest
from tests.test_reproduce import TINY, in_process, reproduce

import plans_py.reproduce.stages
from plans_py.identity import dataset_identity
from plans_py.reproduce.reuse import mismatch

# The source run keeps two checkpoints more than TINY asks for: the same weights, extra files.
SOURCE = TINY.replace("eval_programs = 4", "eval_programs = 4\nkeep_checkpoints = [0.5, 1.0]")


def tree_digest(root: Path) -> str:
    """One hash of every file's path and bytes under `root`."""
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


@pytest.fixture(scope="module")
def source_run(tmp_path_factory):
    """A run whose generate and train stages are complete (the rest not run)."""
    root = tmp_path_factory.mktemp("source")
    config = root / "source.toml"
    config.write_text(SOURCE)
    run = root / "run"
    monkeypatch = pytest.MonkeyPatch()
    capsys = _Quiet()
    try:
        reproduce(config, run, "--stop-after", "train", capsys=capsys, monkeypatch=monkeypatch)
    finally:
        monkeypatch.undo()
    return run


class _Quiet:
    """capsys stand-in for the module fixture (pytest's capsys is function-scoped)."""

    def readouterr(self):
        class Captured:
            out = ""
            err = ""

        return Captured()


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_same_settings_are_copied_and_the_source_is_untouched(source_run, tmp_path, capsys, monkeypatch):
    before = tree_digest(source_run)
    config = write(tmp_path, "tiny.toml", TINY)
    run = tmp_path / "run"
    planned = reproduce(config, run, "--dry-run", "--reuse-from", str(source_run), capsys=capsys,
                        monkeypatch=monkeypatch)
    assert f"reuse  generate  (from {source_run})" in planned and "reuse  train seed 0" in planned
    assert not run.exists()  # a dry run creates nothing

    output = reproduce(config, run, "--reuse-from", str(source_run), capsys=capsys, monkeypatch=monkeypatch)
    assert "reuse generate: copying" in output and "reuse train seed 0: copying" in output
    assert "generate: done already" in output and "train seed 0: done already" in output
    assert dataset_identity(run / "dataset") == dataset_identity(source_run / "dataset")
    assert (run / "models" / "seed_0" / "checkpoints" / "step_3.pt").exists()  # copied whole, extras included
    assert tree_digest(source_run) == before
    # The copy is recorded with the time it took there, and the report says so.
    timing = json.loads((run / "timing.json").read_text())
    there = json.loads((source_run / "timing.json").read_text())["stages_s"]
    assert timing["reused"]["train seed 0"] == {"from": str(source_run), "seconds_there": there["train seed 0"]}
    assert timing["train_s_per_model"] == pytest.approx(there["train seed 0"])
    assert "generate" not in timing["stages_s"]
    assert "Copied from another run" in (run / "report.md").read_text()
    # A second run of the same command has nothing to copy.
    again = reproduce(config, run, "--reuse-from", str(source_run), capsys=capsys, monkeypatch=monkeypatch)
    assert "complete here already" in again and "copying" not in again


def test_other_settings_are_not_copied(source_run, tmp_path, capsys, monkeypatch):
    other_data = write(tmp_path, "data.toml", TINY.replace("num_train = 30", "num_train = 31"))
    planned = reproduce(other_data, tmp_path / "a", "--dry-run", "--reuse-from", str(source_run), capsys=capsys,
                        monkeypatch=monkeypatch)
    assert "todo  generate" in planned and "todo  train seed 0" in planned
    assert "[dataset] num_train = 31 here, 30 there" in planned

    # The same data, another network: the dataset is copied, the network trained here.
    other_lr = write(tmp_path, "lr.toml", TINY.replace("steps = 6", "steps = 6\nlr = 5e-4"))
    planned = reproduce(other_lr, tmp_path / "b", "--dry-run", "--reuse-from", str(source_run), capsys=capsys,
                        monkeypatch=monkeypatch)
    assert "reuse  generate" in planned and "todo  train seed 0" in planned
    assert "[train] lr = 0.0005 here, (not set) there" in planned

    # A checkpoint the source did not keep cannot come from it.
    more = write(tmp_path, "more.toml", SOURCE.replace("[0.5, 1.0]", "[0.25, 1.0]"))
    planned = reproduce(more, tmp_path / "c", "--dry-run", "--reuse-from", str(source_run), capsys=capsys,
                        monkeypatch=monkeypatch)
    assert "todo  train seed 0" in planned and "[train] keep_checkpoints" in planned


def test_a_partial_output_here_is_resumed_not_replaced(source_run, tmp_path, capsys, monkeypatch):
    config = write(tmp_path, "tiny.toml", TINY)
    run = tmp_path / "run"
    (run / "dataset").mkdir(parents=True)
    planned = reproduce(config, run, "--dry-run", "--reuse-from", str(source_run), capsys=capsys,
                        monkeypatch=monkeypatch)
    assert "todo  generate" in planned and "exists (partial)" in planned


def test_only_a_reproduce_run_directory_can_be_reused(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(plans_py.reproduce.stages, "run_child", in_process)
    config = write(tmp_path, "tiny.toml", TINY)
    (tmp_path / "elsewhere").mkdir()
    code = in_process((sys.executable, "-m", "plans_py", "reproduce", "--config", str(config), "--out",
                       str(tmp_path / "run"), "--dry-run", "--reuse-from", str(tmp_path / "elsewhere")))
    assert code == 1 and "no stages.json there" in capsys.readouterr().err


def test_mismatch_names_the_first_differing_key():
    assert mismatch({"[dataset] seed": 1}, {"[dataset] seed": 1}) is None
    assert mismatch({"[dataset] seed": 1}, {"[dataset] seed": 2}) == "[dataset] seed = 2 here, 1 there"
    assert mismatch({"[train] keep_checkpoints": [0.5, 1.0]}, {}) is None
    assert mismatch({"[train] keep_checkpoints": [0.5, 1.0]}, {"[train] keep_checkpoints": [1.0]}) is None
    assert mismatch({}, {"[train] keep_checkpoints": [1.0]}) == "[train] keep_checkpoints = [1.0] here, (not set) there"
