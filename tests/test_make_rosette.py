"""`make test-rosette` (part of `make test`): the Racket files' rackunit tests run with the z3 the Python
side would give Rosette, and a missing optional tool (raco, Rosette, any z3) is one skip line, exit 0.

A fake `raco` stands in for `raco test` and records the $PLANS_Z3 it was given; a fake `racket`
(through the Makefile's RACKET) answers whether Rosette loads and whether Rosette has its own bin/z3.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from plans_py.synth.rosette_backend import find_z3

ROOT = Path(__file__).resolve().parents[1]
MAKE = shutil.which("make")
REAL_VENV = Path(sys.executable).parent.parent

pytestmark = pytest.mark.skipif(MAKE is None, reason="needs make")

FAKE_RACO = """#!/bin/sh
echo "PLANS_Z3=${PLANS_Z3-unset} $*" >> "$FAKE_LOG"
echo "fake raco $*"
"""

# Rosette loads where $FAKE_ROSETTE is 1; the expression that asks for Rosette's own bin/z3 is true
# where $FAKE_OWN_Z3 is 1.
FAKE_RACKET = """#!/bin/sh
case "$*" in
  *bin*z3*) [ "$FAKE_OWN_Z3" = 1 ] ;;
  *rosette*) [ "$FAKE_ROSETTE" = 1 ] ;;
  *) exit 2 ;;
esac
"""


def write_script(path: Path, text: str) -> Path:
    path.write_text(text)
    path.chmod(0o755)
    return path


@pytest.fixture
def fakes(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    write_script(bin_dir / "raco", FAKE_RACO)
    racket = write_script(tmp_path / "fake-racket", FAKE_RACKET)
    return bin_dir, racket, tmp_path / "raco.log"


def make_test_rosette(path: str, venv: Path, log: Path, **env: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    base = {key: value for key, value in os.environ.items() if key not in ("PLANS_Z3", "RACO", "RACKET", "MAKEFLAGS")}
    result = subprocess.run([MAKE, "-s", "-C", str(ROOT), "test-rosette", f"VENV={venv}"],
                            env={**base, "PATH": path, "FAKE_LOG": str(log), **env},
                            capture_output=True, text=True, timeout=120)
    return result, (log.read_text().splitlines() if log.exists() else [])


def test_without_raco_it_skips(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    result, _ = make_test_rosette(str(empty), REAL_VENV, tmp_path / "log")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("test-rosette: skipped, raco (Racket) is not on PATH")


def test_without_rosette_it_skips(fakes):
    bin_dir, racket, log = fakes
    result, calls = make_test_rosette(str(bin_dir), REAL_VENV, log, RACKET=str(racket), FAKE_ROSETTE="0")
    assert result.returncode == 0, result.stderr
    assert result.stdout == f"test-rosette: skipped, Rosette is not installed for {racket} (raco pkg install rosette)\n"
    assert calls == []


def test_without_any_z3_it_skips(fakes, tmp_path):
    """No venv (so no wheel's z3), no z3 on PATH, none in Rosette's package: an offline install."""
    bin_dir, racket, log = fakes
    result, calls = make_test_rosette(str(bin_dir), tmp_path / "no-venv", log, RACKET=str(racket),
                                      FAKE_ROSETTE="1", FAKE_OWN_Z3="0")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("test-rosette: skipped, no z3 for Rosette: none from $PLANS_Z3, beside ")
    assert calls == []


def test_rosette_own_z3_where_there_is_no_other(fakes, tmp_path):
    bin_dir, racket, log = fakes
    result, calls = make_test_rosette(str(bin_dir), tmp_path / "no-venv", log, RACKET=str(racket),
                                      FAKE_ROSETTE="1", FAKE_OWN_Z3="1")
    assert result.returncode == 0, result.stderr
    assert "test-rosette: z3 Rosette's own" in result.stdout
    assert calls == ["PLANS_Z3=unset test src/plans_py/rosette"]


def test_the_rackunit_tests_get_the_python_sides_z3(fakes):
    """The venv's python answers with find_z3 (the z3-solver wheel's z3 beside it), even where Rosette
    has a z3 of its own."""
    bin_dir, racket, log = fakes
    z3 = find_z3()
    if z3 is None:
        pytest.skip("this environment has no z3 for the Python side")
    result, calls = make_test_rosette(f"{bin_dir}:/usr/bin:/bin", REAL_VENV, log, RACKET=str(racket),
                                      FAKE_ROSETTE="1", FAKE_OWN_Z3="1")
    assert result.returncode == 0, result.stderr
    assert f"test-rosette: z3 {z3}" in result.stdout
    assert calls == [f"PLANS_Z3={z3} test src/plans_py/rosette"]


def test_PLANS_Z3_wins(fakes, tmp_path):
    bin_dir, racket, log = fakes
    z3 = write_script(tmp_path / "my-z3", "#!/bin/sh\n")
    result, calls = make_test_rosette(f"{bin_dir}:/usr/bin:/bin", REAL_VENV, log, RACKET=str(racket),
                                      FAKE_ROSETTE="1", PLANS_Z3=str(z3))
    assert result.returncode == 0, result.stderr
    assert calls == [f"PLANS_Z3={z3} test src/plans_py/rosette"]


@pytest.mark.rosette
def test_the_real_racket_answers_the_makefiles_questions(fakes, tmp_path):
    """Racket's own answers to the two questions (does Rosette load, has it a bin/z3), where Rosette has
    one only; raco stays the fake, so no rackunit test runs here (make test runs them)."""
    bin_dir, _, log = fakes
    racket = shutil.which("racket")
    own = subprocess.run([racket, "-l", "racket/base", "-e",
                          '(display (path->string (simplify-path (build-path (collection-file-path "main.rkt" '
                          '"rosette") (quote up) (quote up) "bin" "z3") #f)))'], capture_output=True, text=True)
    if not Path(own.stdout).exists():
        pytest.skip(f"Rosette has no bin/z3 ({own.stdout})")
    result, calls = make_test_rosette(str(bin_dir), tmp_path / "no-venv", log, RACKET=racket)
    assert result.returncode == 0, result.stderr
    assert "test-rosette: z3 Rosette's own" in result.stdout
    assert calls == ["PLANS_Z3=unset test src/plans_py/rosette"]
