"""Shared fixtures: small generated datasets and programs of the default stream, made once per test session."""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_generator import GeneratedProgram, generate


class StreamPrefix:
    """The first n programs of the default seed-123 stream, drawn lazily: a session pays once for the
    longest prefix any of its tests asks for, and a test run alone only for its own."""

    def __init__(self) -> None:
        self._stream = generate(KarelDatasetConfig())
        self._programs: list[GeneratedProgram] = []

    def __call__(self, n: int) -> list[GeneratedProgram]:
        while len(self._programs) < n:
            self._programs.append(next(self._stream))
        return self._programs[:n]


@pytest.fixture(scope="session")
def stream_prefix() -> StreamPrefix:
    return StreamPrefix()


@pytest.fixture(scope="session")
def first_programs(stream_prefix: StreamPrefix) -> list[GeneratedProgram]:
    """The first 2,000 programs of the default seed-123 stream (in memory, no files)."""
    return stream_prefix(2000)


@pytest.fixture(scope="session")
def karel_dataset(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., Path]]:
    """`karel_dataset(num_train, num_test, num_val)`: a Karel dataset directory of the default stream written
    by the real writer, made once per session for each size. Shared: a test that changes one copies it."""
    from plans_py.data.karel_dataset import generate_dataset

    made: dict[tuple[int, int, int], Path] = {}

    def make(num_train: int, num_test: int, num_val: int) -> Path:
        key = (num_train, num_test, num_val)
        if key not in made:
            out = tmp_path_factory.mktemp("karel") / "ds"
            generate_dataset(out, KarelDatasetConfig(num_train=num_train, num_test=num_test, num_val=num_val))
            made[key] = out
        return made[key]

    yield make
    for path in made.values():
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="session")
def karel_oracle_k6(karel_dataset: Callable[..., Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Oracle specs (k = 6) of the first 40 test programs of the default stream: the input of
    tests/test_answers.py's reference answers, and of the program-choice tests."""
    from plans_py.synth.oracle import oracle_specs

    path = tmp_path_factory.mktemp("oracle_k6") / "oracle.h5"
    oracle_specs(karel_dataset(1, 40, 1), path, k=6)
    return path


@pytest.fixture(scope="session")
def tiny_dataset(karel_dataset: Callable[..., Path]) -> Path:
    """A 60-program dataset directory (40 / 10 / 10) written by the real writer."""
    return karel_dataset(40, 10, 10)


def rosette_available() -> tuple[bool, str]:
    if shutil.which("racket") is None:
        return False, "racket is not installed (apt-get install racket)"
    import subprocess

    try:
        subprocess.run(["racket", "-l", "racket/base", "-l", "rosette", "-e", "(void)"], check=True,
                       capture_output=True, timeout=120)
    except (subprocess.SubprocessError, OSError):
        return False, "Rosette is not installed (raco pkg install rosette)"
    return True, ""


def pytest_collection_modifyitems(config, items):
    ok, reason = rosette_available() if any("rosette" in item.keywords for item in items) else (True, "")
    if ok:
        return
    skip = pytest.mark.skip(reason=reason)
    for item in items:
        if "rosette" in item.keywords:
            item.add_marker(skip)
