"""Issue 11, resources: --workers capped at the CPUs and the work left (one function, every command
and executor), signals never lost while processes start, a full disk ending every writer in one line
with nothing left behind, and metrics.csv after a resume equal to an uninterrupted run's."""

from __future__ import annotations

import csv
import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from tests.test_reliability_processes import alive, descendants

from plans_py.cli import cli
from plans_py.cli.common import USER_ERRORS
from plans_py.data.defaults import KarelDatasetConfig, VizdoomDatasetConfig

PLANS = [sys.executable, "-m", "plans_py"]
ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}


def one_line_error(error: BaseException, *words: str) -> None:
    """An error that `plans` shows as one line ("Error: ..."), naming what it should."""
    assert isinstance(error, USER_ERRORS), repr(error)
    message = str(error)
    assert "\n" not in message, message
    for word in words:
        assert word in message, message


def temporaries(directory: Path) -> list[Path]:
    return sorted(directory.rglob("*.tmp"))


# -- 1: workers capped at the CPUs and at the work left ----------------------------------------------------


@pytest.fixture()
def cpus(monkeypatch):
    """`cpus(n)`: this process may run on n CPUs (as under taskset), whatever the machine has."""

    def set_cpus(n: int) -> None:
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(n)))
        monkeypatch.setattr(os, "cpu_count", lambda: n)

    return set_cpus


class PoolStarted(Exception):
    """Stops a command at its pool's start: the test needs the worker count, not the work."""


@pytest.fixture()
def pools(monkeypatch) -> list[int]:
    """The worker counts of the process pools the local executor opens (none is started)."""
    from plans_py.executors import local

    started: list[int] = []

    def recording(workers, **kwargs):
        started.append(workers)
        raise PoolStarted

    monkeypatch.setattr(local, "ProcessPoolExecutor", recording)
    return started


def test_cap_workers_is_the_one_rule_with_one_warning_line(capsys):
    from plans_py.runtime.processes import cap_workers

    assert cap_workers(1000, 6, 2, work="programs left") == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == ["warning: --workers 1000 capped at 2 (2 CPUs this process may use)"]
    assert cap_workers(1000, 3, 8, work="shards left") == 3
    assert "capped at 3 (3 shards left)" in capsys.readouterr().err
    assert cap_workers(4, 10, 4) == 4 and cap_workers(4, None, None) == 4
    assert cap_workers(4, 0, 2) == 1  # nothing left to do: nothing to warn about
    assert capsys.readouterr().err == ""
    with pytest.raises(ValueError, match="--workers is 0"):
        cap_workers(0)


def test_generate_karel_starts_no_more_workers_than_cpus(tmp_path, cpus, pools):
    cpus(3)
    result = CliRunner().invoke(cli, ["generate", "karel", str(tmp_path / "ds"), "--num-train", "3", "--num-test",
                                      "2", "--num-val", "1", "--workers", "1000"])
    assert isinstance(result.exception, PoolStarted), result.output
    assert pools == [3]
    assert "--workers 1000 capped at 3 (3 CPUs" in result.stderr


def test_generate_vizdoom_starts_no_more_workers_than_cpus_or_shards(tmp_path, cpus, pools):
    from plans_py.data import vizdoom_dataset

    config = VizdoomDatasetConfig.for_variant("main", num_train=25, num_test=0, num_val=0)  # 3 shards
    cpus(2)
    with pytest.raises(PoolStarted):
        vizdoom_dataset.generate_dataset(tmp_path / "a", config, workers=1000)
    cpus(16)
    with pytest.raises(PoolStarted):
        vizdoom_dataset.generate_dataset(tmp_path / "b", config, workers=1000)
    assert pools == [2, 3]


def test_solve_starts_no_more_workers_than_cpus(tiny_dataset, tmp_path, cpus, pools, capsys):
    from plans_py.formats.specs import Specs
    from plans_py.synth.oracle import oracle_specs
    from plans_py.synth.runner import SolveJob, run_solve

    specs = tmp_path / "specs.h5"
    oracle_specs(tiny_dataset, specs, k=2)
    with Specs(specs) as opened:
        ids = list(opened.ids)[:5]
    cpus(2)
    with pytest.raises(PoolStarted):
        run_solve(SolveJob(specs, tmp_path / "s.jsonl", "z3", workers=1000, timeout_s=20.0, ids=ids))
    assert pools == [2]
    assert "capped at 2 (2 CPUs" in capsys.readouterr().err


class _FakeActor:
    def __init__(self) -> None:
        self.run = self

    def remote(self, *args):
        return self


class _FakeRay:
    """What RayExecutor asks of ray before any work: an existing connection to a 4-CPU cluster."""

    def is_initialized(self) -> bool:
        return True

    def cluster_resources(self) -> dict:
        return {"CPU": 4.0}

    def remote(self, **options):
        return lambda cls: _FakeActor()

    def kill(self, actor, no_restart: bool) -> None:
        pass


def test_the_ray_executor_starts_no_more_actors_than_cluster_cpus_or_work(monkeypatch, capsys):
    from plans_py.executors import ExecutorSpec, Work, open_executor

    monkeypatch.setitem(sys.modules, "ray", _FakeRay())
    with open_executor(ExecutorSpec("ray"), 1000, work=Work(3, "shards left")) as executor:
        assert executor.workers == 3
    with open_executor(ExecutorSpec("ray"), 1000, work=Work(100, "shards left")) as executor:
        assert executor.workers == 4
    err = capsys.readouterr().err
    assert err.splitlines() == [
        "warning: --workers 1000 capped at 3 (3 shards left)",
        "warning: --workers 1000 capped at 4 (4 workers fit the Ray cluster's CPUs at 1 CPU each)",
    ]


def test_reproduce_starts_no_more_cpu_training_processes_than_cpus(tmp_path, cpus):
    from plans_py.reproduce.config import load_config
    from plans_py.reproduce.stages import stages

    path = tmp_path / "x.toml"
    path.write_text('[experiment]\nname = "x"\nenv = "karel"\nseeds = [0]\n\n[train]\nsteps = 2\nnproc_per_node = 64\n')
    cpus(2)
    train = next(stage for stage in stages(load_config(path), tmp_path / "run") if stage.name == "train seed 0")
    assert "--nproc-per-node=2" in train.command


# -- 1: a signal while processes start is never lost ----------------------------------------------------


def terminate_when(command: list[str], marker: Path, within_s: float) -> tuple[int, str, set[int]]:
    """Start `command`, SIGTERM it once `marker` exists, and wait `within_s` for it to end: (exit code,
    stderr, every descendant seen). A command still running then is killed and reported as None."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    seen: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while not marker.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert marker.exists(), process.communicate()[1]
        seen |= descendants(process.pid)
        process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + within_s
        while process.poll() is None and time.monotonic() < deadline:
            seen |= descendants(process.pid)
            time.sleep(0.05)
        code = process.poll()
    finally:
        if process.poll() is None:
            process.kill()
        _, err = process.communicate()
    return code, err, seen


def assert_none_alive(pids: set[int]) -> None:
    deadline = time.monotonic() + 10
    while alive(pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = alive(pids)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"orphans: {left}"


def test_one_sigterm_while_the_pool_starts_stops_generate(tmp_path):
    """The SIGTERM arrives while the workers are forked: Python runs the fork hooks (logging's among
    them, here a slow one) where it prints and drops any exception, so a Terminated raised there was lost."""
    import multiprocessing

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one CPU here: --workers 2 is capped at 1 and no pool starts")
    if multiprocessing.get_start_method() != "fork":
        pytest.skip("pools here start their workers in a fork server: this process runs no fork hooks")
    marker = tmp_path / "forking"
    code = (
        "import os, sys, time\n"
        "def slow_hook():\n"
        f"    open({str(marker)!r}, 'a').close()\n"
        "    time.sleep(1.0)\n"
        "os.register_at_fork(after_in_parent=slow_hook)\n"
        f"sys.argv = ['plans', 'generate', 'karel', {str(tmp_path / 'ds')!r}, '--num-train', '3', '--num-test', '2',"
        " '--num-val', '1', '--workers', '2']\n"
        "from plans_py.cli import main\n"
        "main()\n"
    )
    returncode, err, children = terminate_when([sys.executable, "-c", code], marker, within_s=10)
    assert returncode == 143, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines()[-1].startswith("Terminated"), err
    assert children, "the pool had started"
    assert_none_alive(children)


def test_a_sigterm_dropped_by_a_finaliser_is_sent_again(tmp_path):
    marker = tmp_path / "finalising"
    code = (
        "import sys, time\n"
        "from plans_py.runtime.processes import Terminated, install_signal_handlers\n"
        "install_signal_handlers()\n"
        "class Slow:\n"
        "    def __del__(self):\n"
        f"        open({str(marker)!r}, 'a').close()\n"
        "        time.sleep(2)\n"
        "try:\n"
        "    Slow()\n"
        "    time.sleep(60)\n"
        "except Terminated:\n"
        "    sys.exit(143)\n"
    )
    returncode, err, _ = terminate_when([sys.executable, "-c", code], marker, within_s=5)
    assert returncode == 143, err
    assert "Exception ignored" not in err, err


# -- 2: a full disk --------------------------------------------------------------------------------------


@pytest.fixture()
def small_disk(tmp_path):
    """`small_disk("40k")`: a directory on a tmpfs of that size (mounting needs root; skipped, saying
    why, where it cannot be mounted: the simulated ENOSPC tests below cover the same code)."""
    mounted: list[Path] = []

    def mount(size: str) -> Path:
        target = tmp_path / f"disk_{size}"
        target.mkdir()
        try:
            result = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(target)],
                                    capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError) as error:
            pytest.skip(f"cannot mount a tmpfs here ({error})")
        if result.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({result.stderr.strip() or 'mount failed'})")
        mounted.append(target)
        return target

    yield mount
    for target in mounted:
        subprocess.run(["umount", "-l", str(target)], capture_output=True, timeout=30)


def assert_one_error_line(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 1, (result.returncode, result.stderr[-3000:])
    for noise in ("Traceback", "Exception ignored", "BrokenProcessPool", "Segmentation"):
        assert noise not in result.stderr, result.stderr[-3000:]
    errors = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert len(errors) == 1, result.stderr[-3000:]
    for word in words:
        assert word in errors[0], errors[0]


def test_infer_onto_a_full_disk_fails_in_one_line_leaving_nothing(tiny_dataset, small_disk):
    disk = small_disk("40k")
    result = subprocess.run([*PLANS, "infer", str(tiny_dataset), "--oracle", "--out", str(disk / "specs.h5")],
                            capture_output=True, text=True, env=ENV, timeout=300)
    assert_one_error_line(result, str(disk / "specs.h5"), "No space left on device", "bytes")
    assert list(disk.iterdir()) == []  # no temporary file filling the disk for the next command


def test_generate_onto_a_full_disk_fails_in_one_line_leaving_no_temporary_file(small_disk):
    disk = small_disk("300k")
    result = subprocess.run([*PLANS, "generate", "karel", str(disk / "ds"), "--num-train", "400", "--num-test",
                             "50", "--num-val", "50", "--workers", "2"],
                            capture_output=True, text=True, env=ENV, timeout=600)
    assert_one_error_line(result, str(disk / "ds"), "No space left on device", "bytes")
    assert temporaries(disk) == []


def _failing_after(limit: int, real):
    """A pwrite/write that writes `limit` bytes in all, then fails as a full disk does."""
    written = [0]

    def write(fd, data, *offset):
        room = limit - written[0]
        if room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        done = real(fd, bytes(data)[:room], *offset)
        written[0] += done
        return done

    return write


def test_a_specs_file_on_a_full_disk_is_one_error_and_no_temporary_file(tiny_dataset, tmp_path, monkeypatch):
    from plans_py.synth.oracle import oracle_specs

    monkeypatch.setattr(os, "pwrite", _failing_after(5000, os.pwrite))
    with pytest.raises(OSError) as raised:
        oracle_specs(tiny_dataset, tmp_path / "specs.h5", k=3)
    one_line_error(raised.value, str(tmp_path / "specs.h5"), "No space left on device", "bytes")
    assert list(tmp_path.iterdir()) == []


def test_a_worker_on_a_full_disk_is_one_error_from_the_parent(tmp_path, monkeypatch, cpus):
    """A worker's ENOSPC comes back as the worker's one-line error, the pool is stopped and the
    shards being written are removed (forked workers inherit the failing pwrite)."""
    import multiprocessing

    from plans_py.data.karel_dataset import generate_dataset

    if multiprocessing.get_start_method() != "fork":
        pytest.skip("pools here do not fork: the workers would not inherit the failing pwrite")
    real = os.pwrite

    def shard_writes_fail(fd, data, offset):
        if "/.partial/.shard_" in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, data, offset)

    monkeypatch.setattr(os, "pwrite", shard_writes_fail)
    cpus(2)
    out = tmp_path / "ds"
    started = time.monotonic()
    with pytest.raises(OSError) as raised:
        generate_dataset(out, KarelDatasetConfig(num_train=40, num_test=10, num_val=10), workers=2)
    one_line_error(raised.value, str(out / ".partial" / "shard_"), "No space left on device", "bytes")
    assert time.monotonic() - started < 120
    assert multiprocessing.active_children() == []
    assert temporaries(out) == []


def disk_with_free(monkeypatch, free: int) -> None:
    """Every disk reports `free` bytes free (shutil.disk_usage), whatever it holds."""
    import shutil

    monkeypatch.setattr(shutil, "disk_usage", lambda path: shutil._ntuple_diskusage(10**9, 10**9 - free, free))


def test_the_merge_is_refused_up_front_when_the_disk_cannot_hold_it(tmp_path, monkeypatch):
    from plans_py.data.karel_dataset import generate_dataset

    config = KarelDatasetConfig(num_train=6, num_test=2, num_val=2)
    out = tmp_path / "ds"
    disk_with_free(monkeypatch, 1000)
    with pytest.raises(OSError) as raised:
        generate_dataset(out, config)
    one_line_error(raised.value, str(out / "data.hdf5"), "needs about", "1,000 bytes are free")
    assert not (out / "data.hdf5").exists() and temporaries(out) == []
    monkeypatch.undo()
    generate_dataset(out, config)  # the shards were kept: the re-run only merges
    assert (out / "data.hdf5").exists()


def test_json_and_text_outputs_on_a_full_disk_name_the_file(tmp_path, monkeypatch):
    from plans_py.runtime.files import write_json_atomic

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OSError) as raised:
        write_json_atomic(tmp_path / "results.json", {"a": 1})  # results, reports, prior, meta, config.json
    one_line_error(raised.value, str(tmp_path / "results.json"), "No space left on device")
    assert list(tmp_path.iterdir()) == []


def test_a_checkpoint_on_a_full_disk_names_the_file(tmp_path, monkeypatch):
    """torch.save reports a full disk without its errno ("unexpected pos ...")."""
    import torch

    from plans_py.neural.checkpoint import save_checkpoint

    def full(obj, path):
        Path(path).write_bytes(b"PK")
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 576 vs 534")

    monkeypatch.setattr(torch, "save", full)
    disk_with_free(monkeypatch, 0)
    with pytest.raises(OSError) as raised:
        save_checkpoint(tmp_path, {"step": 1})
    one_line_error(raised.value, str(tmp_path / "checkpoint.pt"), "disk is full", "bytes")
    assert list(tmp_path.iterdir()) == []


class _FullDiskOs:
    """plans_py.runtime.files' view of `os` with a disk that takes `room` more bytes of os.write."""

    def __init__(self, room: int) -> None:
        self.write = _failing_after(room, os.write)

    def __getattr__(self, name):
        return getattr(os, name)


def test_solutions_on_a_full_disk_stop_solve_with_whole_lines_only(tiny_dataset, tmp_path, monkeypatch):
    from plans_py.formats.specs import Specs
    from plans_py.runtime import files
    from plans_py.synth.oracle import oracle_specs
    from plans_py.synth.runner import SolveJob, run_solve

    specs = tmp_path / "specs.h5"
    oracle_specs(tiny_dataset, specs, k=2)
    with Specs(specs) as opened:
        ids = list(opened.ids)[:3]
    out = tmp_path / "s.jsonl"
    run_solve(SolveJob(specs, out, "z3", timeout_s=20.0, ids=ids[:1]))
    before = out.read_bytes()
    monkeypatch.setattr(files, "os", _FullDiskOs(room=10))  # part of the next line fits
    with pytest.raises(OSError) as raised:
        run_solve(SolveJob(specs, out, "z3", timeout_s=20.0, ids=ids))
    one_line_error(raised.value, str(out), "No space left on device", "bytes")
    assert out.read_bytes() == before  # the torn line was cut off again


def test_metrics_on_a_full_disk_stop_training_in_one_line(tiny_dataset, tmp_path, monkeypatch):
    from plans_py.neural.train import TrainConfig, train
    from plans_py.runtime import files

    monkeypatch.setattr(files, "os", _FullDiskOs(room=0))
    with pytest.raises(OSError) as raised:
        train(tiny_dataset, tmp_path / "run", TrainConfig(arch="aligned", steps=2, batch_size=2, k=2))
    one_line_error(raised.value, str(tmp_path / "run" / "metrics.csv"), "No space left on device")


# -- 3: metrics.csv after a resume ------------------------------------------------------------------------

TIMING = ("demos_per_s", "elapsed_s")


def metrics_without_timing(run: Path) -> list[str]:
    """metrics.csv's lines, as written, with the timing columns blanked."""
    with (run / "metrics.csv").open(newline="") as handle:
        rows = list(csv.reader(handle))
    header = rows[0]
    timing = {header.index(name) for name in TIMING}
    return [",".join("" if i in timing else value for i, value in enumerate(row)) for row in rows]


def test_metrics_after_a_resume_equal_an_uninterrupted_runs(karel_dataset, tmp_path):
    import torch

    from plans_py.neural.train import TrainConfig, train

    dataset = karel_dataset(24, 4, 4)
    config = TrainConfig(arch="aligned", steps=12, batch_size=4, k=3, checkpoint_every=4, log_every=5,
                         eval_every=10, eval_programs=4, seed=1)
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    train(dataset, whole, config)

    def interrupt(step, total, row):
        if step == 7:  # the last checkpoint is at step 4, between the rows of steps 0 and 5
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(dataset, parts, config, progress=interrupt)
    # Loadable as plain data (what the window adds to the checkpoint included).
    assert torch.load(parts / "checkpoint.pt", weights_only=True)["step"] == 4
    train(dataset, parts, config)
    assert [line.split(",")[0] for line in metrics_without_timing(whole)] == ["step", "5", "10", "12"]
    assert metrics_without_timing(parts) == metrics_without_timing(whole)
    assert (parts / "metrics.csv").read_bytes().count(b"\r\n") == (whole / "metrics.csv").read_bytes().count(b"\r\n")
