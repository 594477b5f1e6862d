"""Writing a ViZDoom dataset in the demo2program layout (demo2program's `vizdoom_env/generator.py`;
docs/vizdoom.md), resumably and in parallel.

The job is cut into shards of `SHARD_SIZE` programs. Shard k draws its initial states and its
programs from two random streams seeded with (seed, k), so a shard's content depends only on the
seed and k - not on the number of workers, nor on interruptions. Each worker process keeps one
engine. A shard is written atomically into OUT_DIR/.partial; a re-run skips the shards that exist.
When enough shards exist they are merged in shard order into `data.hdf5`, with `id.txt`,
`generation.json` (provenance) and `stats.json` (the statistics of docs/vizdoom.md).

Leakage (docs/vizdoom.md, "Splits and leakage"; demo2program's `vizdoom_env/generate_dataset.sh` and
`merge_datasets.py`): the original merged ten sub-datasets so that the test split
came from one sub-dataset's train block, and same-seed sub-datasets held identical (program, worlds)
attempts. Here the dataset is one stream of attempts split into id.txt blocks (train, test, val), and
the merge drops any program whose program string *and* 50 initial states equal an earlier one, so no
(program, worlds) pair is in two splits. Program strings alone may repeat across splits (a single
ATTACK is a frequent program), as in the original; stats.json counts how often.

Frames are stored as uint8 with gzip (the original stored int16 without compression); the reader
accepts both.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import shutil
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict
from pathlib import Path

import h5py
import numpy as np

from plans_py.data.defaults import VizdoomDatasetConfig
from plans_py.data.exclusion import ExcludedPrograms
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
from plans_py.data.vizdoom_generator import GeneratedProgram, generate
from plans_py.dsl.ast import iter_statements
from plans_py.dsl.syntax import parse, to_ids
from plans_py.dsl.vocab import VIZDOOM
from plans_py.envs.vizdoom import FRAME_SIZE, POSITION_KEYS, SPAWNED_CLASSES, Rollout
from plans_py.executors import LOCAL, ExecutorSpec, Work, open_executor
from plans_py.formats.dataset import DATA_FILE, GENERATION_INFO, write_generation_info
from plans_py.runtime.files import atomic_hdf5, write_json_atomic
from plans_py.runtime.locks import exclusive_lock
from plans_py.runtime.provenance import provenance

SHARD_SIZE = 10
SETTINGS = "settings.json"
STATS = "stats.json"


# -- arrays of one program ---------------------------------------------------------------------------


def demo_arrays(demos: Sequence[Rollout], length: int, positions: int) -> dict[str, np.ndarray]:
    """s_h, s_h_len, a_h, a_h_len, p_v_h, vizdoom_init_pos(_len) of a demo set, padded to `length` frames."""
    n = len(demos)
    s_h = np.zeros((n, length, FRAME_SIZE, FRAME_SIZE, 3), dtype=np.uint8)
    p_v_h = np.zeros((n, length, VIZDOOM.num_perceptions), dtype=bool)
    a_h = np.zeros((n, length - 1), dtype=np.int8)
    init_pos = np.zeros((n, len(POSITION_KEYS), positions, 2), dtype=np.int32)
    init_pos_len = np.zeros((n, len(POSITION_KEYS)), dtype=np.int32)
    for i, demo in enumerate(demos):
        s_h[i, : demo.num_states] = demo.frames
        p_v_h[i, : demo.num_states] = demo.perceptions
        a_h[i, : len(demo.actions)] = demo.actions
        init_pos[i], init_pos_len[i] = demo.init.to_arrays(positions)
    s_h_len = np.array([demo.num_states for demo in demos], dtype=np.int16)
    return {
        "s_h": s_h, "s_h_len": s_h_len, "a_h": a_h, "a_h_len": s_h_len - 1, "p_v_h": p_v_h,
        "vizdoom_init_pos": init_pos, "vizdoom_init_pos_len": init_pos_len,
    }


def program_key(program: GeneratedProgram) -> str:
    """Identity of (program string, the 50 initial states), for the leakage check."""
    worlds = [demo.init.groups() for demo in program.seen + program.unseen]
    return hashlib.sha256(json.dumps([program.code, worlds]).encode()).hexdigest()


def write_program(parent: h5py.Group, name: str, program: GeneratedProgram) -> None:
    group = parent.create_group(name)
    group.create_dataset("program", data=np.array(to_ids(program.program, VIZDOOM), dtype=np.int8))
    demos = program.seen + program.unseen
    length = max(demo.num_states for demo in demos)  # T over all 50 demos (demo2program's vizdoom_env/generator.py)
    positions = max(len(group) for demo in demos for group in demo.init.groups())
    for prefix, subset in (("", program.seen), ("test_", program.unseen)):
        for field, values in demo_arrays(subset, length, positions).items():
            options = COMPRESSION if field in ("s_h", "p_v_h", "vizdoom_init_pos") else {}
            group.create_dataset(prefix + field, data=values, **options)


# -- shards --------------------------------------------------------------------------------------------


def shard_streams(seed: int, shard: int) -> tuple[np.random.RandomState, np.random.RandomState]:
    """(initial states, programs) random streams of one shard."""
    return np.random.RandomState([seed, shard, 0]), np.random.RandomState([seed, shard, 1])


def write_shard(path: Path, programs: Sequence[GeneratedProgram]) -> None:
    """Programs as groups '0', '1', ...; per-program facts for the merge and the statistics as attrs."""
    meta = [
        {
            "code": p.code,
            "key": program_key(p),
            "attempts": p.attempts,
            "statements": list(p.statements),
            # objects asked for vs. present after the spawn tic, summed over the 50 demos (SPAWNED_CLASSES order)
            "requested": np.sum([[len(g) for g in d.init.groups()[1:]] for d in p.seen + p.unseen], axis=0).tolist(),
            "spawned": np.sum([d.spawned for d in p.seen + p.unseen], axis=0).tolist(),
        }
        for p in programs
    ]
    with atomic_hdf5(path) as out:
        for position, program in enumerate(programs):
            write_program(out.file, str(position), program)
            out.check()  # a full disk stops the shard here, with one line naming it
        out.file.attrs["programs"] = json.dumps(meta)


def read_shard_meta(path: Path) -> list[dict]:
    with h5py.File(path, "r") as file:
        return json.loads(file.attrs["programs"])


_ENGINE = None  # one engine per worker process


def _engine():
    global _ENGINE
    if _ENGINE is None:
        from multiprocessing.util import Finalize

        from plans_py.envs.vizdoom import DoomGame

        _ENGINE = DoomGame()
        # Pool workers leave through multiprocessing's exit path, which skips atexit but runs
        # finalizers; without this the engine process would outlive its worker.
        Finalize(_ENGINE, _ENGINE.close, exitpriority=10)
    return _ENGINE


def make_shard(config: VizdoomDatasetConfig, shard: int, path: Path) -> int:
    """Generate shard `shard` into `path`; returns the number of programs in it."""
    states, programs = shard_streams(config.seed, shard)
    made = list(generate(_engine(), config, states, programs, SHARD_SIZE))
    write_shard(path, made)
    return len(made)


def shard_name(shard: int) -> str:
    return f"shard_{shard:05d}.h5"


# -- the whole job -------------------------------------------------------------------------------------


def _settings(config: VizdoomDatasetConfig, exclude: ExcludedPrograms | None = None) -> dict:
    # The split sizes only decide where id.txt blocks end, not what a shard holds, so a run may be
    # resumed (or extended) with other sizes; everything else must match.
    values = asdict(config)
    for key in ("num_train", "num_test", "num_val"):
        values.pop(key)
    settings = {"config": values, "shard_size": SHARD_SIZE, "format": 1}
    if exclude is not None:  # only where used, so that datasets made before it keep their settings
        settings["exclude"] = exclude.settings()
    return settings


def generate_dataset(
    out_dir: str | Path,
    config: VizdoomDatasetConfig,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    executor: ExecutorSpec = LOCAL,
    exclude: ExcludedPrograms | None = None,
) -> Path:
    """Generate (or finish generating) a dataset into `out_dir`; returns the data file path.

    `progress(n)` is called with the number of programs generated so far. `executor` says where the
    `workers` shard makers run (plans_py/executors): the dataset is the same for any. Programs whose
    string is in `exclude` (data/exclusion.py: a locked split) are dropped at the merge, as repeats are,
    so that the shards stay a function of (seed, shard). The whole run holds the lock of `out_dir`
    (plans_py/runtime/locks.py): a second writer fails at once, naming the process holding it.
    """
    with exclusive_lock(out_dir, "dataset directory"):
        return _generate(Path(out_dir), config, workers, progress, executor, exclude)


def _generate(
    out_dir: Path, config: VizdoomDatasetConfig, workers: int, progress: Callable[[int], None] | None,
    executor: ExecutorSpec = LOCAL, exclude: ExcludedPrograms | None = None,
) -> Path:
    data_path = out_dir / DATA_FILE
    settings = _settings(config, exclude)
    if (out_dir / GENERATION_INFO).exists() and data_path.exists():
        done = json.loads((out_dir / GENERATION_INFO).read_text())
        if done.get("settings") != settings or done.get("num_programs") != config.num_total:
            raise finished_mismatch(out_dir)
        if progress:
            progress(config.num_total)
        return data_path
    partial = out_dir / PARTIAL_DIR
    partial.mkdir(parents=True, exist_ok=True)
    settings_path = partial / SETTINGS
    if settings_path.exists():
        before = json.loads(settings_path.read_text())
        if before != settings:
            diffs = config_diffs(before["config"], settings["config"])
            if before.get("exclude") != settings.get("exclude"):
                diffs.append(f"exclude: {before.get('exclude')} -> {settings.get('exclude')}")
            raise partial_mismatch(out_dir, diffs or ["shard format"])
    else:
        write_json_atomic(settings_path, settings)
    remove_temporaries(partial)  # of a run whose workers were killed while writing
    try:
        _run_shards(partial, config, workers, progress, executor, exclude)
        _merge(out_dir, partial, config, settings, exclude)
    except BaseException:
        remove_temporaries(partial)
        raise
    shutil.rmtree(partial)
    return data_path


def _unique_programs(partial: Path, shards: int, exclude: ExcludedPrograms | None = None) -> int:
    """Programs the merge will keep from the first `shards` shards: distinct, and not excluded."""
    keys: set[str] = set()
    for shard in range(shards):
        keys.update(m["key"] for m in read_shard_meta(partial / shard_name(shard))
                    if exclude is None or m["code"] not in exclude)
    return len(keys)


def _run_shards(partial: Path, config: VizdoomDatasetConfig, workers: int, progress,
                executor: ExecutorSpec = LOCAL, exclude: ExcludedPrograms | None = None) -> None:
    needed = -(-config.num_total // SHARD_SIZE)
    have = 0
    while True:
        missing = [s for s in range(needed) if not (partial / shard_name(s)).exists()]
        done = (needed - len(missing)) * SHARD_SIZE
        if progress:
            progress(min(done, config.num_total))
        if missing:
            _make_shards(partial, config, missing, workers, progress, done, executor)
        have = _unique_programs(partial, needed, exclude)
        if have >= config.num_total:
            return
        needed += -(-(config.num_total - have) // SHARD_SIZE)  # replace dropped duplicates


def _make_shards(partial: Path, config: VizdoomDatasetConfig, shards: list[int], workers: int, progress, done: int,
                 executor: ExecutorSpec = LOCAL):
    # Local workers are fresh ('spawn') processes: a forked worker would inherit this process's engine
    # handle and drive the same engine as its siblings. Workers die with this process, even on SIGKILL
    # (plans_py/runtime/processes.py); each closes its engine on the way out, and an engine left by a SIGKILLed
    # worker loses its pipes to it. One local worker is this process itself.
    context = multiprocessing.get_context("spawn")
    with open_executor(executor, workers, mp_context=context, work=Work(len(shards), "shards left to make")) as pool:
        for _ in pool.map_unordered(make_shard, [(config, shard, partial / shard_name(shard)) for shard in shards]):
            done += SHARD_SIZE
            if progress:
                progress(min(done, config.num_total))


def data_info(config: VizdoomDatasetConfig, max_demo: int, max_program: int, max_pos: int) -> dict:
    """The `data_info` values of a ViZDoom dataset, in demo2program's order."""
    return {
        "max_demo_length": max_demo,
        "max_program_length": max_program,
        "num_program_tokens": VIZDOOM.num_tokens,
        "num_demo_per_program": config.num_demo_per_program,
        "num_test_demo_per_program": config.num_test_demo_per_program,
        "num_action_tokens": VIZDOOM.num_actions,
        "num_train": config.num_train,
        "num_test": config.num_test,
        "num_val": config.num_val,
        "s_h_h": FRAME_SIZE,
        "s_h_w": FRAME_SIZE,
        "s_h_c": 3,
        "percepts": np.array([name.encode() for name in VIZDOOM.perception_names]),
        "vizdoom_pos_keys": np.array([key.encode() for key in POSITION_KEYS]),
        "vizdoom_max_init_pos_len": max_pos,
        "perception_type": "simple",
    }


def _merge(out_dir: Path, partial: Path, config: VizdoomDatasetConfig, settings: dict,
           exclude: ExcludedPrograms | None = None) -> None:
    """Copy the shards' groups into data.hdf5 under their demo2program ids, in shard order."""
    stats = _Stats(config)
    longest_pos = 0

    def candidates() -> Iterator[Candidate]:
        shard = 0
        while True:  # merge_shards stops once it has num_total programs
            path = partial / shard_name(shard)
            meta = read_shard_meta(path)
            with h5py.File(path, "r") as source:
                for position, facts in enumerate(meta):
                    if exclude is not None and facts["code"] in exclude:
                        stats.excluded += 1
                        continue
                    group = source[str(position)]
                    lengths = np.concatenate([group["s_h_len"][()], group["test_s_h_len"][()]])
                    yield Candidate(group, facts["key"], facts["code"], int(lengths.max()), facts)
            shard += 1

    def copied(index: int, candidate: Candidate) -> None:
        nonlocal longest_pos
        stats.add(index, candidate.facts, candidate.group)
        longest_pos = max(longest_pos, int(candidate.group["vizdoom_init_pos"].shape[2]))

    def duplicate(candidate: Candidate) -> None:
        stats.duplicates += 1

    shards = sorted(partial.glob("shard_*.h5"))
    needed = merge_bytes(shards, sum(len(read_shard_meta(path)) for path in shards), config.num_total)
    ids = merge_shards(out_dir, candidates(), config.num_total,
                       lambda longest_demo, longest_program: data_info(config, longest_demo, longest_program,
                                                                       longest_pos),
                       on_copy=copied, on_duplicate=duplicate, needed_bytes=needed)
    write_json_atomic(out_dir / STATS, stats.summary())
    write_generation_info(
        out_dir,
        provenance(f"plans generate {'vizdoom' if config.variant == 'main' else 'vizdoom-ifelse'}",
                   settings=settings, seed=config.seed, num_programs=len(ids),
                   **({"exclude": exclude.record()} if exclude else {})),
    )


# -- statistics (docs/vizdoom.md) ----------------------------------------------------------------------


def _histogram(counter: Counter) -> dict[str, int]:
    return {str(key): counter[key] for key in sorted(counter)}


class _Stats:
    """Accumulates the statistics written to stats.json."""

    def __init__(self, config: VizdoomDatasetConfig) -> None:
        self.config = config
        self.duplicates = 0
        self.excluded = 0  # programs dropped because their string is excluded (data/exclusion.py)
        self.tokens: Counter = Counter()
        self.top_level: Counter = Counter()
        self.statements: Counter = Counter()
        self.kinds: Counter = Counter()
        self.padded: Counter = Counter()
        self.seen_lengths: Counter = Counter()
        self.unseen_lengths: Counter = Counter()
        self.percept_true = np.zeros(VIZDOOM.num_perceptions)
        self.percept_frames = 0
        self.initial_true = np.zeros(VIZDOOM.num_perceptions)
        self.initial_frames = 0
        self.requested = np.zeros(len(SPAWNED_CLASSES))
        self.spawned = np.zeros(len(SPAWNED_CLASSES))
        self.attempts = 0
        self.codes_by_split: dict[str, set[str]] = {"train": set(), "test": set(), "val": set()}
        self.test_codes_in_train = 0

    def split_of(self, index: int) -> str:
        if index < self.config.num_train:
            return "train"
        return "test" if index < self.config.num_train + self.config.num_test else "val"

    def add(self, index: int, facts: dict, group: h5py.Group) -> None:
        code = facts["code"]
        program = parse(code, VIZDOOM)
        self.tokens[len(code.split())] += 1
        self.top_level[len(facts["statements"])] += 1
        self.statements[len(list(iter_statements(program.body)))] += 1
        self.kinds.update(facts["statements"])
        self.padded[int(group["s_h"].shape[1])] += 1
        for prefix, lengths in (("", self.seen_lengths), ("test_", self.unseen_lengths)):
            demo_lengths = group[f"{prefix}s_h_len"][()]
            perceptions = group[f"{prefix}p_v_h"][()]
            for demo, length in enumerate(demo_lengths):
                lengths[int(length)] += 1
                self.percept_true += perceptions[demo, : int(length)].sum(axis=0)
                self.percept_frames += int(length)
                self.initial_true += perceptions[demo, 0]
                self.initial_frames += 1
        self.requested += facts["requested"]
        self.spawned += facts["spawned"]
        self.attempts += facts["attempts"]
        split = self.split_of(index)
        if split == "test" and code in self.codes_by_split["train"]:
            self.test_codes_in_train += 1
        self.codes_by_split[split].add(code)

    def summary(self) -> dict:
        programs = sum(self.tokens.values())
        names = VIZDOOM.perception_names
        seen_total = sum(self.seen_lengths.values())
        return {
            "programs": programs,
            "variant": self.config.variant,
            "acceptance_rate": programs / self.attempts if self.attempts else None,
            "program_tokens": {"mean": _mean(self.tokens), "histogram": _histogram(self.tokens)},
            # Statements as sampled: an 'action' statement holds 1-3 actions.
            "top_level_statements": _histogram(self.top_level),
            "top_level_statement_kinds": dict(sorted(self.kinds.items())),
            # Every statement node of the program, actions inside bodies included.
            "statements_per_program": {"mean": _mean(self.statements), "histogram": _histogram(self.statements)},
            "padded_demo_states": {"mean": _mean(self.padded), "histogram": _histogram(self.padded)},
            "seen_demo_states": {"mean": _mean(self.seen_lengths), "histogram": _histogram(self.seen_lengths),
                                 "demos": seen_total},
            "unseen_demo_states": {"mean": _mean(self.unseen_lengths), "histogram": _histogram(self.unseen_lengths)},
            "perception_true_rate_all_frames": dict(zip(names, (self.percept_true / self.percept_frames).tolist(),
                                                        strict=True)),
            "perception_true_rate_initial_frames": dict(zip(names, (self.initial_true / self.initial_frames).tolist(),
                                                            strict=True)),
            "spawn_success_rate": dict(zip(SPAWNED_CLASSES, (self.spawned / self.requested).tolist(), strict=True)),
            "distinct_programs": {split: len(codes) for split, codes in self.codes_by_split.items()},
            "test_programs_whose_string_is_in_train": self.test_codes_in_train,
            "dropped_duplicate_program_and_worlds": self.duplicates,
            "dropped_excluded_program_strings": self.excluded,
        }


def _mean(counter: Counter) -> float:
    total = sum(counter.values())
    return sum(k * v for k, v in counter.items()) / total if total else 0.0
