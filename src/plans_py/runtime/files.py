"""Crash-safe file writing: a file is either absent, the old version, or complete - never half.

A write that the disk refuses (full, over quota, file too large, an I/O error) ends in one
`WriteFailed` line naming the file and the bytes (needed, where known before writing; else written
and free), and leaves no temporary file behind: a half-written temporary file on a full disk would
make the next command fail too.

* `atomic_path`: a temporary path beside the output, renamed over it on success (any writer: JSON,
  text, torch.save, numpy).
* `AtomicHDF5`: the same for an HDF5 file written with h5py. HDF5 must never see a failed write: its
  state afterwards is not safe to use (it prints a traceback for every object it drops and may crash
  the interpreter when the file is flushed or closed). So h5py writes through `_GuardedFile`, which
  keeps a refused write in memory instead of reporting it; the writer calls `check()` after each piece
  (a program, a group) and stops there with the error, and the file is closed and deleted cleanly.
* `AppendFile`: a text file grown line by line (solutions, metrics); a line the disk refuses is cut
  off again, so the file holds whole lines only.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
# Writers that report a failed write without its errno (torch.save's "unexpected pos ...") are taken
# to have hit a full disk when less than this is left free on it afterwards.
NEARLY_FULL_BYTES = 1 << 20


class WriteFailed(OSError):
    """An output that could not be written; the message names the file and the bytes. Made from one
    message only, so that it crosses process pools (pickled) unchanged."""


def free_bytes(path: str | os.PathLike[str]) -> int | None:
    """Free bytes on the filesystem of `path` (or of its nearest existing parent); None if unknown."""
    path = Path(path).absolute()
    for folder in (path, *path.parents):
        if folder.exists():
            try:
                return shutil.disk_usage(folder).free
            except OSError:
                return None
    return None


def _bytes(count: int | None) -> str:
    return "an unknown number of bytes" if count is None else f"{count:,} bytes"


def needs_space(path: str | os.PathLike[str], needed: int) -> WriteFailed:
    return WriteFailed(f"{path}: needs about {_bytes(needed)}, but {_bytes(free_bytes(path))} are free on its "
                       "disk; free some space or write it elsewhere")


def check_space(path: str | os.PathLike[str], needed: int) -> None:
    """Refuse at once a write of about `needed` bytes that the disk of `path` has no room for."""
    free = free_bytes(Path(path).parent)
    if free is not None and needed > free:
        raise needs_space(path, needed)


def write_failed(path: str | os.PathLike[str], error: BaseException, written: int | None,
                 free_before: int | None) -> WriteFailed:
    """The one line for a write of `path` that failed with `error` after `written` bytes."""
    code = getattr(error, "errno", None)
    if code in DISK_FULL or not isinstance(error, OSError):
        what = os.strerror(code) if code in DISK_FULL else f"the disk is full ({type(error).__name__}: {error})"
        needs = f"it needs more than {_bytes(written)}" if written else "not a byte of it could be written"
        return WriteFailed(f"{path}: {what}: {needs}, and {_bytes(free_before)} were free when writing started; "
                           "free some space or write it elsewhere")
    return WriteFailed(f"{path}: cannot be written ({error.strerror or error}) after {_bytes(written)}")


def _is_write_failure(error: BaseException, parent: Path) -> bool:
    """A failure of the disk, not of the writer: an OSError saying so, or a writer's own error (torch,
    HDF5) raised when the disk has been all but filled."""
    if isinstance(error, OSError):
        return error.errno in DISK_FULL
    if isinstance(error, RuntimeError):
        free = free_bytes(parent)
        return free is not None and free < NEARLY_FULL_BYTES
    return False


def _temporary(path: Path) -> Path:
    """A new empty file beside `path`, with the permissions an output gets under the user's umask."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    # mkstemp makes the file private (0600); outputs get the usual permissions under the user's umask.
    umask = os.umask(0)
    os.umask(umask)
    Path(tmp).chmod(0o666 & ~umask)
    return Path(tmp)


def _size(path: Path) -> int | None:
    try:
        return path.stat().st_size
    except OSError:
        return None


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], needed_bytes: int | None = None) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path` in one rename. With
    `needed_bytes` the write is refused at once when the disk has less free."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if needed_bytes is not None:
        check_space(path, needed_bytes)
    free_before = free_bytes(path.parent)
    tmp_path = _temporary(path)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except Exception as error:
        if not _is_write_failure(error, path.parent):
            raise
        raise write_failed(path, error, _size(tmp_path), free_before) from None
    finally:
        tmp_path.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")


# -- HDF5 ----------------------------------------------------------------------------------------------


class _GuardedFile:
    """The file object h5py's 'fileobj' driver writes through (seek, tell, read, write, truncate, flush).
    The first write the disk refuses is recorded in `failure`; it and every later write are kept in
    memory (so that what HDF5 reads back is what it wrote) and reported to HDF5 as done."""

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_RDWR)
        self._position = 0
        self.written = 0  # bytes on disk, up to the first failure
        self.failure: OSError | None = None
        self._kept: list[tuple[int, bytes]] = []  # (offset, data) in the order written

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self._position, os.SEEK_END: self._end()}[whence]
        self._position = base + offset
        return self._position

    def tell(self) -> int:
        return self._position

    def _end(self) -> int:
        return max([os.fstat(self._fd).st_size, *(offset + len(data) for offset, data in self._kept)])

    def write(self, data) -> int:
        data = bytes(data)
        if self.failure is None:
            try:
                done = 0
                while done < len(data):
                    done += os.pwrite(self._fd, data[done:], self._position + done)
                self.written = max(self.written, self._position + done)
            except OSError as error:
                self.failure = error
        if self.failure is not None:
            self._kept.append((self._position, data))
        self._position += len(data)
        return len(data)

    def read(self, size: int = -1) -> bytes:
        if size < 0:
            size = max(0, self._end() - self._position)
        start, stop = self._position, self._position + size
        data = bytearray(os.pread(self._fd, size, start))
        for offset, kept in self._kept:
            low, high = max(offset, start), min(offset + len(kept), stop)
            if low < high:
                data.extend(bytes(max(0, high - start - len(data))))
                data[low - start:high - start] = kept[low - offset:high - offset]
        self._position += len(data)
        return bytes(data)

    def truncate(self, size: int | None = None) -> int:
        size = self._position if size is None else size
        if self.failure is None:
            try:
                os.ftruncate(self._fd, size)
            except OSError as error:
                self.failure = error
        return size

    def flush(self) -> None:
        """Nothing to do: every write went to the kernel (or to memory) when it was made."""

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class AtomicHDF5:
    """An HDF5 file written with h5py (`self.file`) under a temporary name beside `path`; `commit()`
    moves it into place, `discard()` deletes it, and a `with` block does one or the other. Call
    `check()` after each piece written: a write the disk refused is raised there as WriteFailed."""

    def __init__(self, path: str | os.PathLike[str], needed_bytes: int | None = None) -> None:
        import h5py

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if needed_bytes is not None:
            check_space(self.path, needed_bytes)
        self._free_before = free_bytes(self.path.parent)
        self._tmp = _temporary(self.path)
        self._sink: _GuardedFile | None = None
        try:
            self._sink = _GuardedFile(self._tmp)
            self.file = h5py.File(self._sink, "w")
        except BaseException:
            self._remove()
            raise

    def _failure(self) -> WriteFailed | None:
        sink = self._sink
        if sink is None or sink.failure is None:
            return None
        return write_failed(self.path, sink.failure, sink.written, self._free_before)

    def check(self) -> None:
        if (failure := self._failure()) is not None:
            raise failure

    def commit(self) -> None:
        """Close the file and move it into place; a write refused on the way is raised (nothing moved)."""
        try:
            self.file.close()
            self.check()
            os.replace(self._tmp, self.path)
        finally:
            self._remove()

    def discard(self) -> None:
        """Close and delete the unfinished file; an older complete file under `path` stays untouched."""
        with contextlib.suppress(Exception):
            self.file.close()
        self._remove()

    def _remove(self) -> None:
        if self._sink is not None:
            self._sink.close()
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> AtomicHDF5:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
            return
        self.discard()
        failure = self._failure()
        if failure is not None and not isinstance(exc, KeyboardInterrupt | WriteFailed):
            # Whatever went wrong next (h5py reading back what it could not write, say) followed from it.
            raise failure from None


@contextlib.contextmanager
def atomic_hdf5(path: str | os.PathLike[str], needed_bytes: int | None = None) -> Iterator[AtomicHDF5]:
    """`with atomic_hdf5(path) as out:` write `out.file`, calling `out.check()` after each piece."""
    with AtomicHDF5(path, needed_bytes) as out:
        yield out


# -- appended lines ------------------------------------------------------------------------------------


class AppendFile:
    """A text file that grows by whole lines, unbuffered: `write(text)` appends all of `text` or, when
    the disk refuses part of it, cuts the file back to where it was and raises WriteFailed."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)

    def write(self, text: str, sync: bool = False) -> None:
        data = text.encode()
        start = os.lseek(self._fd, 0, os.SEEK_END)
        free_before = free_bytes(self.path)
        try:
            done = 0
            while done < len(data):
                done += os.write(self._fd, data[done:])
            if sync:
                os.fsync(self._fd)
        except OSError as error:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, start)
            raise WriteFailed(f"{self.path}: {error.strerror or error}: appending {_bytes(len(data))} failed "
                              f"with {_bytes(free_before)} free; free some space or write it elsewhere") from None

    def close(self) -> None:
        os.close(self._fd)

    def __enter__(self) -> AppendFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
