#!/usr/bin/env bash
# Set up .venv and run the main job: fly the paper's four scenarios with the FLC, print the
# metrics table and write the paper-style figures to out/ (pass --out DIR to change).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
venv="${QUADFLC_VENV:-.venv}"
echo "demo: flying the four paper scenarios with the FLC (quadflc paper $*)" >&2
"$venv/bin/quadflc" paper "$@"
