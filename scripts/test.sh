#!/usr/bin/env bash
# Set up .venv with the test tools and run the whole test suite (what CI runs).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev
venv="${QUADFLC_VENV:-.venv}"
"$venv/bin/python" -m pytest "$@"
