"""Writing a Karel dataset in the demo2program layout, resumably (`plans generate karel`).

Generation runs in shards of `SHARD_SIZE` programs. After each shard, its HDF5 file and then a
checkpoint (the random streams, the set of accepted programs) are written atomically, so an
interrupted run continues from the last shard with the same numbers it would have drawn. When all
shards exist they are merged into `data.hdf5`, and `id.txt` and `generation.json` are written.

`workers=1` (the default) is bit-exact with demo2program. `workers>1` is the parallel mode: this
process draws candidate programs from the program stream, drops every repeat, and hands them out in
blocks; each shard tries its block with its own state streams (seeded from (seed, shard)) in a worker
process. Shards are recorded in shard order, so the dataset does not depend on timing or on the number
of workers. It is valid but not identical to the original one: a candidate is tried once (the original
may redraw a rejected program and accept it later), its demos come from other streams, and its splits
are not drawn from one depleting stream (docs/datasets.md).
"""

from __future__ import annotations

import concurrent.futures
import itertools
import json
import shutil
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.exclusion import ExcludedPrograms
from plans_py.data.karel_generator import (
    Demo,
    GeneratedProgram,
    GeneratorStreams,
    candidate_programs,
    demos_for,
    generate,
)
from plans_py.data.numpy_draws import WordStream
from plans_py.data.shards import (
    COMPRESSION,
    PARTIAL_DIR,
    Candidate,
    config_diffs,
    finished_mismatch,
    merge_bytes,
    merge_shards,
    partial_mismatch,
    remove_temporaries,
)
from plans_py.dsl.syntax import parse, to_ids
from plans_py.dsl.vocab import KAREL
from plans_py.envs.karel import rollout_tensors
from plans_py.executors import LOCAL, ExecutorSpec, Work, open_executor
from plans_py.formats.dataset import DATA_FILE, GENERATION_INFO, write_generation_info
from plans_py.runtime.files import atomic_hdf5, atomic_path, write_json_atomic
from plans_py.runtime.locks import exclusive_lock
from plans_py.runtime.processes import kill_pool, pool_kwargs, signals_deferred
from plans_py.runtime.provenance import provenance

SHARD_SIZE = 500
# Candidate programs per parallel shard (about 1 in 8 is accepted, so ~100 programs): small, so that
# little work is wasted at the end of a run (the last shards still running are not needed).
PARALLEL_SHARD_CANDIDATES = 800
CHECKPOINT = "checkpoint.json"
STREAMS = "streams.npz"


# -- arrays of one program ---------------------------------------------------------------------------


def demo_arrays(demos: Sequence[Demo]) -> dict[str, np.ndarray]:
    """s_h, s_h_len, a_h, a_h_len and per of a demo set, padded to its longest demo (docs/datasets.md)."""
    longest = max(demo.num_states for demo in demos)
    first = demos[0].initial
    s_h = np.zeros((len(demos), longest, first.height, first.width, 16), dtype=bool)
    per = np.zeros((len(demos), longest, KAREL.num_perceptions), dtype=bool)
    a_h = np.zeros((len(demos), longest - 1), dtype=np.int8)
    for i, demo in enumerate(demos):
        s_h[i, : demo.num_states], per[i, : demo.num_states] = rollout_tensors(demo.initial, demo.actions)
        a_h[i, : len(demo.actions)] = demo.actions
    s_h_len = np.array([demo.num_states for demo in demos], dtype=np.int16)
    return {"s_h": s_h, "s_h_len": s_h_len, "a_h": a_h, "a_h_len": s_h_len - 1, "per": per}


def write_program(parent: h5py.Group, name: str, program: GeneratedProgram) -> None:
    group = parent.create_group(name)
    group.create_dataset("program", data=np.array(to_ids(parse(program.code, KAREL), KAREL), dtype=np.int8))
    for prefix, demos in (("", program.seen), ("test_", program.unseen)):
        for field, values in demo_arrays(demos).items():
            options = COMPRESSION if values.ndim >= 2 else {}
            group.create_dataset(prefix + field, data=values, **options)


def data_info(config: KarelDatasetConfig, max_demo_length: int, max_program_length: int) -> dict:
    """The `data_info` values of a Karel dataset, in demo2program's order."""
    return {
        "max_demo_length": max_demo_length,
        "dsl_type": "prob",
        "max_program_length": max_program_length,
        "num_program_tokens": KAREL.num_tokens,
        "num_demo_per_program": config.num_demo_per_program,
        "num_action_tokens": KAREL.num_actions,
        "num_train": config.num_train,
        "num_test": config.num_test,
        "num_val": config.num_val,
        "num_test_demo_per_program": config.num_test_demo_per_program,
    }


# -- shards --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ShardSummary:
    """What the merge needs to know of a shard without reopening every group."""

    codes: tuple[str, ...]
    max_seen_length: tuple[int, ...]


def write_shard(path: Path, programs: Sequence[GeneratedProgram]) -> ShardSummary:
    with atomic_hdf5(path) as out:
        for position, program in enumerate(programs):
            write_program(out.file, str(position), program)
            out.check()  # a full disk stops the shard here, with one line naming it
        out.file.attrs["codes"] = json.dumps([p.code for p in programs])
    return ShardSummary(
        tuple(p.code for p in programs), tuple(max(d.num_states for d in p.seen) for p in programs)
    )


def read_shard_summary(path: Path) -> ShardSummary:
    with h5py.File(path, "r") as file:
        codes = tuple(json.loads(file.attrs["codes"]))
        lengths = tuple(int(file[str(i)]["s_h_len"][()].max()) for i in range(len(codes)))
    return ShardSummary(codes, lengths)


def _parallel_shard(config: KarelDatasetConfig, shard: int, codes: Sequence[str], path: Path) -> ShardSummary:
    """One shard of the parallel mode: the accepted ones among `codes`, with demos from the shard's own
    state streams (seeded from (seed, shard))."""
    streams = GeneratorStreams(
        *(WordStream(np.random.RandomState([config.seed, shard, stream])) for stream in range(3))
    )
    accepted = []
    for code in codes:
        demos = demos_for(code, streams, config)
        if demos is not None:
            accepted.append(GeneratedProgram(len(accepted), code, tuple(demos[0]), tuple(demos[1])))
    return write_shard(path, accepted)


def _candidate_blocks(config: KarelDatasetConfig, exclude: ExcludedPrograms | None) -> Iterator[list[str]]:
    """The candidate programs of shard 0, 1, ...: the program stream of the bit-exact mode with every
    repeat and every excluded string dropped, cut into blocks of PARALLEL_SHARD_CANDIDATES."""
    candidates = candidate_programs(config, WordStream(np.random.RandomState(config.seed)),
                                    exclude.codes if exclude else ())
    while True:
        yield list(itertools.islice(candidates, PARALLEL_SHARD_CANDIDATES))


# -- the whole job -------------------------------------------------------------------------------------


def _checkpoint_settings(config: KarelDatasetConfig, independent_shards: bool,
                         exclude: ExcludedPrograms | None) -> dict:
    settings = {"config": asdict(config), "mode": "parallel" if independent_shards else "bit-exact"}
    if exclude is not None:  # only where used, so that datasets made before it keep their settings
        settings["exclude"] = exclude.settings()
    return settings


def generate_dataset(
    out_dir: str | Path,
    config: KarelDatasetConfig,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    independent_shards: bool | None = None,
    executor: ExecutorSpec = LOCAL,
    exclude: ExcludedPrograms | None = None,
) -> Path:
    """Generate (or finish generating) a dataset into `out_dir`; returns the data file path.

    `progress(n)` is called with the number of programs completed so far. `exclude` holds program
    strings that are rejected as repeats are (data/exclusion.py: a locked split). `independent_shards`
    (default: workers > 1) picks the parallel mode's per-shard streams; asking for it with one
    worker measures that mode's scaling (benchmarks/generate.py). `executor` says where the parallel
    mode's shards run (plans_py/executors); the bit-exact mode is one stream, drawn in this process, so
    it has no executor but this one. The whole run holds the lock of `out_dir` (plans_py/runtime/locks.py): a
    second writer fails at once, naming the process that holds it.
    """
    if independent_shards is None:
        independent_shards = workers > 1
    if executor.kind != "local" and not independent_shards:
        raise ValueError(f"the bit-exact Karel stream (--workers 1) is drawn in one process and cannot run on "
                         f"{executor.kind}; give --workers N (N > 1) for the parallel mode, or leave out --executor")
    with exclusive_lock(out_dir, "dataset directory"):
        return _generate(Path(out_dir), config, workers, progress, independent_shards, executor, exclude)


def _generate(
    out_dir: Path, config: KarelDatasetConfig, workers: int, progress: Callable[[int], None] | None,
    independent_shards: bool, executor: ExecutorSpec = LOCAL, exclude: ExcludedPrograms | None = None,
) -> Path:
    data_path = out_dir / DATA_FILE
    info_path = out_dir / GENERATION_INFO
    partial = out_dir / PARTIAL_DIR
    settings = _checkpoint_settings(config, independent_shards, exclude)
    if info_path.exists() and data_path.exists():
        done = json.loads(info_path.read_text())
        if done.get("settings") != settings:
            raise finished_mismatch(out_dir)
        if progress:
            progress(config.num_total)
        return data_path
    partial.mkdir(parents=True, exist_ok=True)
    checkpoint_path = partial / CHECKPOINT
    if checkpoint_path.exists():
        checkpoint = json.loads(checkpoint_path.read_text())
        if checkpoint["settings"] != settings:
            diffs = config_diffs(checkpoint["settings"]["config"], settings["config"])
            for key in ("mode", "exclude"):
                if checkpoint["settings"].get(key) != settings.get(key):
                    diffs.append(f"{key}: {checkpoint['settings'].get(key)} -> {settings.get(key)}")
            raise partial_mismatch(out_dir, diffs)
    else:
        checkpoint = {"settings": settings, "shards": [], "programs": 0}
    # Shards newer than the checkpoint are leftovers of an interrupted write.
    known = set(checkpoint["shards"])
    for stray in partial.glob("shard_*.h5"):
        if stray.name not in known:
            stray.unlink()
    remove_temporaries(partial)
    try:
        if not independent_shards:
            _run_sequential(partial, config, checkpoint, progress, exclude)
        else:
            _run_parallel(partial, config, checkpoint, workers, progress, executor, exclude)
        _merge(out_dir, partial, config, checkpoint, settings, exclude)
    except BaseException:
        remove_temporaries(partial)  # of the shards the killed workers were writing
        raise
    shutil.rmtree(partial)
    return data_path


def _save_checkpoint(partial: Path, checkpoint: dict, stream_state: dict | None) -> None:
    if stream_state is not None:
        arrays = {
            f"{name}/{key}": np.asarray(value)
            for name, fields in stream_state.items()
            for key, value in fields.items()
        }
        with atomic_path(partial / STREAMS) as tmp, open(tmp, "wb") as handle:
            np.savez(handle, **arrays)
    write_json_atomic(partial / CHECKPOINT, checkpoint)


def _load_streams(partial: Path, seed: int) -> GeneratorStreams:
    streams = GeneratorStreams.from_seed(seed)
    with np.load(partial / STREAMS) as arrays:
        state: dict[str, dict] = {}
        for key in arrays.files:
            name, field = key.split("/")
            value = arrays[key]
            state.setdefault(name, {})[field] = value if field in ("key", "pending") else value.item()
    streams.set_state(state)
    return streams


def _run_sequential(partial: Path, config: KarelDatasetConfig, checkpoint: dict, progress,
                    exclude: ExcludedPrograms | None = None) -> None:
    done = checkpoint["programs"]
    if done >= config.num_total:
        return
    if done:
        streams = _load_streams(partial, config.seed)
        codes: set[str] = set()
        for name in checkpoint["shards"]:
            codes.update(read_shard_summary(partial / name).codes)
    else:
        streams, codes = GeneratorStreams.from_seed(config.seed), set()
    if exclude is not None:
        codes.update(exclude.codes)  # drawn again, an excluded string is skipped as a repeat is
    if progress:
        progress(done)
    # Shards are written by a second process while this one goes on generating; a shard's checkpoint
    # (with the stream state captured when its last program was drawn) follows once it is on disk.
    pending: tuple[concurrent.futures.Future, str, int, dict] | None = None

    def settle() -> None:
        future, name, programs, stream_state = pending
        future.result()
        checkpoint["shards"].append(name)
        checkpoint["programs"] = programs
        _save_checkpoint(partial, checkpoint, stream_state)
        if progress:
            progress(programs)

    batch: list[GeneratedProgram] = []
    # The writer dies with this process, even on SIGKILL (plans_py/runtime/processes.py).
    writer = concurrent.futures.ProcessPoolExecutor(1, **pool_kwargs())
    try:
        for program in generate(config, streams, codes, start_index=done):
            batch.append(program)
            if len(batch) == SHARD_SIZE or program.index == config.num_total - 1:
                name = f"shard_{len(checkpoint['shards']) + (pending is not None):05d}.h5"
                with signals_deferred():  # the first submit starts the writer (fork)
                    future = writer.submit(write_shard, partial / name, batch)
                if pending is not None:
                    settle()
                pending = (future, name, program.index + 1, streams.get_state())
                batch = []
        if pending is not None:
            settle()
    except BaseException:
        # Interrupted or failed: a shard being written is a temporary file, a stray for the re-run.
        kill_pool(writer)
        raise
    writer.shutdown()


def _run_parallel(partial: Path, config: KarelDatasetConfig, checkpoint: dict, workers: int, progress,
                  executor: ExecutorSpec = LOCAL, exclude: ExcludedPrograms | None = None) -> None:
    """Run shards on `workers` workers; record finished shards in shard order (so that the merge, and
    hence the dataset, does not depend on timing, on the executor or on the number of workers) until
    they hold enough programs. Candidates are distinct across shards, so no shard's work is thrown away
    as a duplicate."""
    programs = sum(len(read_shard_summary(partial / name).codes) for name in checkpoint["shards"])
    if progress:
        progress(min(programs, config.num_total))
    if programs >= config.num_total:
        return
    first = len(checkpoint["shards"])  # finished shards are always 0 .. n - 1
    blocks = _candidate_blocks(config, exclude)
    for _ in range(first):
        next(blocks)
    jobs = ((config, shard, block, partial / f"shard_{shard:05d}.h5") for shard, block in enumerate(blocks, first))
    finished: dict[int, ShardSummary] = {}  # shards done but not yet recorded (a lower one still runs)
    # Shards still running once enough programs are recorded are not needed (or the run was
    # interrupted): their files are strays, so the executor kills its workers rather than wait for them.
    # A shard holds ~100 programs, so the programs left bound the shards that can still be needed.
    with open_executor(executor, workers, work=Work(config.num_total - programs, "programs left to generate")) as pool:
        for (_, shard, _, _), summary in pool.map_unordered(_parallel_shard, jobs):
            finished[shard] = summary
            while programs < config.num_total and first in finished:
                programs += len(finished.pop(first).codes)
                checkpoint["shards"].append(f"shard_{first:05d}.h5")
                checkpoint["programs"] = programs
                _save_checkpoint(partial, checkpoint, stream_state=None)
                first += 1
                if progress:
                    progress(min(programs, config.num_total))
            if programs >= config.num_total:
                break


def _merge(out_dir: Path, partial: Path, config: KarelDatasetConfig, checkpoint: dict, settings: dict,
           exclude: ExcludedPrograms | None = None) -> None:
    """Copy the shards' groups into data.hdf5 under their demo2program ids, in order."""

    def candidates() -> Iterator[Candidate]:
        for name in checkpoint["shards"]:
            summary = read_shard_summary(partial / name)
            with h5py.File(partial / name, "r") as shard:
                for position, (code, max_len) in enumerate(zip(summary.codes, summary.max_seen_length, strict=True)):
                    yield Candidate(shard[str(position)], code, code, max_len)

    needed = merge_bytes([partial / name for name in checkpoint["shards"]], checkpoint["programs"], config.num_total)
    ids = merge_shards(out_dir, candidates(), config.num_total,
                       lambda longest_demo, longest_program: data_info(config, longest_demo, longest_program),
                       needed_bytes=needed)
    write_generation_info(
        out_dir, provenance("plans generate karel", settings=settings, seed=config.seed, num_programs=len(ids),
                            **({"exclude": exclude.record()} if exclude else {})),
    )


def iter_codes(out_dir: str | Path) -> Iterator[str]:
    """Program strings of a finished dataset, in id order (for quick checks)."""
    from plans_py.data.dataset import Dataset
    from plans_py.dsl.syntax import to_string

    with Dataset(out_dir) as dataset:
        for program_id in dataset.ids:
            yield to_string(parse(dataset.program_tokens(program_id), KAREL))
