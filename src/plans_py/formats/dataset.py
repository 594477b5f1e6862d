"""The dataset directory of `plans generate`, in demo2program's layout (docs/datasets.md).

    data.hdf5        one group per program (`program`, `s_h`, `a_h`, `s_h_len`, the perceptions, ...) and
                     the `data_info` group of sizes and vocabulary counts (write_data_info)
    id.txt           the program ids, one a line: train, test and val blocks in that order
    generation.json  written last by `plans generate`: its provenance and settings; a directory without
                     it is not (yet) a complete dataset of ours

Reading and validating the programs' groups is plans_py.data.dataset (`Dataset`), which raises this
module's DatasetError.

Schema version: SCHEMA. demo2program's own files carry no version (and must stay readable), nor does
our generation.json (files already written must stay byte-identical); a generation.json that declares
a field "schema" of another value is refused.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py

from plans_py.formats.json_files import check_version, read_json_object
from plans_py.runtime.files import write_json_atomic, write_text_atomic

SCHEMA = "plans-dataset/1"
DATA_FILE = "data.hdf5"
ID_FILE = "id.txt"
GENERATION_INFO = "generation.json"
DATA_INFO = "data_info"


class DatasetError(ValueError):
    """A file that is not a (complete) demo2program dataset."""


def write_data_info(file: h5py.File, values: Mapping[str, Any]) -> None:
    """The `data_info` group: one scalar or array dataset per key, in the order given (demo2program's
    readers look keys up by name; the order only keeps our files identical from run to run)."""
    info = file.create_group(DATA_INFO)
    for key, value in values.items():
        info.create_dataset(key, data=value)


def write_ids(out_dir: Path, ids: Sequence[str]) -> None:
    write_text_atomic(out_dir / ID_FILE, "".join(f"{i}\n" for i in ids))


def write_generation_info(out_dir: Path, info: dict[str, Any]) -> None:
    """Write generation.json: call it last, it marks the dataset complete."""
    write_json_atomic(out_dir / GENERATION_INFO, info)


def read_generation_info(out_dir: Path) -> dict[str, Any] | None:
    """generation.json of `out_dir`, or None when there is none (no complete dataset of ours)."""
    path = Path(out_dir) / GENERATION_INFO
    if not path.is_file():
        return None
    value = read_json_object(path, DatasetError, "the generation record of `plans generate`")
    check_version(value, path, "schema", SCHEMA, DatasetError)
    return value


def is_complete(out_dir: Path) -> bool:
    """`plans generate` finished in `out_dir` (generation.json and data.hdf5 are there)."""
    return (Path(out_dir) / GENERATION_INFO).exists() and (Path(out_dir) / DATA_FILE).exists()
