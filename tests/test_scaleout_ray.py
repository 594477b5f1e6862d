"""Issue 12: generate and solve on an executor (plans_py/executors) give the files of the local run.

The tests marked slow start a Ray instance on this machine (2 CPUs, 127.0.0.1 only) and skip, saying
why, where ray is not installed; the others check the local executor and the refusals, without ray.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.data import karel_dataset
from plans_py.data.defaults import KarelDatasetConfig, VizdoomDatasetConfig
from plans_py.executors import LOCAL, ExecutorError, ExecutorSpec, open_executor
from plans_py.formats.specs import Specs
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.runner import SolveJob, run_solve

PLANS = [sys.executable, "-m", "plans_py"]
SRC = str(Path(__file__).resolve().parents[1] / "src")
# The Ray instance of these tests listens on 127.0.0.1 only (read when ray is imported; ray is imported
# by nothing before the fixture below): plans_py.executors.ray_cluster.import_ray.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
KAREL_SMALL = KarelDatasetConfig(num_train=24, num_test=8, num_val=8)
VIZDOOM_SMALL = VizdoomDatasetConfig.for_variant("main", num_train=12, num_test=2, num_val=1, seed=5,
                                                 num_demo_per_program=4, num_test_demo_per_program=2)


def h5_content(path: Path) -> dict[str, object]:
    """Every dataset (dtype, shape, bytes) and attribute of an HDF5 file, by path: its content, which
    two runs must share, not its bytes (the library may lay the same content out differently)."""
    content: dict[str, object] = {}
    with h5py.File(path, "r") as file:
        def visit(name: str, item) -> None:
            if isinstance(item, h5py.Dataset):
                value = item[()]
                content[name] = (str(item.dtype), np.shape(value), np.asarray(value).tobytes())
            for key, attribute in item.attrs.items():
                content[f"{name}@{key}"] = np.asarray(attribute).tobytes()

        file.visititems(visit)
    return content


def assert_same_dataset(a: Path, b: Path, files: tuple[str, ...] = ("id.txt",)) -> None:
    assert h5_content(a / "data.hdf5") == h5_content(b / "data.hdf5")
    for name in files:
        assert (a / name).read_text() == (b / name).read_text(), name


def square(x: int) -> int:
    return x * x


# -- without ray ----------------------------------------------------------------------------------------


def test_executor_settings_are_checked_with_the_field_and_expected_values():
    with pytest.raises(ExecutorError, match="'dask'; expected one of: local, ray"):
        ExecutorSpec("dask")
    with pytest.raises(ExecutorError, match="cpus_per_task is 0; expected a number > 0"):
        ExecutorSpec("ray", cpus_per_task=0)
    with pytest.raises(ExecutorError, match="settings of the ray executor"):
        ExecutorSpec("local", address="127.0.0.1:6379")


@pytest.mark.parametrize("workers", [1, 2])
def test_the_local_executor_gives_every_result_once(workers):
    with open_executor(LOCAL, workers) as executor:
        results = dict(executor.map_unordered(square, [(x,) for x in range(12)]))
    assert results == {(x,): x * x for x in range(12)}


def test_the_local_executor_pulls_items_lazily_and_a_caller_may_stop_early():
    pulled = []

    def endless():
        for x in itertools.count():
            pulled.append(x)
            yield (x,)

    with open_executor(LOCAL, 2) as executor:
        for _, result in executor.map_unordered(square, endless()):
            if result >= 9:
                break
    # At most two items per worker beyond those whose results were read.
    assert len(pulled) <= 4 + 4


def test_without_ray_the_ray_executor_is_refused_in_one_line_saying_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails as where it is not installed
    with pytest.raises(ExecutorError, match=r"pip install 'plans-py\[ray\]'"), open_executor(ExecutorSpec("ray"), 2):
        pass
    result = CliRunner().invoke(cli, ["solve", "specs.h5", "--out", "s.jsonl", "--executor", "ray"])
    assert isinstance(result.exception, ExecutorError)


def test_ray_settings_without_the_ray_executor_are_a_usage_error(tmp_path):
    result = CliRunner().invoke(cli, ["generate", "vizdoom", str(tmp_path / "ds"), "--address", "127.0.0.1:6379"])
    assert result.exit_code == 2 and "settings of the ray executor" in result.output
    assert not (tmp_path / "ds").exists()


def test_the_bit_exact_karel_stream_is_refused_on_ray_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match=r"bit-exact Karel stream \(--workers 1\)"):
        karel_dataset.generate_dataset(tmp_path / "ds", KAREL_SMALL, workers=1, executor=ExecutorSpec("ray"))
    assert not (tmp_path / "ds").exists()


def _config(tmp_path: Path, env: str, extra: str) -> Path:
    tmp_path.mkdir(exist_ok=True)
    path = tmp_path / f"{env}.toml"
    path.write_text(f'[experiment]\nname = "x"\nenv = "{env}"\nseeds = [0]\n\n'
                    "[dataset]\nnum_train = 20\nnum_test = 10\nnum_val = 10\n\n"
                    f"[train]\nsteps = 2\nbatch_size = 4\nnproc_per_node = 2\n\n{extra}")
    return path


def test_reproduce_runs_generate_and_solve_on_the_executor_and_training_under_torchrun(tmp_path):
    from plans_py.reproduce.config import load_config
    from plans_py.reproduce.stages import shown, stages

    ray_table = '[executor]\nkind = "ray"\naddress = "head.example:6379"\ncpus_per_task = 2\n'
    runs = {}
    for env in ("vizdoom", "karel"):
        for name, extra in (("local", ""), ("ray", ray_table)):
            config = load_config(_config(tmp_path / name, env, extra))
            runs[env, name] = {stage.name.split()[0]: stage for stage in stages(config, tmp_path / f"run-{env}")}
    options = ("--executor", "ray", "--address", "head.example:6379", "--cpus-per-task", "2")
    command = " ".join(runs["vizdoom", "ray"]["generate"].command)
    assert " ".join(options) in command
    assert " ".join(options) in " ".join(runs["karel", "ray"]["solve"].command)
    assert "--executor" not in runs["karel", "ray"]["generate"].command  # the bit-exact stream: this process
    train = runs["karel", "ray"]["train"]
    assert shown(train.command).startswith("torchrun --standalone --nproc-per-node=2 -m plans_py train ")
    # Where stages run is no part of what they make: a run may move between executors and process counts.
    for env in ("vizdoom", "karel"):
        for stage in ("generate", "train", "solve"):
            assert runs[env, "ray"][stage].settings == runs[env, "local"][stage].settings
    assert "[train] nproc_per_node" not in train.settings


def test_a_bad_executor_table_is_refused_naming_the_file_table_and_key(tmp_path):
    from plans_py.reproduce.config import ConfigError, load_config

    for table, message in (('[executor]\nkind = "dask"\n', r"\[executor\] kind"),
                           ('[executor]\naddress = "h:1"\n', r"\[executor\] an address and cpus_per_task"),
                           ('[executor]\nkind = "ray"\ncpus_per_task = 0\n', r"\[executor\] cpus_per_task"),
                           ('[executor]\nnodes = 3\n', r"\[executor\]")):
        with pytest.raises(ConfigError, match=message):
            load_config(_config(tmp_path, "karel", table))


# -- on a Ray instance of this machine ------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_cluster():
    """A Ray instance with 2 CPUs on 127.0.0.1, shared by the tests below; its address."""
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'plans-py[ray]')")
    from plans_py.executors.ray_cluster import _descendants
    from plans_py.runtime.processes import kill_when_gone

    for attempt in (1, 2):
        try:
            ray.init(address="local", num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1",
                     logging_level="WARNING")
            break
        except Exception:
            # On a busy machine Ray's node can miss its own start-up deadline (its agents start late);
            # a second start is the remedy Ray's message suggests. A real failure fails again.
            ray.shutdown()
            if attempt == 2:
                raise
    reaper = kill_when_gone(_descendants(os.getpid()))  # should this process be killed
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()
        if reaper is not None:
            reaper.release()


RAY = ExecutorSpec("ray")


@pytest.fixture(scope="module")
def noisy_specs(tiny_dataset, tmp_path_factory):
    """Specs where several programs fit (noise, 2 demos): which one a solver returns is a real choice."""
    path = tmp_path_factory.mktemp("noisy") / "specs.h5"
    oracle_specs(tiny_dataset, path, split="train", k=2, noise=0.02, seed=1)
    return path


def solutions(path: Path) -> dict[str, tuple]:
    records = [json.loads(line) for line in path.read_text().splitlines()]
    assert len({r["id"] for r in records}) == len(records)  # every program once
    return {r["id"]: (r["status"], r["program"]) for r in records}


@pytest.mark.slow
def test_vizdoom_generation_on_ray_gives_the_local_dataset(ray_cluster, tmp_path):
    from plans_py.data.vizdoom_dataset import generate_dataset
    from plans_py.envs.vizdoom import engine_problem

    if problem := engine_problem():
        pytest.skip(f"the ViZDoom engine cannot start here: {problem}")
    generate_dataset(tmp_path / "local", VIZDOOM_SMALL, workers=1)
    generate_dataset(tmp_path / "ray", VIZDOOM_SMALL, workers=2, executor=RAY)
    assert_same_dataset(tmp_path / "local", tmp_path / "ray", ("id.txt", "stats.json"))


@pytest.mark.slow
def test_karel_parallel_generation_on_ray_gives_the_local_dataset(ray_cluster, tmp_path, monkeypatch):
    monkeypatch.setattr(karel_dataset, "PARALLEL_SHARD_CANDIDATES", 20)  # several shards for 40 programs
    karel_dataset.generate_dataset(tmp_path / "local", KAREL_SMALL, workers=2)
    karel_dataset.generate_dataset(tmp_path / "ray", KAREL_SMALL, workers=2, executor=RAY)
    assert_same_dataset(tmp_path / "local", tmp_path / "ray")


@pytest.mark.slow
def test_solving_on_ray_gives_the_local_solutions_and_resumes(ray_cluster, noisy_specs, tmp_path):
    with Specs(noisy_specs) as specs:
        ids = list(specs.ids)[:12]
    run_solve(SolveJob(noisy_specs, tmp_path / "local.jsonl", "z3", workers=1, timeout_s=20.0, ids=ids))
    resumed = tmp_path / "ray.jsonl"
    run_solve(SolveJob(noisy_specs, resumed, "z3", workers=2, timeout_s=20.0, ids=ids[:5], executor=RAY))
    # A second run on the same --out (the first as if stopped after 5 programs) only adds the rest.
    counts = run_solve(SolveJob(noisy_specs, resumed, "z3", workers=2, timeout_s=20.0, ids=ids, executor=RAY))
    assert sum(counts.values()) == len(ids)
    assert solutions(resumed) == solutions(tmp_path / "local.jsonl")
    assert json.loads(Path(f"{resumed}.meta.json").read_text())["executor"].startswith("ray")


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": SRC}


def _actor_processes() -> set[int]:
    """Live processes of Ray actors of the executor (their title is ray::_Worker...)."""
    found = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                title = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")[0]
                state = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if title.startswith(b"ray::_Worker") and state != "Z":
                found.add(int(entry))
    return found


def _wait_for(condition, seconds: float = 180.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if value := condition():
            return value
        time.sleep(0.2)
    raise AssertionError("condition not reached")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_an_interrupted_ray_run_takes_its_actors_down_and_a_rerun_resumes(ray_cluster, noisy_specs, tmp_path, sig):
    """Ctrl-C (or a SIGKILL) of `plans solve --executor ray` ends its actors; the same command resumes."""
    out = tmp_path / "s.jsonl"
    command = [*PLANS, "solve", str(noisy_specs), "--out", str(out), "--backend", "z3", "--timeout", "20",
               "--workers", "2", "--executor", "ray", "--address", ray_cluster]
    before = _actor_processes()
    log = tmp_path / "stderr.txt"
    with log.open("w") as stderr:
        # The environment as it is now: ray.init above set the cluster's authentication mode in it.
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr, env=env())
    try:
        # Interrupted once its actors run and it has written some, but not all, solutions.
        actors = _wait_for(lambda: (_actor_processes() - before) if out.exists() and out.read_text() else None)
        process.send_signal(sig)
        code = process.wait(120)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert code == (130 if sig == signal.SIGINT else -signal.SIGKILL), log.read_text()
    _wait_for(lambda: not (actors & _actor_processes()), 60.0)
    with Specs(noisy_specs) as specs:
        total = len(specs.ids)
    assert 0 < len(out.read_text().splitlines()) < total
    rerun = subprocess.run(command, capture_output=True, text=True, env=env(), timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    assert "already solved, resuming" in rerun.stderr
    assert len(solutions(out)) == total
