"""Shared fixtures: small generated datasets, made once per test session."""

from __future__ import annotations

import itertools
import shutil

import pytest

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_generator import generate


@pytest.fixture(scope="session")
def first_programs():
    """The first 2,000 programs of the default seed-123 stream (in memory, no files)."""
    return list(itertools.islice(generate(KarelDatasetConfig()), 2000))


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A 60-program dataset directory written by the real writer."""
    from plans_py.data.karel_dataset import generate_dataset

    out = tmp_path_factory.mktemp("karel") / "ds"
    generate_dataset(out, KarelDatasetConfig(num_train=40, num_test=10, num_val=10))
    yield out
    shutil.rmtree(out, ignore_errors=True)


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
