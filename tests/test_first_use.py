"""The first use of the compiled core: one line on stderr when it compiles, none when it is cached.

Each case runs in a new process with its own ``NUMBA_CACHE_DIR`` (an empty folder is a cold
machine).  The processes compile two small kernels of the core, not the env step (which takes
tens of seconds): the notice is sent on numba's first compile of any ``quad_env`` function.
"""

import os
import subprocess
import sys

from quad_env._numba_cache import COMPILE_NOTICE

NOTICE_START = COMPILE_NOTICE.split("(")[0]

#: compiles two kernels of the core (two notices would show up if it were sent per kernel)
COMPILE_TWO_KERNELS = """
import numpy as np
import quad_env
from quad_env.core import all_finite, clip_action
all_finite(np.zeros(3))
clip_action(np.zeros((1, 2)), 0, 0)
print("flown")
"""


def _run(code: str, cache: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, *args, "-c", code], env=env, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr
    assert "flown" in out.stdout
    return out


def test_the_first_compile_says_so_once_on_stderr_and_a_warm_cache_says_nothing(tmp_path):
    cache = str(tmp_path / "numba")
    cold = _run(COMPILE_TWO_KERNELS, cache, "-W", "error")  # a notice, not a warning: -W error does not fail
    lines = [line for line in cold.stderr.splitlines() if line.startswith(NOTICE_START)]
    assert len(lines) == 1, cold.stderr
    assert cache in lines[0] and "python -m quad_env.warmup" in lines[0]
    assert NOTICE_START not in cold.stdout
    warm = _run(COMPILE_TWO_KERNELS, cache)
    assert NOTICE_START not in warm.stderr, warm.stderr


def test_the_notice_can_be_silenced_with_logging(tmp_path):
    code = "import logging; logging.getLogger('quad_env').setLevel(logging.ERROR)\n" + COMPILE_TWO_KERNELS
    out = _run(code, str(tmp_path / "numba"))
    assert NOTICE_START not in out.stderr, out.stderr


def test_the_cli_shows_the_library_notice_once_on_its_console(tmp_path):
    """quadflc's note_compiling routes the library's line to the CLI's stderr console: the
    command and the library do not both say it."""
    code = "from quadflc.common import note_compiling\nnote_compiling()\nnote_compiling()\n" + COMPILE_TWO_KERNELS
    out = _run(code, str(tmp_path / "numba"))
    assert out.stderr.count(NOTICE_START) == 1, out.stderr
    assert "compiling the core (first run only)" not in out.stderr


WARM_UP_TWO_KERNELS = """
import sys
import numpy as np
from quad_env.core import all_finite, clip_action
from quad_env.warmup import warm_up
def tiny():
    all_finite(np.zeros(3))
    clip_action(np.zeros((1, 2)), 0, 0)
warm_up([("tiny", "two small kernels", tiny)], report=lambda line: print(line, file=sys.stderr))
print("flown")
"""


def test_the_warm_up_compiles_without_the_hint_to_run_the_warm_up(tmp_path):
    cold = _run(WARM_UP_TWO_KERNELS, str(tmp_path / "numba"))
    assert "quad_env.warmup: compiling the core into" in cold.stderr and "quad_env.warmup: tiny (two small kernels)" in cold.stderr
    assert NOTICE_START not in cold.stderr and "compiles them all ahead" not in cold.stderr, cold.stderr


def test_setup_says_what_it_installs_before_pip_runs(tmp_path):
    """scripts/setup.sh (which demo.sh and test.sh run first) names the packages before the quiet
    pip starts.  Run here against a stand-in venv whose pip only records its arguments."""
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    log = tmp_path / "pip.log"
    python = venv / "bin" / "python"
    python.write_text(f'#!/usr/bin/env bash\nif [ "$1 $2" = "-m pip" ]; then echo "pip $*" >> {log}; echo "(pip ran)" >&2; exit 0; fi\n'
                      f'exec {sys.executable} "$@"\n')
    python.chmod(0o755)
    env = dict(os.environ, QUADFLC_VENV=str(venv), QUADFLC_NO_WARMUP="1")
    out = subprocess.run(["bash", str(repo / "scripts" / "setup.sh"), "dev"], cwd=repo, env=env, capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    lines = out.stderr.splitlines()
    install = next(i for i, line in enumerate(lines) if line.startswith("setup: installing quadflc[dev,zoo]"))
    assert lines[install + 1] == "(pip ran)" and lines.index("setup: upgrading pip in " + str(venv)) < install
    for package in ("numpy", "numba", "gymnasium", "torch", "stable-baselines3", "pytest", "rl-zoo3"):
        assert package in lines[install]
    assert "--quiet -c constraints-cpu.txt -e .[dev,zoo]" in log.read_text()
