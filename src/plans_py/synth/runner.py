"""`plans solve` without the command line: every program of a specs file, in parallel, resumable.

Results go to an append-only JSONL file, one line per program written and flushed as soon as it is
known; re-running skips the ids already there (a torn last line from a crash is dropped). The sidecar
`<out>.meta.json` records what made the file (provenance, backend, profile, filter, timeout).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from plans_py.dsl.vocab import vocabulary
from plans_py.files import write_json_atomic
from plans_py.locks import exclusive_lock
from plans_py.processes import kill_pool, pool_kwargs
from plans_py.provenance import provenance
from plans_py.synth.backend import Backend
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.search import RESULT_KEYS, SearchConfig, solve_program
from plans_py.synth.sketches import profile as get_profile
from plans_py.synth.specs import Specs

BACKENDS = ("rosette", "z3")


def make_backend(name: str, z3_path: str | None = None) -> Backend:
    if name == "z3":
        from plans_py.synth.z3_backend import Z3Backend

        return Z3Backend()
    if name == "rosette":
        from plans_py.synth.rosette_backend import RosetteBackend

        return RosetteBackend(z3_path)
    raise ValueError(f"unknown backend {name!r}; expected one of: {', '.join(BACKENDS)}")


def default_backend() -> tuple[str, str]:
    """(name, why): Rosette where Racket + Rosette are installed, else the in-process z3."""
    from plans_py.synth.rosette_backend import rosette_available

    usable, reason = rosette_available()
    if usable:
        return "rosette", "Racket and Rosette are installed"
    return "z3", f"Rosette unavailable ({reason})"


def read_done(out: Path) -> dict[str, dict]:
    """Results already in `out`, by id; a torn last line (no newline) is cut off the file."""
    done: dict[str, dict] = {}
    if not out.exists():
        return done
    data = out.read_bytes()
    complete = data[: data.rfind(b"\n") + 1]
    if len(complete) != len(data):
        with open(out, "r+b") as handle:
            handle.truncate(len(complete))
    for number, line in enumerate(complete.decode().splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            raise ValueError(f"{out}: line {number} is not JSON; expected one solutions record per line") from None
        if not isinstance(record, dict) or "id" not in record:
            raise ValueError(f"{out}: line {number} has no field 'id'")
        done[record["id"]] = record
    return done


# -- worker processes ---------------------------------------------------------------------------------


def worker_count(requested: int, programs: int) -> int:
    """Workers to start: never more than the programs left (each worker costs a process, and with
    Rosette a Racket and a z3 process); a warning on stderr above the number of CPUs."""
    workers = max(1, min(requested, programs))
    cpus = os.cpu_count() or 1
    if workers > cpus:
        print(f"warning: --workers {workers} is more than the {cpus} CPUs here; programs will wait for the CPU "
              "and their timeouts still count", file=sys.stderr)
    return workers


_STATE: dict = {}


def _init_worker(specs_path: str, backend_name: str, z3_path: str | None, config: SearchConfig) -> None:
    _STATE["specs"] = Specs(specs_path)
    _STATE["backend"] = make_backend(backend_name, z3_path)
    _STATE["config"] = config


def _solve_one(program_id: str) -> dict:
    return solve_program(_STATE["specs"][program_id], _STATE["backend"], _STATE["config"])


def run_solve(specs_path: str | Path, out: str | Path, *args, **kwargs) -> dict:
    """`_run_solve` (below, which lists the arguments) under `out`'s lock, held for the whole run: a
    second run on the same --out fails at once instead of appending the same programs again."""
    with exclusive_lock(out, "solutions file"):
        return _run_solve(specs_path, out, *args, **kwargs)


def _run_solve(
    specs_path: str | Path, out: str | Path, backend: str, profile: str = "paper",
    filter_config: FilterConfig | None = None, workers: int = 1, timeout_s: float = 60.0,
    z3_path: str | None = None, ids: list[str] | None = None, backend_choice: str | None = None,
    progress: Callable[[int], None] | None = None, on_start: Callable[[int, int], None] | None = None,
) -> dict:
    """Solve every program of `specs_path` not yet in `out`; returns counts by status."""
    if timeout_s <= 0:
        raise ValueError(f"--timeout must be positive, got {timeout_s}")
    filter_config = filter_config or FilterConfig()
    out = Path(out)
    with Specs(specs_path) as specs:
        env, program_ids, specs_provenance = specs.env, list(specs.ids), specs.provenance
    vocab = vocabulary(env)
    config = SearchConfig(env, vocab, get_profile(profile), filter_config, timeout_s)
    config.profile.ladder(env)  # fail early on an environment without a ladder
    if ids is not None:
        unknown = sorted(set(ids) - set(program_ids))
        if unknown:
            raise ValueError(f"{specs_path}: no program {unknown[0]!r}")
        program_ids = [i for i in program_ids if i in set(ids)]
    done = read_done(out)
    for record in done.values():
        mine = {"backend": backend, "profile": profile, "filter": filter_config.mode}
        theirs = {key: record.get(key) for key in mine}
        if theirs != mine:
            raise ValueError(
                f"{out}: already holds results made with {theirs}, not {mine}; choose another --out"
            )
    todo = [i for i in program_ids if i not in done]
    probe = make_backend(backend, z3_path)  # fails here, before any work, if the backend is missing
    if on_start is not None:
        on_start(len(program_ids), len(todo))
    meta = provenance(
        "plans solve", specs=str(specs_path), specs_provenance=specs_provenance, backend=probe.describe(),
        profile=profile, filter=filter_config.__dict__ | {"proportions": list(filter_config.proportions)},
        timeout_s=timeout_s, workers=workers, keys=list(RESULT_KEYS),
        backend_choice=backend_choice or f"--backend {backend}",
    )
    probe.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(f"{out}.meta.json", meta)
    counts: dict[str, int] = {}
    for record in done.values():
        if record.get("id") in set(program_ids):
            counts[record["status"]] = counts.get(record["status"], 0) + 1
    finished = len(program_ids) - len(todo)
    if progress is not None:
        progress(finished)
    with open(out, "a") as handle:

        def write(record: dict) -> None:
            nonlocal finished
            handle.write(json.dumps({key: record[key] for key in RESULT_KEYS}) + "\n")
            handle.flush()
            os.fsync(handle.fileno())
            counts[record["status"]] = counts.get(record["status"], 0) + 1
            finished += 1
            if progress is not None:
                progress(finished)

        workers = worker_count(workers, len(todo))
        if workers <= 1:
            _init_worker(str(specs_path), backend, z3_path, config)
            try:
                for program_id in todo:
                    write(_solve_one(program_id))
            finally:
                _STATE["backend"].close()
                _STATE["specs"].close()
                _STATE.clear()
        else:
            # Workers die with this process (even on SIGKILL), and their Racket workers with them.
            initargs = (str(specs_path), backend, z3_path, config)
            pool = ProcessPoolExecutor(workers, **pool_kwargs(_init_worker, initargs))
            try:
                # Lines are written in the order programs finish, so nothing done waits on a slow one.
                for future in as_completed([pool.submit(_solve_one, program_id) for program_id in todo]):
                    write(future.result())
            except BaseException:
                # Ctrl-C, SIGTERM or a failure: drop the queued programs and kill the workers at once
                # (a worker's Racket process group goes with it); what is written stays valid.
                kill_pool(pool)
                raise
            pool.shutdown()
    meta["counts"] = counts
    write_json_atomic(f"{out}.meta.json", meta)
    return counts
