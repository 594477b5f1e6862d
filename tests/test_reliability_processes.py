"""Issue 11, cases 5, 7, 8, 9: answers independent of history and worker count, one writer per output,
no child process outliving its parent, workers capped at the work left."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.dsl.vocab import vocabulary
from plans_py.formats.specs import Specs
from plans_py.runtime.locks import OutputLocked, exclusive_lock, lock_path
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.runner import SolveJob, run_solve, worker_count
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import profile

PLANS = [sys.executable, "-m", "plans_py"]
ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}


@pytest.fixture(scope="module")
def noisy_specs(tiny_dataset, tmp_path_factory):
    """Oracle specs of the training split with a little noise and 2 demos: several fillings fit, so
    which one the solver returns is a real choice (with exact specs every order gives the same)."""
    path = tmp_path_factory.mktemp("noisy") / "specs.h5"
    oracle_specs(tiny_dataset, path, split="train", k=2, noise=0.02, seed=1)
    return path


def programs(specs_path: Path, ids: list[str], backend) -> dict[str, tuple]:
    config = SearchConfig("karel", vocabulary("karel"), profile("paper"), FilterConfig("none"), 20.0)
    with Specs(specs_path) as specs:
        results = {i: solve_program(specs[i], backend, config) for i in ids}
    return {i: (r["status"], r["program"]) for i, r in results.items()}


# -- 5: the same program for the same query, whatever ran before --------------------------------------


def test_z3_answers_do_not_depend_on_the_order_of_queries(noisy_specs):
    from plans_py.synth.z3_backend import Z3Backend

    with Specs(noisy_specs) as specs:
        ids = list(specs.ids)[:8]
    backend = Z3Backend()
    forward = programs(noisy_specs, ids, backend)
    backward = programs(noisy_specs, ids[::-1], backend)
    assert sum(status == "solved" for status, _ in forward.values()) >= 6
    assert forward == backward


def test_z3_answers_do_not_depend_on_the_number_of_workers(noisy_specs, tmp_path):
    import json

    with Specs(noisy_specs) as specs:
        ids = list(specs.ids)[:12]
    found = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}.jsonl"
        run_solve(SolveJob(noisy_specs, out, "z3", workers=workers, timeout_s=20.0, ids=ids))
        found[workers] = {r["id"]: r["program"] for r in map(json.loads, out.read_text().splitlines())}
    assert found[1] == found[2] and len(found[1]) == len(ids)


@pytest.mark.rosette
def test_rosette_answers_do_not_depend_on_the_order_of_queries(noisy_specs):
    from plans_py.synth.rosette_backend import RosetteBackend

    with Specs(noisy_specs) as specs:
        ids = list(specs.ids)[:3]
    backend = RosetteBackend()
    try:
        assert programs(noisy_specs, ids, backend) == programs(noisy_specs, ids[::-1], backend)
    finally:
        backend.close()


# -- 7: one writer per output ---------------------------------------------------------------------------


def test_a_second_solve_on_the_same_out_fails_at_once_naming_the_holder(noisy_specs, tmp_path):
    out = tmp_path / "solutions.jsonl"
    with exclusive_lock(out):
        result = subprocess.run([*PLANS, "solve", str(noisy_specs), "--out", str(out), "--backend", "z3"],
                                capture_output=True, text=True, env=ENV, timeout=120)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"process {os.getpid()}" in lines[0] and str(lock_path(out)) in lines[0]
    assert not out.exists() and not Path(f"{out}.meta.json").exists()
    assert not lock_path(out).exists()  # released and removed


def test_the_lock_is_released_by_the_kernel_when_its_holder_is_killed(tmp_path):
    out = tmp_path / "x.jsonl"
    code = (f"from plans_py.runtime.locks import exclusive_lock; import time\n"
            f"with exclusive_lock({str(out)!r}):\n    print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputLocked, match=f"process {holder.pid}"), exclusive_lock(out):
            pass
    finally:
        holder.kill()
        holder.wait()
    with exclusive_lock(out):  # the stale lock file blocks nobody
        pass


def test_a_second_generate_into_the_same_directory_fails_untouched(tmp_path):
    from plans_py.data import vizdoom_dataset
    from plans_py.data.defaults import VizdoomDatasetConfig
    from plans_py.data.karel_dataset import generate_dataset

    out = tmp_path / "ds"
    with exclusive_lock(out):
        with pytest.raises(OutputLocked, match=f"process {os.getpid()}"):
            generate_dataset(out, KarelDatasetConfig(num_train=4, num_test=2, num_val=2))
        with pytest.raises(OutputLocked, match="dataset directory"):
            vizdoom_dataset.generate_dataset(out, VizdoomDatasetConfig.for_variant("main", num_train=2))
    assert not out.exists()


def test_a_second_train_on_the_same_run_dir_fails(tiny_dataset, tmp_path):
    run = tmp_path / "run"
    with exclusive_lock(run):
        result = subprocess.run([*PLANS, "train", str(tiny_dataset), "--out", str(run), "--steps", "1"],
                                capture_output=True, text=True, env=ENV, timeout=300)
    assert result.returncode == 1 and f"process {os.getpid()}" in result.stderr.strip().splitlines()[-1]
    assert not run.exists()


# -- 8: children die with their parent --------------------------------------------------------------------


def _parents() -> dict[int, int]:
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                status = Path(f"/proc/{entry}/status").read_text()
            except OSError:
                continue
            fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
            if not fields.get("State", "").startswith("Z"):
                parents[int(entry)] = int(fields["PPid"])
    return parents


def descendants(pid: int) -> set[int]:
    parents, found, frontier = _parents(), set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def alive(pids: set[int]) -> set[int]:
    return pids & set(_parents())


def wait_for(condition, seconds: float = 120.0):
    """Poll until `condition()` is truthy (the bound only stops a broken test from hanging)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError("condition not reached")


def start_and_kill(command: list[str], ready, sig: int = signal.SIGKILL, **popen) -> tuple[set[int], int]:
    """Start `command`, wait until `ready(descendants)`, send `sig`; returns (the descendants then,
    the exit code). Leftovers are killed after the check, so a failing test leaves nothing behind."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV, **popen)
    try:
        children = wait_for(lambda: (lambda found: found if ready(found) else None)(descendants(process.pid)))
        process.send_signal(sig)
        code = process.wait(60)
        return children, code
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def assert_all_gone(children: set[int]) -> None:
    try:
        wait_for(lambda: not alive(children), 10.0)
    finally:
        for pid in alive(children):
            os.kill(pid, signal.SIGKILL)


def _command_names(pids: set[int]) -> list[str]:
    names = []
    for pid in pids:
        with contextlib.suppress(OSError):
            names.append(Path(f"/proc/{pid}/comm").read_text().strip())
    return names


def _command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").replace("\0", " ")
    except OSError:
        return ""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_solve_workers_die_with_plans_solve(noisy_specs, tmp_path, sig):
    command = [*PLANS, "solve", str(noisy_specs), "--out", str(tmp_path / "s.jsonl"), "--backend", "z3",
               "--workers", "2", "--timeout", "30"]
    children, code = start_and_kill(command, lambda found: len(found) >= 2, sig)
    assert code == (-signal.SIGKILL if sig == signal.SIGKILL else 143)
    assert_all_gone(children)


@pytest.mark.rosette
def test_racket_and_z3_die_with_plans_solve(noisy_specs, tmp_path):
    # The plans-py profile asks many more queries than paper (candidates, later steps, the nested
    # ladder), so both workers' z3 are up for seconds rather than for the last fraction of one: with
    # paper these 40 programs are solved so fast that the poll below could miss the two z3 together.
    command = [*PLANS, "solve", str(noisy_specs), "--out", str(tmp_path / "s.jsonl"), "--backend", "rosette",
               "--workers", "2", "--timeout", "30", "--profile", "plans-py"]
    children, _ = start_and_kill(command, lambda found: _command_names(found).count("z3") >= 2)
    assert_all_gone(children)


def test_the_dataset_writer_dies_with_plans_generate(tmp_path):
    # The real writer path, with shards of 5 programs so that the writer starts within a second.
    code = ("from plans_py.data import karel_dataset as k; from plans_py.data.defaults import KarelDatasetConfig\n"
            "k.SHARD_SIZE = 5\n"
            f"k.generate_dataset({str(tmp_path / 'ds')!r}, KarelDatasetConfig(num_train=5000, num_test=0, num_val=0))")
    children, _ = start_and_kill([sys.executable, "-c", code], lambda found: len(found) >= 1)
    assert_all_gone(children)


def test_the_vizdoom_engine_dies_with_its_worker():
    """The vizdoom library starts its engine itself; a SIGKILLed worker must not leave it running."""
    from plans_py.envs.vizdoom import engine_problem

    problem = engine_problem()
    if problem:
        pytest.skip(f"the ViZDoom engine cannot start here: {problem}")
    code = "import time\nfrom plans_py.envs.vizdoom import DoomGame\ngame = DoomGame()\ntime.sleep(120)"

    def ready(found: set[int]) -> bool:  # the engine is up and its reaper started (DoomGame() returned)
        return "vizdoom" in _command_names(found) and any("--reap" in _command_line(pid) for pid in found)

    children, _ = start_and_kill([sys.executable, "-c", code], ready)
    assert "vizdoom" in _command_names(children)
    assert_all_gone(children)


def test_terminated_reproduce_takes_its_running_stage_down(tmp_path):
    """SIGTERM of `plans reproduce` (started with SIGINT ignored, as a shell's background job is):
    the running stage and its children go too; SIGINT then also interrupts it."""
    config = tmp_path / "big.toml"
    config.write_text('[experiment]\nname = "big"\nenv = "karel"\nseeds = [0]\n\n'
                      "[dataset]\nnum_train = 5000\nnum_test = 10\nnum_val = 10\n")
    command = [*PLANS, "reproduce", "--config", str(config), "--out", str(tmp_path / "run")]

    def background() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    # Killed while its generate stage runs (that stage's own writer is covered by the test above).
    stage = lambda found: len(found) >= 1  # noqa: E731
    children, code = start_and_kill(command, stage, signal.SIGTERM, preexec_fn=background)
    assert code == 143
    assert_all_gone(children)
    children, code = start_and_kill(command, stage, signal.SIGINT, preexec_fn=background)
    assert code == 130
    assert_all_gone(children)


# -- 9: no more workers than programs ----------------------------------------------------------------------


def test_workers_are_capped_at_the_programs_left_and_the_cpus_with_a_warning(capsys, monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(64)))
    assert worker_count(64, 10) == 10
    assert worker_count(4, 0) == 1
    assert worker_count(1, 10) == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    capsys.readouterr()
    assert worker_count(3, 7) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["warning: --workers 3 capped at 2 (2 CPUs this process may use)"]
    worker_count(2, 2)
    assert capsys.readouterr().err == ""


def test_solve_starts_no_more_workers_than_programs(noisy_specs, tmp_path, monkeypatch):
    import concurrent.futures

    from plans_py.executors import local

    started = []

    class Recording(concurrent.futures.ProcessPoolExecutor):
        def __init__(self, workers, **kwargs):
            started.append(workers)
            super().__init__(workers, **kwargs)

    monkeypatch.setattr(local, "ProcessPoolExecutor", Recording)
    with Specs(noisy_specs) as specs:
        ids = list(specs.ids)[:2]
    run_solve(SolveJob(noisy_specs, tmp_path / "s.jsonl", "z3", workers=64, timeout_s=20.0, ids=ids))
    assert started == [2]


def _sleep(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_kill_pool_kills_workers_in_the_middle_of_a_task():
    # ProcessPoolExecutor.shutdown() forgets its worker processes, so they must be taken before it:
    # a worker kill_pool missed would run its task to the end, writing while the caller cleans up.
    import concurrent.futures

    from plans_py.runtime.processes import kill_pool, pool_kwargs

    pool = concurrent.futures.ProcessPoolExecutor(2, **pool_kwargs())
    started = [pool.submit(_sleep, 0) for _ in range(2)]
    pids = {future.result() for future in started}  # the workers exist and are idle
    pool.submit(_sleep, 60)
    pool.submit(_sleep, 60)
    time.sleep(0.5)
    began = time.monotonic()
    kill_pool(pool)
    assert time.monotonic() - began < 10
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
