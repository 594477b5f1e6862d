"""Output guards shared by every command: no command overwrites one of its inputs or a file of another kind.

Each command calls `check_output` (or `check_dataset_dir` / `check_run_dir` for directory outputs)
before it writes anything. A file's kind is sniffed from its content, not its name: the HDF5 signature
and the specs' `format` attribute or the dataset's `data_info` group, the zip container of a torch
checkpoint, the keys of a JSON document, JSON lines of solution records (docs/architecture.md,
"What is guaranteed").
"""

from __future__ import annotations

import json
import os
import stat
import zipfile
from collections.abc import Iterable
from pathlib import Path

import h5py

from plans_py.formats.specs import FORMAT as SPECS_FORMAT

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
ZIP_SIGNATURE = b"PK\x03\x04"
IMAGE_SIGNATURES = (b"\x89PNG\r\n\x1a\n", b"GIF87a", b"GIF89a")
# Text files larger than this are not sniffed further (no output of ours is near it but data.hdf5,
# which the HDF5 signature identifies first).
MAX_SNIFF_BYTES = 256 << 20

# What each kind is called in error messages.
KINDS = {
    "empty": "an empty file",
    "dataset": "a demo2program dataset (HDF5 with data_info)",
    "specs": "a specs file (plans-specs/1 HDF5)",
    "hdf5": "an HDF5 file",
    "checkpoint": "a torch checkpoint",
    "solutions": "a solutions file (JSON lines with id and status)",
    "results": "a results file of `plans evaluate`",
    "solve-meta": "the meta file of a `plans solve` output",
    "json": "a JSON file",
    "image": "a PNG or GIF image",
    "other": "a file that is none of the pipeline's outputs",
}


class OutputError(ValueError):
    """An output path that would overwrite an input or a file of another kind."""


def is_solutions_record(value: object) -> bool:
    """A line of solutions.jsonl: a record with id and status, or the provenance header."""
    if not isinstance(value, dict):
        return False
    return ("id" in value and "status" in value) or ("provenance" in value and "id" not in value)


def complete_lines_are_records(data: bytes) -> int | None:
    """The number of solution records in the complete (newline-terminated) lines of `data`, or None
    if one of those lines is not a solutions record. A torn last line is not looked at."""
    complete = data[: data.rfind(b"\n") + 1]
    try:
        text = complete.decode()
    except UnicodeDecodeError:
        return None
    records = 0
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            value = json.loads(line)
        except json.JSONDecodeError:
            return None
        if not is_solutions_record(value):
            return None
        records += "id" in value
    return records


def _hdf5_kind(path: Path) -> str:
    try:
        with h5py.File(path, "r") as file:
            if file.attrs.get("format") == SPECS_FORMAT:
                return "specs"
            if "data_info" in file:
                return "dataset"
    except OSError:
        pass  # a damaged HDF5 file is still an HDF5 file: refuse to overwrite it as anything else
    return "hdf5"


def _json_kind(value: object) -> str:
    if isinstance(value, dict):
        if "summary" in value and "provenance" in value:
            return "results"
        if value.get("command") == "plans solve":
            return "solve-meta"
    return "json"


def file_kind(path: str | os.PathLike[str]) -> str:
    """What an existing file holds: one of the keys of KINDS."""
    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        return "empty"
    with open(path, "rb") as handle:
        head = handle.read(8)
    if head == HDF5_SIGNATURE:
        return _hdf5_kind(path)
    if head.startswith(IMAGE_SIGNATURES):
        return "image"
    if head.startswith(ZIP_SIGNATURE):
        try:
            with zipfile.ZipFile(path) as archive:
                if any(name.endswith("data.pkl") for name in archive.namelist()):
                    return "checkpoint"
        except zipfile.BadZipFile:
            pass
        return "other"
    if size > MAX_SNIFF_BYTES:
        return "other"
    data = path.read_bytes()
    try:
        value = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError):
        value = None
    else:
        # One JSON document: a one-line solutions file if it is a record, else a JSON file by its keys.
        if not (isinstance(value, dict) and "id" in value and "status" in value):
            return _json_kind(value)
    records = complete_lines_are_records(data)
    return "solutions" if records else "other"


def special_kind(path: str | os.PathLike[str]) -> str | None:
    """What a path that exists but is not a regular file or directory is (after symlinks), else None.

    Writers replace their output by a rename, which would turn a FIFO, a device or a socket into a
    regular file (or, for /dev/full, write nowhere): such outputs are refused, never replaced."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return None


def refuse_special(path: str | os.PathLike[str], option: str = "--out") -> None:
    if (found := special_kind(path)) is not None:
        raise OutputError(f"{path}: is {found}, not a regular file; {option} names a file (choose another {option})")


def same_path(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name the same file (hard links and symlinks included)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): compare where they would be
        return Path(a).resolve() == Path(b).resolve()


def dataset_files(directory: str | os.PathLike[str]) -> list[Path]:
    """The files a command reads from a dataset directory."""
    return [Path(directory) / name for name in ("data.hdf5", "id.txt", "generation.json")]


def run_files(run_dir: str | os.PathLike[str]) -> list[Path]:
    """The files a command reads from a training run directory."""
    return [Path(run_dir) / name for name in ("checkpoint.pt", "config.json")]


def check_output(
    out: str | os.PathLike[str], kind: str, inputs: Iterable[str | os.PathLike[str]] = (),
    option: str = "--out", allowed: Iterable[str] = (),
) -> None:
    """Refuse `out` if it is one of `inputs`, a directory, or an existing file of another kind than
    `kind` (or one of `allowed`); an absent or empty file is always fine."""
    out = Path(out)
    for source in inputs:
        if same_path(out, source):
            raise OutputError(f"{out}: is an input of this command ({source}); choose another {option}")
    if out.is_dir():
        raise OutputError(f"{out}: is a directory; {option} names a file")
    refuse_special(out, option)
    if not out.exists():
        return
    found = file_kind(out)
    if found not in {kind, "empty", *allowed}:
        raise OutputError(
            f"{out}: exists and holds {KINDS[found]}, not {KINDS[kind]}; refusing to overwrite it "
            f"(choose another {option})"
        )


def check_dataset_dir(out_dir: str | os.PathLike[str], partial_dir: str = ".partial") -> None:
    """Refuse a `plans generate` OUT_DIR that holds something generate did not make: a dataset
    without generation.json (e.g. a published one), a training run or a `plans reproduce` run."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a directory; OUT_DIR names a dataset directory")
    if not out_dir.is_dir():
        return
    for name in ("data.hdf5", "id.txt", "generation.json"):
        refuse_special(out_dir / name, "OUT_DIR")
    if (out_dir / "checkpoint.pt").exists():
        raise OutputError(f"{out_dir}: is a training run directory (holds checkpoint.pt); choose another OUT_DIR")
    if (out_dir / "config.toml").exists() and (out_dir / "dataset").is_dir():
        raise OutputError(f"{out_dir}: is a `plans reproduce` run directory; choose another OUT_DIR")
    data = out_dir / "data.hdf5"
    if data.exists() and file_kind(data) not in ("dataset", "empty"):
        raise OutputError(f"{data}: exists and holds {KINDS[file_kind(data)]}, not a dataset; choose another OUT_DIR")
    # generation.json is written last and .partial/ removed after it; a data.hdf5 or id.txt with
    # neither is someone else's dataset, which merging would overwrite.
    ours = (out_dir / "generation.json").exists() or (out_dir / partial_dir).is_dir()
    for name in ("data.hdf5", "id.txt"):
        if (out_dir / name).exists() and not ours:
            raise OutputError(
                f"{out_dir / name}: exists but {out_dir} has no generation.json (not made by `plans generate`); "
                "refusing to overwrite it (choose another OUT_DIR)"
            )


def check_run_dir(run_dir: str | os.PathLike[str], dataset_dir: str | os.PathLike[str]) -> None:
    """Refuse a `plans train --out` that is the dataset, holds a dataset, or holds foreign files
    under the names training writes (checkpoint.pt, config.json, metrics.csv)."""
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise OutputError(f"{run_dir}: exists and is not a directory; --out names a run directory")
    if same_path(run_dir, dataset_dir):
        raise OutputError(f"{run_dir}: is the dataset directory, an input of this command; choose another --out")
    if not run_dir.is_dir():
        return
    for name in ("checkpoint.pt", "config.json", "metrics.csv"):
        refuse_special(run_dir / name)
    for name in ("data.hdf5", "id.txt"):
        if (run_dir / name).exists():
            raise OutputError(f"{run_dir}: holds {name} (a dataset directory); choose another --out")
    checkpoint = run_dir / "checkpoint.pt"
    if checkpoint.exists():
        check_output(checkpoint, "checkpoint")
    config = run_dir / "config.json"
    if config.exists():
        try:
            value = json.loads(config.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            value = None
        command = value.get("provenance", {}).get("command") if isinstance(value, dict) else None
        if command != "plans train":
            raise OutputError(f"{config}: exists and is not the config.json of `plans train`; choose another --out")
    metrics = run_dir / "metrics.csv"
    if metrics.exists() and metrics.stat().st_size:
        with open(metrics, "rb") as handle:
            first = handle.readline()
        if not first.startswith(b"step,"):
            raise OutputError(f"{metrics}: exists and is not the metrics.csv of `plans train`; choose another --out")
