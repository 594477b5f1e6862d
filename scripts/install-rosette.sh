#!/usr/bin/env bash
# Install Rosette 4 from the Racket package catalog and point it at the z3 of the z3-solver wheel
# (Debian's z3 4.8.12 fails to decode some models). Needs racket (apt-get install racket).
#   scripts/install-rosette.sh [VENV_DIR]   (default .venv)
set -euo pipefail
venv=${1:-.venv}
command -v raco >/dev/null || { echo "install-rosette.sh: raco not found; apt-get install racket" >&2; exit 1; }
raco pkg install --auto --skip-installed --no-docs rosette
# Rosette looks for its solver at <package>/bin/z3, beside the `rosette` collection.
package_dir=$(dirname "$(racket -e '(display (path->string (collection-file-path "main.rkt" "rosette")))')")/..
z3="$venv/bin/z3"  # the z3-solver wheel installs its binary there
[ -x "$z3" ] || { echo "install-rosette.sh: $z3 not found (pip install z3-solver into $venv)" >&2; exit 1; }
mkdir -p "$package_dir/bin"
ln -sf "$(readlink -f "$z3")" "$package_dir/bin/z3"
racket -l racket/base -l rosette -e '(void)'
echo "Rosette installed; z3: $z3"
