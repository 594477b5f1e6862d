"""`plans solve` without the command line: every program of a specs file, in parallel, resumable.

Results go to an append-only JSONL file, one line per program written and flushed as soon as it is
known; re-running skips the ids already there (a torn last line from a crash is dropped). The sidecar
`<out>.meta.json` records what made the file (provenance, backend, profile, filter, timeout).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

from plans_py.dsl.vocab import vocabulary
from plans_py.executors import LOCAL, ExecutorSpec, open_executor
from plans_py.files import write_json_atomic
from plans_py.formats.solutions import CHOICE_KEYS, RESULT_KEYS, record_line
from plans_py.formats.specs import Specs
from plans_py.guards import KINDS, check_output, complete_lines_are_records, file_kind, same_path
from plans_py.identity import file_sha256
from plans_py.locks import exclusive_lock
from plans_py.logs import log
from plans_py.provenance import provenance
from plans_py.synth import likelihood
from plans_py.synth.backend import Backend
from plans_py.synth.choice import CHOICES, NEEDS_LIKELIHOOD, NEEDS_PRIOR
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.prior import ProgramPrior
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import profile as get_profile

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
    """Results already in `out`, by id; a torn last line (no newline) is cut off the file.

    Nothing is cut before `out` is known to be ours: every complete line must be a solutions record,
    and a file with no complete record must have the `<out>.meta.json` of `plans solve` beside it
    (a run killed while writing its first line). Anything else is refused untouched.
    """
    done: dict[str, dict] = {}
    if not out.exists():
        return done
    if out.is_dir():
        raise ValueError(f"{out}: is a directory; --out names a solutions file")
    if file_kind(out) in ("empty", "solutions"):
        data = out.read_bytes()
    else:
        data = out.read_bytes() if _meta_kind(out) == "solve-meta" else b""
        if not data or complete_lines_are_records(data) != 0:
            raise ValueError(
                f"{out}: exists and holds {KINDS[file_kind(out)]}, not solutions of `plans solve`; "
                "refusing to touch it (choose another --out)"
            )
    complete = data[: data.rfind(b"\n") + 1]
    if len(complete) != len(data):
        with open(out, "r+b") as handle:
            handle.truncate(len(complete))
    for line in complete.decode().splitlines():
        if line.strip():
            record = json.loads(line)
            if "id" in record:
                done[record["id"]] = record
    return done


def _meta_kind(out: Path) -> str | None:
    meta = Path(f"{out}.meta.json")
    return file_kind(meta) if meta.is_file() else None


def check_same_specs(out: Path, specs_path: str | Path, specs_sha256: str, done: dict[str, dict]) -> None:
    """Refuse to resume `out` if it was made from other specs: `<out>.meta.json` records their SHA-256.

    A meta file from before the hash was recorded is accepted only when it names the same specs path.
    """
    meta_path = Path(f"{out}.meta.json")
    if not meta_path.exists():
        if done:
            raise ValueError(
                f"{meta_path}: missing, so the specs that made the {len(done)} results in {out} are unknown; "
                "choose another --out"
            )
        return
    if file_kind(meta_path) != "solve-meta":
        raise ValueError(f"{meta_path}: not the meta file of `plans solve`; refusing to overwrite it")
    meta = json.loads(meta_path.read_text())
    recorded = meta.get("specs_sha256")
    if recorded is None:
        if done and not same_path(meta.get("specs", ""), specs_path):
            raise ValueError(
                f"{meta_path}: field 'specs' is {meta.get('specs')!r} (no 'specs_sha256' recorded), "
                f"not {specs_path}; choose another --out"
            )
        return
    if recorded != specs_sha256:
        raise ValueError(
            f"{meta_path}: field 'specs_sha256' says {out} was made from other specs than {specs_path} "
            f"(recorded {recorded[:12]}, now {specs_sha256[:12]}); choose another --out"
        )


def _prior(choose: str, prior_path: str | Path | None, profile: str) -> tuple[ProgramPrior | None, str | None]:
    """The prior that --choose needs (and its SHA-256), with the errors a user can act on."""
    if choose not in CHOICES:
        raise ValueError(f"--choose {choose!r}: expected one of {', '.join(CHOICES)}")
    if get_profile(profile).candidates <= 1 and (choose != "first" or prior_path is not None):
        raise ValueError(f"--choose and --prior need a profile with candidates (--profile plans-py); "
                         f"profile {profile!r} returns the first model")
    if choose in NEEDS_PRIOR and prior_path is None:
        raise ValueError(f"--choose {choose} needs --prior PRIOR.json (made by `plans prior DATASET --out PRIOR.json`)")
    if prior_path is None:
        return None, None
    return ProgramPrior.load(prior_path), file_sha256(prior_path)


# -- worker processes ---------------------------------------------------------------------------------


def worker_count(requested: int, programs: int) -> int:
    """Workers to start: never more than the programs left (each worker costs a process, and with
    Rosette a Racket and a z3 process); a warning on stderr above the number of CPUs."""
    workers = max(1, min(requested, programs))
    cpus = os.cpu_count() or 1
    if workers > cpus:
        log.warning(f"--workers {workers} is more than the {cpus} CPUs here; programs will wait for the CPU and "
                    "their timeouts still count")
    return workers


_STATE: dict = {}


# Backend settings that change which model is answered: a resume must not mix them in one file.
ANSWER_SETTINGS = ("backend", "z3_default_tactic")


def _check_same_solver(out: Path, description: dict) -> None:
    """Refuse to add lines to `out` with a solver set up otherwise than the one that wrote its lines
    (recorded in its meta file; a meta file without the key was written with z3's default strategy)."""
    from plans_py.synth.rosette_backend import TACTIC_VARIABLE

    meta_path = Path(f"{out}.meta.json")
    if not meta_path.is_file():
        return
    try:
        recorded = json.loads(meta_path.read_text()).get("backend") or {}
    except (OSError, ValueError, AttributeError):
        return  # check_output has already judged the file; an unreadable one holds no settings
    theirs = {key: recorded.get(key) for key in ANSWER_SETTINGS}
    mine = {key: description.get(key) for key in ANSWER_SETTINGS}
    if theirs != mine:
        raise ValueError(f"{out}: its results were solved with {theirs} (in {meta_path.name}), not {mine}; "
                         f"choose another --out (or set ${TACTIC_VARIABLE}=default for z3's default strategy)")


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
    choose: str = "first", prior_path: str | Path | None = None,
    executor: ExecutorSpec = LOCAL,
) -> dict:
    """Solve every program of `specs_path` not yet in `out`; returns counts by status. `executor` says
    where the `workers` run (plans_py/executors); the solutions are the same for any."""
    if timeout_s <= 0:
        raise ValueError(f"--timeout must be positive, got {timeout_s}")
    prior, prior_sha256 = _prior(choose, prior_path, profile)
    filter_config = filter_config or FilterConfig()
    out = Path(out)
    with Specs(specs_path) as specs:
        env, program_ids, specs_provenance = specs.env, list(specs.ids), specs.provenance
        dataset_identity = specs.dataset_identity
    vocab = vocabulary(env)
    config = SearchConfig(env, vocab, get_profile(profile), filter_config, timeout_s, choose, prior)
    config.profile.ladder(env)  # fail early on an environment without a ladder
    if choose in NEEDS_LIKELIHOOD and env not in likelihood.ENVIRONMENTS:
        raise ValueError(f"{specs_path}: --choose {choose} models demo2program's "
                         f"{', '.join(likelihood.ENVIRONMENTS)} generator only, and these are {env} specs")
    if ids is not None:
        unknown = sorted(set(ids) - set(program_ids))
        if unknown:
            raise ValueError(f"{specs_path}: no program {unknown[0]!r}")
        program_ids = [i for i in program_ids if i in set(ids)]
    check_output(out, "solutions", [specs_path], allowed=("other",))  # "other": read_done decides
    check_output(f"{out}.meta.json", "solve-meta", [specs_path])
    specs_sha256 = file_sha256(specs_path)
    done = read_done(out)
    check_same_specs(out, specs_path, specs_sha256, done)
    for record in done.values():
        mine = {"backend": backend, "profile": profile, "filter": filter_config.mode}
        if config.profile.candidates > 1:
            mine["choose"] = choose
        theirs = {key: record.get(key) for key in mine}
        if theirs != mine:
            raise ValueError(
                f"{out}: already holds results made with {theirs}, not {mine}; choose another --out"
            )
    todo = [i for i in program_ids if i not in done]
    probe = make_backend(backend, z3_path)  # fails here, before any work, if the backend is missing
    if done and todo:
        _check_same_solver(out, probe.describe())
    if on_start is not None:
        on_start(len(program_ids), len(todo))
    meta = provenance(
        "plans solve", specs=str(specs_path), specs_sha256=specs_sha256, dataset_identity=dataset_identity,
        specs_provenance=specs_provenance, backend=probe.describe(),
        profile=profile, filter=filter_config.__dict__ | {"proportions": list(filter_config.proportions)},
        timeout_s=timeout_s, workers=workers, executor=executor.describe(), keys=list(RESULT_KEYS),
        backend_choice=backend_choice or f"--backend {backend}",
    )
    if config.profile.candidates > 1:
        meta.update(choose=choose, prior=None if prior_path is None else str(prior_path), prior_sha256=prior_sha256,
                    keys=list(RESULT_KEYS + CHOICE_KEYS))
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
            handle.write(record_line(record))
            handle.flush()
            os.fsync(handle.fileno())
            counts[record["status"]] = counts.get(record["status"], 0) + 1
            finished += 1
            if progress is not None:
                progress(finished)

        workers = worker_count(workers, len(todo)) if executor.kind == "local" else max(1, min(workers, len(todo)))
        if workers <= 1 and executor.kind == "local":
            _init_worker(str(specs_path), backend, z3_path, config)
            try:
                for program_id in todo:
                    write(_solve_one(program_id))
            finally:
                _STATE["backend"].close()
                _STATE["specs"].close()
                _STATE.clear()
        elif todo:
            # Local workers die with this process (even on SIGKILL), and their Racket workers with them;
            # Ray actors are killed at the end (plans_py/executors). Ctrl-C, SIGTERM or a failure drops
            # the queued programs and kills the workers at once; what is written stays valid. Lines are
            # written here, in the order programs finish, so nothing done waits on a slow one.
            initargs = (str(specs_path), backend, z3_path, config)
            with open_executor(executor, workers, _init_worker, initargs) as pool:
                for _, record in pool.map_unordered(_solve_one, [(program_id,) for program_id in todo]):
                    write(record)
    meta["counts"] = counts
    write_json_atomic(f"{out}.meta.json", meta)
    return counts
