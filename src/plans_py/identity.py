"""Content identities of pipeline files, so that a resume or an evaluation can tell "the same input"
from "an input of the same name" (docs/architecture.md, "What is guaranteed").

Both are cheap: a specs file is hashed whole (a few MB), a dataset by what names and sizes its content
(id.txt, data_info, the size and first and last MiB of data.hdf5) rather than by its hundreds of MB of
frames: an edit in the middle of data.hdf5 that keeps its size is not seen.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py

CHUNK = 1 << 20


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def dataset_identity(directory: str | Path) -> str:
    """An identity of a demo2program dataset directory: SHA-256 of id.txt, data_info, data.hdf5's size
    and its first and last MiB.

    Two datasets from different seeds or sizes differ in their ids (which hold each program's length and
    longest demonstration) or data_info; a copy of a dataset keeps its identity. Rewriting data.hdf5
    with other HDF5 settings (h5repack) changes the size and so the identity: such a copy counts as
    another dataset, which errs on the side of refusing.
    """
    from plans_py.data.dataset import DATA_FILE, ID_FILE, DatasetError, read_scalar
    from plans_py.formats.hdf5_reading import DAMAGE, damaged

    directory = Path(directory)
    data, ids = directory / DATA_FILE, directory / ID_FILE
    for required in (data, ids):
        if not required.is_file():
            raise DatasetError(f"{required}: missing; a dataset directory holds {DATA_FILE} and {ID_FILE}")
    try:
        with h5py.File(data, "r") as file:
            if "data_info" not in file:
                raise DatasetError(f"{data}: group 'data_info' is missing")
            info = {key: read_scalar(value) for key, value in file["data_info"].items()}
    except OSError as error:
        raise DatasetError(f"{data}: not a readable HDF5 file ({error})") from None
    except DAMAGE as cause:
        raise damaged(data, DatasetError, cause) from None
    digest = hashlib.sha256()
    digest.update(file_sha256(ids).encode())
    digest.update(json.dumps(info, sort_keys=True, default=str).encode())
    size = data.stat().st_size
    digest.update(str(size).encode())
    # The first and last MiB (HDF5 metadata, the last groups written) catch many same-size rewrites
    # for the price of 2 MiB read; hashing every byte would take seconds on a GB-sized ViZDoom set.
    with open(data, "rb") as handle:
        digest.update(handle.read(CHUNK))
        handle.seek(max(size - CHUNK, 0))
        digest.update(handle.read(CHUNK))
    return digest.hexdigest()
