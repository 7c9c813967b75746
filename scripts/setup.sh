#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv and install the package
# with the extras given as arguments, e.g. `bash scripts/setup.sh dev`.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
extras=$(IFS=,; echo "$*")
spec="."
if [ -n "$extras" ]; then spec=".[$extras]"; fi
.venv/bin/python -m pip install --quiet -c constraints.txt -e "$spec"
