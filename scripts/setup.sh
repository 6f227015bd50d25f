#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv, install the project into it, and
# compile the numba core ahead (python -m quad_env.warmup: about a minute of CPU once per machine
# and version of the core; a few seconds when it is cached), so the first env step, simulate()
# and vector env do not wait for the compiler.
#   scripts/setup.sh          runtime dependencies
#   scripts/setup.sh dev      plus the test tools (pytest, hypothesis, ruff, pyfuzzylite) and the zoo
#                             extra (rl-zoo3, which tests/test_zoo.py runs)
# Set QUADFLC_VENV to use another location, QUADFLC_CONSTRAINTS to use other pins (e.g. a CUDA torch),
# QUADFLC_NO_WARMUP=1 to skip the compilation, QUADFLC_PIP_VERBOSE=1 to see pip's own output.
# Each step says on stderr what it does before it starts.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${QUADFLC_VENV:-.venv}"
constraints="${QUADFLC_CONSTRAINTS:-constraints-cpu.txt}"
extra=""
extras=""
[ "${1:-}" = "dev" ] && extra="[dev,zoo]" && extras="dev zoo"
quiet="--quiet"
[ -n "${QUADFLC_PIP_VERBOSE:-}" ] && quiet=""
say() { echo "setup: $*" >&2; }
if [ ! -x "$venv/bin/python" ]; then
  say "creating the virtual environment $venv"
  python3 -m venv "$venv"
fi
say "upgrading pip in $venv"
"$venv/bin/python" -m pip install $quiet --upgrade pip
# the packages pyproject.toml lists (the runtime's, then the extras'), by name
packages=$("$venv/bin/python" - $extras <<'PY'
import re, sys
text = open("pyproject.toml").read()
def names(block):
    return [re.split(r"[\s<>=!~\[;]", d, maxsplit=1)[0] for d in re.findall(r'^\s*"([^"]+)"', block, re.M)]
blocks = [re.search(r"^dependencies = \[(.*?)^\]", text, re.S | re.M).group(1)]
blocks += [re.search(rf"^{e} = \[(.*?)^\]", text, re.S | re.M).group(1) for e in sys.argv[1:]]
print(", ".join(n for b in blocks for n in names(b)))
PY
)
say "installing quadflc$extra into $venv with pip, pinned by $constraints (torch: the CPU build): $packages" \
    "and what they need (about a minute the first time, seconds when they are there)"
"$venv/bin/python" -m pip install $quiet -c "$constraints" -e ".$extra"
say "installed into $venv"
if [ -z "${QUADFLC_NO_WARMUP:-}" ]; then
  say "compiling the numba core ahead (python -m quad_env.warmup)"
  "$venv/bin/python" -m quad_env.warmup
fi
