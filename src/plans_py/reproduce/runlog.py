"""RUN_DIR/log.txt: what each `plans reproduce` invocation did, for reading after the fact.

One header line per invocation (`== TIME plans reproduce ARGS`), then per stage that runs: its
command, everything it printed on stdout and stderr (a progress bar as its last state before each
newline; blank lines left out), and a closing line with its start time, wall seconds and exit code.
The file is only ever appended to, one line at a time, each written through to the OS as it comes,
so a run that crashes or is killed leaves every line it had printed.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import TextIO

HEADER = "== "
OUTPUT_INDENT = "  | "


def now() -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S")


class RunLog:
    """Appends to one log file; safe to feed from the threads that read a stage's two pipes."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        # Line buffered: every complete line reaches the file when it is written.
        self._file: TextIO = open(path, "a", encoding="utf-8", buffering=1)  # noqa: SIM115 (closed by close())
        self._lock = threading.Lock()
        self._partial: dict[str, str] = {}

    def line(self, text: str) -> None:
        with self._lock:
            for part in text.splitlines() or [""]:
                self._file.write(part + "\n")

    def header(self, argv: list[str]) -> None:
        self.line(f"{HEADER}{now()} plans {' '.join(argv)}")

    def output(self, stream: str, text: str) -> None:
        """Part of a stage's output on `stream`: whole lines are written; a line a carriage return
        rewrote (a progress bar) keeps what it showed last."""
        with self._lock:
            pending = self._partial.get(stream, "") + text
            *lines, rest = pending.split("\n")
            for line in lines:
                if shown := _shown(line):  # blank lines (one that ends a progress bar) say nothing here
                    self._file.write(OUTPUT_INDENT + shown + "\n")
            self._partial[stream] = rest

    def end_output(self) -> None:
        """Write what a stage left without a final newline."""
        with self._lock:
            for stream in sorted(self._partial):
                if (rest := _shown(self._partial[stream])).strip():
                    self._file.write(OUTPUT_INDENT + rest + "\n")
            self._partial.clear()

    def close(self) -> None:
        with self._lock:
            self._file.close()


def _shown(line: str) -> str:
    """A line as a terminal last showed it: the text after its last carriage return that has any."""
    parts = [part for part in line.rstrip("\r").split("\r") if part.strip()]
    return parts[-1] if parts else ""
