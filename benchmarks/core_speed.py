"""Core speed (issue 2): cold compile time, one 60 s scenario, the batched FLC + RK4 step.
Prints a Markdown table; the logic lives in quadflc/bench_core.py (also `quadflc bench`).

    python benchmarks/core_speed.py [--quick]
"""

import sys

from quadflc.bench_core import main

if __name__ == "__main__":
    sys.exit(main())
