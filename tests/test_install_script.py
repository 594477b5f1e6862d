"""scripts/install.sh (what `make install` runs) against a fake python: nothing is installed.

The fake answers the version query with $FAKE_VERSION, makes a "venv" whose bin/python is itself,
prints pip-like lines (a `WARNING: Location` one among them) and fails the pip install whose arguments
contain $FAKE_PIP_FAIL; the import check succeeds, as it would over an old install. Each call is
logged to $FAKE_LOG.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "scripts" / "install.sh"

FAKE_PYTHON = """#!/bin/bash
echo "$*" >> "$FAKE_LOG"
case "$1 $2" in
  "-c "*version_info*) echo "${FAKE_VERSION:-3.11.7}" ;;
  "-c "*) exit 0 ;;
  "-m venv") mkdir -p "$3/bin" && cp "$(readlink -f "$0")" "$3/bin/python" ;;
  "-m pip")
    echo "WARNING: Location '/nowhere' is ignored: it is either a non-existing path or lacks a specific scheme."
    echo "fake pip: $*"
    if [ -n "${FAKE_PIP_FAIL:-}" ] && [[ " $* " == *" $FAKE_PIP_FAIL "* ]]; then
      echo "ERROR: fake pip failed" >&2
      exit 1
    fi ;;
  *) echo "fake python: unexpected $*" >&2; exit 2 ;;
esac
"""


@pytest.fixture
def fake(tmp_path):
    """A bin directory holding a fake `python3`, and the environment that puts it first on PATH."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    python = bin_dir / "python3"
    python.write_text(FAKE_PYTHON)
    python.chmod(0o755)
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHON", "FAKE_PIP_FAIL")}
    env.update(PATH=f"{bin_dir}:/usr/bin:/bin", FAKE_LOG=str(tmp_path / "log"), FAKE_VERSION="3.11.7")
    return env


def run_install(env: dict, venv: Path, **extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(INSTALL), str(venv)], env={**env, **extra}, cwd=venv.parent,
                          capture_output=True, text=True, timeout=60)


def calls(env: dict) -> list[str]:
    log = Path(env["FAKE_LOG"])
    return log.read_text().splitlines() if log.exists() else []


def test_an_old_python_stops_before_anything_is_made(fake, tmp_path):
    venv = tmp_path / "venv"
    result = run_install(fake, venv, FAKE_VERSION="3.10.12")
    assert result.returncode != 0
    assert result.stderr == "install.sh: plans-py needs Python >= 3.11; python3 is 3.10.12 (set PYTHON=python3.11)\n"
    assert not venv.exists()
    assert not any("pip" in call or "venv" in call for call in calls(fake))


def test_PYTHON_names_the_interpreter_in_the_message(fake, tmp_path):
    python = Path(fake["PATH"].split(":")[0]) / "python3"
    result = run_install(fake, tmp_path / "venv", FAKE_VERSION="3.9.2", PYTHON=str(python))
    assert result.returncode != 0
    assert result.stderr.strip() == f"install.sh: plans-py needs Python >= 3.11; {python} is 3.9.2 " \
                                    "(set PYTHON=python3.11)"


def test_a_missing_python_is_one_line(fake, tmp_path):
    result = run_install(fake, tmp_path / "venv", PYTHON=str(tmp_path / "no-such-python"))
    assert result.returncode != 0
    assert result.stderr.strip() == (f"install.sh: plans-py needs Python >= 3.11; {tmp_path / 'no-such-python'} "
                                     "is not found or does not run (set PYTHON=python3.11)")


def test_an_existing_venv_of_an_old_python_is_named(fake, tmp_path):
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    shutil.copy(Path(fake["PATH"].split(":")[0]) / "python3", venv / "bin" / "python")
    result = run_install(fake, venv, FAKE_VERSION="3.10.12")
    assert result.returncode != 0
    assert result.stderr.strip() == (f"install.sh: plans-py needs Python >= 3.11; {venv}/bin/python is 3.10.12 "
                                     f"(remove {venv} and set PYTHON=python3.11)")


def test_a_good_install_runs_the_import_check_and_drops_only_the_location_warnings(fake, tmp_path):
    venv = tmp_path / "venv"
    result = run_install(fake, venv)
    assert result.returncode == 0, result.stderr
    assert (venv / "bin" / "python").exists()
    assert "WARNING: Location" not in result.stdout + result.stderr
    assert "fake pip: -m pip install --quiet --upgrade pip" in result.stdout
    assert "fake pip: -m pip install --quiet -e .[dev]" in result.stdout
    assert any(call.startswith("-c import plans_py") for call in calls(fake))


@pytest.mark.parametrize("failing, message", [("pip", "upgrading pip in"), ("-e", "pip install -e '.[dev]' into")])
def test_a_failed_pip_install_fails_install_sh(fake, tmp_path, failing, message):
    """Over an old install the import check would pass: pip's failure must end the script first."""
    venv = tmp_path / "venv"
    result = run_install(fake, venv, FAKE_PIP_FAIL=failing)
    assert result.returncode != 0
    assert "ERROR: fake pip failed" in result.stdout  # pip's own message still shows
    assert result.stderr.strip() == f"install.sh: {message} {venv} failed"
    assert not any(call.startswith("-c import plans_py") for call in calls(fake))


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_install_does_not_stamp_a_failed_install(fake, tmp_path):
    venv = tmp_path / "venv"
    result = subprocess.run(["make", "-C", str(ROOT), "install", f"VENV={venv}"], env={**fake, "FAKE_PIP_FAIL": "-e"},
                            capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert (venv / "bin" / "python").exists() and not (venv / ".installed").exists()
    result = subprocess.run(["make", "-C", str(ROOT), "install", f"VENV={venv}"], env=fake,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (venv / ".installed").exists()
