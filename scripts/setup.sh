#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv and install the project into it.
#   scripts/setup.sh          runtime dependencies
#   scripts/setup.sh dev      plus the test tools (pytest, hypothesis, ruff, pyfuzzylite)
# Set QUADFLC_VENV to use another location, QUADFLC_CONSTRAINTS to use other pins (e.g. a CUDA torch).
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${QUADFLC_VENV:-.venv}"
constraints="${QUADFLC_CONSTRAINTS:-constraints-cpu.txt}"
extra=""
[ "${1:-}" = "dev" ] && extra="[dev]"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet -c "$constraints" -e ".$extra"
echo "installed into $venv" >&2
