"""`plans reproduce` (and --dry-run) before it makes anything: which stages need CUDA, refused where
torch has none; the dataset's estimated size against the free disk, refused where it does not fit;
the estimate itself against datasets actually generated."""

from __future__ import annotations

import shutil
import sys
from collections import namedtuple
from pathlib import Path

import pytest
from tests.test_reproduce import TINY, in_process

import plans_py.reproduce.preflight
import plans_py.reproduce.stages
from plans_py.reproduce.config import load_config
from plans_py.reproduce.preflight import directory_bytes, estimate_dataset_bytes, peak_dataset_bytes

ROOT = Path(__file__).resolve().parents[1]
KAREL_PAPER = ROOT / "configs" / "karel-paper.toml"
CUDA_STAGES = ["train seed 0", "train seed 1", "train seed 2", "infer seed 0 k=10", "infer seed 1 k=10",
               "infer seed 2 k=10"]
Usage = namedtuple("Usage", "total used free")


def reproduce(capsys, config: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = in_process((sys.executable, "-m", "plans_py", "reproduce", "--config", str(config), "--out", str(out),
                       *extra))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def no_cuda(monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def test_a_cuda_config_without_cuda_lists_its_cuda_stages_and_is_refused(tmp_path, capsys, no_cuda):
    out = tmp_path / "run"
    code, stdout, stderr = reproduce(capsys, KAREL_PAPER, out, "--dry-run")
    assert code == 1
    flagged = [line.split("  ")[1] for line in stdout.splitlines() if line.endswith("(needs CUDA)")]
    assert flagged == CUDA_STAGES
    assert "todo  generate\n" in stdout and "todo  solve oracle_k10_none\n" in stdout  # no CUDA for those
    error = stderr.strip().splitlines()
    assert len(error) == 1
    assert error[0].startswith(f"Error: {KAREL_PAPER}: [experiment] device = 'cuda'")
    assert "torch.cuda.is_available() is false" in error[0] and ", ".join(CUDA_STAGES) in error[0]
    # The real run says the same and refuses before it makes anything.
    code, _, stderr = reproduce(capsys, KAREL_PAPER, out)
    assert code == 1 and stderr.strip() == error[0] and not out.exists()


def test_a_cuda_config_with_cuda_passes_the_dry_run(tmp_path, capsys, monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    code, stdout, stderr = reproduce(capsys, KAREL_PAPER, tmp_path / "run", "--dry-run")
    assert code == 0, stderr
    assert sum(line.endswith("(needs CUDA)") for line in stdout.splitlines()) == len(CUDA_STAGES)
    assert "disk: the dataset takes about 1.0 GB" in stdout
    # A GPU that is not there is refused the same way.
    second = tmp_path / "second.toml"
    second.write_text(KAREL_PAPER.read_text().replace('device = "cuda"', 'device = "cuda:1"'))
    code, _, stderr = reproduce(capsys, second, tmp_path / "run", "--dry-run")
    assert code == 1 and stderr.strip().startswith(f"Error: {second}: [experiment] device = 'cuda:1', but torch "
                                                   "sees 1 CUDA GPU(s) here (cuda:0 to cuda:0)")


def test_a_cpu_config_needs_no_cuda(tmp_path, capsys, no_cuda):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    code, stdout, _ = reproduce(capsys, config, tmp_path / "run", "--dry-run")
    assert code == 0 and "CUDA" not in stdout


def small_disk(monkeypatch, free: int) -> None:
    real = shutil.disk_usage

    def usage(path):
        total, used, _ = real(path)
        return Usage(total, used, free)

    monkeypatch.setattr(plans_py.reproduce.preflight.shutil, "disk_usage", usage)


def test_a_dataset_that_does_not_fit_is_refused_before_anything_is_made(tmp_path, capsys, monkeypatch):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    out = tmp_path / "new" / "run"  # its nearest existing parent is asked
    small_disk(monkeypatch, 1_000_000)
    code, stdout, stderr = reproduce(capsys, config, out, "--dry-run")
    assert code == 1
    assert ("disk: the dataset takes about 1.2 MB (estimate; up to 2.4 MB while its shards are merged), "
            f"1.0 MB free at {tmp_path}") in stdout
    error = stderr.strip().splitlines()
    assert len(error) == 1 and error[0].startswith(f"Error: {config}: the [dataset] table makes a karel dataset of ")
    assert f"but {tmp_path} has 1.0 MB free" in error[0]
    code, _, stderr = reproduce(capsys, config, out)
    assert code == 1 and stderr.strip() == error[0] and not out.exists()
    # With room for the shards and the merged file, it goes on.
    small_disk(monkeypatch, 3_000_000)
    assert reproduce(capsys, config, out, "--dry-run")[0] == 0


def test_a_reused_dataset_needs_its_size_and_a_finished_one_none(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(plans_py.reproduce.stages, "run_child", in_process)
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    source = tmp_path / "source"
    assert reproduce(capsys, config, source, "--stop-after", "generate")[0] == 0
    size = directory_bytes(source / "dataset")
    # Room for a copy (files are copied, not linked), not for generating it (twice the estimate).
    small_disk(monkeypatch, size + 1000)
    assert reproduce(capsys, config, tmp_path / "generated", "--dry-run")[0] == 1
    code, stdout, stderr = reproduce(capsys, config, tmp_path / "run", "--dry-run", "--reuse-from", str(source))
    assert code == 0, stderr
    assert "reuse  generate" in stdout and f"disk: the dataset is copied from {source / 'dataset'} (1.2 MB)" in stdout
    small_disk(monkeypatch, size - 1000)
    code, _, stderr = reproduce(capsys, config, tmp_path / "run", "--dry-run", "--reuse-from", str(source))
    assert code == 1 and "copying it needs up to 1.2 MB more disk" in stderr
    small_disk(monkeypatch, 0)
    code, stdout, stderr = reproduce(capsys, config, source, "--dry-run")
    assert code == 0 and "disk: the dataset is already generated" in stdout, stderr


def test_the_estimate_is_near_a_generated_datasets_size(tmp_path, capsys, monkeypatch):
    """The estimate is a typical size, not an upper bound: it is held to within 0.8x-1.25x of a real
    Karel dataset here (2 % off when written), and of the sizes docs/vizdoom.md measured."""
    config = tmp_path / "karel.toml"
    config.write_text(TINY.replace("num_train = 30", "num_train = 50").replace("num_test = 6", "num_test = 10")
                      .replace("num_val = 4", "num_val = 10"))
    monkeypatch.setattr(plans_py.reproduce.stages, "run_child", in_process)
    run = tmp_path / "run"
    assert reproduce(capsys, config, run, "--stop-after", "generate")[0] == 0
    measured = directory_bytes(run / "dataset")
    estimate = estimate_dataset_bytes(load_config(config))
    assert 0.8 * measured <= estimate <= 1.25 * measured, (estimate, measured)
    assert peak_dataset_bytes(load_config(config)) == 2 * estimate


@pytest.mark.parametrize(("name", "measured"), [
    ("vizdoom-paper", 135e9),  # docs/vizdoom.md: 1.5 MB per program x 89,000
    ("vizdoom-quick", 927e6),  # docs/vizdoom.md: the quick dataset, 600 programs
    ("vizdoom-ifelse-quick", 693e6),
    ("karel-paper", 1.07e9),  # docs/datasets.md: the full default dataset, 35,000 programs
])
def test_the_estimate_matches_the_documented_sizes(name, measured):
    estimate = estimate_dataset_bytes(load_config(ROOT / "configs" / f"{name}.toml"))
    assert 0.8 * measured <= estimate <= 1.25 * measured, (name, estimate, measured)
