"""What the Karel and ViZDoom dataset writers share: the partial directory of a resumable run, the
HDF5 compression of frames, refusing to resume or reuse a run made with other settings, and merging
the finished shards into data.hdf5 + id.txt under demo2program's group ids.

A run writes its shards into OUT_DIR/.partial (PARTIAL_DIR) and only merges them once all exist, so
an interrupted run leaves no data.hdf5 behind; generation.json (formats/dataset.py) is written last.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py

from plans_py.formats.dataset import DATA_FILE, GENERATION_INFO, write_data_info, write_ids
from plans_py.runtime.files import atomic_hdf5

PARTIAL_DIR = ".partial"
# Frames are large and repetitive; gzip 4 with byte shuffling is the size / speed compromise.
COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


class GenerationMismatch(ValueError):
    """OUT_DIR holds a dataset, or a partial run, made with other settings."""


def finished_mismatch(out_dir: Path) -> GenerationMismatch:
    return GenerationMismatch(
        f"{out_dir} already holds a dataset made with other settings ({out_dir / GENERATION_INFO}); "
        "choose another directory"
    )


def config_diffs(before: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    """`key: old -> new` for every key of `now` whose value differs in `before`."""
    return [f"{key}: {before.get(key)!r} -> {value!r}" for key, value in now.items() if before.get(key) != value]


def partial_mismatch(out_dir: Path, diffs: list[str]) -> GenerationMismatch:
    return GenerationMismatch(
        f"{out_dir} holds a partial dataset made with other settings ({'; '.join(diffs)}); "
        "re-run with the same options, or use another directory"
    )


@dataclass(frozen=True)
class Candidate:
    """One program of a shard, offered to the merge in shard order."""

    group: h5py.Group  # the shard's group (valid while the merge consumes this candidate)
    key: str  # programs with a key already merged are dropped as duplicates
    code: str  # the program's token string
    max_length: int  # longest demonstration (states), part of the group id
    facts: Any = None  # whatever the writer needs back in `on_copy`


def remove_temporaries(directory: Path) -> None:
    """Delete the temporary files (files.atomic_path's `.NAME.XXXX.tmp`) of writes that never finished:
    a worker killed while writing a shard (Ctrl-C, a failure elsewhere, SIGKILL) cannot remove its own,
    and on a full disk they hold the space the next run needs. Only the holder of the directory's lock
    calls this, so no write of another process is still going on."""
    for stray in directory.glob(".*.tmp"):
        stray.unlink(missing_ok=True)


def merge_bytes(shards: Iterable[Path], programs_in_shards: int, num_total: int) -> int:
    """About how many bytes data.hdf5 takes: the shards' share that the merge copies."""
    total = sum(path.stat().st_size for path in shards)
    return total * min(num_total, programs_in_shards) // max(1, programs_in_shards)


def merge_shards(
    out_dir: Path, candidates: Iterable[Candidate], num_total: int,
    data_info: Callable[[int, int], Mapping[str, Any]],
    on_copy: Callable[[int, Candidate], None] | None = None,
    on_duplicate: Callable[[Candidate], None] | None = None,
    needed_bytes: int | None = None,
) -> list[str]:
    """Copy the first `num_total` distinct candidates into OUT_DIR/data.hdf5 (atomically) under the ids
    `no_I_prog_len_L_max_s_h_len_M`, add `data_info(longest demo, longest program)`, write id.txt, and
    return the ids. `on_copy(index, candidate)` sees each program copied, `on_duplicate` each dropped.
    With `needed_bytes` (merge_bytes) a disk without that much free is refused before anything is copied."""
    ids: list[str] = []
    keys: set[str] = set()
    longest_demo = longest_program = 0
    offered = iter(candidates)
    with atomic_hdf5(out_dir / DATA_FILE, needed_bytes) as target:
        out = target.file
        # Pull no further than needed: a writer may offer shards beyond the last one it made.
        while len(ids) < num_total and (candidate := next(offered, None)) is not None:
            if candidate.key in keys:
                if on_duplicate is not None:
                    on_duplicate(candidate)
                continue
            keys.add(candidate.key)
            tokens = len(candidate.code.split())
            group_id = f"no_{len(ids)}_prog_len_{tokens}_max_s_h_len_{candidate.max_length}"
            candidate.group.file.copy(candidate.group, out, name=group_id)
            target.check()  # a full disk stops the merge here, with one line naming data.hdf5
            if on_copy is not None:
                on_copy(len(ids), candidate)
            ids.append(group_id)
            longest_demo = max(longest_demo, candidate.max_length)
            longest_program = max(longest_program, tokens)
        close = getattr(offered, "close", None)
        if close is not None:
            close()  # a generator's open shard file is closed now, not when it is collected
        if len(ids) != num_total:
            raise RuntimeError(f"internal: merged {len(ids)} programs, expected {num_total}")
        write_data_info(out, data_info(longest_demo, longest_program))
    write_ids(out_dir, ids)
    return ids
