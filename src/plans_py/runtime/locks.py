"""One writer per output: an exclusive lock held for a whole `plans` run.

Two runs writing the same output at once (two `plans solve --out X`, two `plans generate` into one
directory, two `plans train --out` on one run directory) would interleave their results: duplicate
solution lines, a shard renamed under the other's feet. Each such command holds `fcntl.flock` on
`<output>.lock` (beside the file or directory) while it runs; a second one fails at once with one
line naming the process that holds it. flock locks belong to the open file, so the kernel drops them
when the holder exits in any way, SIGKILL included: a stale lock file never blocks anyone.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from plans_py.runtime.files import WriteFailed


class OutputLocked(ValueError):
    """Another process is writing the same output (a ValueError: the CLI shows it as one line)."""


def lock_path(output: str | os.PathLike[str]) -> Path:
    path = Path(output)
    return path.with_name(path.name + ".lock")


def _holder(fd: int) -> str:
    with contextlib.suppress(OSError, ValueError):
        text = os.pread(fd, 64, 0).decode().strip()
        if text:
            return f"process {int(text)}"
    return "another process"


@contextlib.contextmanager
def exclusive_lock(output: str | os.PathLike[str], what: str = "output") -> Iterator[Path]:
    """Hold the lock of `output` (a file or a directory, which need not exist yet) for the `with` block.

    The lock file holds the owner's pid and is removed on release. A process that opened the file
    just before it was removed may lock the removed inode; so after locking, the path must still name
    the locked file, else we try again on the new one."""
    path = lock_path(output)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise OutputLocked(
                f"{output}: the {what} is being written by {holder} (lock {path}); wait for it to finish or stop it"
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        try:
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as error:  # a full disk: one line naming the file, as every writer gives
            raise WriteFailed(f"{path}: {error.strerror}: the lock of {output} cannot be written; free some "
                              "space or write it elsewhere") from None
        yield path
    finally:
        # Unlink before unlocking, so that nobody can lock this inode once it is no longer the path's.
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)
