#!/usr/bin/env bash
# Set up .venv with the test tools and run the whole test suite (what CI runs).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev
venv="${QUADFLC_VENV:-.venv}"
echo "test: running the test suite (python -m pytest $*)" >&2
"$venv/bin/python" -m pytest "$@"
