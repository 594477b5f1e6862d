#!/usr/bin/env bash
# Create or update the project's virtual environment from pyproject.toml.
# The Makefile and docker/Dockerfile both run this script, so CI exercises the image's install steps.
#   scripts/install.sh [VENV_DIR]   (default .venv)
set -euo pipefail
venv=${1:-.venv}
python=${PYTHON:-python3}
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
# torch is pinned in pyproject.toml (a CPU build on our machines); CUDA users install their own first.
"$venv/bin/python" -m pip install --quiet -e ".[dev]" 2>&1 | grep -v '^WARNING: Location' || true
"$venv/bin/python" -c "import plans_py, torch, h5py, z3, sexpdata" \
  || { echo "install.sh: the environment in $venv is incomplete" >&2; exit 1; }
