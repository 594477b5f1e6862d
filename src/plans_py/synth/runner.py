"""`plans solve` without the command line: every program of a specs file, in parallel, resumable.

Results go to an append-only JSONL file, one line per program written and flushed as soon as it is
known; re-running skips the ids already there (a torn last line from a crash is dropped). The sidecar
`<out>.meta.json` records what made the file (provenance, backend, profile, filter, timeout).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from plans_py.dsl.vocab import vocabulary
from plans_py.executors import LOCAL, ExecutorSpec, Work, open_executor
from plans_py.formats.solutions import CHOICE_KEYS, RESULT_KEYS, record_line
from plans_py.formats.specs import Specs
from plans_py.guards import KINDS, check_output, complete_lines_are_records, file_kind, same_path
from plans_py.identity import file_sha256
from plans_py.runtime.files import AppendFile, write_json_atomic
from plans_py.runtime.locks import exclusive_lock
from plans_py.runtime.processes import cap_workers, usable_cpus
from plans_py.runtime.provenance import provenance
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


PROGRAMS_LEFT = "programs left to solve"


def worker_count(requested: int, programs: int, executor: ExecutorSpec = LOCAL) -> int:
    """Workers to start: never more than the programs left (each worker costs a process, and with
    Rosette a Racket and a z3 process), nor, on this machine, than its CPUs (programs would wait for the
    CPU while their timeouts run); a cap is reported on stderr. A Ray cluster's CPUs are counted by the
    executor once it has joined the cluster."""
    cpus = usable_cpus() if executor.kind == "local" else None
    return cap_workers(requested, programs, cpus, work=PROGRAMS_LEFT)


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


@dataclass(frozen=True)
class SolveJob:
    """One `plans solve` run: the specs to solve, the file the solutions go to, and how to search.

    `ids` restricts the run to those programs (all of them by default); `backend_choice` records how the
    backend was picked (`--backend NAME`, or the default's reason); `executor` says where the `workers`
    run (plans_py/executors). The solutions are the same for any number of workers and any executor."""

    specs: Path
    out: Path
    backend: str
    profile: str = "paper"
    filter: FilterConfig = field(default_factory=FilterConfig)
    workers: int = 1
    timeout_s: float = 60.0
    z3_path: str | None = None
    ids: Sequence[str] | None = None
    backend_choice: str | None = None
    choose: str = "first"
    prior: Path | None = None
    executor: ExecutorSpec = LOCAL


@dataclass
class _Worker:
    """What one worker process holds for the whole run: the open specs, its backend, the search."""

    specs: Specs
    backend: Backend
    config: SearchConfig

    def close(self) -> None:
        self.backend.close()
        self.specs.close()


# The worker of this process (a pool's initializer sets it; the program ids then come one at a time).
_worker: _Worker | None = None


def _init_worker(specs_path: str, backend_name: str, z3_path: str | None, config: SearchConfig) -> None:
    global _worker
    _worker = _Worker(Specs(specs_path), make_backend(backend_name, z3_path), config)


def _solve_one(program_id: str) -> dict:
    assert _worker is not None, "_init_worker runs first"
    return solve_program(_worker.specs[program_id], _worker.backend, _worker.config)


def run_solve(job: SolveJob, progress: Callable[[int], None] | None = None,
              on_start: Callable[[int, int], None] | None = None) -> dict[str, int]:
    """Solve every program of `job.specs` not yet in `job.out`; returns counts by status. The run holds
    `job.out`'s lock throughout: a second run on the same file fails at once instead of appending the same
    programs again. `on_start(programs, todo)` is called once the work is known, `progress(done)` after
    each program."""
    if job.timeout_s <= 0:
        raise ValueError(f"--timeout must be positive, got {job.timeout_s}")
    with exclusive_lock(job.out, "solutions file"):
        config, program_ids, meta = _prepare(job)
        done = read_done(Path(job.out))
        check_same_specs(Path(job.out), job.specs, meta["specs_sha256"], done)
        _check_same_search(job, config, done)
        todo = [i for i in program_ids if i not in done]
        probe = make_backend(job.backend, job.z3_path)  # fails here, before any work, if the backend is missing
        try:
            if done and todo:
                _check_same_solver(Path(job.out), probe.describe())
            meta["backend"] = probe.describe()
        finally:
            probe.close()
        if on_start is not None:
            on_start(len(program_ids), len(todo))
        Path(job.out).parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(f"{job.out}.meta.json", meta)
        counts = _count(done.values(), set(program_ids))
        _solve_all(job, config, todo, counts, len(program_ids) - len(todo), progress)
        meta["counts"] = counts
        write_json_atomic(f"{job.out}.meta.json", meta)
        return counts


def _prepare(job: SolveJob) -> tuple[SearchConfig, list[str], dict]:
    """The search of `job`, the ids it solves, and its meta record; everything checked before any output."""
    prior, prior_sha256 = _prior(job.choose, job.prior, job.profile)
    with Specs(job.specs) as specs:
        env, program_ids, specs_provenance = specs.env, list(specs.ids), specs.provenance
        dataset_identity = specs.dataset_identity
    config = SearchConfig(env, vocabulary(env), get_profile(job.profile), job.filter, job.timeout_s, job.choose,
                          prior)
    config.profile.ladder(env)  # fail early on an environment without a ladder
    if job.choose in NEEDS_LIKELIHOOD and env not in likelihood.ENVIRONMENTS:
        raise ValueError(f"{job.specs}: --choose {job.choose} models demo2program's "
                         f"{', '.join(likelihood.ENVIRONMENTS)} generator only, and these are {env} specs")
    if job.ids is not None:
        unknown = sorted(set(job.ids) - set(program_ids))
        if unknown:
            raise ValueError(f"{job.specs}: no program {unknown[0]!r}")
        program_ids = [i for i in program_ids if i in set(job.ids)]
    check_output(job.out, "solutions", [job.specs], allowed=("other",))  # "other": read_done decides
    check_output(f"{job.out}.meta.json", "solve-meta", [job.specs])
    specs_sha256 = file_sha256(job.specs)
    meta = provenance(
        "plans solve", specs=str(job.specs), specs_sha256=specs_sha256, dataset_identity=dataset_identity,
        specs_provenance=specs_provenance, backend=None, profile=job.profile,
        filter=job.filter.__dict__ | {"proportions": list(job.filter.proportions)},
        timeout_s=job.timeout_s, workers=job.workers, executor=job.executor.describe(), keys=list(RESULT_KEYS),
        backend_choice=job.backend_choice or f"--backend {job.backend}",
    )
    if config.profile.candidates > 1:
        meta.update(choose=job.choose, prior=None if job.prior is None else str(job.prior),
                    prior_sha256=prior_sha256, keys=list(RESULT_KEYS + CHOICE_KEYS))
    return config, program_ids, meta


def _check_same_search(job: SolveJob, config: SearchConfig, done: dict[str, dict]) -> None:
    """Refuse to add lines to a file whose lines were solved with another backend, profile, filter or choice."""
    mine = {"backend": job.backend, "profile": job.profile, "filter": job.filter.mode}
    if config.profile.candidates > 1:
        mine["choose"] = job.choose
    for record in done.values():
        theirs = {key: record.get(key) for key in mine}
        if theirs != mine:
            raise ValueError(f"{job.out}: already holds results made with {theirs}, not {mine}; choose another --out")


def _count(records, ids: set[str]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for record in records:
        if record.get("id") in ids:
            counts[record["status"]] = counts.get(record["status"], 0) + 1
    return counts


def _solve_all(job: SolveJob, config: SearchConfig, todo: list[str], counts: dict[str, int], finished: int,
               progress: Callable[[int], None] | None) -> None:
    """Solve `todo`, appending each record to `job.out` as it comes and counting it in `counts`."""
    if progress is not None:
        progress(finished)
    # Each line is written whole and synced, or cut off again with one error line on a full disk.
    with AppendFile(job.out) as handle:

        def write(record: dict) -> None:
            nonlocal finished
            handle.write(record_line(record), sync=True)
            counts[record["status"]] = counts.get(record["status"], 0) + 1
            finished += 1
            if progress is not None:
                progress(finished)

        workers = worker_count(job.workers, len(todo), job.executor)
        initargs = (str(job.specs), job.backend, job.z3_path, config)
        if workers <= 1 and job.executor.kind == "local":
            _solve_here(initargs, todo, write)
        elif todo:
            # Local workers die with this process (even on SIGKILL), and their Racket workers with them;
            # Ray actors are killed at the end (plans_py/executors). Ctrl-C, SIGTERM or a failure drops
            # the queued programs and kills the workers at once; what is written stays valid. Lines are
            # written here, in the order programs finish, so nothing done waits on a slow one.
            with open_executor(job.executor, workers, _init_worker, initargs,
                               work=Work(len(todo), PROGRAMS_LEFT)) as pool:
                for _, record in pool.map_unordered(_solve_one, [(program_id,) for program_id in todo]):
                    write(record)


def _solve_here(initargs: tuple, todo: list[str], write: Callable[[dict], None]) -> None:
    """One worker, this process: the same worker state as a pool's, closed at the end."""
    global _worker
    _init_worker(*initargs)
    try:
        for program_id in todo:
            write(_solve_one(program_id))
    finally:
        if _worker is not None:
            _worker.close()
        _worker = None
