#!/usr/bin/env bash
# Create or update the project's virtual environment from pyproject.toml.
# The Makefile and docker/Dockerfile both run this script, so CI exercises the image's install steps.
#   scripts/install.sh [VENV_DIR]   (default .venv; PYTHON picks the interpreter, default python3)
set -euo pipefail
venv=${1:-.venv}
python=${PYTHON:-python3}

# pyproject.toml's requires-python, checked before anything is made: pip's own refusal comes after a
# venv exists and is many lines long.
needs_python() {  # INTERPRETER HINT
  local version major minor
  if ! version=$("$1" -c 'import sys; print(*sys.version_info[:3], sep=".")' 2>/dev/null); then
    echo "install.sh: plans-py needs Python >= 3.11; $1 is not found or does not run ($2)" >&2
    exit 1
  fi
  IFS=. read -r major minor _ <<<"$version"
  if (( major < 3 || (major == 3 && minor < 11) )); then
    echo "install.sh: plans-py needs Python >= 3.11; $1 is $version ($2)" >&2
    exit 1
  fi
}

if [ -x "$venv/bin/python" ]; then
  needs_python "$venv/bin/python" "remove $venv and set PYTHON=python3.11"
else
  needs_python "$python" "set PYTHON=python3.11"
  "$python" -m venv "$venv"
fi

# pip's output without its "WARNING: Location ... is ignored" lines (an index or find-links location
# of the machine's pip configuration that does not exist); the braces keep grep's status (1 when
# every line is dropped) out of the pipeline, so under pipefail its status is pip's.
pip_install() {
  "$venv/bin/python" -m pip install --quiet "$@" 2>&1 | { grep -v '^WARNING: Location' || true; }
}
pip_install --upgrade pip || { echo "install.sh: upgrading pip in $venv failed" >&2; exit 1; }
# torch is pinned in pyproject.toml; pip keeps a torch 2.13.0 already in the venv, so a CPU-only or other
# CUDA build installed there first stays (README, "Set-up").
pip_install -e ".[dev]" || { echo "install.sh: pip install -e '.[dev]' into $venv failed" >&2; exit 1; }
"$venv/bin/python" -c "import plans_py, torch, h5py, z3, sexpdata" \
  || { echo "install.sh: the environment in $venv is incomplete" >&2; exit 1; }
