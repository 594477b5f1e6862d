"""Hostile files and paths: a checkpoint never runs code, and no output is written through a link onto an
input, onto a file of another kind, or into a FIFO, a device or a socket."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tests.test_reliability_data import invoke, refused

from plans_py.neural.checkpoint import CheckpointError, load_checkpoint
from plans_py.neural.train import TrainConfig, train
from plans_py.synth.oracle import oracle_specs

ROOT = Path(__file__).resolve().parents[1]


class _RunsCode:
    """Pickled as a call of `os.system`: loading it without weights_only would run the command."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def dataset(karel_dataset) -> Path:
    return karel_dataset(24, 4, 4)


@pytest.fixture()
def run(dataset, tmp_path) -> Path:
    out = tmp_path / "run"
    train(dataset, out, TrainConfig(arch="aligned", steps=2, batch_size=4, k=3, checkpoint_every=2, log_every=1,
                                    eval_every=2, eval_programs=4, seed=1))
    return out


def _poison(run: Path, marker: Path) -> None:
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    state["config"]["note"] = _RunsCode(marker)
    torch.save(state, run / "checkpoint.pt")


def test_a_checkpoint_that_would_run_code_is_refused_by_infer(dataset, run, tmp_path):
    marker = tmp_path / "pwned"
    _poison(run, marker)
    result = invoke("infer", dataset, run, "--out", tmp_path / "specs.h5")
    refused(result, "checkpoint.pt", "weights_only")
    assert not marker.exists()
    assert not (tmp_path / "specs.h5").exists()


def test_a_checkpoint_that_would_run_code_is_refused_by_a_resumed_train(dataset, run, tmp_path):
    marker = tmp_path / "pwned"
    _poison(run, marker)
    result = invoke("train", dataset, "--out", run, "--arch", "aligned", "--steps", "4")
    refused(result, "checkpoint.pt", "posix.system")
    assert not marker.exists()


def test_the_refusal_is_one_line_on_stderr_of_the_real_command(dataset, run, tmp_path):
    marker = tmp_path / "pwned"
    _poison(run, marker)
    done = subprocess.run([sys.executable, "-m", "plans_py", "infer", str(dataset), str(run), "--out",
                           str(tmp_path / "specs.h5")], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert [line for line in done.stderr.splitlines() if line.startswith("Error:")] == done.stderr.splitlines()[-1:]
    assert not marker.exists()


@pytest.mark.parametrize("field", ["config", "model", "shapes", "step", "arch"])
def test_a_checkpoint_without_a_field_names_it(dataset, run, tmp_path, field):
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    del state[field]
    torch.save(state, run / "checkpoint.pt")
    with pytest.raises(CheckpointError, match=f"field '{field}' is missing"):
        load_checkpoint(run)
    refused(invoke("infer", dataset, run, "--out", tmp_path / "specs.h5"), f"'{field}'")


@pytest.mark.parametrize("change,words", [
    (lambda s: s.update(step="7"), ("'step'", "str", "int")),
    (lambda s: s.update(arch="gpt"), ("'arch'", "gpt")),
    (lambda s: s["config"].update(k=0), ("'config.k'",)),
    (lambda s: s["shapes"].pop("max_len"), ("'shapes.max_len'",)),
    (lambda s: s["model"].update(extra=[1, 2]), ("'model.extra'", "tensor")),
])
def test_a_checkpoint_with_a_mistyped_field_names_it(run, change, words):
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    change(state)
    torch.save(state, run / "checkpoint.pt")
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(run)
    assert all(word in str(error.value) for word in words), str(error.value)


def test_a_resume_with_a_foreign_config_field_is_one_line(dataset, run):
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    state["config"]["unknown_setting"] = 1
    torch.save(state, run / "checkpoint.pt")
    refused(invoke("train", dataset, "--out", run, "--arch", "aligned", "--steps", "4"), "field 'config'")


# -- plans show --out ------------------------------------------------------------------------------------


@pytest.fixture()
def own_dataset(dataset, tmp_path) -> Path:
    copy = tmp_path / "ds"
    shutil.copytree(dataset, copy)
    return copy


@pytest.mark.parametrize("link", [os.symlink, os.link])
def test_show_refuses_an_out_linked_to_the_dataset(own_dataset, tmp_path, link):
    data = own_dataset / "data.hdf5"
    before = data.read_bytes()
    evil = tmp_path / "evil.png"
    link(data, evil)
    refused(invoke("show", own_dataset, "0", "--out", evil), "evil.png", "input")
    assert data.read_bytes() == before


def test_show_refuses_to_overwrite_specs_or_results(own_dataset, tmp_path):
    specs = tmp_path / "s.png"
    oracle_specs(own_dataset, specs, k=2)
    before = specs.read_bytes()
    refused(invoke("show", own_dataset, "0", "--out", specs), "s.png", "specs")
    assert specs.read_bytes() == before
    results = tmp_path / "r.png"
    results.write_text('{"summary": {}, "provenance": {}}')
    refused(invoke("show", own_dataset, "0", "--out", results), "r.png", "results")


def test_show_replaces_its_own_picture_and_leaves_no_temp_file(own_dataset, tmp_path):
    out = tmp_path / "demo.png"
    for suffix in ("png", "png", "gif"):
        out = tmp_path / f"demo.{suffix}"
        result = invoke("show", own_dataset, "0", "--out", out)
        assert result.exit_code == 0, result.output
    assert (tmp_path / "demo.png").read_bytes().startswith(b"\x89PNG")
    assert (tmp_path / "demo.gif").read_bytes().startswith(b"GIF8")
    assert not list(tmp_path.glob(".demo.*"))


def test_show_refuses_another_suffix_before_rendering(own_dataset, tmp_path):
    result = invoke("show", own_dataset, "0", "--out", tmp_path / "demo.jpg")
    assert result.exit_code != 0 and "must end in .png or .gif" in result.output
    assert not (tmp_path / "demo.jpg").exists()


# -- FIFOs, devices and sockets as outputs --------------------------------------------------------------


def _special_outputs(tmp_path: Path) -> list[Path]:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    sock_path = tmp_path / "sock"
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(sock_path))
    server.close()
    return [fifo, sock_path, Path("/dev/full"), Path("/dev/null")]


def _commands(dataset: Path, specs: Path, solutions: Path, out: Path) -> list[list]:
    return [
        ["infer", dataset, "--oracle", "--k", "2", "--out", out],
        ["prior", dataset, "--out", out],
        ["solve", specs, "--backend", "z3", "--out", out],
        ["evaluate", dataset, solutions, "--out", out],
        ["show", dataset, "0", "--out", out],
    ]


def test_no_command_writes_into_a_fifo_a_device_or_a_socket(own_dataset, tmp_path):
    specs = tmp_path / "specs.h5"
    oracle_specs(own_dataset, specs, k=2)
    solutions = tmp_path / "solutions.jsonl"
    assert invoke("solve", specs, "--backend", "z3", "--out", solutions).exit_code == 0
    for target in _special_outputs(tmp_path):
        kind_before = os.stat(target).st_mode
        for args in _commands(own_dataset, specs, solutions, target):
            if args[0] == "show":
                link = tmp_path / "special.png"  # show's --out must end in .png or .gif
                link.unlink(missing_ok=True)
                link.symlink_to(target)
                args = [*args[:-1], link]
            result = invoke(*args)
            refused(result, "not a regular file")
            assert os.stat(target).st_mode == kind_before, (args, target)


def test_a_fifo_named_like_a_run_file_is_refused_not_read(dataset, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    os.mkfifo(run / "config.json")  # reading it would block forever
    refused(invoke("train", dataset, "--out", run, "--steps", "1"), "config.json", "FIFO")
