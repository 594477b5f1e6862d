"""Reading an HDF5 file that may be damaged: h5py's low-level failures become one line naming the file.

A bit flip or a truncation in an HDF5 file surfaces, wherever the reader happens to touch it, as a
RuntimeError, KeyError, OSError or TypeError from h5py's C layer ("Unable to synchronously open object
(bad object header version number)"), or as a field of the wrong type. `reading(path, error)` wraps a
reader's method so that each of these becomes the reader's own error class with the file's name and the
first line of h5py's message; the reader's own errors (already one line naming file and field) pass through.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

# What h5py raises for a damaged file; numpy's TypeError for a field of another dtype than expected.
DAMAGE = (RuntimeError, KeyError, OSError, TypeError)


def damaged(path: Path | str, error: type[Exception], cause: BaseException) -> Exception:
    text = str(cause).strip().strip("'\"")
    first = text.splitlines()[0] if text else type(cause).__name__
    return error(f"{path}: damaged or not as written by plans-py ({type(cause).__name__}: {first[:200]})")


def reading(error: type[Exception]) -> Callable[[F], F]:
    """Decorate a method of a reader with a `path` attribute: DAMAGE raised inside it becomes `error`."""

    def decorate(method: F) -> F:
        @functools.wraps(method)
        def wrapper(self, *args, **kwargs):
            try:
                return method(self, *args, **kwargs)
            except error:
                raise
            except DAMAGE as cause:
                # An OSError names its own file (e.g. the dataset's id.txt); the rest are the reader's.
                where = getattr(cause, "filename", None) or getattr(self, "path", None) or "(unknown file)"
                raise damaged(where, error, cause) from None

        return wrapper  # type: ignore[return-value]

    return decorate
